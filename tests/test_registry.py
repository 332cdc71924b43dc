"""desmrta.registry: unique names, the provider of each entry, "did you mean" for unknown names."""

from __future__ import annotations

import pytest

from desmrta.errors import NameClashError, PluginError, UnknownNameError
from desmrta.registry import UNKNOWN_PROVIDER, Provider, Registry

ACME = Provider("acme-robotics", "1.2.0", "acme")
LAB = Provider("lab-plugins", "0.3", "lab")


def make() -> Registry[object]:
    reg: Registry[object] = Registry("strategy")
    reg.provider = ACME
    reg.register("greedy", "G", description="nearest first")
    reg.register("arbr", "A")
    return reg


def test_entries_record_their_provider() -> None:
    reg = make()
    reg.provider = LAB
    reg.register("periodic", "P")
    assert reg.entry("greedy").provider == ACME
    assert reg.entry("periodic").provider == LAB
    e = reg.entry("greedy")
    assert (e.kind, e.name, e.obj, e.description) == ("strategy", "greedy", "G", "nearest first")


def test_direct_registration_has_the_unknown_provider() -> None:
    reg: Registry[int] = Registry("metric")
    reg.register("m", 1)
    assert reg.entry("m").provider == UNKNOWN_PROVIDER


def test_a_name_two_providers_register_is_a_clash_naming_both() -> None:
    reg = make()
    reg.provider = LAB
    reg.register("greedy", "other")
    with pytest.raises(NameClashError) as info:
        reg.get("greedy", file="s.toml", field="strategy")
    message = str(info.value)
    assert "strategy 'greedy' is registered by more than one plugin" in message
    assert "acme-robotics 1.2.0 (acme) and lab-plugins 0.3 (lab)" in message
    assert reg.names() == ["arbr", "greedy"]
    assert [e.obj for e in reg.clashes()["greedy"]] == ["G", "other"]


def test_a_fallback_that_finds_its_name_taken_is_overridden_not_a_clash() -> None:
    reg = make()
    reg.provider = LAB
    reg.fallback = True
    reg.register("greedy", "fallback")
    reg.register("periodic", "P")
    assert reg.get("greedy") == "G" and reg.get("periodic") == "P"
    assert reg.clashes() == {}
    [(lost, won)] = reg.overridden()
    assert (lost.obj, lost.provider, won.provider) == ("fallback", LAB, ACME)


def test_the_same_provider_registering_a_name_twice_is_a_plugin_error() -> None:
    reg = make()
    with pytest.raises(PluginError, match=r"'greedy' is registered twice by acme-robotics 1\.2\.0"):
        reg.register("greedy", "again")


def test_rollback_undoes_entries_clashes_and_overrides() -> None:
    reg = make()
    mark = reg.checkpoint()
    reg.provider = LAB
    reg.register("greedy", "clash")
    reg.register("new", "N")
    reg.fallback = True
    reg.register("arbr", "fallback")
    reg.rollback(mark)
    assert reg.names() == ["arbr", "greedy"]
    assert reg.get("greedy") == "G"
    assert reg.clashes() == {} and reg.overridden() == []


@pytest.mark.parametrize("name", ["", None, 3])
def test_a_name_is_a_non_empty_string(name: object) -> None:
    reg = make()
    with pytest.raises(PluginError, match="needs a non-empty name"):
        reg.register(name, "x")  # type: ignore[arg-type]


def test_unknown_name_suggests_the_closest() -> None:
    reg = make()
    with pytest.raises(UnknownNameError) as info:
        reg.get("greedyy", file="s.toml", field="strategy")
    assert str(info.value) == "s.toml: strategy: unknown strategy 'greedyy'; did you mean 'greedy'?"
    assert info.value.exit_code == 2


def test_unknown_name_without_a_close_one_lists_them_all() -> None:
    reg = make()
    with pytest.raises(UnknownNameError, match=r"unknown strategy 'zzz'; known: 'arbr', 'greedy'"):
        reg.entry("zzz")


def test_unknown_name_in_an_empty_registry() -> None:
    reg: Registry[object] = Registry("metric")
    with pytest.raises(UnknownNameError, match=r"^unknown metric 'x'$"):
        reg.get("x")


def test_names_are_sorted_and_the_registry_is_a_collection() -> None:
    reg = make()
    assert reg.names() == ["arbr", "greedy"]
    assert [e.name for e in reg.entries()] == ["arbr", "greedy"]
    assert list(reg) == ["arbr", "greedy"]
    assert len(reg) == 2
    assert "arbr" in reg and "nope" not in reg
