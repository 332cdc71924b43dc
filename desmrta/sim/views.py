"""What each part of a run sees of it: narrow, read-mostly views of the kernel's run state.

The kernel's :class:`~desmrta.sim.kernel.Run` is the one implementation; the agent, the
faults, the invariants and the record are written against these protocols instead, so none
of them imports the kernel (the kernel imports them) and none can reach past what it needs.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    import simpy

    from desmrta.interfaces import Navigator, SocialCostShape, Strategy
    from desmrta.sim.comms import MessageBus
    from desmrta.sim.context import RunContext
    from desmrta.sim.mission import Mission, Trace
    from desmrta.sim.robot import Robot
    from desmrta.spec.model import ScenarioSpec


class RunClock(Protocol):
    """The run's environment, spec and event trace: what every view shares."""

    @property
    def env(self) -> simpy.Environment: ...

    @property
    def spec(self) -> ScenarioSpec: ...

    @property
    def trace(self) -> Trace: ...


class AgentRun(RunClock, Protocol):
    """What a robot's :class:`~desmrta.sim.agent.RobotAgent` reads and does on its behalf."""

    @property
    def robot_ids(self) -> tuple[str, ...]: ...

    @property
    def failure_detection(self) -> bool: ...

    @property
    def navigator(self) -> Navigator: ...

    @property
    def social_cost(self) -> SocialCostShape: ...

    @property
    def released(self) -> Mapping[str, tuple[float, float]]: ...

    @property
    def bus(self) -> MessageBus: ...

    @property
    def counters(self) -> dict[str, int]: ...

    @property
    def between(self) -> dict[tuple[str, str], float]: ...

    def schedule(self, delay_s: float, callback: Callable[[], None]) -> None: ...

    def arrived_now(self, robot: Robot) -> None: ...


class FaultRun(RunClock, Protocol):
    """What injected faults act on: the robots and the message bus."""

    @property
    def robots(self) -> Sequence[Robot]: ...

    @property
    def robot_ids(self) -> tuple[str, ...]: ...

    @property
    def bus(self) -> MessageBus: ...


class InvariantRun(RunClock, Protocol):
    """What the invariants watch: robots, ground truth, reachability and the strategies'
    own :meth:`~desmrta.interfaces.Strategy.snapshot` (never their internals)."""

    @property
    def robots(self) -> Sequence[Robot]: ...

    @property
    def mission(self) -> Mission: ...

    @property
    def navigator(self) -> Navigator: ...

    @property
    def strategies(self) -> Sequence[Strategy]: ...


class FinishedRun(RunClock, Protocol):
    """What the record and trace of a finished run are assembled from."""

    @property
    def ctx(self) -> RunContext: ...

    @property
    def robots(self) -> Sequence[Robot]: ...

    @property
    def robot_ids(self) -> tuple[str, ...]: ...

    @property
    def mission(self) -> Mission: ...

    @property
    def bus(self) -> MessageBus: ...

    @property
    def counters(self) -> dict[str, int]: ...

    @property
    def samples(self) -> Mapping[float, Mapping[str, Any]]: ...
