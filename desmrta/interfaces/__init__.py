"""What each kind of plugin provides: the protocols the kernel calls.

A registered object is a *factory*: it names its parameter dataclass in ``Params`` (or
``None``) and builds the per-run object. Everything here is called while a run is wired up,
except the per-run objects' methods, which the kernel calls from its processes.
"""

from desmrta.interfaces.agents import (
    Agent,
    Strategy,
    StrategyFactory,
    TrackerView,
)
from desmrta.interfaces.base import (
    BoolArray,
    Factory,
    FloatArray,
    Message,
    WorldLoader,
)
from desmrta.interfaces.humans import (
    HumanContext,
    HumanMotionModel,
    ImposedAgent,
    PedestrianStepper,
    ReactiveHumanModel,
    ResolvedHuman,
    Trajectory,
)
from desmrta.interfaces.navigation import (
    LocalPlanner,
    LocalView,
    NavigationModel,
    Navigator,
)
from desmrta.interfaces.outcomes import (
    Executor,
    ExecutorSession,
    Metric,
    MetricInfo,
    MetricInputs,
)
from desmrta.interfaces.sensing import (
    Perceiver,
    PerceptionModel,
    SocialCostModel,
    SocialCostShape,
)

__all__ = [
    "Agent",
    "BoolArray",
    "Executor",
    "ExecutorSession",
    "Factory",
    "FloatArray",
    "HumanContext",
    "HumanMotionModel",
    "ImposedAgent",
    "LocalPlanner",
    "LocalView",
    "Message",
    "Metric",
    "MetricInfo",
    "MetricInputs",
    "NavigationModel",
    "Navigator",
    "PedestrianStepper",
    "Perceiver",
    "PerceptionModel",
    "ReactiveHumanModel",
    "ResolvedHuman",
    "SocialCostModel",
    "SocialCostShape",
    "Strategy",
    "StrategyFactory",
    "TrackerView",
    "Trajectory",
    "WorldLoader",
]
