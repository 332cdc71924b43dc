"""``desmrta study run``: seeds, the journal and its manifest, resume, failures, executors.

Most runs go through ``CliRunner`` (the local pool forks the test process). Whatever needs
its own process runs as one: the kill test, plugins loaded through ``DESMRTA_PLUGINS``,
and every use of Dask (so no Dask thread lives in a process the local pool later forks).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner, Result

from desmrta import __version__
from desmrta.cli.main import cli
from desmrta.plugins import source_hash
from desmrta.study.journal import Journal, read_rows
from desmrta.study.progress import Progress
from desmrta.study.spec import load_study

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "tests" / "data" / "studies"
SMALL = STUDIES / "arena-small.toml"
WITH_PLUGINS = STUDIES / "with-plugins.toml"
FLAKY = STUDIES / "flaky.toml"
TEST_PLUGINS = ROOT / "tests" / "plugins_for_tests"
R1 = ROOT / "worlds" / "arena-r1" / "r-i.toml"

RECORD_KEYS = {
    "desmrta_version",
    "scenario",
    "strategy",
    "perception",
    "seed",
    "finished",
    "sim_time_s",
    "metrics",
    "tasks",
    "robots",
    "counters",
}
STUDY_KEYS = {"run_id", "index", "params", "status", "error", "wall_s"}
#: every process this module starts is given this long, at most
TIMEOUT_S = 120


# --- helpers ------------------------------------------------------------------------------


def invoke(*args: str | Path) -> Result:
    return CliRunner().invoke(cli, [str(a) for a in args])


def study_run(study: Path, out: Path, *extra: str | Path) -> Result:
    return invoke("study", "run", study, "--out", out, *extra)


def command(*args: str | Path) -> list[str]:
    return [sys.executable, "-m", "desmrta", *(str(a) for a in args)]


def plugin_env(*modules: str, **extra: str) -> dict[str, str]:
    """The environment of a process that loads the test-only plugins (and its workers)."""
    env = dict(os.environ)
    env["DESMRTA_PLUGINS"] = ",".join(modules)
    env["PYTHONPATH"] = os.pathsep.join(
        p for p in (str(TEST_PLUGINS), env.get("PYTHONPATH", "")) if p
    )
    env.update(extra)
    return env


def process(
    *args: str | Path, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        command(*args),
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
        timeout=TIMEOUT_S,
        check=False,
    )


def journal(out: Path) -> list[dict[str, Any]]:
    """The journal's rows sorted by run id, without the one field that may differ."""
    rows, _ = read_rows(out / "runs.jsonl")
    for r in rows:
        r.pop("wall_s")
    return sorted(rows, key=lambda r: r["run_id"])


def snapshot(folder: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(folder)): p.read_bytes() if p.is_file() else b"<dir>"
        for p in sorted(folder.rglob("*"))
    }


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def one_line_error(stderr: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("error: "), stderr
    assert "Traceback" not in stderr
    return lines[0]


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Result]:
    """The small study, run once on the local executor with two workers."""
    out = tmp_path_factory.mktemp("small") / "out"
    result = study_run(SMALL, out, "--jobs", "2")
    assert result.exit_code == 0, result.output
    return out, result


def test_a_grid_over_the_tracking_backend_runs_both_filters(tmp_path: Path) -> None:
    """tracking.backend is a grid key like any field: the two cells share their seeds and
    agree (filterpy's filters are the batched tracker's reference)."""
    study = tmp_path / "backends.toml"
    study.write_text(
        f'scenarios = ["{R1}"]\nstrategies = ["arbr"]\nperceptions = ["conic"]\nruns = 1\n'
        '[grid]\n"tracking.backend" = ["batched", "filterpy"]\n',
        encoding="utf-8",
    )
    out = tmp_path / "out"
    result = invoke("study", "run", study, "--out", out, "--jobs", "1")
    assert result.exit_code == 0, result.output
    rows, _ = read_rows(out / "runs.jsonl")
    by = {r["params"]["tracking.backend"]: r for r in rows}
    assert sorted(by) == ["batched", "filterpy"] and all(r["status"] == "ok" for r in rows)
    assert by["batched"]["seed"] == by["filterpy"]["seed"]
    assert by["batched"]["metrics"] == by["filterpy"]["metrics"]


