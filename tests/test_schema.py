"""desmrta.spec.schema: types, bounds, unions, unknown keys, and the field path in every error."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import pytest

from desmrta.errors import SpecError, UnknownNameError, UserError, describe
from desmrta.spec.model import Distribution, HumanSpec, RobotSpec, ScenarioSpec
from desmrta.spec.schema import convert, field_docs, parse, spec_field

FILE = "scenario.toml"


@dataclass(frozen=True)
class Inner:
    rate_hz: float = spec_field(1.0, gt=0.0, doc="a rate")
    flag: bool = spec_field(False, doc="a switch")


@dataclass(frozen=True)
class Outer:
    name: str = spec_field(min_len=1, doc="required, non-empty")
    count: int = spec_field(1, ge=0, le=10, doc="0 to 10")
    ratio: float = spec_field(0.5, ge=0.0, lt=1.0, doc="[0, 1)")
    where: str | tuple[float, float] = spec_field("home", doc="a name or [x, y]")
    delay: float | Distribution = spec_field(0.0, doc="fixed or drawn")
    mode: Literal["a", "b"] = spec_field("a", doc="a or b")
    points: tuple[tuple[float, float], ...] = spec_field((), doc="some [x, y]")
    items: tuple[Inner, ...] = spec_field((), min_len=0, doc="tables")
    inner: Inner = spec_field(default_factory=Inner)
    extra: Mapping[str, Any] = spec_field(default_factory=dict, doc="free-form")


def test_defaults_and_frozen() -> None:
    out = parse(Outer, {"name": "x"}, file=FILE)
    assert out == Outer(name="x")
    assert out.inner == Inner()
    with pytest.raises(dataclasses.FrozenInstanceError):
        out.name = "y"  # type: ignore[misc]


def test_values_are_converted() -> None:
    out = parse(
        Outer,
        {
            "name": "x",
            "count": 3,
            "ratio": 0,  # an integer is a number
            "where": [1, 2.5],
            "delay": {"kind": "uniform", "low": 1.0, "high": 2.0},
            "mode": "b",
            "points": [[0, 0], [1, 1]],
            "items": [{"rate_hz": 2}, {}],
            "inner": {"flag": True},
            "extra": {"k": [1, 2]},
        },
        file=FILE,
    )
    assert out.ratio == 0.0 and isinstance(out.ratio, float)
    assert out.where == (1.0, 2.5)
    assert out.delay == Distribution(kind="uniform", low=1.0, high=2.0)
    assert out.points == ((0.0, 0.0), (1.0, 1.0))
    assert out.items == (Inner(rate_hz=2.0), Inner())
    assert out.inner.flag is True
    assert out.extra["k"] == [1, 2]
    with pytest.raises(TypeError):
        out.extra["k"] = 3  # type: ignore[index]


@pytest.mark.parametrize(
    ("data", "field", "expected", "found"),
    [
        ({"name": 3}, "name", "a string", "3"),
        ({"name": ""}, "name", "a non-empty string", "''"),
        ({"name": "x", "count": 1.5}, "count", "an integer ≥ 0 and ≤ 10", "1.5"),
        ({"name": "x", "count": True}, "count", "an integer", "true"),
        ({"name": "x", "count": 11}, "count", "≤ 10", "11"),
        ({"name": "x", "count": -1}, "count", "≥ 0", "-1"),
        ({"name": "x", "ratio": 1.0}, "ratio", "a number ≥ 0 and < 1", "1.0"),
        ({"name": "x", "ratio": "half"}, "ratio", "a number", "'half'"),
        ({"name": "x", "ratio": float("nan")}, "ratio", "a number", "nan"),
        ({"name": "x", "ratio": float("inf")}, "ratio", "a number", "inf"),
        ({"name": "x", "inner": {"rate_hz": 0}}, "inner.rate_hz", "a number > 0", "0.0"),
        ({"name": "x", "inner": {"flag": "yes"}}, "inner.flag", "true or false", "'yes'"),
        ({"name": "x", "inner": 5}, "inner", "a table", "5"),
        ({"name": "x", "where": 5}, "where", "a string or an array of 2 numbers", "5"),
        ({"name": "x", "where": [1, 2, 3]}, "where", "an array of 2 numbers", "[1, 2, 3]"),
        ({"name": "x", "where": [1, "b"]}, "where[1]", "a number", "'b'"),
        ({"name": "x", "delay": "soon"}, "delay", "a number or a table", "'soon'"),
        ({"name": "x", "delay": {"low": -1}}, "delay.low", "a number ≥ 0", "-1.0"),
        ({"name": "x", "mode": 1}, "mode", "one of 'a', 'b'", "1"),
        ({"name": "x", "points": [[0, 0], [1]]}, "points[1]", "an array of 2 numbers", "[1]"),
        ({"name": "x", "points": "none"}, "points", "an array of", "'none'"),
        ({"name": "x", "items": [{}, {"rate_hz": -2}]}, "items[1].rate_hz", "> 0", "-2.0"),
        ({"name": "x", "items": {"rate_hz": 1}}, "items", "an array of tables", "a table"),
        ({"name": "x", "extra": []}, "extra", "a table", "an empty array"),
        ({}, "name", "a string", "nothing"),
    ],
)
def test_bad_values_name_field_expected_and_found(
    data: dict[str, Any], field: str, expected: str, found: str
) -> None:
    with pytest.raises(SpecError) as info:
        parse(Outer, data, file=FILE)
    err = info.value
    assert err.file == FILE
    assert err.field == field
    assert expected in err.expected
    assert str(err) == f"{FILE}: {field}: expected {err.expected}, found {found}"


def test_top_level_must_be_a_table() -> None:
    with pytest.raises(SpecError, match=r"\(top level\): expected a table, found \[1, 2\]"):
        parse(Outer, [1, 2], file=FILE)


@pytest.mark.parametrize(
    ("data", "field", "suggestion"),
    [
        ({"name": "x", "cuont": 1}, "cuont", "'count'"),
        ({"name": "x", "inner": {"rate": 1}}, "inner.rate", "'rate_hz'"),
        ({"name": "x", "items": [{}, {"flags": True}]}, "items[1].flags", "'flag'"),
        ({"name": "x", "delay": {"kind": "uniform", "hi": 2}}, "delay.hi", "'high'"),
    ],
)
def test_unknown_keys_get_did_you_mean(data: dict[str, Any], field: str, suggestion: str) -> None:
    with pytest.raises(UnknownNameError) as info:
        parse(Outer, data, file=FILE)
    assert info.value.field == field
    assert f"did you mean {suggestion}" in str(info.value)
    assert str(info.value).startswith(f"{FILE}: {field}: unknown key")


def test_unknown_literal_value_lists_the_choices() -> None:
    with pytest.raises(UnknownNameError, match=r"mode: unknown value 'c'; known: 'a', 'b'"):
        parse(Outer, {"name": "x", "mode": "c"}, file=FILE)


def test_union_prefers_the_member_of_the_right_shape() -> None:
    assert convert(float | Distribution, 2, file=FILE, path="d") == 2.0
    assert convert(float | Distribution, {"kind": "fixed", "value": 3}, file=FILE, path="d") == (
        Distribution(kind="fixed", value=3.0)
    )
    assert convert(str | tuple[float, float], "dock", file=FILE, path="p") == "dock"
    assert convert(float | tuple[float, float], [0.6, 0.9], file=FILE, path="s") == (0.6, 0.9)


def test_unsupported_hint_is_a_bug_not_a_user_error() -> None:
    with pytest.raises(TypeError):
        convert(set[int], [1], file=FILE, path="x")


def test_scenario_spec_paths_in_arrays() -> None:
    data = {
        "world": ".",
        "robots": [{"id": "r1", "start": "a"}, {"id": "r2", "start": "b", "speed_mps": 0}],
        "tasks": [{"id": "t1", "location": "c"}],
    }
    with pytest.raises(SpecError) as info:
        parse(ScenarioSpec, data, file=FILE)
    assert (
        str(info.value) == f"{FILE}: robots[1].speed_mps: expected a number > 0 and ≤ 5, found 0.0"
    )


def test_scenario_spec_needs_robots_and_tasks() -> None:
    with pytest.raises(SpecError, match=r"robots: expected an array of tables with at least 1"):
        parse(ScenarioSpec, {"world": ".", "robots": [], "tasks": []}, file=FILE)


def test_spec_errors_are_user_errors_with_exit_status_2() -> None:
    with pytest.raises(UserError) as info:
        parse(RobotSpec, {"id": "r", "start": "a", "speed_mps": -1}, file=FILE)
    assert info.value.exit_code == 2


def test_human_speed_range_and_delay_table() -> None:
    h = parse(
        HumanSpec,
        {"id": "h", "route": ["a", [1, 2]], "speed_mps": [0.6, 0.9], "start_delay_s": 1},
        file=FILE,
    )
    assert h.route == ("a", (1.0, 2.0))
    assert h.speed_mps == (0.6, 0.9)
    assert h.start_delay_s == 1.0


def test_describe_shows_short_arrays_as_written() -> None:
    assert describe([2.0, 2.0]) == "[2.0, 2.0]"
    assert describe(("a", True)) == "['a', true]"
    assert describe([[1, 2], [3, 4]]) == "an array of 2"
    assert describe(list(range(10))) == "an array of 10"
    assert describe([]) == "an empty array"
    assert describe({"a": 1}) == "a table"
    assert describe(None) == "nothing"


def test_field_docs_cover_every_field() -> None:
    docs = field_docs(Inner)
    assert docs == [("rate_hz", "a rate", 1.0), ("flag", "a switch", False)]
    for name, doc, _ in field_docs(RobotSpec):
        assert doc, f"RobotSpec.{name} has no doc"
