"""The scenario spec: frozen dataclasses that mirror a scenario TOML file, field by field.

Defaults are SPEC.md's (the paper's where it gives one). :mod:`desmrta.scenario.load` reads a
file into these, then checks them against the world.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

from desmrta.spec.schema import spec_field

Location = str | tuple[float, float]
"""A named spot of the world, or ``[x, y]`` in metres."""

# Physical bounds (docs/scenarios.md, "Physical bounds"): a value outside them is a typo or
# a unit mistake (mm for m, a pixel speed), refused before a run that would mean nothing.
#: people walk at 0.5–2 m/s; at 3 m/s they run
MAX_WALKING_SPEED_MPS = 3.0
#: indoor service robots drive below 2 m/s; 5 m/s is a fast car park
MAX_ROBOT_SPEED_MPS = 5.0
#: sensors and planners of mobile robots run at 1–60 Hz
MAX_RATE_HZ = 100.0
#: sampling steps below a millisecond only cost memory
MIN_STEP_S = 0.001
#: a mobile robot's footprint radius (the MBot's is 0.325 m)
MAX_ROBOT_RADIUS_M = 2.0
#: the clearances and keep-out distances around robots and people
MAX_CLEARANCE_M = 5.0
#: a person's body radius (shoulder half-width): with the MBot's 0.325 m, the 0.575 m
#: between centres at which a robot and a person touch
PERSON_RADIUS_M = 0.25
RATES = "sensors and planners of mobile robots run at 1–60 Hz"
STEPS = "a finer step only costs memory"
WALKING = f"people walk at 0.5–2 m/s and run from about {MAX_WALKING_SPEED_MPS:g}"


@dataclass(frozen=True)
class Distribution:
    """A scalar drawn once per run: ``{kind = "uniform", low, high}``, ``fixed`` or ``normal``."""

    kind: Literal["fixed", "uniform", "normal"] = spec_field("uniform", doc="distribution family")
    value: float = spec_field(0.0, ge=0.0, doc="fixed: the value")
    low: float = spec_field(0.0, ge=0.0, doc="uniform: lower bound")
    high: float = spec_field(10.0, ge=0.0, doc="uniform: upper bound")
    mean: float = spec_field(0.0, ge=0.0, doc="normal: mean (clipped at 0)")
    std: float = spec_field(1.0, ge=0.0, doc="normal: standard deviation")


@dataclass(frozen=True)
class RobotSpec:
    id: str = spec_field(min_len=1, doc="unique robot id, e.g. 'robot1'")
    start: Location = spec_field(doc="start position: a spot name or [x, y]")
    heading_deg: float = spec_field(0.0, doc="initial heading (camera direction), degrees")
    speed_mps: float = spec_field(
        0.5,
        gt=0.0,
        le=MAX_ROBOT_SPEED_MPS,
        doc="cruise speed v_max [m/s]",
        why="indoor service robots drive below 2 m/s",
    )


@dataclass(frozen=True)
class TaskSpec:
    id: str = spec_field(min_len=1, doc="unique task id, e.g. 'task1'")
    location: Location = spec_field(doc="where the task is: a spot name or [x, y]")
    release_s: float = spec_field(0.0, ge=0.0, doc="time the task becomes known to the team")


@dataclass(frozen=True)
class HumanSpec:
    id: str = spec_field(min_len=1, doc="unique human id, e.g. 'human1'")
    motion: str = spec_field("scripted", doc="human motion model (plugin name)")
    dynamics: Literal["W", "S", "A"] = spec_field(
        "W", doc="W walk the route, S stand (after walking there), A alternate back and forth"
    )
    route: tuple[Location, ...] = spec_field(
        (), doc="waypoints: spot names (graph: also room and door names) or [x, y]"
    )
    routing: Literal["straight", "graph"] = spec_field(
        "straight",
        doc="straight: walk leg by leg (each in free space); graph: walk the shortest path "
        "between consecutive places through the navigation graph",
    )
    random_stops: int = spec_field(
        0, ge=0, doc="graph, with route = []: draw this many stops (≥ 2) per run"
    )
    route_clearance_m: float = spec_field(
        0.25,
        ge=0.0,
        le=MAX_CLEARANCE_M,
        doc="graph: least distance of every leg from walls and obstacles",
    )
    speed_mps: float | tuple[float, float] = spec_field(
        1.0,
        gt=0.0,
        le=MAX_WALKING_SPEED_MPS,
        doc="walking speed, or [low, high] drawn uniformly per run",
        why=WALKING,
    )
    pauses_s: tuple[float, ...] = spec_field((), doc="pause at each waypoint (s)")
    start_delay_s: float | Distribution = spec_field(
        default_factory=Distribution, doc="delay before the person starts moving (s)"
    )
    cycles: int = spec_field(0, ge=0, doc="A: crossings to make (0 = until the time limit)")
    params: Mapping[str, Any] = spec_field(
        default_factory=dict, doc="options of the motion model (e.g. a recording's file)"
    )


@dataclass(frozen=True)
class RatesSpec:
    perception_hz: float = spec_field(
        10.0, gt=0.0, le=MAX_RATE_HZ, doc="perception update rate per robot", why=RATES
    )
    planning_hz: float = spec_field(
        2.0, gt=0.0, le=MAX_RATE_HZ, doc="planning step rate (the paper's k)", why=RATES
    )
    control_hz: float = spec_field(
        10.0,
        gt=0.0,
        le=MAX_RATE_HZ,
        doc="control rate of a navigation model that steers (fmm-dwa's DWA)",
        why=RATES,
    )
    metric_step_s: float = spec_field(
        0.032,
        ge=MIN_STEP_S,
        doc="ground-truth metric step (Webots' basic time step; M4 counts these steps)",
        why=STEPS,
    )


@dataclass(frozen=True)
class NavigationSpec:
    model: str = spec_field("fmm", doc="navigation model (plugin name)")
    resolution_m: float = spec_field(
        0.05,
        ge=0.005,
        le=1.0,
        doc="occupancy grid cell size",
        why="a finer grid than 5 mm only costs memory; a coarser one than 1 m has no corridors",
    )
    robot_radius_m: float = spec_field(
        0.325,
        ge=0.0,
        le=MAX_ROBOT_RADIUS_M,
        doc="robot footprint radius (MBot 0.65 m)",
        why="a mobile robot's footprint radius is 0.1–1 m",
    )
    clearance_margin_m: float = spec_field(
        0.05,
        ge=0.0,
        le=MAX_CLEARANCE_M,
        doc="extra inflation so a rasterised path never grazes a wall",
    )
    waypoint_spacing_m: float | None = spec_field(
        None,
        gt=0.0,
        doc="arc length between a path's waypoints (risk sums over them); default: the grid "
        "resolution, the planner's own waypoints",
    )
    safety_radius_m: float = spec_field(
        0.5, ge=0.0, le=MAX_CLEARANCE_M, doc="halt while a person's centre is this close ahead"
    )

    @property
    def spacing_m(self) -> float:
        """The waypoint spacing in force: ``waypoint_spacing_m``, else the grid resolution."""
        return self.waypoint_spacing_m if self.waypoint_spacing_m is not None else self.resolution_m


@dataclass(frozen=True)
class CommsSpec:
    latency_s: float = spec_field(0.05, ge=0.0, doc="per-message delivery latency")
    loss_probability: float = spec_field(0.0, ge=0.0, le=1.0, doc="per-message drop probability")
    share_detections: bool = spec_field(True, doc="broadcast directly perceived humans")


@dataclass(frozen=True)
class TrackingSpec:
    lost_timeout_s: float = spec_field(3.0, gt=0.0, doc="predict a lost person this long")
    noise_m: float = spec_field(0.05, ge=0.0, doc="perception position noise σ")
    process_noise: float = spec_field(
        0.1,
        gt=0.0,
        doc="white-acceleration spectral density q of the CV filter [m²/s³]: walking speed "
        "wanders by about √q ≈ 0.3 m/s per second",
    )
    initial_speed_std_mps: float = spec_field(1.0, gt=0.0, doc="prior σ of a new track's velocity")
    motion_confidence: float = spec_field(
        0.99,
        gt=0.0,
        lt=1.0,
        doc="a track counts as moving when its speed is non-zero at this confidence "
        "(v̂ᵀ P_v⁻¹ v̂ ≥ the χ²₂ quantile): the speed σ reads, and ARBR's static people",
    )
    fuse_shared: Literal["on_arrival", "per_tick"] = spec_field(
        "on_arrival",
        doc="on_arrival: a teammate's detections are fused the moment they arrive; "
        "per_tick: kept until the robot's next perception tick and fused there, all of a "
        "tick's in one batched update (a fleet's R − 1 messages per tick), oldest first",
    )
    backend: Literal["batched", "compiled", "filterpy"] = spec_field(
        "batched",
        doc="batched: all people in a few numpy products; compiled: the batched filter's "
        "predict and update as one numba loop per batch (equal to rounding, for fleets' "
        "many small batches); filterpy: one filterpy.kalman.KalmanFilter per person (the "
        "reference, equal to rounding, slower)",
    )


@dataclass(frozen=True)
class MarketSpec:
    revenue: float = spec_field(100.0, gt=0.0, doc="revenue R per task")
    max_plan_length: int = spec_field(3, ge=1, doc="longest plan considered")
    risk_weight: float = spec_field(
        4.0,
        ge=0.0,
        doc="λ of f(γ) = λ·Δs·γ: metres of cost per metre of path through personal space "
        "(Δs the waypoint spacing; 4 is the earlier 1 m per risk unit at Δs = 0.25 m)",
    )
    message_timeout_s: float = spec_field(1.0, gt=0.0, doc="time-out of each coordination step")
    max_risk_tasks: int = spec_field(
        8,
        ge=0,
        doc="risk for the plan's tasks and the nearest others, this many (0: all)",
    )
    risk_backend: Literal["numpy", "numba"] = spec_field(
        "numpy",
        doc="numpy: vectorised passes (the reference); numba: one compiled loop, equal to "
        "~1e-13 relative, twice as fast for a hospital fleet",
    )


@dataclass(frozen=True)
class TraceSpec:
    pose_step_s: float = spec_field(
        0.1, ge=MIN_STEP_S, doc="sampling step of poses in trace.jsonl", why=STEPS
    )


@dataclass(frozen=True)
class LatencySpec:
    """Per-message latency: ``{kind = "fixed", value}``, ``uniform`` or ``exponential``."""

    kind: Literal["fixed", "uniform", "exponential"] = spec_field("fixed", doc="distribution")
    value: float = spec_field(0.05, ge=0.0, doc="fixed: the latency [s]")
    low: float = spec_field(0.0, ge=0.0, doc="uniform: lower bound [s]")
    high: float = spec_field(0.1, ge=0.0, doc="uniform: upper bound [s]")
    mean: float = spec_field(0.05, ge=0.0, doc="exponential: mean [s]")
    jitter_s: float = spec_field(0.0, ge=0.0, doc="extra uniform jitter in [0, jitter_s]")
    reorder: bool = spec_field(
        True, doc="messages on one link may overtake each other (false: FIFO per link)"
    )

    def bound_s(self) -> float:
        """A delay few messages exceed: the largest one, or for an exponential its 99.9th
        percentile (mean × ln 1000), plus the jitter."""
        if self.kind == "fixed":
            base = self.value
        elif self.kind == "uniform":
            base = max(self.low, self.high)
        else:
            base = self.mean * math.log(1000.0)
        return base + self.jitter_s


@dataclass(frozen=True)
class RobotFailure:
    robot: str = spec_field(min_len=1, doc="robot id")
    at_s: float = spec_field(ge=0.0, doc="time of the failure")
    mode: Literal["announced", "silent"] = spec_field(
        "announced", doc="announced: it tells the team; silent: noticed by heartbeat time-out"
    )


@dataclass(frozen=True)
class Slowdown:
    robot: str = spec_field(min_len=1, doc="robot id")
    at_s: float = spec_field(ge=0.0, doc="time it slows down")
    speed_factor: float = spec_field(gt=0.0, doc="new speed = factor × speed")


@dataclass(frozen=True)
class Partition:
    groups: tuple[tuple[str, ...], ...] = spec_field(
        min_len=2, doc="robot ids per side; messages between sides are lost"
    )
    from_s: float = spec_field(ge=0.0, doc="start of the partition")
    to_s: float = spec_field(ge=0.0, doc="end (heal) of the partition")


@dataclass(frozen=True)
class FaultsSpec:
    """Injected faults, all drawn from the run's own seeded streams (replayable)."""

    latency: LatencySpec | None = spec_field(None, doc="replaces comms.latency_s when set")
    robot_failures: tuple[RobotFailure, ...] = spec_field((), doc="robots that die")
    slowdowns: tuple[Slowdown, ...] = spec_field((), doc="robots that slow down")
    partitions: tuple[Partition, ...] = spec_field((), doc="network partitions")
    heartbeat_timeout_s: float = spec_field(
        3.0, gt=0.0, doc="a teammate silent this long is presumed dead"
    )