# --- the journal, the manifest, the parquet file --------------------------------------------


def test_journal_rows_are_run_records_plus_study_fields(small: tuple[Path, Result]) -> None:
    out, result = small
    assert result.stdout == ""  # stdout stays clean: progress and summary go to stderr
    assert "4 runs planned: 4 run now, 0 already in the journal, 0 failed" in result.stderr
    assert "runs 4/4, 0 failed" in result.stderr
    lines = (out / "runs.jsonl").read_text(encoding="utf-8").splitlines()
    assert len(lines) == 4
    rows = [json.loads(line) for line in lines]
    for r in rows:
        assert set(r) >= RECORD_KEYS | STUDY_KEYS, set(RECORD_KEYS | STUDY_KEYS) - set(r)
        assert (r["status"], r["error"], r["params"]) == ("ok", None, {})
        assert isinstance(r["wall_s"], float) and r["wall_s"] > 0
        assert r["scenario"] == "R-I" and r["finished"] is True
        assert set(r["metrics"]) >= {"M1", "M2", "M3", "M4", "M5"}
    tasks = {t.run_id: t for t in load_study(SMALL).tasks}
    assert sorted(r["run_id"] for r in rows) == sorted(tasks)
    for r in rows:
        t = tasks[r["run_id"]]
        assert (r["index"], r["seed"], r["strategy"], r["run"]) == (
            t.index,
            t.seed,
            t.strategy,
            t.run,
        )
    # keep_traces = 1: the first run of each cell keeps its trace
    assert sorted(p.stem for p in (out / "traces").iterdir()) == sorted(
        t.run_id for t in tasks.values() if t.run == 0
    )


def test_manifest_names_hash_versions_seed_and_times(small: tuple[Path, Result]) -> None:
    out, _ = small
    m = json.loads((out / "manifest.json").read_text(encoding="utf-8"))
    assert m["study_hash"] == hashlib.sha256(SMALL.read_bytes()).hexdigest()
    assert m["study_file"] == str(SMALL)
    assert m["desmrta_version"] == __version__
    strategies = m["plugins"]["builtin-strategies"]
    assert (strategies["distribution"], strategies["version"]) == ("desmrta", __version__)
    assert strategies["source_sha256"] == source_hash(sys.modules["desmrta_builtins.strategies"])
    # every built-in is one package: one hash, which a change to any of its files changes
    assert m["plugins"]["builtin-worlds"]["source_sha256"] == strategies["source_sha256"]
    assert m["python"] == ".".join(map(str, sys.version_info[:3]))
    assert m["numpy"] == np.__version__
    assert (m["root_seed"], m["runs_per_cell"], m["planned_runs"]) == (2019, 2, 4)
    assert m["started"] <= m["ended"]
    assert [(s["executor"], s["jobs"], s["ran"]) for s in m["sessions"]] == [("local", 2, 4)]
    assert oct((out / "manifest.json").stat().st_mode & 0o044) == oct(0o044)  # not private


def test_parquet_holds_every_row(small: tuple[Path, Result]) -> None:
    pq = pytest.importorskip("pyarrow.parquet")
    out, _ = small
    table = pq.read_table(out / "runs.parquet").to_pylist()
    rows = {r["run_id"]: r for r in journal(out)}
    assert sorted(r["run_id"] for r in table) == sorted(rows)
    for t in table:
        assert t["metrics.M2"] == rows[t["run_id"]]["metrics"]["M2"]
        assert t["status"] == "ok"


