"""Plugin isolation as a user sees it: broken plugins are listed as failed, by name and
distribution, and the others load; a strategy that raises fails its run, named.

tests/test_plugins.py covers the manager itself (failures recorded, load order of entry
points); this module covers what the commands show, plugins given by ``DESMRTA_PLUGINS``,
and a raising strategy through ``desmrta run`` and ``desmrta study run``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

import desmrta.cli.plugins_cmd as plugins_cmd
from desmrta.cli.main import cli
from desmrta.plugins import build_registries, default_registries
from desmrta.study.journal import read_rows

ROOT = Path(__file__).resolve().parents[1]
TEST_PLUGINS = ROOT / "tests" / "plugins_for_tests"
R1 = ROOT / "worlds" / "arena-r1" / "r-i.toml"
ENV_DIST = "(DESMRTA_PLUGINS)"
MISSING = "no_such_dependency_of_a_plugin"

MODULES = {
    # fails to import: a dependency it needs is missing
    "iso_missing_dep": "import no_such_dependency_of_a_plugin\n",
    # imports, then raises half-way through registering (its first entry is rolled back)
    "iso_raising_hook": """
        import desmrta

        from desmrta_builtins.strategies.greedy import Greedy

        @desmrta.hookimpl
        def desmrta_register_strategies(registry):
            registry.register("iso-half", Greedy())
            raise RuntimeError("iso_raising_hook: cannot register")
        """,
    # a good plugin, loaded between the two broken ones in sorted order
    "iso_good": """
        from desmrta_builtins.strategies.greedy import Greedy
        import desmrta

        @desmrta.hookimpl
        def desmrta_register_strategies(registry):
            registry.register("iso-good", Greedy(), description="greedy, again")
        """,
}


@pytest.fixture
def plugin_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The three test plugins as modules on ``sys.path`` and in ``DESMRTA_PLUGINS``."""
    folder = tmp_path / "plugins"
    folder.mkdir()
    for name, source in MODULES.items():
        (folder / f"{name}.py").write_text(textwrap.dedent(source), encoding="utf-8")
    monkeypatch.syspath_prepend(str(folder))
    for name in MODULES:
        monkeypatch.delitem(sys.modules, name, raising=False)
    # out of order on purpose: the manager sorts them
    monkeypatch.setenv("DESMRTA_PLUGINS", "iso_raising_hook, iso_good,iso_missing_dep")
    return folder


def _plugins_output(monkeypatch: pytest.MonkeyPatch, *args: str) -> Any:
    regs = build_registries()
    monkeypatch.setattr(plugins_cmd, "default_registries", lambda: regs)
    result = CliRunner().invoke(cli, ["plugins", *args])
    assert result.exit_code == 0, result.output
    return result.stdout


