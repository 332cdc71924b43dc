"""What each kind of plugin provides: the protocols the kernel calls.

A registered object is a *factory*: it names its parameter dataclass in ``Params`` (or
``None``) and builds the per-run object. Everything here is called while a run is wired up,
except the per-run objects' methods, which the kernel calls from its processes.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from desmrta.spec.world import World

if TYPE_CHECKING:
    from desmrta.rng import Streams
    from desmrta.spec.model import HumanSpec, MarketSpec, NavigationSpec

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


# --- messages ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Message:
    """One message between robots.

    Attributes:
        kind: what it is ("plan", "request", "detections", …).
        src: sender id.
        dst: recipient id.
        sent_at: simulated send time (observations inside carry their own stamps).
        payload: the content; plain data only.
    """

    kind: str
    src: str
    dst: str
    sent_at: float
    payload: Mapping[str, Any] = field(default_factory=dict)


# --- what every factory has ----------------------------------------------------------------


class Factory(Protocol):
    """What every registered factory declares: its parameters.

    ``Params`` is read-only here so that a class attribute (``Params = GreedyParams`` or
    ``Params = None``) satisfies it: a protocol's plain attribute would be mutable, and a
    class's ``type[GreedyParams]`` could then not stand for ``type | None``.
    """

    @property
    def Params(self) -> type | None:
        """The frozen dataclass a ``[params.NAME]`` table is parsed into, or ``None``."""
        ...


# --- worlds -------------------------------------------------------------------------------


class WorldLoader(Protocol):
    """Reads a map file or folder into a :class:`~desmrta.spec.world.World`."""

    def can_load(self, path: Path) -> bool:
        """Whether this loader understands ``path`` (by suffix or content)."""
        ...

    def load(self, path: Path) -> World:
        """Read ``path``; raise :class:`~desmrta.errors.UserError` naming file and field."""
        ...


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


# --- humans -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Trajectory:
    """A person's ground-truth motion as a piecewise-linear function of time.

    Before ``t[0]`` the person stands at ``xy[0]``; after ``t[-1]`` at ``xy[-1]``. Outside
    ``[t_enter, t_exit]`` the person is absent (recorded data: people enter and leave).
    """

    id: str
    t: FloatArray
    xy: FloatArray
    t_enter: float = -np.inf
    t_exit: float = np.inf


@dataclass(frozen=True)
class ResolvedHuman:
    """A human spec with its route resolved to coordinates."""

    spec: HumanSpec
    route_xy: tuple[tuple[float, float], ...]
    field_path: str


@dataclass(frozen=True)
class HumanContext:
    """What a human motion model may use to build trajectories."""

    world: World
    rng: np.random.Generator
    time_limit_s: float
    scenario_dir: Path
    scenario_file: Path
    streams: Streams
    params: Any = None


class HumanMotionModel(Factory, Protocol):
    """Turns human specs into trajectories; scripted and recorded models both do."""

    def trajectories(
        self, humans: Sequence[ResolvedHuman], ctx: HumanContext
    ) -> list[Trajectory]: ...


@dataclass(frozen=True)
class ImposedAgent:
    """A body a reactive crowd must walk around but does not move: a robot, or a person
    another motion model walks. Its motion is imposed on the crowd step by step."""

    id: str
    xy: tuple[float, float]
    #: the body's radius; ``None`` for a person (the model's own body radius)
    radius_m: float | None


class PedestrianStepper(Protocol):
    """One run's reactive people, advanced a fixed step at a time by the kernel."""

    @property
    def dt_s(self) -> float:
        """The model's own time step [s]."""
        ...

    def positions(self) -> FloatArray:
        """(H, 2) where the model's people are now, in the order they were given."""
        ...

    def imposed_positions(self) -> FloatArray:
        """(N, 2) where the model holds the imposed agents now (their stand-ins), in the
        order they were given: how closely it follows the imposed motion is its error."""
        ...

    def step(self, imposed_xy: FloatArray) -> FloatArray:
        """Advance ``dt_s`` while the imposed agents move to ``imposed_xy`` (N, 2); return
        the people's (H, 2) positions at the step's end."""
        ...


@runtime_checkable
class ReactiveHumanModel(HumanMotionModel, Protocol):
    """A human motion model whose people react to each other and to the robots.

    ``trajectories`` gives its plan (the walk with nobody in the way); a run steps
    ``start``'s stepper instead, from a kernel process, so people see where robots are.
    """

    def start(
        self,
        humans: Sequence[ResolvedHuman],
        ctx: HumanContext,
        imposed: Sequence[ImposedAgent],
    ) -> PedestrianStepper: ...


# --- perception ---------------------------------------------------------------------------


