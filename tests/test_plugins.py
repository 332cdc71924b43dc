"""desmrta.plugins: built-ins arrive through entry points; extras, failures and load order."""

from __future__ import annotations

import importlib.metadata as md
import types
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

import desmrta
from desmrta import hookimpl
from desmrta.errors import NameClashError, PluginError
from desmrta.plugins import (
    ENTRY_POINT_GROUP,
    HOOKS,
    PluginFailure,
    Registries,
    build_registries,
    default_registries,
    make_manager,
)
from desmrta.registry import Provider, Registry

IN_PROCESS = "(in-process)"


def stub(kind: str, label: str = "") -> Any:
    """The smallest object with the members of ``kind``'s protocol (never run)."""
    methods: dict[str, Callable[..., Any]] = {
        "strategies": lambda params, robot_id: None,
        "perception": lambda params, world: None,
        "human_motion": lambda humans, ctx: [],
        "navigation": lambda params, world, goals, nav: None,
        "social_cost": lambda params: None,
        "metrics": lambda inputs: {},
    }
    names = {
        "strategies": "create",
        "perception": "build",
        "human_motion": "trajectories",
        "navigation": "build",
        "social_cost": "build",
        "metrics": "compute",
    }
    obj = types.SimpleNamespace(Params=None, label=label)
    if kind == "world_loaders":
        obj.can_load = lambda path: False
        obj.load = lambda path: None
    elif kind == "executors":
        obj.open = lambda *, jobs, scheduler: None
    else:
        setattr(obj, names[kind], methods[kind])
    if kind == "metrics":
        obj.names = ("extra",)
    return obj


class EverythingPlugin:
    """One implementation of every hook, each registering one object named ``extra``."""

    @hookimpl
    def desmrta_register_strategies(self, registry: Registry[Any]) -> None:
        registry.register("extra", stub("strategies"), description="from a test")

    @hookimpl
    def desmrta_register_perception(self, registry: Registry[Any]) -> None:
        registry.register("extra", stub("perception"))

    @hookimpl
    def desmrta_register_human_motion(self, registry: Registry[Any]) -> None:
        registry.register("extra", stub("human_motion"))

    @hookimpl
    def desmrta_register_navigation(self, registry: Registry[Any]) -> None:
        registry.register("extra", stub("navigation"))

    @hookimpl
    def desmrta_register_world_loaders(self, registry: Registry[Any]) -> None:
        registry.register("extra", stub("world_loaders"))

    @hookimpl
    def desmrta_register_social_cost(self, registry: Registry[Any]) -> None:
        registry.register("extra", stub("social_cost"))

    @hookimpl
    def desmrta_register_metrics(self, registry: Registry[Any]) -> None:
        registry.register("extra", stub("metrics"))

    @hookimpl
    def desmrta_register_executors(self, registry: Registry[Any]) -> None:
        registry.register("extra", stub("executors"))


def strategy_plugin(name: str, **marks: bool) -> object:
    """A plugin (a module, as an entry point would load) registering strategy ``name``;
    ``marks`` are hookimpl options (``trylast=True``)."""
    module = types.ModuleType(f"plugin_{name}")

    @hookimpl(**marks)
    def desmrta_register_strategies(registry: Registry[Any]) -> None:
        registry.register(name, stub("strategies", f"strategy {name}"))

    module.desmrta_register_strategies = desmrta_register_strategies  # type: ignore[attr-defined]
    return module


def returning(obj: object) -> Callable[[], object]:
    """A loader returning ``obj``, as :meth:`FakeEntryPoint.load` calls it."""
    return lambda: obj


class BrokenPlugin:
    @hookimpl
    def desmrta_register_strategies(self, registry: Registry[Any]) -> None:
        registry.register("half", stub("strategies", "registered before the failure"))
        raise RuntimeError("boom")