def test_journal_reader_stops_at_a_torn_line(tmp_path: Path) -> None:
    good = b'{"run_id": "a"}\n{"run_id": "b"}\n'
    (tmp_path / "runs.jsonl").write_bytes(good + b'{"run_id": "c", "met')
    rows, length = read_rows(tmp_path / "runs.jsonl")
    assert [r["run_id"] for r in rows] == ["a", "b"] and length == len(good)
    j = Journal(tmp_path)  # truncates the torn tail before appending
    j.append({"run_id": "c"})
    j.close()
    assert (tmp_path / "runs.jsonl").read_bytes() == good + b'{"run_id":"c"}\n'


# --- resume ---------------------------------------------------------------------------------


def test_jobs_1_and_jobs_2_give_identical_journals(
    small: tuple[Path, Result], tmp_path: Path
) -> None:
    out, _ = small
    result = study_run(SMALL, tmp_path / "one", "--jobs", "1")
    assert result.exit_code == 0, result.output
    assert journal(tmp_path / "one") == journal(out)
    for trace in (out / "traces").iterdir():
        assert (tmp_path / "one" / "traces" / trace.name).read_bytes() == trace.read_bytes()


def test_a_finished_study_resumes_to_nothing(small: tuple[Path, Result], tmp_path: Path) -> None:
    out = tmp_path / "out"
    shutil.copytree(small[0], out)
    before = (out / "runs.jsonl").read_bytes()
    result = study_run(SMALL, out, "--jobs", "1")
    assert result.exit_code == 0, result.output
    assert "4 runs planned: 0 run now, 4 already in the journal" in result.stderr
    assert (out / "runs.jsonl").read_bytes() == before


