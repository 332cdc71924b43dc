"""The market's records: a teammate's plan as heard, one step's evaluation, open exchanges."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from desmrta.coordination.plans import CostTable
from desmrta.interfaces import BoolArray, FloatArray, TrackerView

__all__ = ["Begun", "Evaluation", "PlanInfo", "_Buying", "_Selling"]


@dataclass(frozen=True)
class PlanInfo:
    """A teammate's plan as last heard."""

    robot: str
    tasks: tuple[str, ...]
    costs: Mapping[str, float]
    stamp: float
    active: str | None
    contracted: frozenset[str]
    #: locked task → (when it became locked, its cost then): see :meth:`Market._they_win`
    claims: Mapping[str, tuple[float, float]] = field(default_factory=dict)


@dataclass
class Evaluation:
    """Costs and risks of every open task for this robot at one planning step."""

    t: float
    tasks: list[str]
    dist: dict[str, float]
    gamma: dict[str, float]
    sigma: dict[str, float]
    direct_cost: dict[str, float]
    table: CostTable
    human_ids: list[str]
    per_human: FloatArray
    speeds: FloatArray
    #: (tasks, people): whether each person impacts each task's path (reaches the costmap's
    #: cutoff at one waypoint in expectation)
    impacts: BoolArray


@dataclass
class Begun:
    """The first half of an evaluation at ``t``: distances to the open tasks, and the
    paths and arrival times of those whose risk it computes (``reachable``), with the
    tracks the risk will read (a snapshot once the evaluation is deferred)."""

    t: float
    tasks: list[str]
    dist: dict[str, float]
    reachable: list[str]
    paths: list[FloatArray]
    times: list[FloatArray]
    tracker: TrackerView


@dataclass
class _Buying:
    nid: str
    task: str
    seller: str
    lift: bool
    stage: str  # "requested" | "accepted"


@dataclass
class _Selling:
    nid: str
    task: str
    buyer: str
    price: float
