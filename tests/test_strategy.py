"""desmrta.MarketStrategy's building blocks, and the public API the built-in strategies use."""

from __future__ import annotations

import re
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import desmrta
from desmrta import MarketStrategy

ROOT = Path(__file__).resolve().parents[1]
INTERNAL = re.compile(r"^\s*(from|import) desmrta\.(?!testing\b)(\w+)", re.MULTILINE)


class StubAgent:
    """Records what a strategy asks of its robot."""

    def __init__(self) -> None:
        self.calls: list[tuple[Any, ...]] = []
        self.now = 3.0

    def count(self, counter: str, n: int = 1) -> None:
        self.calls.append(("count", counter, n))

    def stop(self, reason: str = "") -> None:
        self.calls.append(("stop", reason))

    def resume(self) -> None:
        self.calls.append(("resume",))

    def trace(self, kind: str, **fields: Any) -> None:
        self.calls.append(("trace", kind, fields))


def market_strategy(plan: list[str]) -> tuple[MarketStrategy, StubAgent]:
    s = MarketStrategy("robot1", allow_lift=True)
    s.market.plan = list(plan)
    agent = StubAgent()
    s.market.rebid = lambda a, task: agent.calls.append(("rebid", task))
    s.market.execute = lambda a: agent.calls.append(("execute",))
    return s, agent


def test_stop_and_rebid_counts_stops_rebids_and_waits_on_the_active_task() -> None:
    s, agent = market_strategy(["t2", "t1"])
    s.stop_and_rebid(agent, "t1", "too risky")
    assert agent.calls == [("count", "rebids", 1), ("stop", "too risky"), ("rebid", "t1")]
    assert s.waiting_for == "t2" and s.active == "t2" and s.plan == ("t2", "t1")


def test_wait_or_resume_waits_while_asked_then_resumes_with_a_wait_end() -> None:
    s, agent = market_strategy(["t1"])
    s.stop_and_rebid(agent, "t1", "")
    agent.calls.clear()
    s.wait_or_resume(agent, lambda t: True)
    assert agent.calls == [] and s.waiting_for == "t1"
    s.market.buying = object()
    s.wait_or_resume(agent, lambda t: False)
    assert agent.calls == [] and s.waiting_for == "t1", "an exchange under way decides"
    s.market.buying = None
    asked: list[str] = []
    s.wait_or_resume(agent, lambda t: asked.append(t) or False)
    assert asked == ["t1"]
    assert agent.calls == [("trace", "wait_end", {"task": "t1"}), ("resume",)]
    assert s.waiting_for is None


def test_wait_or_resume_goes_on_to_the_next_task_once_the_task_was_sold() -> None:
    s, agent = market_strategy(["t1", "t2"])
    s.stop_and_rebid(agent, "t1", "")
    agent.calls.clear()
    s.market.plan = ["t2"]  # a teammate bought t1
    s.wait_or_resume(agent, lambda t: True)
    assert agent.calls == [("resume",), ("execute",)] and s.waiting_for is None


def test_record_risk_traces_gamma_sigma_cost_and_the_extra_fields() -> None:
    class Filtered(MarketStrategy):
        def extra_risk_fields(self, task: str) -> dict[str, float]:
            return {"filtered": 1.0} if task == "t1" else {}

    s, agent = Filtered("robot1"), StubAgent()
    ev = SimpleNamespace(
        tasks=["t1", "t2"],
        gamma={"t1": 0.1234567, "t2": 2.0},
        sigma={"t1": 0.123456, "t2": 0.0},
        direct_cost={"t1": 3.14159265, "t2": 1.0},
    )
    s.record_risk(agent, ev, 7)
    assert agent.calls == [
        ("trace", "risk", {"k": 7, "task": "t1", "gamma": 0.12346, "sigma": 0.1235,
                           "cost": 3.1416, "filtered": 1.0}),
        ("trace", "risk", {"k": 7, "task": "t2", "gamma": 2.0, "sigma": 0.0, "cost": 1.0}),
    ]  # fmt: skip


def test_every_public_name_is_importable_from_desmrta() -> None:
    missing = [name for name in desmrta.__all__ if not hasattr(desmrta, name)]
    assert missing == []
    for name in ("hookimpl", "Registry", "Agent", "Message", "MarketStrategy", "spec_field"):
        assert name in desmrta.__all__


#: the public subpackages beside ``desmrta`` itself (docs/plugins.md, "The public API")
PUBLIC_SUBPACKAGES = {"maps", "people"}


def test_the_plugins_and_the_example_import_only_the_public_api() -> None:
    found: dict[str, set[str]] = {}
    for folder in (ROOT / "plugins", ROOT / "examples"):
        for path in sorted(folder.rglob("*.py")):
            for m in INTERNAL.finditer(path.read_text(encoding="utf-8")):
                found.setdefault(path.relative_to(ROOT).as_posix(), set()).add(m[2])
    assert {path: names - PUBLIC_SUBPACKAGES for path, names in found.items()} == {
        path: set() for path in found
    }
