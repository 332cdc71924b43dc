"""Navigation models: the global path, and a local planner that steers."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from desmrta.interfaces.agents import TrackerView
from desmrta.interfaces.base import Factory, FloatArray
from desmrta.spec.world import World

if TYPE_CHECKING:
    from desmrta.spec.model import NavigationSpec

# --- navigation ---------------------------------------------------------------------------


class Navigator(Protocol):
    """Paths and path costs on the static map, plus the local rule that keeps people safe."""

    def distance(self, goal: str, xy: tuple[float, float]) -> float:
        """Path length [m] from ``xy`` to the goal named ``goal`` (inf if unreachable)."""
        ...

    def path(self, goal: str, xy: tuple[float, float]) -> FloatArray:
        """Waypoints (N, 2) from ``xy`` to ``goal``, spaced by the waypoint spacing."""
        ...

    def must_halt(self, xy: FloatArray, heading_rad: float, humans_xy: FloatArray) -> bool:
        """Whether the robot at ``xy`` must halt for a person (the local safety rule)."""
        ...


class NavigationModel(Factory, Protocol):
    """Builds a :class:`Navigator` for one world and set of goals.

    ``build`` may also declare a keyword-only ``fields`` argument: it then receives the
    session's :class:`desmrta.maps.FieldCache` (distance fields kept across runs, and on
    disk when the session has a cache folder). A model that does not declare it is called
    without it.
    """

    def build(
        self,
        params: Any,
        world: World,
        goals: Mapping[str, tuple[float, float]],
        nav: NavigationSpec,
    ) -> Navigator: ...


@dataclass(frozen=True)
class LocalView:
    """What a robot's local planner gets at one control tick.

    ``humans_xy`` and ``robots_xy`` are ground truth: the planner's own range sensors (the
    MBot's lasers) decide what of it they see, and see it only as obstacles. People's
    identities, velocities and uncertainty come from ``tracker`` alone: the robot's own
    tracks (its perception and what teammates shared).

    Attributes:
        now: simulated time [s].
        robot_id: the robot's id.
        xy: (2,) the robot's position.
        velocity: (2,) its velocity over the last control period [m/s] (0 when it stood).
        speed_mps: its cruising (maximum) speed.
        goal: the goal it drives to (a navigator goal name).
        path: (N, 2) the rest of its global path, from here to the goal.
        humans_xy: (H, 2) true positions of the people, NaN rows for absent ones.
        robots_xy: (R, 2) true positions of the other living robots.
        tracker: the robot's tracker (``ids``, ``predict_blocks(times)``).
        period_s: the control period: the command holds this long.
    """

    now: float
    robot_id: str
    xy: FloatArray
    velocity: FloatArray
    speed_mps: float
    goal: str
    path: FloatArray
    humans_xy: FloatArray
    robots_xy: FloatArray
    tracker: TrackerView
    period_s: float


@runtime_checkable
class LocalPlanner(Protocol):
    """A navigator that also steers: the kernel runs one control process per robot at
    ``rates.control_hz`` and drives the robot at the velocity it commands (constant, so
    analytic, between ticks). A navigator without :meth:`command` keeps the event-driven
    path following with :meth:`Navigator.must_halt` as its only local rule."""

    def command(self, view: LocalView) -> tuple[float, float] | None:
        """The velocity (vx, vy) [m/s] to hold until the next tick, or None once the robot
        is at the end of its path (the kernel then completes the arrival)."""
        ...
