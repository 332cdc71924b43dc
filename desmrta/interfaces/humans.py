"""Human motion models: scripted trajectories, and reactive pedestrians."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from desmrta.interfaces.base import Factory, FloatArray
from desmrta.spec.world import World

if TYPE_CHECKING:
    from desmrta.rng import Streams
    from desmrta.spec.model import HumanSpec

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
    #: the fastest it moves [m/s]: a model that steps at dt may place it by up to
    #: ``speed_mps·dt`` off (its motion can change within a step); 0 for a known motion
    speed_mps: float = 0.0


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
