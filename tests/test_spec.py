"""desmrta.spec.model: docs/scenarios.md documents every field, with its default, by section."""

from __future__ import annotations

import dataclasses
import inspect
import re
from pathlib import Path

import pytest

from desmrta.spec import model as spec

DOC = Path(__file__).resolve().parents[1] / "docs" / "scenarios.md"

#: spec dataclass → the heading of its table in docs/scenarios.md
SECTIONS = {
    "ScenarioSpec": "Top level",
    "RobotSpec": "`[[robots]]`",
    "TaskSpec": "`[[tasks]]`",
    "HumanSpec": "`[[humans]]`",
    "Distribution": "Distributions (`start_delay_s = {…}`)",
    "RatesSpec": "`[rates]`",
    "NavigationSpec": "`[navigation]`",
    "CommsSpec": "`[comms]`",
    "TrackingSpec": "`[tracking]`",
    "MarketSpec": "`[market]`",
    "TraceSpec": "`[trace]`",
    "FaultsSpec": "`[faults]`",
    "LatencySpec": "`faults.latency = {…}`",
    "RobotFailure": "`[[faults.robot_failures]]`",
    "Slowdown": "`[[faults.slowdowns]]`",
    "Partition": "`[[faults.partitions]]`",
    "InvariantsSpec": "`[invariants]`",
}


def spec_classes() -> list[type]:
    return [
        obj
        for _, obj in inspect.getmembers(spec, inspect.isclass)
        if dataclasses.is_dataclass(obj) and obj.__module__ == spec.__name__
    ]


def doc_sections() -> dict[str, str]:
    text = DOC.read_text(encoding="utf-8")
    parts = re.split(r"^### (.+)$", text, flags=re.MULTILINE)
    return {parts[i].strip(): parts[i + 1] for i in range(1, len(parts), 2)}


def test_every_spec_class_has_a_section() -> None:
    assert {c.__name__ for c in spec_classes()} == set(SECTIONS)
    assert set(SECTIONS.values()) <= set(doc_sections())


@pytest.mark.parametrize("cls", spec_classes(), ids=lambda c: c.__name__)
def test_every_field_is_documented_with_its_default(cls: type) -> None:
    section = doc_sections()[SECTIONS[cls.__name__]]
    rows = {
        m.group(1): m.group(0) for m in re.finditer(r"^\| `(\w+)` \|.*$", section, re.MULTILINE)
    }
    fields = dataclasses.fields(cls)
    assert set(rows) == {f.name for f in fields}, "docs/scenarios.md is out of date"
    for f in fields:
        row = rows[f.name]
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            assert "**required**" in row, f.name
        elif isinstance(f.default, bool):
            assert f"`{str(f.default).lower()}`" in row, f.name
        elif isinstance(f.default, int | float):
            assert f"`{f.default:g}`" in row, f"{cls.__name__}.{f.name}: default {f.default:g}"
        elif isinstance(f.default, str):
            assert f'`"{f.default}"`' in row, f.name
        doc = f.metadata.get("doc", "")
        if doc:
            assert doc in row, f"{cls.__name__}.{f.name}: the doc line differs"