class FakeEntryPoint:
    """Enough of :class:`importlib.metadata.EntryPoint` for :func:`build_registries`."""

    def __init__(self, name: str, load: Callable[[], object], log: list[str]):
        self.name = name
        self.dist = types.SimpleNamespace(name=f"dist-{name}", version="9.9")
        self._load = load
        self._log = log

    def load(self) -> object:
        self._log.append(self.name)
        return self._load()


@pytest.fixture
def fake_entry_points(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[FakeEntryPoint]]:
    """Replace the installed entry points (built-ins included) with a test's own list."""
    eps: list[FakeEntryPoint] = []

    def entry_points(*, group: str) -> list[FakeEntryPoint]:
        assert group == ENTRY_POINT_GROUP
        return list(eps)

    monkeypatch.setattr(md, "entry_points", entry_points)
    yield eps


# --- built-ins --------------------------------------------------------------------------


def test_builtins_come_from_entry_points_of_the_desmrta_distribution() -> None:
    regs = build_registries()
    assert regs.failures == []
    # other installed distributions (a third party's plugins) may add entry points of their own
    builtin_eps = {
        ep.name
        for ep in md.entry_points(group=ENTRY_POINT_GROUP)
        if ep.dist is not None and ep.dist.name == "desmrta"
    }
    assert builtin_eps >= {
        "builtin-worlds",
        "builtin-navigation",
        "builtin-humans",
        "builtin-perception",
        "builtin-strategies",
        "builtin-social-cost",
        "builtin-metrics",
    }
    for kind, registry in regs.all().items():
        builtins = [e for e in registry.entries() if e.provider.distribution == "desmrta"]
        assert builtins, f"no built-in {kind}"
        for entry in builtins:
            assert entry.provider.version == desmrta.__version__
            assert entry.provider.plugin in builtin_eps
        for entry in registry.entries():
            assert (entry.provider.plugin in builtin_eps) == (entry in builtins), entry
    assert {p.plugin for p in regs.plugins if p.distribution == "desmrta"} == builtin_eps


def test_the_named_builtins_exist() -> None:
    regs = default_registries()
    assert "greedy" in regs.strategies
    assert "global" in regs.perception
    assert "scripted" in regs.human_motion
    assert "fmm" in regs.navigation
    assert "geojson" in regs.world_loaders
    assert "isotropic" in regs.social_cost
    assert "paper" in regs.metrics


def test_without_entry_points_nothing_is_registered() -> None:
    regs = build_registries(entry_points=False)
    assert all(len(r) == 0 for r in regs.all().values())
    assert regs.plugins == [] and regs.failures == []


def test_the_kernel_never_imports_a_builtin_by_name() -> None:
    package = Path(desmrta.__file__).parent
    for source in package.rglob("*.py"):
        assert "desmrta_builtins" not in source.read_text(encoding="utf-8"), source


def test_default_registries_are_built_once() -> None:
    assert default_registries() is default_registries()


def test_default_registries_refuse_an_empty_install(monkeypatch: pytest.MonkeyPatch) -> None:
    import desmrta.plugins as plugins_module

    monkeypatch.setattr(plugins_module, "build_registries", lambda: Registries())
    with pytest.raises(PluginError, match="no desmrta plugins are loaded"):
        default_registries.__wrapped__()


def test_the_manager_knows_every_hook() -> None:
    pm = make_manager()
    for hook_name in HOOKS.values():
        assert getattr(pm.hook, hook_name).has_spec()


# --- extra and third-party plugins ------------------------------------------------------


def test_an_in_process_plugin_implements_every_hook() -> None:
    regs = build_registries(extra=[("everything", EverythingPlugin())])
    assert regs.failures == []
    for kind, registry in regs.all().items():
        entry = registry.entry("extra")
        assert entry.provider == Provider(IN_PROCESS, "", "everything"), kind
    assert regs.strategies.entry("extra").description == "from a test"
    assert "greedy" in regs.strategies  # the built-ins are still there
    assert Provider(IN_PROCESS, "", "everything") in regs.plugins


