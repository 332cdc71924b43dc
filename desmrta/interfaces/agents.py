"""Strategies and what they see: the agent, its tracker."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from desmrta.interfaces.base import BoolArray, Factory, FloatArray, Message
from desmrta.interfaces.sensing import SocialCostShape

if TYPE_CHECKING:
    from desmrta.spec.model import MarketSpec

# --- strategies ---------------------------------------------------------------------------


class TrackerView(Protocol):
    """What a strategy reads of its robot's people tracker; the kernel alone updates it.

    Track ``j`` of every array is person ``ids[j]``; positions and velocities are in the
    world frame [m, m/s].
    """

    @property
    def ids(self) -> Sequence[str]:
        """The tracked people, in track order."""
        ...

    @property
    def first_seen(self) -> FloatArray:
        """When each track was first seen [s] (N,)."""
        ...

    def __len__(self) -> int: ...

    def predict(self, times: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Predicted position means (N, T, 2) and covariances (N, T, 2, 2) at ``times``."""
        ...

    def predict_blocks(
        self, times: FloatArray
    ) -> tuple[FloatArray, tuple[FloatArray, FloatArray, FloatArray]]:
        """:meth:`predict` with the covariances as their entries (xx, xy, yy), each (N, T)."""
        ...

    def cv_state(self) -> tuple[FloatArray, FloatArray, FloatArray, float]:
        """The constant-velocity filter's means (N, 4), covariances (N, 4, 4), their times
        (N,) and process noise q."""
        ...

    def speeds(self) -> FloatArray:
        """Estimated speed of each track [m/s] (N,)."""
        ...

    def velocities(self) -> FloatArray:
        """Estimated velocity of each track [m/s] (N, 2)."""
        ...

    def moving(self) -> BoolArray:
        """Whether each track's speed is non-zero at ``tracking.motion_confidence`` (N,)."""
        ...

    def pop_events(self) -> list[tuple[float, str, str]]:
        """Events since the last call: (t, "seen" | "lost", person id)."""
        ...

    def snapshot(self) -> TrackerView:
        """The tracks as they are now, for the queries above: later updates of this
        tracker do not change it."""
        ...


