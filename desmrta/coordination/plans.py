"""Plans and their local balance (the paper's eq. 1), with bounded enumeration.

A plan is an ordered sequence of at most ``max_plan_length`` tasks. Its balance is
``B = Σ R − (C + Σ f(γᵢ))`` with C the FMM length of the whole sequence from the robot and
``f(γ) = w·γ``. Enumeration is exhaustive while the number of sequences stays within
``max_sequences``; beyond that only the cheapest tasks (by their direct cost) are
enumerated — the heuristic documented in docs/model.md.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class CostTable:
    """What plan costs are made of, for one robot at one planning step.

    Attributes:
        start: FMM distance from the robot to each task.
        between: FMM distance from task a's location to task b's, ``between[a][b]``.
        risk_cost: f(γ) of each task.
        revenue: R per task.
    """

    start: Mapping[str, float]
    between: Mapping[str, Mapping[str, float]]
    risk_cost: Mapping[str, float]
    revenue: float

    def path_cost(self, plan: Sequence[str]) -> float:
        """C: FMM length of the sequence, from the robot's position."""
        if not plan:
            return 0.0
        total = self.start[plan[0]]
        for a, b in itertools.pairwise(plan):
            total += self.between[a][b]
        return total

    def cost(self, plan: Sequence[str]) -> float:
        """C + Σ f(γ)."""
        return self.path_cost(plan) + sum(self.risk_cost[t] for t in plan)

    def balance(self, plan: Sequence[str]) -> float:
        """Eq. 1: Σ R − (C + Σ f(γ))."""
        return self.revenue * len(plan) - self.cost(plan)

    def marginal(self, plan: Sequence[str], task: str) -> float:
        """What ``task`` adds to the cost of ``plan`` (which contains it)."""
        rest = [t for t in plan if t != task]
        return self.cost(plan) - self.cost(rest)

    def insertion(self, plan: Sequence[str], task: str, max_len: int, keep_first: bool) -> float:
        """Least extra cost of inserting ``task`` into ``plan`` (inf if it is full)."""
        if len(plan) >= max_len:
            return math.inf
        base = self.cost(plan)
        lo = 1 if keep_first and plan else 0
        best = math.inf
        for i in range(lo, len(plan) + 1):
            cand = [*plan[:i], task, *plan[i:]]
            best = min(best, self.cost(cand) - base)
        return best


def best_plan(
    table: CostTable,
    candidates: Sequence[str],
    max_len: int,
    *,
    prefix: Sequence[str] = (),
    max_sequences: int = 20000,
) -> tuple[tuple[str, ...], float]:
    """The most profitable plan over ``candidates`` (after a fixed ``prefix``).

    Returns:
        (plan, balance); the empty plan (balance 0) if no plan is profitable.
    """
    pool = [t for t in candidates if t not in prefix and math.isfinite(table.start[t])]
    room = max_len - len(prefix)
    pool = _bounded_pool(table, pool, room, max_sequences)
    best: tuple[str, ...] = tuple(prefix)
    best_b = table.balance(best) if prefix else 0.0
    # the table's numbers for these tasks in plain dicts, read once
    members = [*prefix, *pool]
    start = {t: table.start[t] for t in members}
    risk = {t: table.risk_cost[t] for t in members}
    between = {a: {b: table.between[a][b] for b in members if b != a} for a in members}
    revenue = table.revenue
    for m in range(1, room + 1):
        best, best_b = _search(prefix, pool, m, start, between, risk, revenue, best, best_b)
    return best, best_b


def _search(
    prefix: Sequence[str],
    pool: Sequence[str],
    m: int,
    start: Mapping[str, float],
    between: Mapping[str, Mapping[str, float]],
    risk: Mapping[str, float],
    revenue: float,
    best: tuple[str, ...],
    best_b: float,
) -> tuple[tuple[str, ...], float]:
    """The best plan so far after visiting the plans ``(*prefix, *seq)`` for every ``seq`` of
    ``m`` tasks of ``pool``, in ``itertools.permutations(pool, m)``'s order.

    Each balance is ``CostTable.balance``'s expression with its additions in the same
    order, kept as partial sums along the branch (the same floats). A branch is cut where
    no completion can beat the best by more than the tie tolerance: distances and risk
    costs are ≥ 0 and rounding is monotone, so ``revenue·len − (partial cost + partial
    risk)`` bounds every completion's balance. The plans of a cut branch would have been
    visited next, with this same best, and none of them could have replaced it: the result
    is exactly the unpruned enumeration's.
    """
    full = len(prefix) + m
    top = revenue * full
    if prefix:
        total0 = start[prefix[0]]
        for a, b in itertools.pairwise(prefix):
            total0 += between[a][b]
        risk0 = sum(risk[t] for t in prefix)
    n = len(pool)
    used = [False] * n
    seq: list[str] = []

    def visit(depth: int, last: str | None, total: float, rsum: float) -> None:
        nonlocal best, best_b
        for i in range(n):
            if used[i]:
                continue
            t = pool[i]
            if last is None:
                tot = start[t]
                rs = 0 + risk[t]
            else:
                tot = total + between[last][t]
                rs = rsum + risk[t]
            if depth + 1 == m:
                plan = (*prefix, *seq, t)
                b = top - (tot + rs)
                if b > best_b + 1e-9 or (abs(b - best_b) <= 1e-9 and plan < best):
                    best, best_b = plan, b
            elif top - (tot + rs) >= best_b - 1e-9:
                used[i] = True
                seq.append(t)
                visit(depth + 1, t, tot, rs)
                seq.pop()
                used[i] = False

    if prefix:
        visit(0, prefix[-1], total0, risk0)
    else:
        visit(0, None, 0.0, 0.0)
    return best, best_b


def count_sequences(n: int, max_len: int) -> int:
    return sum(math.perm(n, m) for m in range(1, min(n, max_len) + 1))


def _bounded_pool(table: CostTable, pool: list[str], room: int, max_sequences: int) -> list[str]:
    if count_sequences(len(pool), room) <= max_sequences:
        return pool
    ranked = sorted(pool, key=lambda t: (table.start[t] + table.risk_cost[t], t))
    n = len(ranked)
    while n > room and count_sequences(n, room) > max_sequences:
        n -= 1
    return ranked[:n]
