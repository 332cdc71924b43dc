"""Plans and their balance (eq. 1): CostTable arithmetic and the bounded best-plan search."""

from __future__ import annotations

import itertools
import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from desmrta.coordination.plans import CostTable, best_plan, count_sequences


def _table(
    start: dict[str, float],
    between: dict[tuple[str, str], float],
    risk: dict[str, float] | None = None,
    revenue: float = 100.0,
) -> CostTable:
    """A table with symmetric task-to-task distances given once per pair."""
    tasks = list(start)
    full = {
        a: {b: between.get((a, b), between.get((b, a), math.inf)) for b in tasks} for a in tasks
    }
    return CostTable(start, full, risk or dict.fromkeys(tasks, 0.0), revenue)


# a robot at the origin; tasks a, b, c on a line at x = 2, 5, 10; a has a person near it
LINE = _table(
    {"a": 2.0, "b": 5.0, "c": 10.0},
    {("a", "b"): 3.0, ("b", "c"): 5.0, ("a", "c"): 8.0},
    {"a": 1.5, "b": 0.0, "c": 0.5},
    revenue=10.0,
)


def test_path_cost_is_the_length_of_the_sequence_from_the_robot() -> None:
    assert LINE.path_cost([]) == 0.0
    assert LINE.path_cost(["a"]) == 2.0
    assert LINE.path_cost(["a", "b", "c"]) == 2.0 + 3.0 + 5.0
    assert LINE.path_cost(["c", "a"]) == 10.0 + 8.0
    assert LINE.path_cost(["b", "a", "c"]) == 5.0 + 3.0 + 8.0


def test_cost_adds_the_risk_cost_of_each_task() -> None:
    assert LINE.cost([]) == 0.0
    assert LINE.cost(["a", "b"]) == 2.0 + 3.0 + 1.5 + 0.0
    assert LINE.cost(["c"]) == 10.0 + 0.5


def test_balance_is_revenue_minus_cost() -> None:
    assert LINE.balance([]) == 0.0
    assert LINE.balance(["a"]) == 10.0 - 3.5
    assert LINE.balance(["a", "b", "c"]) == 30.0 - (10.0 + 2.0)
    assert LINE.balance(["c"]) == pytest.approx(-0.5)


def test_marginal_is_what_a_task_adds_to_its_plan() -> None:
    plan = ["a", "b", "c"]
    assert LINE.marginal(plan, "b") == pytest.approx(LINE.cost(plan) - LINE.cost(["a", "c"]))
    assert LINE.marginal(plan, "b") == pytest.approx(0.0)  # b lies on the way from a to c
    assert LINE.marginal(plan, "a") == pytest.approx(12.0 - (5.0 + 5.0 + 0.5))
    assert LINE.marginal(["c"], "c") == pytest.approx(10.5)
    # the marginals of a plan need not add up to its cost
    assert sum(LINE.marginal(plan, t) for t in plan) != pytest.approx(LINE.cost(plan))


def test_insertion_is_the_cheapest_place_for_a_task() -> None:
    # into [a, c]: before a (5+3+8+…), between (2+3+5), after c (2+8+5)
    base = LINE.cost(["a", "c"])
    want = min(LINE.cost(p) for p in (["b", "a", "c"], ["a", "b", "c"], ["a", "c", "b"])) - base
    assert LINE.insertion(["a", "c"], "b", 3, keep_first=False) == pytest.approx(want)
    assert LINE.insertion(["a", "c"], "b", 3, keep_first=False) == pytest.approx(0.0)
    assert LINE.insertion([], "b", 3, keep_first=True) == pytest.approx(5.0)


def test_insertion_keeps_the_first_task_first_when_asked() -> None:
    # b before c is cheapest overall, but c is the robot's active task
    assert LINE.insertion(["c"], "b", 3, keep_first=False) == pytest.approx(0.0)
    assert LINE.insertion(["c"], "b", 3, keep_first=True) == pytest.approx(5.0)


def test_insertion_into_a_full_plan_is_impossible() -> None:
    assert LINE.insertion(["a", "c"], "b", 2, keep_first=False) == math.inf
    assert LINE.insertion(["a"], "b", 1, keep_first=True) == math.inf


def _exhaustive(table: CostTable, tasks: list[str], max_len: int) -> tuple[tuple[str, ...], float]:
    best: tuple[str, ...] = ()
    best_b = 0.0
    for m in range(1, max_len + 1):
        for plan in itertools.permutations(tasks, m):
            b = table.balance(plan)
            if b > best_b + 1e-9:
                best, best_b = plan, b
    return best, best_b


def test_best_plan_has_the_largest_balance() -> None:
    plan, balance = best_plan(LINE, ["a", "b", "c"], 3)
    assert plan == ("a", "b", "c")
    assert balance == pytest.approx(LINE.balance(plan))
    want_plan, want_b = _exhaustive(LINE, ["a", "b", "c"], 3)
    assert (plan, balance) == (want_plan, pytest.approx(want_b))


def test_best_plan_honours_max_len() -> None:
    plan, balance = best_plan(LINE, ["a", "b", "c"], 2)
    assert plan == ("a", "b")
    assert balance == pytest.approx(20.0 - 6.5)
    # alone, a (10 − 2 − 1.5) beats b (10 − 5) despite its risk
    assert best_plan(LINE, ["a", "b", "c"], 1) == (("a",), pytest.approx(6.5))


