"""``desmrta study run`` when things go wrong: bad input, failing and dying runs, --retry-failed,
changed plugins, Dask executors; and the progress line."""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from click.testing import Result

# the fixtures and helpers shared with test_study.py, defined there
from test_study import (  # noqa: F401
    FLAKY,
    R1,
    ROOT,
    SMALL,
    STUDY_KEYS,
    TEST_PLUGINS,
    WITH_PLUGINS,
    free_port,
    invoke,
    journal,
    one_line_error,
    plugin_env,
    process,
    small,
    snapshot,
    study_run,
)

from desmrta.study.journal import read_rows
from desmrta.study.progress import Progress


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
