"""The plugin contract: pluggy's hook order, protocol checks at register time, failed and empty
plugins reported, entry-point load order."""

from __future__ import annotations

import sys
import types
from pathlib import Path
from typing import Any

import pytest

# the fixtures and helpers shared with test_plugins.py, defined there
from test_plugins import (  # noqa: F401
    BrokenPlugin,
    FakeEntryPoint,
    fake_entry_points,
    logging_plugin,
    returning,
    strategy_plugin,
    stub,
)

from desmrta import hookimpl
from desmrta.errors import NameClashError, UnknownNameError
from desmrta.plugins import (
    HOOKS,
    KINDS,
    PluginFailure,
    build_registries,
    default_registries,
)
from desmrta.registry import Provider, Registry


def test_hooks_are_called_in_pluggys_order() -> None:
    log: list[str] = []
    plugins = [
        ("last", logging_plugin("last", log, trylast=True)),
        ("early", logging_plugin("early", log)),
        ("first", logging_plugin("first", log, tryfirst=True)),
        ("late", logging_plugin("late", log)),
    ]
    regs = build_registries(extra=plugins, entry_points=False)
    # tryfirst, then the plain ones last-registered first, then trylast
    assert log == ["first", "late", "early", "last"]
    assert regs.strategies.entry("own-last").provider.plugin == "last"
    # tryfirst won "shared"; the plain ones clash with it; the fallback is just overridden
    assert [e.provider.plugin for e in regs.strategies.clashes()["shared"]] == [
        "first",
        "late",
        "early",
    ]
    assert [(a.provider.plugin, b.provider.plugin) for a, b in regs.strategies.overridden()] == [
        ("last", "first")
    ]


@pytest.mark.parametrize("order", ["fallback-first", "override-first"])
def test_a_trylast_fallback_loses_to_an_override(
    order: str, fake_entry_points: list[FakeEntryPoint]
) -> None:
    log: list[str] = []
    fallback = FakeEntryPoint(
        "a-fallback", returning(logging_plugin("fallback", log, trylast=True)), log
    )
    override = FakeEntryPoint("b-override", returning(strategy_plugin("shared")), log)
    pair = [fallback, override] if order == "fallback-first" else [override, fallback]
    fake_entry_points.extend(pair)
    regs = build_registries()
    assert regs.failures == []  # the override is not blamed for taking the name
    assert regs.strategies.get("shared").label == "strategy shared"
    assert regs.strategies.get("own-fallback").label == "fallback"  # the rest stays
    assert regs.strategies.clashes() == {}
    [(lost, won)] = regs.strategies.overridden()
    assert (lost.provider.plugin, won.provider.plugin) == ("a-fallback", "b-override")


def test_a_hook_wrapper_is_refused() -> None:
    class Wrapper:
        @hookimpl(wrapper=True)
        def desmrta_register_strategies(self, registry: Registry[Any]) -> Any:
            return (yield)

    regs = build_registries(extra=[("wrapper", Wrapper())], entry_points=False)
    assert [f.plugin for f in regs.failures] == ["wrapper"]
    assert "is a hook wrapper" in regs.failures[0].reason


# --- registrations are checked against the protocol ---------------------------------------


@pytest.mark.parametrize(
    ("obj", "problem"),
    [
        ("a string", "it has no attribute 'Params' (found a str)"),
        (types.SimpleNamespace(Params=None), "it has no method 'create'"),
        (
            types.SimpleNamespace(Params=dict, create=lambda params, robot_id: None),
            "its Params must be None or a frozen dataclass, found <class 'dict'>",
        ),
        (
            types.SimpleNamespace(Params=None, create=lambda robot_id: None),
            "its 'create' cannot be called as the protocol calls it: (params, robot_id): "
            "too many positional arguments",
        ),
        (types.SimpleNamespace(Params=None, create=3), "its 'create' is not callable"),
    ],
)
def test_a_registration_that_is_not_a_strategy_factory_fails_naming_the_plugin(
    obj: object, problem: str
) -> None:
    class Bad:
        @hookimpl
        def desmrta_register_strategies(self, registry: Registry[Any]) -> None:
            registry.register("fine", stub("strategies"))
            registry.register("bad", obj)

    regs = build_registries(extra=[("acme", Bad())], entry_points=False)
    [failure] = regs.failures
    assert failure.plugin == "acme"
    assert failure.reason.startswith(
        "plugin (in-process) (acme): strategy 'bad' is not a StrategyFactory: " + problem
    ), failure.reason
    assert "fine" not in regs.strategies  # the call is rolled back as a whole