def test_a_module_plugin_registers() -> None:
    regs = build_registries(extra=[("mine", strategy_plugin("mine"))], entry_points=False)
    assert regs.strategies.names() == ["mine"]
    assert regs.strategies.get("mine").label == "strategy mine"


def test_a_hook_that_raises_is_recorded_and_does_not_stop_the_others() -> None:
    regs = build_registries(
        extra=[("broken", BrokenPlugin()), ("fine", strategy_plugin("fine"))],
    )
    assert regs.failures == [
        PluginFailure(
            "broken",
            IN_PROCESS,
            "",
            "RuntimeError: boom",
            stage="strategies",
            lost=(("strategy", "half"),),
        )
    ]
    assert "fine" in regs.strategies
    assert "greedy" in regs.strategies
    assert regs.perception.names()  # later hooks still ran
    assert "broken" not in {p.plugin for p in regs.plugins}
    assert "fine" in {p.plugin for p in regs.plugins}


def test_a_name_clash_makes_the_name_an_error_naming_both_and_keeps_the_rest() -> None:
    first = types.ModuleType("first")

    @hookimpl
    def desmrta_register_strategies(registry: Registry[Any]) -> None:
        registry.register("dup", stub("strategies", "first"))
        registry.register("only-first", stub("strategies"))

    first.desmrta_register_strategies = desmrta_register_strategies  # type: ignore[attr-defined]
    regs = build_registries(
        extra=[("first", first), ("second", strategy_plugin("dup"))], entry_points=False
    )
    # neither plugin failed: each keeps what it alone provides
    assert regs.failures == []
    assert regs.strategies.names() == ["dup", "only-first"]
    with pytest.raises(NameClashError) as info:
        regs.strategies.get("dup", file="s.toml", field="strategy")
    message = str(info.value)
    assert message.startswith("s.toml: strategy: strategy 'dup' is registered by more than one")
    assert "(in-process) (first)" in message and "(in-process) (second)" in message
    assert info.value.exit_code == 2
    assert [e.provider.plugin for e in regs.strategies.clashes()["dup"]] == ["second", "first"]
    assert regs.problems() == [
        "strategy 'dup' is registered by more than one plugin ((in-process) (second) and "
        "(in-process) (first)); asking for it is an error"
    ]


def test_a_third_party_reusing_a_builtin_name_does_not_silently_run_the_builtin(
    tmp_path: Path,
) -> None:
    from desmrta.api import run_scenario

    regs = build_registries(extra=[("intruder", strategy_plugin("greedy"))])
    assert regs.failures == []
    assert "arbr" in regs.strategies  # the built-ins' other strategies stay
    scenario = Path(__file__).resolve().parent / "data" / "tiny" / "ok.toml"
    with pytest.raises(NameClashError) as info:
        run_scenario(scenario, strategy="greedy", registries=regs)
    assert "desmrta 0.1.0 (builtin-strategies)" in str(info.value)
    assert "(in-process) (intruder)" in str(info.value)


def test_the_same_plugin_registering_a_name_twice_fails() -> None:
    class Twice:
        @hookimpl
        def desmrta_register_strategies(self, registry: Registry[Any]) -> None:
            registry.register("twice", stub("strategies"))
            registry.register("twice", stub("strategies"))

    regs = build_registries(extra=[("twice", Twice())], entry_points=False)
    assert [f.reason for f in regs.failures] == [
        "strategy 'twice' is registered twice by (in-process) (twice)"
    ]
    assert "twice" not in regs.strategies


# --- hook order: pluggy's tryfirst / trylast / registration order -------------------------


def logging_plugin(name: str, log: list[str], **marks: bool) -> object:
    module = types.ModuleType(name)

    @hookimpl(**marks)
    def desmrta_register_strategies(registry: Registry[Any]) -> None:
        log.append(name)
        registry.register("shared", stub("strategies", name))
        registry.register(f"own-{name}", stub("strategies", name))

    module.desmrta_register_strategies = desmrta_register_strategies  # type: ignore[attr-defined]
    return module