def test_plugins_json_lists_the_broken_plugins_with_why(
    plugin_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    data = json.loads(_plugins_output(monkeypatch, "--json"))
    failed = {f["plugin"]: f for f in data["failed"]}
    assert sorted(failed) == ["iso_missing_dep", "iso_raising_hook"]
    missing = failed["iso_missing_dep"]
    assert missing["distribution"] == ENV_DIST
    assert missing["reason"] == f"ModuleNotFoundError: No module named '{MISSING}'"
    assert failed["iso_raising_hook"]["reason"] == "RuntimeError: iso_raising_hook: cannot register"
    strategies = {e["name"]: e for e in data["plugins"]["strategies"]}
    assert strategies["iso-good"]["plugin"] == "iso_good"
    assert strategies["iso-good"]["distribution"] == ENV_DIST
    assert "iso-half" not in strategies  # a failing hook leaves nothing behind
    assert {"greedy", "non-adaptive", "arbr"} <= set(strategies)  # built-ins still load


def test_plugins_human_readable_shows_each_failure_on_a_line(
    plugin_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    lines = _plugins_output(monkeypatch).splitlines()
    failed = [line for line in lines if line.startswith("FAILED ")]
    assert failed == [
        f"FAILED iso_missing_dep ({ENV_DIST}): ModuleNotFoundError: No module named '{MISSING}'",
        f"FAILED iso_raising_hook ({ENV_DIST}): RuntimeError: iso_raising_hook: cannot register",
    ]
    assert any(line.split()[:2] == ["iso-good", ENV_DIST] for line in lines)


def test_plugins_named_in_the_environment_load_in_sorted_order(plugin_dir: Path) -> None:
    regs = build_registries(entry_points=False)
    assert [p.plugin for p in regs.plugins] == ["iso_good"]
    assert [f.plugin for f in regs.failures] == ["iso_missing_dep", "iso_raising_hook"]
    again = build_registries(entry_points=False)
    assert again.failures == regs.failures and again.plugins == regs.plugins


@pytest.fixture
def fresh_defaults() -> Iterator[None]:
    """``default_registries()`` rebuilt for this test's environment, and again after it."""
    default_registries.cache_clear()
    yield
    default_registries.cache_clear()


def test_a_name_clash_between_environment_plugins_is_shown_and_an_error_on_use(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fresh_defaults: None
) -> None:
    for name in ("iso_b_second", "iso_a_first"):
        (tmp_path / f"{name}.py").write_text(
            "import desmrta\nfrom desmrta_builtins.strategies.greedy import Greedy\n\n"
            "@desmrta.hookimpl\ndef desmrta_register_strategies(registry):\n"
            "    registry.register('iso-dup', Greedy())\n",
            encoding="utf-8",
        )
        monkeypatch.delitem(sys.modules, name, raising=False)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("DESMRTA_PLUGINS", "iso_b_second,iso_a_first")
    listing = CliRunner().invoke(cli, ["plugins"])
    clash = (
        f"CLASH strategy 'iso-dup': registered by iso_b_second ({ENV_DIST}) and iso_a_first "
        f"({ENV_DIST}); asking for it fails"
    )
    assert clash in listing.stdout.splitlines()
    data = json.loads(CliRunner().invoke(cli, ["plugins", "--json"]).stdout)
    assert [c["name"] for c in data["clashes"]] == ["iso-dup"]
    result = CliRunner().invoke(cli, ["run", str(R1), "--strategy", "iso-dup"])
    assert result.exit_code == 2
    warning, error = result.stderr.splitlines()
    assert warning.startswith("warning: strategy 'iso-dup' is registered by more than one plugin")
    assert error.startswith(f"error: {R1}: strategy: strategy 'iso-dup' is registered by more")
    assert error.endswith("(from --strategy iso-dup)")
    assert result.stdout == ""
    # a run that does not ask for the name runs, after the same warning
    ok = CliRunner().invoke(cli, ["run", str(R1), "--strategy", "greedy", "--json"])
    assert ok.exit_code == 0, ok.output
    assert ok.stderr.splitlines() == [warning]
    assert json.loads(ok.stdout)["finished"] is True


def test_run_and_study_run_warn_once_per_failed_plugin_and_name_it_for_an_unknown_strategy(
    plugin_dir: Path, tmp_path: Path, fresh_defaults: None
) -> None:
    result = CliRunner().invoke(cli, ["run", str(R1), "--strategy", "iso-half"])
    assert result.exit_code == 2
    lines = result.stderr.splitlines()
    assert lines[:2] == [
        f"warning: plugin {ENV_DIST} (iso_missing_dep) failed: ModuleNotFoundError: No module "
        f"named '{MISSING}' (see `desmrta plugins`)",
        f"warning: plugin {ENV_DIST} (iso_raising_hook) failed: RuntimeError: "
        "iso_raising_hook: cannot register (see `desmrta plugins`)",
    ]
    assert lines[2].startswith(f"error: {R1}: strategy: unknown strategy 'iso-half'")
    assert f"plugin {ENV_DIST} (iso_raising_hook) would have provided it but failed" in lines[2]
    assert len(lines) == 3
    study = tmp_path / "s.toml"
    study.write_text(
        f'scenarios = ["{R1}"]\nstrategies = ["iso-missing"]\nperceptions = ["global"]\n',
        encoding="utf-8",
    )
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, ["study", "run", str(study), "--out", str(out)])
    assert result.exit_code == 2
    lines = result.stderr.splitlines()
    assert lines[:2] == [line for line in result.stderr.splitlines() if "warning" in line]
    assert len(lines) == 3
    assert "unknown strategy 'iso-missing'" in lines[2]
    # the entry point named like the strategy comes first
    assert lines[2].index("(iso_missing_dep), which failed to load, may provide it") < lines[
        2
    ].index("(iso_raising_hook)")
    assert not out.exists()


# -- a strategy that raises during a run ---------------------------------------------------------


def _env() -> dict[str, str]:
    env = dict(os.environ, DESMRTA_PLUGINS="raising_strategy")
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(TEST_PLUGINS), env.get("PYTHONPATH")) if p)
    return env