def test_every_kind_checks_its_own_protocol() -> None:
    for attr, hook_name in HOOKS.items():
        plugin = types.ModuleType(f"wrong_{attr}")

        @hookimpl(specname=hook_name)
        def register(registry: Registry[Any]) -> None:
            registry.register("wrong", object())

        plugin.register = register  # type: ignore[attr-defined]
        regs = build_registries(extra=[("wrong", plugin)], entry_points=False)
        [failure] = regs.failures
        assert f"{KINDS[attr]} 'wrong' is not a " in failure.reason, failure.reason
        assert failure.stage == attr


def test_a_registry_of_a_protocol_accepts_a_real_builtin() -> None:
    regs = default_registries()
    for attr in HOOKS:
        registry = getattr(regs, attr)
        fresh: Registry[Any] = Registry("x", registry.protocol)
        for e in registry.entries():
            fresh.register(e.name, e.obj)  # every built-in passes the register-time check
        assert len(fresh) == len(registry)


# --- plugins that register nothing, and what failed plugins would have provided ----------


def test_a_module_without_any_hookimpl_is_reported(
    fake_entry_points: list[FakeEntryPoint],
) -> None:
    log: list[str] = []
    empty = types.ModuleType("acme_empty")
    undecorated = types.ModuleType("acme_undecorated")
    undecorated.desmrta_register_strategies = lambda registry: None  # type: ignore[attr-defined]
    fake_entry_points.append(FakeEntryPoint("empty", returning(empty), log))
    fake_entry_points.append(FakeEntryPoint("undecorated", returning(undecorated), log))
    regs = build_registries()
    assert [(f.plugin, f.reason) for f in regs.failures] == [
        ("empty", "registers nothing: it has no function decorated with @desmrta.hookimpl"),
        (
            "undecorated",
            "registers nothing: desmrta_register_strategies is not decorated with "
            "@desmrta.hookimpl",
        ),
    ]
    assert regs.plugins == []
    assert regs.problems()[0] == (
        "plugin dist-empty 9.9 (empty) failed: registers nothing: it has no function "
        "decorated with @desmrta.hookimpl"
    )


def test_an_unknown_name_names_the_failed_plugin_that_may_provide_it(
    fake_entry_points: list[FakeEntryPoint],
) -> None:
    log: list[str] = []

    def fail() -> object:
        raise ImportError("No module named 'torch'")

    fake_entry_points.append(FakeEntryPoint("other-broken", fail, log))
    fake_entry_points.append(FakeEntryPoint("risk-horizon", fail, log))
    fake_entry_points.append(FakeEntryPoint("half", returning(BrokenPlugin()), log))
    regs = build_registries()
    with pytest.raises(UnknownNameError) as info:
        regs.strategies.get("risk-horizon", field="--strategy")
    # the plugin named like the request first, then any other whose module failed
    assert str(info.value) == (
        "--strategy: unknown strategy 'risk-horizon' (plugin dist-risk-horizon 9.9 "
        "(risk-horizon), which failed to load, may provide it: ImportError: No module named "
        "'torch'; plugin dist-other-broken 9.9 (other-broken), which failed to load, may "
        "provide it: ImportError: No module named 'torch'; plugin dist-half 9.9 (half), "
        "which failed to load, may provide it: RuntimeError: boom)"
    )
    with pytest.raises(UnknownNameError, match=r"plugin dist-half 9.9 \(half\) would have "):
        regs.strategies.get("half")
    # a perception model cannot come from a strategy hook that raised
    with pytest.raises(UnknownNameError) as info:
        regs.perception.get("ring")
    assert "(half)" not in str(info.value) and "(risk-horizon)" in str(info.value)


def test_without_failures_an_unknown_name_is_only_did_you_mean() -> None:
    with pytest.raises(UnknownNameError) as info:
        default_registries().strategies.get("greedyy")
    assert str(info.value) == "unknown strategy 'greedyy'; did you mean 'greedy'?"


def test_a_misspelt_hook_is_a_failure_with_did_you_mean() -> None:
    class Typo:
        @hookimpl
        def desmrta_register_strategy(self, registry: Registry[Any]) -> None:
            registry.register("never", "x")

    regs = build_registries(extra=[("typo", Typo())], entry_points=False)
    assert len(regs.failures) == 1
    assert regs.failures[0].plugin == "typo"
    assert "unknown hook 'desmrta_register_strategy'" in regs.failures[0].reason
    assert "did you mean 'desmrta_register_strategies'" in regs.failures[0].reason
    assert regs.plugins == []


# --- entry points: load order and failures ----------------------------------------------


