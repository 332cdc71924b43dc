"""``desmrta replay``: bad input is refused (exit 2, nothing written); runs of a study replayed."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

# the fixtures and helpers shared with test_replay.py, defined there
from test_replay import (  # noqa: F401
    R1,
    ROOT,
    assert_refused,
    copy_run,
    invoke,
    page_data,
    r1_arbr,
    r1_run,
    synthetic_run,
)

from desmrta.replay.record import RunFiles
from desmrta.replay.scene import Scene
from desmrta.replay.timeline import (
    build_timeline,
)
from desmrta.spec.world import World


def test_a_missing_run_folder_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "x.gif"
    assert_refused(invoke("replay", tmp_path / "nope", "--out", out), str(tmp_path / "nope"))
    assert not out.exists()


def test_a_run_folder_without_a_trace_is_refused(r1_run: Path, tmp_path: Path) -> None:
    run = copy_run(r1_run, tmp_path / "run")
    (run / "trace.jsonl").unlink()
    out = tmp_path / "x.html"
    assert_refused(invoke("replay", run, "--out", out), str(run / "trace.jsonl"), "not found")
    assert not out.exists()


@pytest.mark.parametrize(
    ("damage", "expected"),
    [
        (lambda text: text[: len(text) // 2], "not valid JSON"),  # a torn write
        (lambda text: text + '{"kind": "go"}\n', "a number 't'"),
        (lambda text: '{"t": 5.0, "kind": "go"}\n' + text, "out of time order"),
        (lambda text: "\n".join(ln for ln in text.splitlines() if '"poses"' not in ln), "poses"),
    ],
)
def test_a_torn_or_invalid_trace_is_refused(
    r1_run: Path, tmp_path: Path, damage: Any, expected: str
) -> None:
    run = copy_run(r1_run, tmp_path / "run")
    trace = run / "trace.jsonl"
    trace.write_text(damage(trace.read_text(encoding="utf-8")), encoding="utf-8")
    out = tmp_path / "x.gif"
    assert_refused(invoke("replay", run, "--out", out), str(trace), expected)
    assert not out.exists()


def test_a_bad_run_json_is_refused(r1_run: Path, tmp_path: Path) -> None:
    run = copy_run(r1_run, tmp_path / "run")
    (run / "run.json").write_text("{", encoding="utf-8")
    assert_refused(invoke("replay", run, "--out", tmp_path / "x.gif"), str(run / "run.json"))


def test_an_unknown_output_type_is_refused(r1_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "x.avi"
    assert_refused(invoke("replay", r1_run, "--out", out), str(out), ".gif, .mp4 or .html")
    assert not out.exists()


def test_an_unwritable_output_is_refused(r1_run: Path, tmp_path: Path) -> None:
    missing = tmp_path / "no" / "x.gif"
    assert_refused(invoke("replay", r1_run, "--out", missing), str(missing.parent))
    folder = tmp_path / "folder.gif"
    folder.mkdir()
    assert_refused(invoke("replay", r1_run, "--out", folder), str(folder), "found a folder")
    if os.geteuid() != 0:  # root writes anywhere
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        assert_refused(invoke("replay", r1_run, "--out", locked / "x.gif"), str(locked / "x.gif"))
        assert list(locked.iterdir()) == []


def test_mp4_without_ffmpeg_names_the_alternatives(
    r1_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import desmrta.replay.movie as movie

    monkeypatch.setattr(movie, "ffmpeg_available", lambda: False)
    out = tmp_path / "x.mp4"
    assert_refused(invoke("replay", r1_run, "--out", out), str(out), "ffmpeg", ".gif", ".html")
    assert not out.exists()


def test_a_window_outside_the_run_is_refused(r1_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "x.gif"
    assert_refused(invoke("replay", r1_run, "--out", out, "--from", "500"), "--from")
    assert_refused(invoke("replay", r1_run, "--out", out, "--from", "2", "--to", "1"), "--to")
    assert not out.exists()


def test_too_many_frames_are_refused(r1_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "x.gif"
    result = invoke("replay", r1_run, "--out", out, "--fps", "1000", "--speed", "0.001")
    assert_refused(result, "--speed", "frames")
    assert not out.exists()


def test_a_failure_while_rendering_leaves_nothing(
    r1_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import desmrta.replay.movie as movie

    def half_then_fail(path: Path, *args: object) -> None:
        path.write_bytes(b"GIF89a half a picture")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(movie, "write_movie", half_then_fail)
    out = tmp_path / "x.gif"
    assert_refused(invoke("replay", r1_run, "--out", out), str(out), "No space left")
    assert list(tmp_path.iterdir()) == []


# --- a study's run ---------------------------------------------------------------------

STUDY = ROOT / "tests" / "data" / "studies" / "arena-small.toml"


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """arena-small: runs 0–1 non-adaptive, 2–3 ARBR; the first of each cell keeps its trace."""
    out = tmp_path_factory.mktemp("study") / "out"
    result = invoke("study", "run", STUDY, "--out", out)
    assert result.exit_code == 0, result.output
    return out


def test_a_study_run_is_replayed_from_its_kept_trace(study_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "run2.html"
    result = invoke("replay", study_dir, "--run", "2", "--out", out)
    assert result.exit_code == 0, result.output
    assert result.stderr == ""  # the scenario was found: nothing guessed
    data = page_data(out.read_text(encoding="utf-8"))
    rows = [json.loads(line) for line in (study_dir / "runs.jsonl").read_text().splitlines()]
    [row] = [r for r in rows if r["index"] == 2]
    assert data["ident"] == f"R-I · arbr · global · seed {row['seed']}"
    # the kept trace has the predicted tracks, and the replay draws them
    assert any(frame[0] for frame in data["frames"]["tracks"])
    assert data["tasks"] == [{"id": "task1", "xy": [3.6, 5.0]}]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["--run", "1"],
            r"traces/[0-9a-f]+-0001\.jsonl: --run: run 1 \([0-9a-f]+-0001\) kept no trace "
            r"\(a study keeps the first keep_traces runs of each cell\); runs with a trace: 0, 2",
        ),
        (
            ["--run", "7"],
            r"runs\.jsonl: --run: expected a run of the journal \(runs 0–3\), found 7",
        ),
        ([], r"a study folder: choose one of its runs with --run N \(runs with a trace: 0, 2\)"),
    ],
)
def test_a_study_run_without_a_trace_is_refused(
    study_dir: Path, tmp_path: Path, args: list[str], message: str
) -> None:
    out = tmp_path / "r.html"
    result = invoke("replay", study_dir, *args, "--out", out)
    assert result.exit_code == 2
    assert re.search(message, result.stderr), result.stderr
    assert len(result.stderr.strip().splitlines()) == 1  # one line, no traceback
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_run_on_a_run_folder_or_a_bad_number_is_refused(r1_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "r.html"
    result = invoke("replay", r1_run, "--run", "0", "--out", out)
    assert result.exit_code == 2
    assert "runs.jsonl: expected a study folder (holding runs.jsonl) for --run" in result.stderr
    result = invoke("replay", r1_run, "--run", "-1", "--out", out)
    assert result.exit_code == 2 and "--run" in result.stderr
    missing = tmp_path / "nothing"
    result = invoke("replay", missing, "--run", "0", "--out", out)
    assert result.exit_code == 2 and f"{missing}: study folder not found" in result.stderr
    assert not out.exists()


def test_a_failed_study_run_is_refused(study_dir: Path, tmp_path: Path) -> None:
    study = copy_run(study_dir, tmp_path / "study")
    journal = study / "runs.jsonl"
    rows = [json.loads(line) for line in journal.read_text().splitlines()]
    [first] = [r for r in rows if r["index"] == 0]
    rows.append({**first, "status": "error", "error": "Traceback …"})  # retried, and failed
    journal.write_text("".join(json.dumps(r) + "\n" for r in rows))
    result = invoke("replay", study, "--run", "0", "--out", tmp_path / "r.html")
    assert result.exit_code == 2
    assert "--run: run 0 (" in result.stderr and ") failed: there is nothing to replay" in (
        result.stderr
    )
    assert not (tmp_path / "r.html").exists()


def test_a_study_run_is_drawn_with_its_set_and_grid_values(tmp_path: Path) -> None:
    study = tmp_path / "cone.toml"
    study.write_text(
        f'name = "cone"\nscenarios = ["{R1}"]\nstrategies = ["arbr"]\nperceptions = ["conic"]\n'
        'runs = 1\nseed = 7\nset = ["params.conic.range_m=3.0"]\n\n'
        '[grid]\n"params.conic.fov_deg" = [40.0]\n',
        encoding="utf-8",
    )
    out = tmp_path / "out"
    assert invoke("study", "run", study, "--out", out).exit_code == 0
    page = tmp_path / "run0.html"
    result = invoke("replay", out, "--run", "0", "--out", page)
    assert result.exit_code == 0, result.output
    data = page_data(page.read_text(encoding="utf-8"))
    angles = data["cone"]["angles"]
    assert np.degrees(angles[-1] - angles[0]) == pytest.approx(40.0, abs=0.01)  # not 65°
    assert max(max(r) for f in data["frames"]["reach"] for r in f) == pytest.approx(3.0)


def test_bad_tracks_or_headings_in_a_trace_are_refused(r1_arbr: Path, tmp_path: Path) -> None:
    for key, bad in (("tracks", {"robot1": {"human1": [1.0, 2.0]}}), ("headings", [0.0])):
        run = copy_run(r1_arbr, tmp_path / key)
        lines = (run / "trace.jsonl").read_text(encoding="utf-8").splitlines()
        n = next(i for i, line in enumerate(lines) if '"poses"' in line)
        e = json.loads(lines[n])
        e[key] = bad
        lines[n] = json.dumps(e)
        (run / "trace.jsonl").write_text("\n".join(lines) + "\n", encoding="utf-8")
        out = tmp_path / f"{key}.html"
        result = invoke("replay", run, "--out", out)
        assert result.exit_code == 2
        assert f"trace.jsonl: line {n + 1}: expected '{key}' to be an object of" in result.stderr
        assert not out.exists()


def test_a_track_ellipse_has_the_covariance_axes(tiny_world: World) -> None:
    # σ 2 m along 30°, 1 m across: C = R diag(4, 1) Rᵀ
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    cov = np.array([[c, -s], [s, c]]) @ np.diag([4.0, 1.0]) @ np.array([[c, s], [-s, c]])
    base = synthetic_run([])
    sample = {"r2": {"h1": [5.0, 3.0, cov[0, 0], cov[0, 1], cov[1, 1]]}}
    run = RunFiles(
        base.folder, base.record, [], base.t, base.robot_ids, base.robot_xy,
        base.human_ids, base.human_xy, None, [sample] * len(base.t),
    )  # fmt: skip
    scene = Scene(tiny_world, [], {}, [None, 1.0], None, 0.5, 0.3)
    tl = build_timeline(run, scene, np.array([0.0, 2.0]))
    assert tl.track_ids == ["h1"] and tl.tracks[1][0] == []
    [(person, x, y, a, b, angle)] = tl.tracks[1][1]
    assert (person, x, y) == (0, 5.0, 3.0)
    assert (a, b, np.degrees(angle)) == pytest.approx((2.0, 1.0, 30.0), abs=1e-2)
