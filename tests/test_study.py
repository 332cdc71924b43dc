"""``desmrta study run``: seeds, the journal and its manifest, resume, failures, executors.

Most runs go through ``CliRunner`` (the local pool forks the test process). Whatever needs
its own process runs as one: the kill test, plugins loaded through ``DESMRTA_PLUGINS``,
and every use of Dask (so no Dask thread lives in a process the local pool later forks).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner, Result

from desmrta import __version__
from desmrta.cli.main import cli
from desmrta.plugins import source_hash
from desmrta.study.journal import Journal, read_rows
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