def test_entry_points_load_in_sorted_order(fake_entry_points: list[FakeEntryPoint]) -> None:
    log: list[str] = []
    for name in ("zeta", "alpha", "mid"):
        fake_entry_points.append(FakeEntryPoint(name, returning(strategy_plugin(name)), log))
    regs = build_registries()
    assert log == ["alpha", "mid", "zeta"]
    assert [p.plugin for p in regs.plugins] == ["alpha", "mid", "zeta"]
    assert regs.strategies.entry("mid").provider == Provider("dist-mid", "9.9", "mid")


def test_an_entry_point_that_fails_to_import_is_recorded(
    fake_entry_points: list[FakeEntryPoint],
) -> None:
    log: list[str] = []

    def fail() -> object:
        raise ImportError("No module named 'missing_dependency'")

    fake_entry_points.append(FakeEntryPoint("b-broken", fail, log))
    fake_entry_points.append(FakeEntryPoint("a-good", lambda: strategy_plugin("good"), log))
    fake_entry_points.append(FakeEntryPoint("c-good", lambda: strategy_plugin("also"), log))
    regs = build_registries()
    assert log == ["a-good", "b-broken", "c-good"]
    assert regs.failures == [
        PluginFailure(
            "b-broken", "dist-b-broken", "9.9", "ImportError: No module named 'missing_dependency'"
        )
    ]
    assert regs.strategies.names() == ["also", "good"]
    assert [p.plugin for p in regs.plugins] == ["a-good", "c-good"]


def test_an_entry_point_with_a_bad_hook_signature_is_recorded(
    fake_entry_points: list[FakeEntryPoint],
) -> None:
    class WrongArgument:
        @hookimpl
        def desmrta_register_strategies(self, reg: Registry[Any]) -> None:
            reg.register("never", "x")

    log: list[str] = []
    fake_entry_points.append(FakeEntryPoint("wrong", lambda: WrongArgument(), log))
    fake_entry_points.append(FakeEntryPoint("right", lambda: strategy_plugin("right"), log))
    regs = build_registries()
    assert [f.plugin for f in regs.failures] == ["wrong"]
    assert "PluginValidationError" in regs.failures[0].reason
    assert regs.strategies.names() == ["right"]


# --- the documented example -------------------------------------------------------------


def test_the_example_plugin_in_the_docs_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    from desmrta.api import run_scenario

    text = (Path(__file__).resolve().parents[1] / "docs" / "plugins.md").read_text("utf-8")
    source = text.split("# acme_mrta/strategies.py\n", 1)[1].split("```", 1)[0]
    module = types.ModuleType("acme_mrta_strategies")
    monkeypatch.setitem(sys.modules, module.__name__, module)  # dataclasses look it up
    exec(compile(source, "docs/plugins.md", "exec", dont_inherit=True), module.__dict__)
    regs = build_registries(extra=[("acme-strategies", module)])
    assert regs.failures == []
    scenario = Path(__file__).resolve().parent / "data" / "tiny" / "ok.toml"
    outcome = run_scenario(
        scenario,
        strategy="lazy",
        overrides=["params.lazy.patience_s=2"],
        registries=regs,
    )
    assert outcome.record["strategy"] == "lazy"
    assert outcome.record["finished"] is True
    assert outcome.record["tasks"][0]["completed_at_s"] > 2.0


@pytest.mark.parametrize(("attr", "name"), [("metrics", "paper"), ("world_loaders", "geojson")])
def test_a_metric_or_world_loader_two_plugins_register_fails_the_run_instead_of_picking(
    attr: str, name: str
) -> None:
    from desmrta.api import run_scenario

    class Again:
        @hookimpl(specname=HOOKS[attr])
        def register(self, registry: Registry[Any]) -> None:
            registry.register(name, stub(attr))

    regs = build_registries(extra=[("again", Again())])
    assert regs.failures == []
    scenario = Path(__file__).resolve().parent / "data" / "tiny" / "ok.toml"
    with pytest.raises(NameClashError, match=f"{KINDS[attr]} '{name}' is registered by"):
        run_scenario(scenario, registries=regs)


def test_an_unknown_params_table_names_a_failed_plugin() -> None:
    from desmrta.api import run_scenario

    regs = build_registries(extra=[("risk-horizon", BrokenPlugin())])
    scenario = Path(__file__).resolve().parent / "data" / "tiny" / "ok.toml"
    with pytest.raises(UnknownNameError) as info:
        run_scenario(scenario, overrides=["params.half.x=1"], registries=regs)
    assert "unknown plugin 'half'" in str(info.value)
    assert "plugin (in-process) (risk-horizon) would have provided it but failed" in str(info.value)
