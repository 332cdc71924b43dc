"""desmrta: discrete-event simulation of human-aware multi-robot task allocation.

The public API: everything a plugin needs is importable from here (and the conformance
checks from :mod:`desmrta.testing`); the built-in plugins use nothing else. The modules
these names come from are the kernel's own and may move.
"""

from __future__ import annotations

from desmrta._version import __version__
from desmrta.coordination.market import Evaluation, Market
from desmrta.coordination.strategy import MarketStrategy
from desmrta.errors import PluginError, SpecError, UnknownNameError, UserError
from desmrta.hookspecs import hookimpl
from desmrta.interfaces import (
    Agent,
    BoolArray,
    Executor,
    ExecutorSession,
    Factory,
    FloatArray,
    HumanContext,
    HumanMotionModel,
    ImposedAgent,
    LocalPlanner,
    LocalView,
    Message,
    Metric,
    MetricInfo,
    MetricInputs,
    NavigationModel,
    Navigator,
    PedestrianStepper,
    Perceiver,
    PerceptionModel,
    ReactiveHumanModel,
    ResolvedHuman,
    SocialCostModel,
    SocialCostShape,
    Strategy,
    StrategyFactory,
    TrackerView,
    Trajectory,
    WorldLoader,
)
from desmrta.people.social import costmap_values, proxemic_costmap
from desmrta.plugins import build_registries, default_registries
from desmrta.registry import Entry, Provider, Registry
from desmrta.spec.model import Distribution, NavigationSpec
from desmrta.spec.schema import parse, spec_field
from desmrta.spec.world import Spot, World

__all__ = [
    "Agent",
    "BoolArray",
    "Distribution",
    "Entry",
    "Evaluation",
    "Executor",
    "ExecutorSession",
    "Factory",
    "FloatArray",
    "HumanContext",
    "HumanMotionModel",
    "ImposedAgent",
    "LocalPlanner",
    "LocalView",
    "Market",
    "MarketStrategy",
    "Message",
    "Metric",
    "MetricInfo",
    "MetricInputs",
    "NavigationModel",
    "NavigationSpec",
    "Navigator",
    "PedestrianStepper",
    "Perceiver",
    "PerceptionModel",
    "PluginError",
    "Provider",
    "ReactiveHumanModel",
    "Registry",
    "ResolvedHuman",
    "SocialCostModel",
    "SocialCostShape",
    "SpecError",
    "Spot",
    "Strategy",
    "StrategyFactory",
    "TrackerView",
    "Trajectory",
    "UnknownNameError",
    "UserError",
    "World",
    "WorldLoader",
    "__version__",
    "build_registries",
    "costmap_values",
    "default_registries",
    "hookimpl",
    "parse",
    "proxemic_costmap",
    "spec_field",
]
