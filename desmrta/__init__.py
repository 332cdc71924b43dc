"""desmrta: discrete-event simulation of human-aware multi-robot task allocation.

The public API: everything a plugin needs is importable from here (and the conformance
checks from :mod:`desmrta.testing`); the built-in plugins use nothing else. The modules
these names come from are the kernel's own and may move.
"""

from __future__ import annotations

__version__ = "0.1.0"

from desmrta.comms import Message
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
    LocalPlanner,
    LocalView,
    Metric,
    MetricInfo,
    MetricInputs,
    NavigationModel,
    Navigator,
    Perceiver,
    PerceptionModel,
    ResolvedHuman,
    SocialCostModel,
    SocialCostShape,
    Strategy,
    StrategyFactory,
    Trajectory,
    WorldLoader,
)
from desmrta.market import Evaluation, Market
from desmrta.plugins import build_registries, default_registries
from desmrta.registry import Entry, Provider, Registry
from desmrta.schema import spec_field
from desmrta.social import costmap_values, proxemic_costmap
from desmrta.spec import Distribution, NavigationSpec
from desmrta.strategy import MarketStrategy
from desmrta.world import Spot, World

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
    "Perceiver",
    "PerceptionModel",
    "PluginError",
    "Provider",
    "Registry",
    "ResolvedHuman",
    "SocialCostModel",
    "SocialCostShape",
    "SpecError",
    "Spot",
    "Strategy",
    "StrategyFactory",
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
    "proxemic_costmap",
    "spec_field",
]