class Perceiver(Protocol):
    """Decides which people a robot perceives."""

    def visible(self, xy: FloatArray, heading_rad: float, humans_xy: FloatArray) -> BoolArray:
        """Mask (H,) of the people the robot at ``xy`` sees; absent people are NaN rows."""
        ...


class PerceptionModel(Factory, Protocol):
    """Builds a :class:`Perceiver` for one run.

    A model may also declare ``code: str``, a short code (the paper's ``G``, ``L``) that
    reports join with the strategy's into a cell's name (``AG``); without one, a cell is
    named ``strategy/perception``.
    """

    def build(self, params: Any, world: World) -> Perceiver: ...


# --- social cost --------------------------------------------------------------------------


class SocialCostShape(Protocol):
    """A person's social cost: the Gaussian N the risk integrates (peak 1, covariance S
    per person), and the ground-truth costmap the metrics read."""

    @property
    def amplitude(self) -> float:
        """Peak costmap value A, in costmap units."""
        ...

    @property
    def cutoff(self) -> float:
        """Costmap values below this are not written; a point is in a social area when its
        value is at least this (0 < cutoff ≤ amplitude)."""
        ...

    def covariances(self, humans_vel: FloatArray) -> FloatArray:
        """(H, 2, 2) covariance S of each person's social Gaussian, given velocities (H, 2)."""
        ...

    def costmap(
        self, points: FloatArray, humans_xy: FloatArray, humans_vel: FloatArray
    ) -> FloatArray:
        """Ground-truth costmap value at ``points`` (..., 2) given people (..., H, 2) with
        NaN rows for absent people, and their velocities (..., H, 2): (...,) values, 0
        outside every social area."""
        ...


class SocialCostModel(Factory, Protocol):
    """Builds a :class:`SocialCostShape` for one run."""

    def build(self, params: Any) -> SocialCostShape: ...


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


# --- metrics ------------------------------------------------------------------------------


@dataclass(frozen=True)
class MetricInputs:
    """Ground truth of one run, sampled on the metric step.

    Attributes:
        t: sample times (T,).
        robot_ids: the robots, in scenario order.
        robot_xy: (R, T, 2) true robot positions.
        robot_moving: (R, T) whether each robot is moving at each sample.
        robot_holding: (R, T) whether each robot holds a task (has a goal) at each sample,
            moving or not (the reports' robustness column counts these samples).
        human_ids: the people, in scenario order.
        human_xy: (T, H, 2) true positions, NaN while a person is absent.
        human_vel: (T, H, 2) true velocities (0 while absent).
        social_cost: the run's social cost model (for costmap values).
        distance_m: (R,) exact distance each robot travelled.
        mission_time_s: time of the last task completion, or the end of the run.
        finished: whether every task was done.
    """

    t: FloatArray
    robot_ids: tuple[str, ...]
    robot_xy: FloatArray
    robot_moving: BoolArray
    human_ids: tuple[str, ...]
    human_xy: FloatArray
    human_vel: FloatArray
    social_cost: SocialCostShape
    distance_m: FloatArray
    mission_time_s: float
    finished: bool
    robot_holding: BoolArray | None = None


@dataclass(frozen=True)
class MetricInfo:
    """What one value of a metric means, as reports label it ("M1 distance travelled [m]").

    Attributes:
        title: a few words, lower case ("distance travelled").
        unit: the SI unit ("m", "s"), or "" for a count or a pure number.
    """

    title: str
    unit: str = ""

    def label(self, name: str) -> str:
        """``name`` with its title and unit: ``M1 distance travelled [m]``."""
        return f"{name} {self.title}" + (f" [{self.unit}]" if self.unit else "")


class Metric(Factory, Protocol):
    """Computes named values from a run's ground truth.

    A metric may also declare ``info: Mapping[str, MetricInfo]`` (value name → title and
    unit): reports then label its values in tables, CSV headers and figures; a value
    without one is labelled by its bare name.
    """

    @property
    def names(self) -> tuple[str, ...]:
        """The value names ``compute`` reports (unique across metrics)."""
        ...

    def compute(self, inputs: MetricInputs) -> Mapping[str, float | int | None]: ...


# --- executors ----------------------------------------------------------------------------


class ExecutorSession(Protocol):
    """An open executor: runs tasks and yields their results as they finish."""

    def run(self, fn: Callable[[Any], Any], tasks: Sequence[Any]) -> Iterator[Any]:
        """Apply ``fn`` to every task; yield each result as soon as it is ready (any order)."""
        ...

    def close(self) -> None: ...


class Executor(Factory, Protocol):
    """Where a study's runs execute (a local process pool, a Dask cluster, …)."""

    def open(self, *, jobs: int, scheduler: str | None) -> ExecutorSession:
        """Start workers or connect to them.

        Raises:
            UserError: the executor cannot start or reach its cluster (before any output).
        """
        ...
