"""Metrics and executors."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

from desmrta.interfaces.base import BoolArray, Factory, FloatArray
from desmrta.interfaces.sensing import SocialCostShape

if TYPE_CHECKING:
    pass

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