def _desmrta(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "desmrta", *(str(a) for a in args)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=_env(),
        timeout=120,
        check=False,
    )


def test_a_strategy_that_raises_fails_the_run_with_a_message_naming_the_plugin(
    tmp_path: Path,
) -> None:
    out = tmp_path / "out"
    proc = _desmrta("run", R1, "--strategy", "raises", "--json", "--out", out)
    assert proc.returncode == 1, proc.stderr
    assert proc.stdout == ""
    assert "Traceback" not in proc.stderr
    (line,) = proc.stderr.splitlines()
    assert line.startswith(
        f"error: plugin failure: strategy 'raises' ({ENV_DIST}) raised in on_planning_step "
        "for robot1 at t=1.500: RaisingStrategyError: raising_strategy: deliberate failure"
    ), line
    assert not out.exists()


def test_a_strategy_that_raises_is_journaled_as_an_error_naming_the_plugin(
    tmp_path: Path,
) -> None:
    study = tmp_path / "raises.toml"
    study.write_text(
        f'scenarios = ["{R1}"]\nstrategies = ["greedy", "raises"]\nperceptions = ["global"]\n'
        "runs = 1\nseed = 3\n",
        encoding="utf-8",
    )
    out = tmp_path / "out"
    proc = _desmrta("study", "run", study, "--out", out, "--jobs", "1")
    assert proc.returncode == 1, proc.stderr
    rows, _ = read_rows(out / "runs.jsonl")
    by_strategy = {r["strategy"]: r for r in rows}
    assert by_strategy["greedy"]["status"] == "ok"
    failed = by_strategy["raises"]
    assert failed["status"] == "error"
    last = failed["error"].strip().splitlines()[-1]
    assert last.startswith(
        f"desmrta.errors.PluginError: strategy 'raises' ({ENV_DIST}) raised in on_planning_step"
    ), last


def test_a_module_that_registers_nothing_is_listed_and_warned_about(tmp_path: Path) -> None:
    # a real process: what a user who forgot @desmrta.hookimpl sees
    (tmp_path / "iso_forgot.py").write_text(
        "def desmrta_register_strategies(registry):\n    pass\n", encoding="utf-8"
    )
    env = dict(os.environ, DESMRTA_PLUGINS="iso_forgot", PYTHONPATH=str(tmp_path))
    reason = (
        "registers nothing: desmrta_register_strategies is not decorated with @desmrta.hookimpl"
    )

    def desmrta(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-m", "desmrta", *args],
            capture_output=True,
            text=True,
            env=env,
            timeout=120,
            check=False,
        )

    listing = desmrta("plugins")
    assert f"FAILED iso_forgot ({ENV_DIST}): {reason}" in listing.stdout.splitlines()
    run = desmrta("run", str(R1), "--strategy", "greedy", "--json")
    assert run.returncode == 0, run.stderr
    assert run.stderr.splitlines() == [
        f"warning: plugin {ENV_DIST} (iso_forgot) failed: {reason} (see `desmrta plugins`)"
    ]
    assert json.loads(run.stdout)["strategy"] == "greedy"
