"""The plugin manager: loads every ``desmrta`` entry point and fills the registries.

Built-ins are entry points of this distribution, so they take exactly the path a third
party's plugin takes. Plugins load in sorted order (deterministic); one that fails to
import or raises while registering is recorded as failed and the others still load.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.metadata as md
import os
import sys
import traceback
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

import pluggy

from desmrta import hookspecs
from desmrta.errors import PluginError, UnknownNameError
from desmrta.interfaces import (
    Executor,
    HumanMotionModel,
    Metric,
    NavigationModel,
    PerceptionModel,
    SocialCostModel,
    StrategyFactory,
    WorldLoader,
)
from desmrta.registry import UNKNOWN_PROVIDER, Provider, Registry

ENTRY_POINT_GROUP = "desmrta"

#: registry attribute → hook that fills it
HOOKS: dict[str, str] = {
    "strategies": "desmrta_register_strategies",
    "perception": "desmrta_register_perception",
    "human_motion": "desmrta_register_human_motion",
    "navigation": "desmrta_register_navigation",
    "world_loaders": "desmrta_register_world_loaders",
    "social_cost": "desmrta_register_social_cost",
    "metrics": "desmrta_register_metrics",
    "executors": "desmrta_register_executors",
}


#: registry attribute → the kind of thing it holds (as messages name it)
KINDS: dict[str, str] = {
    "strategies": "strategy",
    "perception": "perception model",
    "human_motion": "human motion model",
    "navigation": "navigation model",
    "world_loaders": "world loader",
    "social_cost": "social cost model",
    "metrics": "metric",
    "executors": "executor",
}


@dataclass(frozen=True)
class PluginFailure:
    """A plugin that could not be loaded or registered, and why.

    Attributes:
        stage: ``"load"`` (import, hook validation, or a module without hooks: nothing it
            provides is known) or the registry attribute (``"strategies"``) whose hook raised.
        lost: ``(kind, name)`` of what that hook had registered before it raised (rolled
            back): names the plugin would have provided.
        module: the module the plugin was loaded from (its entry point's value).
    """

    plugin: str
    distribution: str
    version: str
    reason: str
    stage: str = "load"
    lost: tuple[tuple[str, str], ...] = ()
    module: str = ""

    @classmethod
    def of(
        cls,
        provider: Provider,
        exc: BaseException,
        *,
        stage: str = "load",
        lost: tuple[tuple[str, str], ...] = (),
        module: str = "",
    ) -> PluginFailure:
        """The failure of ``provider``'s plugin, raising ``exc``."""
        reason = _reason(exc)
        return cls(
            provider.plugin, provider.distribution, provider.version, reason, stage, lost, module
        )

    def label(self) -> str:
        return Provider(self.distribution, self.version, self.plugin).label()


@dataclass
class Registries:
    """Every registry, filled; the one object a run resolves plugin names against."""

    strategies: Registry[StrategyFactory] = field(
        default_factory=lambda: Registry(KINDS["strategies"], StrategyFactory)
    )
    perception: Registry[PerceptionModel] = field(
        default_factory=lambda: Registry(KINDS["perception"], PerceptionModel)
    )
    human_motion: Registry[HumanMotionModel] = field(
        default_factory=lambda: Registry(KINDS["human_motion"], HumanMotionModel)
    )
    navigation: Registry[NavigationModel] = field(
        default_factory=lambda: Registry(KINDS["navigation"], NavigationModel)
    )
    world_loaders: Registry[WorldLoader] = field(
        default_factory=lambda: Registry(KINDS["world_loaders"], WorldLoader)
    )
    social_cost: Registry[SocialCostModel] = field(
        default_factory=lambda: Registry(KINDS["social_cost"], SocialCostModel)
    )
    metrics: Registry[Metric] = field(default_factory=lambda: Registry(KINDS["metrics"], Metric))
    executors: Registry[Executor] = field(
        default_factory=lambda: Registry(KINDS["executors"], Executor)
    )
    failures: list[PluginFailure] = field(default_factory=list)
    plugins: list[Provider] = field(default_factory=list)
    #: plugin name → the object registered with pluggy (a module, usually): its source files
    #: are what a study's manifest hashes
    objects: dict[str, object] = field(default_factory=dict)

    def all(self) -> dict[str, Registry[Any]]:
        """Registries by attribute name."""
        return {name: getattr(self, name) for name in HOOKS}

    def missing_hint(self, name: str, kind: str | None = None) -> str:
        """Which failed plugins would (or may) have provided ``name``, for an unknown-name
        error ("" if none). ``kind`` is a registry's kind, or ``None`` for any kind."""
        return _missing_hint(self.failures, name, kind)

    def problems(self) -> list[str]:
        """One line per failed plugin and per name clash (what the CLI warns about)."""
        reasons: dict[str, list[str]] = {}
        labels: dict[str, str] = {}
        for f in self.failures:  # a plugin may fail in several hooks: one line for it
            reasons.setdefault(f.plugin, []).append(f.reason)
            labels[f.plugin] = f.label()
        lines = [f"plugin {labels[p]} failed: {'; '.join(r)}" for p, r in reasons.items()]
        for registry in self.all().values():
            for name, entries in registry.clashes().items():
                lines.append(
                    f"{registry.kind} {name!r} is registered by more than one plugin ("
                    + " and ".join(e.provider.label() for e in entries)
                    + "); asking for it is an error"
                )
        return lines


def make_manager() -> pluggy.PluginManager:
    """A plugin manager with desmrta's hookspecs and nothing registered."""
    pm = pluggy.PluginManager(hookspecs.PROJECT)
    pm.add_hookspecs(hookspecs)
    return pm


def build_registries(
    extra: Iterable[tuple[str, ModuleType | object]] = (), *, entry_points: bool = True
) -> Registries:
    """Load plugins and fill fresh registries.

    Args:
        extra: ``(name, plugin)`` pairs registered after the entry points (tests use this).
        entry_points: load the ``desmrta`` entry-point group (built-ins included).

    Returns:
        The registries, with any plugin failures recorded in ``failures``.
    """
    pm = make_manager()
    regs = Registries()
    providers: dict[str, Provider] = {}

    def load(provider: Provider, module: str, get: Callable[[], object]) -> None:
        try:
            plugin = get()
            _register(pm, plugin, provider.plugin)
        except Exception as exc:  # a broken third-party plugin must not stop the rest
            regs.failures.append(PluginFailure.of(provider, exc, module=module))
            return
        providers[provider.plugin] = provider
        regs.objects[provider.plugin] = plugin

    if entry_points:
        for ep in sorted(md.entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
            dist = ep.dist.name if ep.dist else "(unknown)"
            version = ep.dist.version if ep.dist else ""
            load(Provider(dist, version, ep.name), getattr(ep, "value", ""), ep.load)
    for name in _env_plugins():
        # DESMRTA_PLUGINS: modules to load as plugins without packaging them (a quick
        # experiment, a test-only plugin); inherited by study workers through the environment
        load(
            Provider("(DESMRTA_PLUGINS)", "", name),
            name,
            functools.partial(importlib.import_module, name),
        )
    for name, plugin in extra:
        load(Provider("(in-process)", "", name), getattr(plugin, "__name__", ""), _const(plugin))
    for attr, hook_name in HOOKS.items():
        registry: Registry[Any] = getattr(regs, attr)
        hook = getattr(pm.hook, hook_name)
        # Implementations are called one by one (to know who registered what, and to
        # isolate failures), in pluggy's own call order: tryfirst ones first, trylast ones
        # last, otherwise the plugin registered last first. The first registration of a
        # name keeps it, so a trylast fallback loses to any override, whatever the order
        # the plugins loaded in. Each call is a transaction: a hook that raises half-way
        # leaves none of its entries behind.
        for impl in reversed(hook.get_hookimpls()):
            provider = providers.get(impl.plugin_name, Provider("?", "", impl.plugin_name))
            registry.provider = provider
            registry.fallback = bool(impl.trylast)
            mark = registry.checkpoint()
            try:
                impl.function(registry=registry)
            except Exception as exc:
                lost = tuple((registry.kind, n) for n in registry.names() if n not in mark.names)
                registry.rollback(mark)
                module = getattr(impl.plugin, "__name__", "")
                regs.failures.append(
                    PluginFailure.of(provider, exc, stage=attr, lost=lost, module=module)
                )
        registry.provider = UNKNOWN_PROVIDER
        registry.fallback = False
        registry.explain_missing = functools.partial(
            _missing_hint, regs.failures, kind=registry.kind
        )
    failed = {f.plugin for f in regs.failures}
    regs.plugins = [p for n, p in sorted(providers.items()) if n not in failed]
    return regs


@functools.cache
def default_registries() -> Registries:
    """The registries of this process's installed plugins (built once, then shared)."""
    regs = build_registries()
    if not regs.strategies and not regs.world_loaders:
        reasons = "; ".join(f"{f.plugin}: {f.reason}" for f in regs.failures)
        raise PluginError(
            "no desmrta plugins are loaded: install the package (pip install -e .) so its "
            "entry points exist" + (f" (failed: {reasons})" if reasons else "")
        )
    return regs


def _register(pm: pluggy.PluginManager, plugin: object, name: str) -> None:
    """Register ``plugin``, refusing implementations of hooks that do not exist, wrappers,
    and a plugin without any hook (it would load "fine" and provide nothing)."""
    pm.register(plugin, name=name)
    callers = pm.get_hookcallers(plugin) or []
    # pluggy accepts a misspelt hook silently; it would then never be called
    unknown = sorted(c.name for c in callers if not c.has_spec())
    wrappers = sorted(
        i.function.__name__
        for c in callers
        for i in c.get_hookimpls()
        if i.plugin is plugin and (i.wrapper or i.hookwrapper)
    )
    if unknown or wrappers or not callers:
        pm.unregister(plugin)
    if unknown:
        raise PluginError(str(UnknownNameError("hook", unknown[0], HOOKS.values())))
    if wrappers:
        raise PluginError(
            f"{wrappers[0]} is a hook wrapper; desmrta calls each register hook on its own, "
            "so a plugin orders itself with tryfirst/trylast instead"
        )
    if not callers:
        unmarked = sorted(h for h in HOOKS.values() if callable(getattr(plugin, h, None)))
        why = (
            f"{unmarked[0]} is not decorated with @desmrta.hookimpl"
            if unmarked
            else "it has no function decorated with @desmrta.hookimpl"
        )
        raise PluginError(f"registers nothing: {why}")


def source_hash(plugin: object) -> str | None:
    """SHA-256 of the source files a plugin is made of, so a study notices a plugin edited
    without a new version (an editable install, a plugin being fixed).

    The files are every ``*.py`` under the plugin module's top-level package (its
    ``__file__`` alone for a top-level module): helpers the module imports from its own
    package count, desmrta's kernel and other distributions do not. A plugin object that is
    not a module is hashed through its class's module. ``None`` if there are no files.
    """
    module = plugin if isinstance(plugin, ModuleType) else sys.modules.get(type(plugin).__module__)
    if module is None or not getattr(module, "__name__", ""):
        return None
    top = sys.modules.get(module.__name__.partition(".")[0], module)
    file = getattr(top, "__file__", None)
    if not file:
        return None
    path = Path(file)
    return _hash_files(path.parent if path.name == "__init__.py" else path)


@functools.cache
def _hash_files(root: Path) -> str:
    # cached: a study hashes the built-ins' one package for each of their entry points
    files = sorted(root.rglob("*.py")) if root.is_dir() else [root]
    digest = hashlib.sha256()
    for f in files:
        rel = f.relative_to(root).as_posix() if root.is_dir() else f.name
        digest.update(rel.encode() + b"\0" + f.read_bytes() + b"\0")
    return digest.hexdigest()


def _const(obj: object) -> Callable[[], object]:
    return lambda: obj


def _env_plugins() -> list[str]:
    raw = os.environ.get("DESMRTA_PLUGINS", "")
    return sorted({p.strip() for p in raw.split(",") if p.strip()})


def _missing_hint(failures: Sequence[PluginFailure], name: str, kind: str | None = None) -> str:
    """The failed plugins that would have provided ``name`` (they registered it before their
    hook raised) or may have (nothing they provide is known, or their hook for this kind
    raised); a plugin named like ``name`` first."""
    certain, maybe = [], []
    for f in failures:
        if any(n == name and (kind is None or k == kind) for k, n in f.lost):
            certain.append(f)
        elif f.stage == "load" or (kind is not None and KINDS.get(f.stage) == kind):
            maybe.append(f)
    want = _norm(name)
    maybe.sort(key=lambda f: want not in _norm(f.plugin) and want not in _norm(f.module))
    parts = [f"plugin {f.label()} would have provided it but failed: {f.reason}" for f in certain]
    parts += [
        f"plugin {f.label()}, which failed to load, may provide it: {f.reason}" for f in maybe
    ]
    return "; ".join(parts)


def _norm(text: str) -> str:
    return text.lower().replace("-", "_").replace(".", "_")


def _reason(exc: BaseException) -> str:
    if isinstance(exc, PluginError):  # our own message is the whole story
        return str(exc)
    last = traceback.format_exception_only(type(exc), exc)[-1].strip()
    return last
