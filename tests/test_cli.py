"""The ``desmrta`` command line: run, plugins, validate, world show; once as a real process."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner, Result

from desmrta import __version__
from desmrta.cli.main import cli
from desmrta.plugins import HOOKS

ROOT = Path(__file__).resolve().parents[1]
R1 = ROOT / "worlds" / "arena-r1" / "r-i.toml"
TINY = ROOT / "tests" / "data" / "tiny" / "ok.toml"

RECORD_KEYS = {
    "desmrta_version": str,
    "scenario": str,
    "strategy": str,
    "perception": str,
    "seed": int,
    "finished": bool,
    "sim_time_s": float,
    "people": int,
    "metrics": dict,
    "tasks": list,
    "robots": list,
    "counters": dict,
}
METRIC_TYPES = {"M1": float, "M2": float, "M3": float, "M4": int, "M5": float}
TASK_KEYS = {"id", "done", "completed_by", "completed_at_s"}
ROBOT_KEYS = {"id", "distance_m", "waiting_time_s", "stops", "rebids"}
COUNTER_KEYS = {"active_coordinations", "rebids", "messages_sent", "messages_lost"}


def invoke(*args: str | Path) -> Result:
    return CliRunner().invoke(cli, [str(a) for a in args])


def run_json(*args: str | Path) -> tuple[str, dict[str, Any]]:
    result = invoke("run", R1, "--json", *args)
    assert result.exit_code == 0, result.output
    return result.stdout, json.loads(result.stdout)


def first_move_s(trace: list[dict[str, Any]], human: str) -> float:
    """When ``human`` first leaves its starting pose (the end of its start delay)."""
    poses = [e for e in trace if e["kind"] == "poses" and human in e["humans"]]
    start = poses[0]["humans"][human]
    return next(e["t"] for e in poses if e["humans"][human] != start)


def read_trace(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines()]


# --- run --------------------------------------------------------------------------------


def test_run_json_is_one_object_with_the_documented_keys() -> None:
    stdout, rec = run_json("--strategy", "greedy", "--seed", "1")
    assert stdout.count("\n") == 1 and stdout.endswith("}\n")  # exactly one JSON line
    for key, kind in RECORD_KEYS.items():
        assert isinstance(rec[key], kind), key
    assert list(rec)[: len(RECORD_KEYS)] == list(RECORD_KEYS)  # schema order
    assert rec["desmrta_version"] == __version__
    assert (rec["scenario"], rec["strategy"], rec["perception"], rec["seed"]) == (
        "R-I",
        "greedy",
        "global",
        1,
    )
    for name, kind in METRIC_TYPES.items():
        assert isinstance(rec["metrics"][name], kind), name
    assert rec["finished"] is True
    assert rec["metrics"]["M2"] == pytest.approx(rec["sim_time_s"])
    assert [t["id"] for t in rec["tasks"]] == ["task1"]
    for task in rec["tasks"]:
        assert set(task) >= TASK_KEYS
        assert task["done"] is True
        assert task["completed_by"] in ("robot1", "robot2")
        assert isinstance(task["completed_at_s"], float)
    assert [r["id"] for r in rec["robots"]] == ["robot1", "robot2"]
    for robot in rec["robots"]:
        assert set(robot) >= ROBOT_KEYS
    assert set(rec["counters"]) >= COUNTER_KEYS
    assert rec["metrics"]["M1"] == pytest.approx(sum(r["distance_m"] for r in rec["robots"]))


def test_same_seed_gives_byte_identical_output() -> None:
    first, _ = run_json("--strategy", "greedy", "--seed", "1")
    second, _ = run_json("--strategy", "greedy", "--seed", "1")
    assert first == second


def test_different_seeds_give_different_human_start_delays(tmp_path: Path) -> None:
    starts = []
    for seed in (1, 2, 3):
        out = tmp_path / f"seed{seed}"
        result = invoke("run", R1, "--seed", str(seed), "--out", out)
        assert result.exit_code == 0, result.output
        starts.append(first_move_s(read_trace(out / "trace.jsonl"), "human1"))
    assert len(set(starts)) > 1, starts
    again = tmp_path / "again"
    assert invoke("run", R1, "--seed", "1", "--out", again).exit_code == 0
    assert first_move_s(read_trace(again / "trace.jsonl"), "human1") == starts[0]


def test_seed_strategy_and_perception_default_to_the_scenarios() -> None:
    result = invoke("run", TINY, "--json")
    assert result.exit_code == 0, result.output
    rec = json.loads(result.stdout)
    assert (rec["scenario"], rec["seed"], rec["strategy"], rec["perception"]) == (
        "tiny",
        0,
        "greedy",
        "global",
    )


def test_out_writes_run_json_and_trace_jsonl(tmp_path: Path) -> None:
    out = tmp_path / "nested" / "out"
    result = invoke("run", R1, "--seed", "1", "--json", "--out", out)
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.iterdir()) == ["run.json", "trace.jsonl"]
    assert json.loads((out / "run.json").read_text(encoding="utf-8")) == json.loads(result.stdout)
    trace = read_trace(out / "trace.jsonl")
    assert trace, "empty trace"
    times = [e["t"] for e in trace]
    assert times == sorted(times)
    kinds = {e["kind"] for e in trace}
    assert {"poses", "task_done"} <= kinds
    poses = next(e for e in trace if e["kind"] == "poses")
    assert set(poses["robots"]) == {"robot1", "robot2"}


def test_out_can_be_an_existing_folder(tmp_path: Path) -> None:
    result = invoke("run", TINY, "--out", tmp_path)
    assert result.exit_code == 0, result.output
    assert (tmp_path / "run.json").is_file() and (tmp_path / "trace.jsonl").is_file()
    assert f"wrote {tmp_path / 'run.json'}" in result.stdout


def test_out_that_is_a_file_is_a_user_error(tmp_path: Path) -> None:
    target = tmp_path / "taken"
    target.write_text("x", encoding="utf-8")
    result = invoke("run", TINY, "--out", target)
    assert result.exit_code == 2
    assert "expected a folder for --out" in result.stderr
    assert target.read_text(encoding="utf-8") == "x"


def test_human_readable_run() -> None:
    result = invoke("run", R1, "--seed", "1")
    assert result.exit_code == 0, result.output
    out = result.stdout
    assert out.startswith("R-I  strategy=greedy  perception=global  seed=1  finished")
    for word in ("M1", "M2", "M3", "M4", "M5", "task1: done by", "robot1:", "robot2:"):
        assert word in out
    with pytest.raises(json.JSONDecodeError):
        json.loads(out)


def test_a_time_limit_is_reported_as_unfinished() -> None:
    result = invoke("run", R1, "--set", "time_limit_s=1.0")
    assert result.exit_code == 0, result.output
    assert "UNFINISHED (time limit)" in result.stdout
    assert "task1: not done" in result.stdout
    _, rec = run_json("--set", "time_limit_s=1.0")
    assert rec["finished"] is False
    assert rec["sim_time_s"] == pytest.approx(1.0)
    assert rec["tasks"][0] == {
        "id": "task1",
        "done": False,
        "completed_by": None,
        "completed_at_s": None,
    }


def test_set_and_options_reach_the_run() -> None:
    _, rec = run_json("--perception", "global", "--set", "comms.loss_probability=1.0")
    assert rec["perception"] == "global"
    c = rec["counters"]
    assert c["messages_sent"] > 0 and c["messages_lost"] == c["messages_sent"]


# --- the other commands -----------------------------------------------------------------


def test_plugins_json_lists_every_builtin_with_its_provider() -> None:
    result = invoke("plugins", "--json")
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert set(data) == {"plugins", "failed", "clashes", "overridden"}
    assert data["failed"] == [] and data["clashes"] == [] and data["overridden"] == []
    assert set(data["plugins"]) == set(HOOKS)
    names = {kind: {e["name"] for e in entries} for kind, entries in data["plugins"].items()}
    assert "greedy" in names["strategies"]
    assert "global" in names["perception"]
    assert "geojson" in names["world_loaders"]
    assert "paper" in names["metrics"]
    for kind, entries in data["plugins"].items():
        builtins = [e for e in entries if e["distribution"] == "desmrta"]
        assert builtins, kind  # (an installed third-party plugin may add entries of its own)
        for e in builtins:
            assert e["version"] == __version__
            assert e["plugin"].startswith("builtin-")
        for e in entries:
            assert set(e) == {"name", "description", "distribution", "version", "plugin"}


def test_plugins_human_readable() -> None:
    result = invoke("plugins")
    assert result.exit_code == 0, result.output
    assert "strategies:" in result.stdout
    assert "greedy" in result.stdout and f"desmrta {__version__}" in result.stdout


def test_validate_a_good_scenario() -> None:
    result = invoke("validate", R1)
    assert result.exit_code == 0, result.output
    assert result.stdout.startswith(f"ok: {R1}: 2 robot(s), 1 task(s), 1 human(s)")


def test_validate_accepts_strategy_and_perception() -> None:
    result = invoke("validate", TINY, "--strategy", "greedy", "--perception", "global")
    assert result.exit_code == 0, result.output
    assert "strategy greedy, perception global" in result.stdout


def test_validate_accepts_set() -> None:
    result = invoke("validate", TINY, "--set", "robots[1].speed_mps=0.8")
    assert result.exit_code == 0, result.output
    result = invoke("validate", TINY, "--set", "robots[1].speed_mps=0")
    assert result.exit_code == 2
    assert "robots[1].speed_mps: expected a number > 0" in result.stderr


def test_world_show_describes_and_draws(tmp_path: Path) -> None:
    png = tmp_path / "r1.png"
    result = invoke("world", "show", R1.parent, "--png", png)
    assert result.exit_code == 0, result.output
    assert result.stdout.startswith("arena-r1: ")
    assert " m, free area " in result.stdout
    assert "dock1" in result.stdout and "task1" in result.stdout
    data = png.read_bytes()
    assert data.startswith(b"\x89PNG\r\n\x1a\n") and len(data) > 1000
    assert [p.name for p in tmp_path.iterdir()] == ["r1.png"]  # no temporary left behind


def test_world_show_a_map_file() -> None:
    result = invoke("world", "show", TINY.parent / "map.geojson")
    assert result.exit_code == 0, result.output
    assert result.stdout.startswith("tiny: 6.00 × 4.00 m")


def test_world_show_a_missing_world() -> None:
    result = invoke("world", "show", "no/such/world")
    assert result.exit_code == 2
    assert "expected a world folder or map file" in result.stderr


def test_version() -> None:
    result = invoke("--version")
    assert result.exit_code == 0
    assert __version__ in result.stdout


def test_an_internal_error_keeps_its_traceback_and_says_it_is_a_bug(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import desmrta.cli.run_cmd as run_cmd

    def explode(*args: object, **kwargs: object) -> None:
        raise RuntimeError("kaboom")

    monkeypatch.setattr(run_cmd, "run_scenario", explode)
    result = invoke("run", TINY)
    assert result.exit_code == 1
    assert "Traceback" in result.stderr and "RuntimeError: kaboom" in result.stderr
    assert "this is a bug in desmrta" in result.stderr


def test_a_plugin_error_exits_with_status_1(monkeypatch: pytest.MonkeyPatch) -> None:
    import desmrta.cli.run_cmd as run_cmd
    from desmrta.errors import PluginError

    def broken(*args: object, **kwargs: object) -> None:
        raise PluginError("metric 'x' reports 'M1', which another metric reports")

    monkeypatch.setattr(run_cmd, "run_scenario", broken)
    result = invoke("run", TINY)
    assert result.exit_code == 1
    assert result.stderr == (
        "error: plugin failure: metric 'x' reports 'M1', which another metric reports\n"
    )


# --- as a real process ------------------------------------------------------------------


def test_a_real_process_gives_the_same_bytes() -> None:
    args = ["run", str(R1), "--strategy", "greedy", "--seed", "1", "--json"]
    proc = subprocess.run(
        [sys.executable, "-m", "desmrta", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert proc.stdout == invoke(*args).stdout


def test_a_real_process_reports_bad_input_with_status_2(tmp_path: Path) -> None:
    script = Path(sys.executable).with_name("desmrta")
    command = [str(script)] if script.exists() else [sys.executable, "-m", "desmrta"]
    bad = ROOT / "tests" / "data" / "bad" / "zero-speed.toml"
    out = tmp_path / "out"
    proc = subprocess.run(
        [*command, "run", str(bad), "--json", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr == (
        f"error: {bad}: robots[1].speed_mps: expected a number > 0 and ≤ 5, found 0.0\n"
    )
    assert not out.exists()


# --- --json on the inspection commands ----------------------------------------------------


def test_validate_json_is_one_object() -> None:
    result = invoke("validate", R1, "--json", "--strategy", "arbr")
    assert result.exit_code == 0, result.output
    assert result.stderr == "" and result.stdout.count("\n") == 1
    rec = json.loads(result.stdout)
    assert rec == {
        "ok": True,
        "file": str(R1),
        "scenario": "R-I",
        "world": "arena-r1",
        "world_source": str(R1.parent / "map.geojson"),
        "strategy": "arbr",
        "perception": "global",
        "social_cost": "isotropic",
        "seed": 0,
        "robots": ["robot1", "robot2"],
        "tasks": ["task1"],
        "humans": 1,
    }


def test_validate_json_on_bad_input_prints_nothing_and_exits_2() -> None:
    result = invoke("validate", R1, "--json", "--set", "humans[0].speed_mps=[1e6, 1e6]")
    assert result.exit_code == 2
    assert result.stdout == ""  # no half of an object: the error is on stderr only
    assert result.stderr == (
        f"error: {R1}: humans[0].speed_mps[0]: expected a number > 0 and ≤ 3, found "
        "1000000.0; people walk at 0.5–2 m/s and run from about 3 (from --set "
        "humans[0].speed_mps=[1e6, 1e6])\n"
    )


def test_world_show_json_is_one_object(tmp_path: Path) -> None:
    png = tmp_path / "r1.png"
    result = invoke("world", "show", R1.parent, "--json", "--png", png)
    assert result.exit_code == 0, result.output
    assert result.stderr == "" and result.stdout.count("\n") == 1
    rec = json.loads(result.stdout)
    assert rec["name"] == "arena-r1" and rec["png"] == str(png) and png.stat().st_size > 5000
    assert rec["bounds_m"] == [0.0, 0.0, 8.0, 6.0] and rec["size_m"] == [8.0, 6.0]
    assert rec["free_area_m2"] == pytest.approx(48.0)
    assert {"name": "dock1", "role": "dock", "xy": [1.0, 1.0]} in rec["spots"]
    assert rec["rooms"] == [] and rec["doors"] == [] and len(rec["content_hash"]) == 32


def test_world_show_json_of_a_missing_world_exits_2() -> None:
    result = invoke("world", "show", "no/such/world", "--json")
    assert result.exit_code == 2 and result.stdout == ""
    assert "expected a world folder or map file" in result.stderr