def test_a_torn_last_line_is_discarded_and_its_run_redone(
    small: tuple[Path, Result], tmp_path: Path
) -> None:
    out = tmp_path / "out"
    shutil.copytree(small[0], out)
    lines = (out / "runs.jsonl").read_bytes().splitlines(keepends=True)
    (out / "runs.jsonl").write_bytes(b"".join(lines[:2]) + lines[2][: len(lines[2]) // 2])
    result = study_run(SMALL, out, "--jobs", "1")
    assert result.exit_code == 0, result.output
    assert "2 run now, 2 already in the journal" in result.stderr
    assert journal(out) == journal(small[0])


def test_a_killed_study_resumes_with_no_run_lost_or_counted_twice(tmp_path: Path) -> None:
    runs = 20  # 40 runs: long enough to be killed part-way with --jobs 1
    planned = {t.run_id for t in load_study(SMALL, runs=runs).tasks}
    killed = tmp_path / "killed"
    args = ["study", "run", SMALL, "--out", killed, "--jobs", "1", "--runs", str(runs)]
    log = (tmp_path / "killed.log").open("wb")
    proc = subprocess.Popen(
        command(*args), cwd=ROOT, stdout=log, stderr=log, start_new_session=True
    )
    journal_file = killed / "runs.jsonl"
    try:
        deadline = time.monotonic() + TIMEOUT_S
        while time.monotonic() < deadline and proc.poll() is None:
            if journal_file.exists() and journal_file.read_bytes().count(b"\n") >= 3:
                break
            time.sleep(0.01)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)  # the study and its pool worker
        proc.wait(timeout=30)
        log.close()
    assert proc.returncode == -signal.SIGKILL, (tmp_path / "killed.log").read_text()
    rows, _ = read_rows(journal_file)
    assert 3 <= len(rows) < len(planned)
    # as if it had died in the middle of writing a row
    with journal_file.open("ab") as fh:
        fh.write(b'{"run_id": "' + rows[-1]["run_id"].encode() + b'", "index": ')

    resumed = process(*args)
    assert resumed.returncode == 0, resumed.stderr
    assert f"{len(planned)} runs planned" in resumed.stderr
    assert f"{len(rows)} already in the journal" in resumed.stderr
    ids = [r["run_id"] for r in read_rows(journal_file)[0]]
    assert len(ids) == len(planned) and set(ids) == planned  # each run exactly once

    whole = tmp_path / "whole"
    result = study_run(SMALL, whole, "--jobs", "2", "--runs", str(runs))
    assert result.exit_code == 0, result.output
    assert journal(killed) == journal(whole)
    assert snapshot(killed / "traces") == snapshot(whole / "traces")
    manifest = json.loads((killed / "manifest.json").read_text(encoding="utf-8"))
    assert manifest["ended"] is not None and manifest["planned_runs"] == len(planned)


def test_a_changed_study_is_refused_and_force_starts_over(tmp_path: Path) -> None:
    study = tmp_path / "study.toml"
    text = SMALL.read_text(encoding="utf-8").replace("../../../worlds", str(ROOT / "worlds"))
    study.write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    assert study_run(study, out, "--jobs", "1").exit_code == 0
    before = snapshot(out)

    study.write_text(text.replace('"arbr"', '"greedy"').replace("seed = 2019", "seed = 1"))
    result = study_run(study, out, "--jobs", "1")
    assert result.exit_code == 2
    line = one_line_error(result.stderr)
    assert "study file fields changed: seed, strategies" in line and "--force" in line
    assert result.stdout == ""
    assert snapshot(out) == before

    result = study_run(SMALL, out, "--runs", "3", "--jobs", "1")  # another file, more runs
    assert result.exit_code == 2
    assert "runs per cell 2 → 3" in one_line_error(result.stderr)
    assert snapshot(out) == before

    result = study_run(study, out, "--jobs", "1", "--force")
    assert result.exit_code == 0, result.output
    assert "4 run now, 0 already in the journal" in result.stderr
    rows = journal(out)
    assert sorted({r["strategy"] for r in rows}) == ["greedy", "non-adaptive"]
    assert len(rows) == 4
    manifest = json.loads((out / "manifest.json").read_text(encoding="utf-8"))
    assert manifest["study_hash"] == hashlib.sha256(study.read_bytes()).hexdigest()


def test_resume_refuses_other_versions_but_not_a_plugin_installed_since(
    small: tuple[Path, Result], tmp_path: Path
) -> None:
    out = tmp_path / "out"
    shutil.copytree(small[0], out)
    original = json.loads((out / "manifest.json").read_text(encoding="utf-8"))

    def resume_with(**changes: Any) -> Result:
        (out / "manifest.json").write_text(json.dumps({**original, **changes}))
        return study_run(SMALL, out, "--jobs", "1")

    plugins = dict(original["plugins"])
    now = plugins["builtin-strategies"]
    plugins["builtin-strategies"] = {**now, "version": "0.0.1"}
    before = snapshot(out)
    result = resume_with(plugins=plugins)
    assert result.exit_code == 2
    digest = now["source_sha256"][:12]
    assert (
        f"plugin builtin-strategies: desmrta 0.0.1, source {digest} → desmrta {__version__}, "
        f"source {digest}" in one_line_error(result.stderr)
    )
    # a manifest from before source hashes names a plugin by "distribution version" alone
    old_style = {k: f"{v['distribution']} {v['version']}" for k, v in original["plugins"].items()}
    result = resume_with(plugins={**old_style, "builtin-strategies": "desmrta 0.0.1"})
    assert result.exit_code == 2
    assert "plugin builtin-strategies: desmrta 0.0.1 → desmrta" in one_line_error(result.stderr)
    result = resume_with(desmrta_version="0.0.1")
    assert result.exit_code == 2
    assert f"desmrta version 0.0.1 → {__version__}" in one_line_error(result.stderr)
    assert snapshot(out) == {**before, "manifest.json": (out / "manifest.json").read_bytes()}

    del plugins["builtin-strategies"]  # as if installed after the journal began
    result = resume_with(plugins=plugins)
    assert result.exit_code == 0, result.output
    assert "0 run now, 4 already in the journal" in result.stderr
    result = resume_with(plugins=old_style)  # same versions: the old manifest resumes
    assert result.exit_code == 0, result.output


def test_a_folder_with_other_files_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    result = study_run(SMALL, out)
    assert result.exit_code == 2
    assert "holds no study manifest" in one_line_error(result.stderr)
    assert snapshot(out) == {"notes.txt": b"mine"}


# --- bad input ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("study", "extra", "message"),
    [
        (
            STUDIES / "unknown-scenario.toml",
            [],
            "no-such-scenario.toml: file not found (in study ",
        ),
        (
            STUDIES / "unknown-strategy.toml",
            [],
            "unknown-strategy.toml: strategies[1]: unknown strategy 'no-such-strategy'",
        ),
        (STUDIES / "empty-grid.toml", [], "empty-grid.toml: scenarios: expected an array"),
        (STUDIES / "no-such-study.toml", [], "no-such-study.toml: file not found"),
        (SMALL, ["--runs", "0"], "--runs: expected an integer ≥ 1, found 0"),
        (SMALL, ["--jobs", "0"], "--jobs: expected an integer ≥ 1, found 0"),
        (SMALL, ["--executor", "slurm"], "--executor: unknown executor 'slurm'"),
        (SMALL, ["--scheduler", "tcp://127.0.0.1:1"], "--scheduler is for --executor dask"),
    ],
    ids=[
        "unknown-scenario",
        "unknown-strategy",
        "empty-grid",
        "missing-study",
        "runs-0",
        "jobs-0",
        "unknown-executor",
        "scheduler-without-dask",
    ],
)
def test_bad_input_is_one_line_status_2_and_writes_nothing(
    tmp_path: Path, study: Path, extra: list[str], message: str
) -> None:
    out = tmp_path / "out"
    result = study_run(study, out, *extra)
    assert result.exit_code == 2, result.output
    assert message in one_line_error(result.stderr)
    assert result.stdout == ""
    assert not out.exists()