class Agent(Protocol):
    """One robot as its strategy sees it: the only way a strategy acts on the run.

    Its own pose and tasks, FMM distances and paths, what its tracker estimates of the
    people it perceived, messages to teammates and timers. Ground truth about people or
    other robots is not reachable from here. The kernel's implementation is
    ``desmrta.sim.agent.RobotAgent``; strategies are typed against this protocol.

    Tasks are a read-only view: :meth:`tasks` maps every released task id to its location
    (done ones included), :meth:`open_tasks` lists those this robot does not know to be
    done. The one thing a strategy writes is :attr:`known_done`, when a teammate tells it
    a task is done.
    """

    rng: np.random.Generator
    #: task ids this robot knows to be done (the strategy adds what teammates report)
    known_done: set[str]
    #: free per-robot storage for a strategy
    memory: dict[str, Any]

    @property
    def id(self) -> str:
        """This robot's id."""
        ...

    @property
    def tracker(self) -> TrackerView:
        """The robot's people tracker (a Kalman filter per perceived person)."""
        ...

    @property
    def team(self) -> tuple[str, ...]:
        """Every robot id of the team, this one included, in scenario order."""
        ...

    @property
    def now(self) -> float:
        """Simulated time [s]."""
        ...

    @property
    def speed_mps(self) -> float:
        """This robot's cruising speed."""
        ...

    @property
    def market(self) -> MarketSpec:
        """The scenario's ``[market]`` table (revenue, plan length, risk weight, time-outs);
        the market *state* is :attr:`desmrta.MarketStrategy.market`."""
        ...

    @property
    def social_cost(self) -> SocialCostShape:
        """The run's social cost model (the proxemic Gaussian risk is computed with)."""
        ...

    @property
    def waypoint_spacing_m(self) -> float:
        """Arc length between the waypoints of :meth:`path`."""
        ...

    @property
    def planning_period_s(self) -> float:
        """Time between planning steps (1 / ``rates.planning_hz``)."""
        ...

    @property
    def goal(self) -> str | None:
        """The task the robot is driving to, if any."""
        ...

    @property
    def is_stopped(self) -> bool:
        """Whether the strategy stopped the robot (it keeps its goal)."""
        ...

    @property
    def is_moving(self) -> bool:
        """Whether the robot is moving now."""
        ...

    def position(self) -> tuple[float, float]:
        """Where the robot is [m]."""
        ...

    def heading(self) -> float:
        """Its heading [rad]."""
        ...

    def presumed_dead(self) -> set[str]:
        """Teammates that announced their failure or have been silent too long."""
        ...

    def tasks(self) -> Mapping[str, tuple[float, float]]:
        """Released tasks by id → location (done ones included); read-only."""
        ...

    def open_tasks(self) -> list[str]:
        """Released tasks this robot does not know to be done, in scenario order."""
        ...

    def distance(self, task_id: str, xy: tuple[float, float] | None = None) -> float:
        """FMM path length [m] from ``xy`` (default: here) to the task; inf if unreachable."""
        ...

    def distance_between(self, from_task: str, to_task: str) -> float:
        """FMM path length [m] from one task's location to another's."""
        ...

    def path(self, task_id: str, xy: tuple[float, float] | None = None) -> FloatArray:
        """Waypoints (N, 2) from ``xy`` (default: here) to the task."""
        ...

    def waypoint_times(self, path: FloatArray, start_s: float | None = None) -> FloatArray:
        """Arrival time at each waypoint of ``path`` at this robot's speed."""
        ...

    def go_to(self, task_id: str) -> None:
        """Drive to ``task_id`` along its FMM path (resumes a stopped robot)."""
        ...

    def stop(self, reason: str = "") -> None:
        """Stop where it is, keeping its goal."""
        ...

    def resume(self) -> None:
        """Go on towards the goal after a stop."""
        ...

    def drop_goal(self, reason: str = "") -> None:
        """Give up the current goal and stand still."""
        ...

    def send(self, dst: str, kind: str, **payload: Any) -> None:
        """Send a message to one teammate (it may be delayed or lost)."""
        ...

    def broadcast(self, kind: str, **payload: Any) -> None:
        """Send a message to every teammate."""
        ...

    def after(self, delay_s: float, callback: Callable[[], None]) -> None:
        """Call ``callback`` after ``delay_s`` of simulated time."""
        ...

    def trace(self, kind: str, **fields: Any) -> None:
        """Write an event of ``kind`` to the run's trace (stamped with time and robot)."""
        ...

    def count(self, counter: str, n: int = 1) -> None:
        """Add to a run counter (``rebids`` and ``active_coordinations`` are reported)."""
        ...


class Strategy(Protocol):
    """One robot's decision maker: when to (re)plan, what to claim, how to coordinate.

    A strategy may also define ``snapshot() -> Mapping[str, Any]``: its state as plain data
    (a :class:`~desmrta.MarketStrategy` gives ``{"plan": [...]}``), which the invariants'
    report shows for each robot when a run deadlocks. The kernel never reads a strategy's
    attributes.
    """

    def start(self, agent: Agent) -> None:
        """Called once at t = 0."""
        ...

    def on_planning_step(self, agent: Agent, k: int) -> None:
        """Called every planning step ``k`` (the paper's time step)."""
        ...

    def on_message(self, agent: Agent, message: Message) -> None:
        """Called when a teammate's message arrives."""
        ...

    def on_arrival(self, agent: Agent, task_id: str) -> None:
        """Called when the robot reaches the location of ``task_id`` (the task is done)."""
        ...

    def on_task_added(self, agent: Agent, task_id: str) -> None:
        """Called when a task is released after the start."""
        ...


class StrategyFactory(Factory, Protocol):
    """Creates one :class:`Strategy` per robot at the start of each run.

    A factory may also declare ``code: str``, a short code (the paper's ``N``, ``A``) that
    reports join with the perception model's into a cell's name (``AG``); without one, a
    cell is named ``strategy/perception``.
    """

    def create(self, params: Any, robot_id: str) -> Strategy: ...