def test_best_plan_honours_a_prefix() -> None:
    plan, balance = best_plan(LINE, ["a", "b", "c"], 3, prefix=("c",))
    assert plan[0] == "c"
    assert len(plan) <= 3
    tails = [("c", *t) for m in range(3) for t in itertools.permutations(["a", "b"], m)]
    assert balance == pytest.approx(max(LINE.balance(p) for p in tails))
    assert plan == max(tails, key=LINE.balance)
    # the prefix is kept even when it alone loses money
    plan, balance = best_plan(LINE, ["c"], 3, prefix=("c",))
    assert plan == ("c",)
    assert balance == pytest.approx(-0.5)
    # a prefix that fills the plan leaves no room
    assert best_plan(LINE, ["a", "b", "c"], 1, prefix=("c",))[0] == ("c",)


def test_best_plan_is_empty_when_nothing_pays() -> None:
    poor = _table({"a": 2.0, "b": 5.0}, {("a", "b"): 3.0}, revenue=1.0)
    assert best_plan(poor, ["a", "b"], 3) == ((), 0.0)
    assert best_plan(LINE, [], 3) == ((), 0.0)


def test_best_plan_skips_unreachable_tasks() -> None:
    table = _table({"a": 2.0, "b": math.inf}, {("a", "b"): 1.0})
    assert best_plan(table, ["a", "b"], 3)[0] == ("a",)


def test_best_plan_breaks_ties_by_task_order() -> None:
    twins = _table({"a": 3.0, "b": 3.0}, {("a", "b"): 100.0}, revenue=10.0)
    assert best_plan(twins, ["b", "a"], 1)[0] == ("a",)


def test_count_sequences() -> None:
    assert count_sequences(0, 3) == 0
    assert count_sequences(3, 3) == 3 + 6 + 6
    assert count_sequences(5, 2) == 5 + 20
    assert count_sequences(2, 3) == 2 + 2  # never longer than the pool


# x and y are nearest the robot but far apart; z is farther but right next to x
CLUSTER = _table(
    {"x": 1.0, "y": 1.1, "z": 5.0, "w": 0.5},
    {
        ("x", "y"): 20.0,
        ("x", "z"): 0.1,
        ("y", "z"): 20.0,
        ("w", "x"): 30.0,
        ("w", "y"): 30.0,
        ("w", "z"): 30.0,
    },
    {"x": 0.0, "y": 0.0, "z": 0.0, "w": 9.0},  # w is near, but costly by its risk
)


def test_bounded_enumeration_keeps_the_cheapest_tasks() -> None:
    tasks = ["x", "y", "z", "w"]
    full, full_b = best_plan(CLUSTER, tasks, 2)
    assert full == ("x", "z")
    want_plan, want_b = _exhaustive(CLUSTER, tasks, 2)
    assert (full, full_b) == (want_plan, pytest.approx(want_b))
    # 4 tasks in plans of ≤ 2 is 16 sequences; a budget of 6 leaves the 2 cheapest by
    # direct cost (start + risk): x (1.0) and y (1.1), not w (9.5) nor z (5.0)
    assert count_sequences(4, 2) == 16
    bounded, bounded_b = best_plan(CLUSTER, tasks, 2, max_sequences=6)
    assert set(bounded) <= {"x", "y"}
    assert bounded == ("x", "y")
    assert bounded_b == pytest.approx(CLUSTER.balance(("x", "y")))
    # a budget of 9 (3 tasks: 3 + 6) brings z back
    assert best_plan(CLUSTER, tasks, 2, max_sequences=9)[0] == ("x", "z")


def test_bounded_enumeration_keeps_at_least_a_plan_s_worth_of_tasks() -> None:
    # even a budget below one plan's permutations keeps `room` tasks to choose from
    plan, _ = best_plan(CLUSTER, ["x", "y", "z", "w"], 2, max_sequences=1)
    assert set(plan) <= {"x", "y"}
    assert len(plan) == 2


def _enumerated(table: CostTable, pool: list[str], room: int, prefix: tuple[str, ...]):
    """The enumeration best_plan's pruned search must equal: every sequence, in
    permutations' order, with the table's own balance and the same tie rule."""
    best, best_b = prefix, table.balance(prefix) if prefix else 0.0
    for m in range(1, room + 1):
        for seq in itertools.permutations(pool, m):
            plan = (*prefix, *seq)
            b = table.balance(plan)
            if b > best_b + 1e-9 or (abs(b - best_b) <= 1e-9 and plan < best):
                best, best_b = plan, b
    return best, best_b


@settings(max_examples=300, deadline=None)
@given(
    n=st.integers(1, 6),
    seed=st.integers(0, 10_000),
    max_len=st.integers(1, 3),
    with_prefix=st.booleans(),
    coarse=st.booleans(),
)
def test_the_pruned_search_finds_exactly_what_the_full_enumeration_finds(
    n: int, seed: int, max_len: int, with_prefix: bool, coarse: bool
) -> None:
    """Same plan and the same balance to the last bit, ties included: coarse costs (whole
    metres, revenue 10) make equal balances common, so the tie rule is exercised too."""
    rng = random.Random(seed)
    tasks = [f"t{k}" for k in range(n)]

    def cost() -> float:
        return float(rng.randint(0, 12)) if coarse else rng.uniform(0.0, 60.0)

    start = {t: cost() for t in tasks}
    between = {a: {b: cost() for b in tasks if b != a} for a in tasks}
    risk = {t: (cost() / 4 if rng.random() < 0.5 else 0.0) for t in tasks}
    table = CostTable(start, between, risk, 10.0 if coarse else 100.0)
    prefix = (tasks[0],) if with_prefix and n > 1 and max_len > 1 else ()
    pool = [t for t in tasks if t not in prefix]
    got = best_plan(table, tasks, max_len, prefix=prefix)
    want = _enumerated(table, pool, max_len - len(prefix), prefix)
    assert got[0] == want[0]
    assert got[1] == want[1]