def test_an_unreachable_scheduler_is_refused_before_anything_is_written(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    out = tmp_path / "out"
    assert study_run(SMALL, out, "--jobs", "1").exit_code == 0
    before = snapshot(out)
    changed = tmp_path / "changed.toml"
    changed.write_text(
        SMALL.read_text(encoding="utf-8").replace("../../../worlds", str(ROOT / "worlds"))
    )
    address = f"tcp://127.0.0.1:{free_port()}"  # nothing listens there
    for target, extra in ((tmp_path / "new", []), (out, ["--force"])):
        start = time.monotonic()
        proc = process(
            "study", "run", changed, "--out", target, "--executor", "dask",
            "--scheduler", address, *extra,
        )  # fmt: skip
        assert proc.returncode == 2, proc.stderr
        line = one_line_error(proc.stderr)
        assert f"--scheduler: cannot reach the Dask scheduler at {address}" in line
        assert proc.stdout == ""
        assert time.monotonic() - start < 30
    assert not (tmp_path / "new").exists()
    assert snapshot(out) == before  # --force clears the folder only once the cluster is up


# --- failures -------------------------------------------------------------------------------


def test_a_run_that_raises_is_journaled_and_the_others_complete(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = process(
        "study",
        "run",
        WITH_PLUGINS,
        "--out",
        out,
        "--jobs",
        "2",
        env=plugin_env("raising_strategy"),
    )
    assert proc.returncode == 1, proc.stderr
    assert proc.stdout == ""
    assert "4 runs planned: 4 run now, 0 already in the journal, 2 failed" in proc.stderr
    rows = journal(out)
    failed = [r for r in rows if r["status"] == "error"]
    assert sorted(r["strategy"] for r in failed) == ["raises", "raises"]
    for r in failed:
        assert r["error"].startswith("Traceback (most recent call last):")
        assert "raising_strategy.py" in r["error"]
        assert "RaisingStrategyError: raising_strategy: deliberate failure" in r["error"]
        assert (r["scenario"], r["perception"]) == ("R-I", "global")
        assert STUDY_KEYS - {"wall_s"} <= set(r)
        assert f"  failed {r['run_id']} (raises): " in proc.stderr
    ok = [r for r in rows if r["status"] == "ok"]
    assert [r["strategy"] for r in ok] == ["non-adaptive", "non-adaptive"]
    assert all(r["finished"] for r in ok)
    # resuming does not redo failed runs (each run is journaled once) and still fails
    again = process(
        "study",
        "run",
        WITH_PLUGINS,
        "--out",
        out,
        "--jobs",
        "1",
        env=plugin_env("raising_strategy"),
    )
    assert again.returncode == 1
    assert "0 run now, 4 already in the journal, 2 failed" in again.stderr
    assert journal(out) == rows


def test_retry_failed_runs_only_the_failed_runs_and_appends_their_rows(tmp_path: Path) -> None:
    out = tmp_path / "out"
    broken = process(
        "study", "run", FLAKY, "--out", out, "--jobs", "2",
        env=plugin_env("flaky_strategy", FLAKY_BROKEN="1"),
    )  # fmt: skip
    assert broken.returncode == 1, broken.stderr
    first, _ = read_rows(out / "runs.jsonl")
    failed = sorted(r["run_id"] for r in first if r["status"] == "error")
    assert len(failed) == 2 and all(r["strategy"] == "flaky" for r in first if r["status"] != "ok")
    fixed = plugin_env("flaky_strategy")
    # the plugin fixed: a plain resume still does not redo them
    again = process("study", "run", FLAKY, "--out", out, "--jobs", "1", env=fixed)
    assert again.returncode == 1
    assert "0 run now, 4 already in the journal, 2 failed" in again.stderr
    retry = process("study", "run", FLAKY, "--out", out, "--jobs", "2", "--retry-failed", env=fixed)
    assert retry.returncode == 0, retry.stderr
    assert (
        "4 runs planned: 2 run now (2 of them retried), 2 already in the journal, 0 failed"
        in retry.stderr
    )
    rows, _ = read_rows(out / "runs.jsonl")
    assert rows[:4] == first  # append-only: the failed rows stay, as history
    assert sorted(r["run_id"] for r in rows[4:]) == failed
    assert all(r["status"] == "ok" and r["finished"] for r in rows[4:])
    manifest = json.loads((out / "manifest.json").read_text(encoding="utf-8"))
    assert [s.get("retried") for s in manifest["sessions"]] == [None, None, 2]
    pq = pytest.importorskip("pyarrow.parquet")
    table = pq.read_table(out / "runs.parquet").to_pylist()
    assert sorted(r["run_id"] for r in table) == sorted({r["run_id"] for r in rows})
    assert {r["status"] for r in table} == {"ok"}
    # nothing left to retry: a retry runs nothing and the report counts each run once
    done = process("study", "run", FLAKY, "--out", out, "--jobs", "1", "--retry-failed", env=fixed)
    assert done.returncode == 0 and "0 run now, 4 already in the journal" in done.stderr
    assert invoke("report", out).exit_code == 0
    assert "4 runs in the journal, 0 failed" in (out / "report" / "index.html").read_text("utf-8")


def test_a_plugin_whose_source_changed_is_refused_on_resume_unless_accepted(
    tmp_path: Path,
) -> None:
    plugins = tmp_path / "plugins"
    plugins.mkdir()
    source = plugins / "edited_plugin.py"
    source.write_text(
        (TEST_PLUGINS / "flaky_strategy.py")
        .read_text(encoding="utf-8")
        .replace('"flaky"', '"edited"'),
        encoding="utf-8",
    )
    study = tmp_path / "edited.toml"
    study.write_text(
        f'scenarios = ["{R1}"]\nstrategies = ["edited"]\nperceptions = ["global"]\nruns = 2\n',
        encoding="utf-8",
    )
    env = plugin_env("edited_plugin", PYTHONPATH=str(plugins) + os.pathsep + str(ROOT / "plugins"))
    out = tmp_path / "out"
    args = ("study", "run", study, "--out", out, "--jobs", "1")
    first = process(*args, "--runs", "1", env=env)
    assert first.returncode == 0, first.stderr
    old = json.loads((out / "manifest.json").read_text(encoding="utf-8"))["plugins"][
        "edited_plugin"
    ]
    source.write_text(source.read_text(encoding="utf-8") + "# fixed a bug\n", encoding="utf-8")
    before = snapshot(out)
    refused = process(*args, "--runs", "1", env=env)
    assert refused.returncode == 2
    line = one_line_error(refused.stderr)
    assert f"plugin edited_plugin: (DESMRTA_PLUGINS), source {old['source_sha256'][:12]} → " in line
    assert "--accept-changed-plugins" in line
    assert snapshot(out) == before
    accepted = process(*args, "--runs", "1", "--accept-changed-plugins", env=env)
    assert accepted.returncode == 0, accepted.stderr
    assert "warning: resumed although plugin edited_plugin: " in accepted.stderr
    manifest = json.loads((out / "manifest.json").read_text(encoding="utf-8"))
    assert manifest["plugins"]["edited_plugin"]["source_sha256"] != old["source_sha256"]
    assert manifest["sessions"][-1]["plugins_changed"][0].startswith("plugin edited_plugin: ")
    # the manifest now holds the accepted state: the next resume needs no flag
    again = process(*args, "--runs", "1", env=env)
    assert again.returncode == 0, again.stderr
    assert "warning" not in again.stderr


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_a_dying_worker_is_retried_a_bounded_number_of_times(tmp_path: Path, jobs: str) -> None:
    study = tmp_path / "dying.toml"
    study.write_text(
        f'scenarios = ["{R1}"]\nstrategies = ["non-adaptive", "dies", "dies-once"]\n'
        'perceptions = ["global"]\nruns = 2\nseed = 5\n'
    )
    markers = tmp_path / "markers"
    markers.mkdir()
    out = tmp_path / "out"
    env = plugin_env("dying_strategy", DESMRTA_TEST_MARKER_DIR=str(markers))
    proc = process("study", "run", study, "--out", out, "--jobs", jobs, env=env)
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert (markers / "died").exists()  # a dies-once run did kill its worker
    rows = {(r["strategy"], r["run"]): r for r in journal(out)}
    assert len(rows) == 6
    assert {k[0] for k, r in rows.items() if r["status"] != "ok"} == {"dies"}
    for run in (0, 1):
        dead = rows[("dies", run)]
        assert dead["status"] == "error"
        assert dead["error"] == "the worker process died 3 times running it"
        # the run that died once was retried and gives the strategy it wraps' result;
        # the runs that shared a pool with dying ones were not charged for it
        assert rows[("dies-once", run)]["status"] == "ok"
        assert rows[("dies-once", run)]["metrics"] == rows[("non-adaptive", run)]["metrics"]
    assert proc.stderr.count("the worker process died 3 times running it") == 2


# --- the dask executor -----------------------------------------------------------------------


def test_dask_local_cluster_gives_the_local_journal(
    small: tuple[Path, Result], tmp_path: Path
) -> None:
    pytest.importorskip("distributed")
    out = tmp_path / "out"
    proc = process("study", "run", SMALL, "--out", out, "--executor", "dask", "--jobs", "2")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == ""
    assert journal(out) == journal(small[0])


def test_dask_gives_up_on_a_run_whose_workers_keep_dying(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    study = tmp_path / "dying.toml"
    study.write_text(
        f'scenarios = ["{R1}"]\nstrategies = ["non-adaptive", "dies"]\n'
        'perceptions = ["global"]\nruns = 1\nseed = 5\n'
    )
    out = tmp_path / "out"
    env = plugin_env("dying_strategy")
    proc = process(
        "study", "run", study, "--out", out, "--executor", "dask", "--jobs", "2", env=env
    )
    assert proc.returncode == 1, proc.stderr
    rows = {r["strategy"]: r for r in journal(out)}
    assert rows["non-adaptive"]["status"] == "ok"
    assert rows["dies"]["status"] == "error"
    assert rows["dies"]["error"].startswith("Dask workers running it died repeatedly")
    assert "on 3 different workers" in rows["dies"]["error"]  # as many tries as locally


def _dask_cli(tool: str) -> list[str]:
    script = Path(sys.executable).with_name("dask")
    if script.exists():
        return [str(script), tool]
    return [sys.executable, "-m", f"distributed.cli.dask_{tool}"]


def _wait(what: str, ready: Any, procs: list[subprocess.Popen[bytes]], logs: Path) -> None:
    deadline = time.monotonic() + 60
    while not ready():
        if any(p.poll() is not None for p in procs) or time.monotonic() > deadline:
            text = "\n".join(f.read_text(errors="replace") for f in sorted(logs.glob("*.log")))
            pytest.fail(f"the Dask {what} did not start:\n{text}")
        time.sleep(0.05)


def _listening(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


@pytest.fixture
def dask_scheduler(tmp_path: Path) -> Iterator[str]:
    """A real ``dask scheduler`` and one ``dask worker`` (started in another folder)."""
    pytest.importorskip("distributed")
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    logs = tmp_path / "dask-logs"
    logs.mkdir()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    procs: list[subprocess.Popen[bytes]] = []
    opened: list[io.BufferedWriter] = []

    def start(name: str, args: list[str]) -> None:
        log = (logs / f"{name}.log").open("wb")
        opened.append(log)
        procs.append(
            subprocess.Popen(
                args, cwd=elsewhere, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
            )
        )

    try:
        start(
            "scheduler",
            [*_dask_cli("scheduler"), "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
        )
        _wait("scheduler", lambda: _listening(port), procs, logs)
        start(
            "worker",
            [
                *_dask_cli("worker"), address, "--nworkers", "1", "--nthreads", "1",
                "--no-dashboard", "--host", "127.0.0.1",
            ],
        )  # fmt: skip
        _wait("worker", lambda: b"Registered to" in (logs / "worker.log").read_bytes(), procs, logs)
        yield address
    finally:
        for p in reversed(procs):
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGTERM)
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)
        for log in opened:
            log.close()


def test_dask_scheduler_gives_the_local_journal(
    small: tuple[Path, Result], tmp_path: Path, dask_scheduler: str
) -> None:
    out = tmp_path / "out"
    args = ["study", "run", SMALL, "--out", out, "--executor", "dask"]
    proc = process(*args, "--scheduler", dask_scheduler)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == ""
    assert journal(out) == journal(small[0])
    assert snapshot(out / "traces") == snapshot(small[0] / "traces")


# --- progress -------------------------------------------------------------------------------


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_is_a_bar_on_a_terminal_and_lines_otherwise() -> None:
    tty = _Terminal()
    bar = Progress(4, done=1, stream=tty)
    for ok in (True, False, True):
        bar.update(ok=ok)
    bar.finish()
    text = tty.getvalue()
    assert text.count("\r") == 3 and text.endswith("\n")
    assert "[" + "#" * 30 + "] runs 4/4, 1 failed" in text

    plain = io.StringIO()
    lines = Progress(3, stream=plain)
    for _ in range(3):
        lines.update(ok=True)
    lines.finish()
    out = plain.getvalue().splitlines()
    assert "\r" not in plain.getvalue()
    assert out[0].startswith("runs 1/3, 0 failed") and out[-1].startswith("runs 3/3, 0 failed")