@dataclass(frozen=True)
class InvariantsSpec:
    """How the run checks its invariants (reported under ``invariants`` in the record)."""

    grace_s: float = spec_field(
        1.5, ge=0.0, doc="two robots may pursue one task this long while a conflict resolves"
    )
    grace_per_latency: float = spec_field(
        2.0,
        ge=0.0,
        doc="the grace grows by this many message-latency bounds (a message each way); "
        "0: a fixed grace",
    )
    deadlock_window_s: float = spec_field(
        60.0,
        gt=0.0,
        doc="no robot moving this long with tasks open is a deadlock; at the time limit, no "
        "task done or released this long is a livelock",
    )
    wall_limit_s: float = spec_field(
        300.0, gt=0.0, doc="wall-clock guard: a run computing longer is stopped (livelock)"
    )


@dataclass(frozen=True)
class ScenarioSpec:
    """A whole scenario file."""

    world: str = spec_field(doc="world folder or map file, relative to the scenario file")
    robots: tuple[RobotSpec, ...] = spec_field(min_len=1, doc="the team")
    tasks: tuple[TaskSpec, ...] = spec_field(min_len=1, doc="locations to visit")
    humans: tuple[HumanSpec, ...] = spec_field((), doc="the people")
    name: str = spec_field("", doc="display name (the file's stem by default)")
    strategy: str = spec_field("greedy", doc="replanning/allocation strategy (plugin name)")
    perception: str = spec_field("global", doc="perception model (plugin name)")
    social_cost: str = spec_field("isotropic", doc="social cost model (plugin name)")
    seed: int = spec_field(0, ge=0, doc="seed of the run's SeedSequence")
    time_limit_s: float = spec_field(600.0, gt=0.0, doc="end of the run if tasks remain")
    rates: RatesSpec = spec_field(default_factory=RatesSpec)
    navigation: NavigationSpec = spec_field(default_factory=NavigationSpec)
    comms: CommsSpec = spec_field(default_factory=CommsSpec)
    tracking: TrackingSpec = spec_field(default_factory=TrackingSpec)
    market: MarketSpec = spec_field(default_factory=MarketSpec)
    trace: TraceSpec = spec_field(default_factory=TraceSpec)
    faults: FaultsSpec = spec_field(default_factory=FaultsSpec)
    invariants: InvariantsSpec = spec_field(default_factory=InvariantsSpec)
    params: Mapping[str, Mapping[str, Any]] = spec_field(
        default_factory=dict, doc="per-plugin parameter tables, e.g. [params.arbr]"
    )
