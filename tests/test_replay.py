"""``desmrta replay``: GIF and HTML replays of a real run, the state rebuilt from a trace,
the page playing in headless Chromium, and bad input (exit 2, nothing written)."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner, Result
from PIL import Image

from desmrta.cli.main import cli
from desmrta.replay.record import RunFiles
from desmrta.replay.scene import Cone, Scene
from desmrta.replay.timeline import (
    CONTESTED,
    DONE,
    HALTED,
    IDLE,
    MOVING,
    OPEN,
    WAITING,
    build_timeline,
    frame_times,
)
from desmrta.spec.world import World

ROOT = Path(__file__).resolve().parents[1]
R1 = ROOT / "worlds" / "arena-r1" / "r-i.toml"
CHROMIUM = Path("/usr/bin/chromium")
# the arena's 8 × 6 m plus a 0.3 m margin at 720 px for the longer side, plus the header
# and the footer (scale bar, legend)
R1_SIZE = (720, 554 + 44 + 48)


def invoke(*args: str | Path) -> Result:
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture(scope="module")
def r1_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``desmrta run worlds/arena-r1/r-i.toml --seed 1 --out DIR``."""
    out = tmp_path_factory.mktemp("r1") / "run"
    result = invoke("run", R1, "--seed", "1", "--out", out)
    assert result.exit_code == 0, result.output
    return out


@pytest.fixture(scope="module")
def r1_arbr(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """R-I under ARBR with the conic camera: two rebids, each settled by active coordination."""
    out = tmp_path_factory.mktemp("r1-arbr") / "run"
    result = invoke(
        "run", R1, "--strategy", "arbr", "--perception", "conic", "--seed", "1", "--out", out
    )
    assert result.exit_code == 0, result.output
    return out


def read_trace(run: Path) -> list[dict[str, Any]]:
    lines = (run / "trace.jsonl").read_text(encoding="utf-8").splitlines()
    return [json.loads(line) for line in lines]


def copy_run(run: Path, dest: Path) -> Path:
    shutil.copytree(run, dest)
    return dest


# --- the record names its files --------------------------------------------------------


def test_run_out_records_the_scenario_file_and_world(r1_run: Path) -> None:
    rec = json.loads((r1_run / "run.json").read_text(encoding="utf-8"))
    assert rec["scenario_file"] == str(R1)
    assert rec["world_path"] == str(R1.parent)


# --- what the trace holds for a replay -------------------------------------------------


def test_the_r_i_arbr_trace_has_tracks_headings_and_the_rebid_events(r1_arbr: Path) -> None:
    trace = read_trace(r1_arbr)
    poses = [e for e in trace if e["kind"] == "poses"]
    # every sample has both robots' headings and tracks (the last may fall between steps)
    assert all(set(e["headings"]) == {"robot1", "robot2"} for e in poses[:-1])
    assert all(set(e["tracks"]) == {"robot1", "robot2"} for e in poses[:-1])
    tracked = [
        (e, rid, v) for e in poses[:-1] for rid, people in e["tracks"].items()
        for v in people.values()
    ]  # fmt: skip
    assert len(tracked) > 200
    for e, _, (x, y, cxx, cxy, cyy) in tracked:
        # a 2 × 2 covariance, and a mean near the person's true position
        assert cxx > 0 and cyy > 0 and cxx * cyy - cxy * cxy > 0
        true = e["humans"]["human1"]
        assert np.hypot(x - true[0], y - true[1]) < 0.5
    # the camera loses the person now and then: the uncertainty grows while unseen
    assert max(v[2] for _, _, v in tracked) > 10 * min(v[2] for _, _, v in tracked)
    kinds = [(e["kind"], e.get("robot"), e.get("task")) for e in trace if e["kind"] != "poses"]
    expected = [
        ("rbrt", "robot1", "task1"),  # the risk of task1 rises: robot1 stops (waits)
        ("stop", "robot1", "task1"),
        ("rebid", "robot1", "task1"),
        ("contract", "robot2", "task1"),  # robot2 buys it: active coordination
        ("rbrt", "robot2", "task1"),
        ("stop", "robot2", "task1"),
        ("rebid", "robot2", "task1"),
        ("contract", "robot1", "task1"),
        ("task_done", "robot1", "task1"),
    ]
    it = iter(kinds)
    assert all(step in it for step in expected), kinds  # in this order
    stops = [e for e in trace if e["kind"] == "stop"]
    assert [e["reason"] for e in stops] == ["rbrt", "rbrt"]


def test_headings_follow_the_direction_of_travel(r1_arbr: Path) -> None:
    poses = [e for e in read_trace(r1_arbr) if e["kind"] == "poses"]
    a, b = poses[20], poses[21]  # robot1 drives to task1 from t = 0 to 5 s
    dx, dy = np.subtract(b["robots"]["robot1"], a["robots"]["robot1"])
    assert np.hypot(dx, dy) > 0.03
    assert abs(np.arctan2(dy, dx) - a["headings"]["robot1"]) < 1e-3


def test_the_record_does_not_change_with_tracks() -> None:
    from desmrta.api import run_scenario

    plain = run_scenario(R1, strategy="arbr", perception="conic", seed=3)
    sampled = run_scenario(R1, strategy="arbr", perception="conic", seed=3, tracks=True)
    assert json.dumps(plain.record) == json.dumps(sampled.record)
    assert not any("tracks" in e or "headings" in e for e in plain.trace)
    strip = [{k: v for k, v in e.items() if k not in ("tracks", "headings")} for e in sampled.trace]
    assert strip == plain.trace


def test_safety_halts_are_trace_events(r1_run: Path) -> None:
    rec = json.loads((r1_run / "run.json").read_text(encoding="utf-8"))
    trace = read_trace(r1_run)
    for robot in rec["robots"]:
        halts = [e for e in trace if e["kind"] == "halt" and e["robot"] == robot["id"]]
        assert len(halts) == robot["halts"]
    assert sum(r["halts"] for r in rec["robots"]) >= 1  # R-I seed 1: robot1 halts once


# --- GIF -------------------------------------------------------------------------------


def test_gif_replay_has_the_frames_and_size_expected(r1_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "r1.gif"
    result = invoke("replay", r1_run, "--out", out, "--fps", "5", "--to", "3")
    assert result.exit_code == 0, result.output
    assert f"wrote {out}: 16 frames, 720 × 646 px" in result.stdout
    with Image.open(out) as gif:
        assert gif.format == "GIF"
        assert gif.size == R1_SIZE
        assert gif.n_frames == 16  # t = 0, 0.2, …, 3.0
        assert gif.info["duration"] == 200
        gif.seek(0)
        first = np.asarray(gif.convert("RGB"))
        gif.seek(15)
        last = np.asarray(gif.convert("RGB"))
    assert (first != last).any(), "the robots did not move"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r1.gif"]  # no temporary left


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="ffmpeg is not installed")
def test_mp4_replay_is_written_with_ffmpeg(r1_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "r1.mp4"
    result = invoke("replay", r1_run, "--out", out, "--fps", "5", "--to", "3")
    assert result.exit_code == 0, result.output
    assert out.read_bytes()[4:8] == b"ftyp"  # an MP4 container
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r1.mp4"]


# --- HTML ------------------------------------------------------------------------------


def page_data(page: str) -> dict[str, Any]:
    m = re.search(r'<script id="replay-data" type="application/json">(.*?)</script>', page, re.S)
    assert m is not None
    data: dict[str, Any] = json.loads(m.group(1))
    return data


def test_html_replay_is_one_self_contained_page(r1_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "r1.html"
    result = invoke("replay", r1_run, "--out", out)
    assert result.exit_code == 0, result.output
    page = out.read_text(encoding="utf-8")
    assert re.search(r"https?:", page, re.I) is None  # no request of any kind
    assert re.search(r"<(link|iframe|img)\b", page, re.I) is None
    # no src/href attributes: the scripts are inline and the map is a data URI set from JSON
    assert re.search(r"\b(src|href)\s*=\s*[\"']", page, re.I) is None
    assert 'id="slider"' in page and 'id="play"' in page
    data = page_data(page)
    assert data["background"].startswith("data:image/png;base64,")
    assert (data["transform"]["width"], data["transform"]["height"]) == R1_SIZE
    frames = data["frames"]
    assert len(frames["t"]) == len(frames["robots"]) == len(frames["humans"]) > 100
    assert [r["id"] for r in data["robots"]] == ["robot1", "robot2"]
    assert data["tasks"] == [{"id": "task1", "xy": [3.6, 5.0]}]
    # robot1 did task1: its colour at the end, a cross
    assert frames["owner"][-1] == [0] and frames["task_state"][-1] == [DONE]
    assert data["cone"] is None  # R-I is a global-perception run


def chromium(*args: str, tmp_path: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [
            str(CHROMIUM),
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={tmp_path / 'chromium-profile'}",
            *args,
        ],
        capture_output=True,
        text=True,
        timeout=90,
        check=False,
    )


@pytest.mark.skipif(not CHROMIUM.exists(), reason="headless Chromium (/usr/bin/chromium) absent")
def test_html_replay_plays_in_headless_chromium(r1_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "r1.html"
    # once as a real process
    proc = subprocess.run(
        [sys.executable, "-m", "desmrta", "replay", str(r1_run), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    url = f"{out.as_uri()}?autoplay=1"
    dom = chromium("--dump-dom", "--virtual-time-budget=3000", url, tmp_path=tmp_path)
    assert dom.returncode == 0, dom.stderr[-2000:]
    title = re.search(r"<title>[^<]*frame (\d+)</title>", dom.stdout)
    assert title is not None, dom.stdout[:500]
    assert int(title.group(1)) > 0, "the page did not play"
    assert re.search(r'<input id="slider" type="range"', dom.stdout)
    shot = tmp_path / "shot.png"
    png = chromium(
        "--hide-scrollbars",
        "--window-size=800,760",
        "--virtual-time-budget=1500",
        f"--screenshot={shot}",
        url,
        tmp_path=tmp_path,
    )
    assert png.returncode == 0 and shot.exists(), png.stderr[-2000:]
    with Image.open(shot) as im:
        pixels = np.asarray(im.convert("RGB"))
    colours = np.unique(pixels.reshape(-1, 3), axis=0)
    assert len(colours) > 50, "a blank screenshot"
    # the map's walls (the dark grey around the arena) are drawn
    assert (np.abs(pixels.astype(int) - 0x44).max(axis=-1) < 8).mean() > 0.05


CAPTIONS = [  # R-I under ARBR, seed 1: what happens, and when
    (5.0, "robot1 stops: risk of task1 rising"),
    (5.0, "robot1 puts task1 up for rebid"),
    (5.25, "task1 → robot2 by active coordination (from robot1)"),
    (11.0, "robot2 stops: risk of task1 rising"),
    (11.0, "robot2 puts task1 up for rebid"),
    (11.25, "task1 → robot1 by active coordination (from robot2)"),
]


def test_the_html_replay_shows_the_captions_at_the_right_times(
    r1_arbr: Path, tmp_path: Path
) -> None:
    out = tmp_path / "arbr.html"
    assert invoke("replay", r1_arbr, "--out", out).exit_code == 0
    data = page_data(out.read_text(encoding="utf-8"))
    caps = [(c["t"], c["text"]) for c in data["captions"]]
    for cap in CAPTIONS:
        assert cap in caps, caps
    frames = data["frames"]
    for t0, text in CAPTIONS:
        i = caps.index((t0, text))
        up = [k for k, shown in enumerate(frames["captions"]) if i in shown]
        # from its event's frame for HOLD_S (3 s) of the run, and at no other frame
        expected = [k for k, t in enumerate(frames["t"]) if t0 - 1e-9 <= t < t0 + 3.0 - 1e-9]
        # the first frame at or after the event, a frame step (0.1 s at 10 fps) at most
        assert up == expected and t0 - 1e-9 <= frames["t"][up[0]] < t0 + 0.1 - 1e-9
    # nothing is said before the first rebid; the task's completion is said at the end
    assert all(
        not shown for t, shown in zip(frames["t"], frames["captions"], strict=True) if t < 5.0
    )
    last = [data["captions"][i]["text"] for i in frames["captions"][-1]]
    assert last[0] == "robot1 completes task1"


def test_the_html_replay_draws_tracks_risk_legend_and_scale(r1_arbr: Path, tmp_path: Path) -> None:
    out = tmp_path / "arbr.html"
    assert invoke("replay", r1_arbr, "--out", out).exit_code == 0
    data = page_data(out.read_text(encoding="utf-8"))
    frames = data["frames"]
    assert data["track_ids"] == ["human1"]
    # each robot's predicted track: its 1σ semi-axes are the covariance's eigenvalues' roots
    poses = {round(e["t"], 3): e for e in read_trace(r1_arbr) if e["kind"] == "poses"}
    k = 40
    tracks = poses[round(frames["t"][k], 3)]["tracks"]
    for j, rid in enumerate(["robot1", "robot2"]):
        [(person, x, y, a, b, _)] = frames["tracks"][k][j]
        mx, my, cxx, cxy, cyy = tracks[rid]["human1"]
        assert (person, x, y) == (0, mx, my)
        lam = np.linalg.eigvalsh([[cxx, cxy], [cxy, cyy]])
        assert (a, b) == pytest.approx((np.sqrt(lam[1]), np.sqrt(lam[0])), abs=1e-4)
    # the risk of its active task beside a robot driving to it; none for one without a goal
    labels = frames["robot_label"]
    at = {round(t, 2): k for k, t in enumerate(frames["t"])}
    assert re.fullmatch(r"robot2 · risk \d+\.\d\d", labels[at[8.0]][1])
    assert labels[at[8.0]][0] == "robot1"  # sold task1 at 5.2 s: no goal
    assert labels[at[5.1]][0].startswith("robot1 wait · risk ")
    assert data["scale_bar_m"] == 1.0  # 8.6 m across: the longest round step ≤ 1.4 m
    assert [key for key, _ in data["legend"]] == [
        "trail", "ahead", "person", "track", "task", "wait", "halt"
    ]  # fmt: skip


@pytest.mark.skipif(not CHROMIUM.exists(), reason="headless Chromium (/usr/bin/chromium) absent")
def test_headless_chromium_shows_the_captions_of_the_frame(r1_arbr: Path, tmp_path: Path) -> None:
    out = tmp_path / "arbr.html"
    assert invoke("replay", r1_arbr, "--out", out).exit_code == 0
    frames = page_data(out.read_text(encoding="utf-8"))["frames"]
    at = {round(t, 2): k for k, t in enumerate(frames["t"])}

    def captions(t: float) -> list[str]:
        url = f"{out.as_uri()}?frame={at[t]}"
        dom = chromium("--dump-dom", "--virtual-time-budget=2000", url, tmp_path=tmp_path)
        assert dom.returncode == 0, dom.stderr[-2000:]
        assert f"frame {at[t]}</title>" in dom.stdout
        return re.findall(r'<div class="caption" data-t="[^"]*">([^<]*)</div>', dom.stdout)

    assert captions(4.9) == []
    assert captions(5.3) == [
        "  5.25 s  task1 → robot2 by active coordination (from robot1)",
        "  5.00 s  robot1 puts task1 up for rebid",
        "  5.00 s  robot1 stops: risk of task1 rising",
    ]
    assert captions(8.3) == []


def test_labels_are_placed_apart() -> None:
    from desmrta.replay.labels import place, text_box

    # three labels at one point and a fixed one where the first choice would go
    fixed = [text_box(108.0, 81.0, "task1")]
    anchors = [(100.0, 100.0, 5.0)] * 3
    texts = ["robot1 · risk 0.50", "robot2", "human1"]
    offsets = place(anchors, texts, fixed, bounds=(0.0, 0.0, 400.0, 300.0))
    boxes = fixed + [
        text_box(x + dx, y + dy, s)
        for (x, y, _), (dx, dy), s in zip(anchors, offsets, texts, strict=True)
    ]
    for i, a in enumerate(boxes):
        for b in boxes[i + 1 :]:
            assert not (a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]), (a, b)
    # near the map's right edge a label goes to the left
    [(dx, _)] = place([(395.0, 100.0, 5.0)], ["robot1"], bounds=(0.0, 0.0, 400.0, 300.0))
    assert dx < 0


# --- the state rebuilt from a trace ----------------------------------------------------


def synthetic_run(events: list[dict[str, Any]]) -> RunFiles:
    """Two robots in the tiny room, sampled every 0.5 s for 5 s: r1 drives from (1, 1) along
    +x, still from 1.5 s to 2 s, reaching (3.5, 1) at 3 s, then along +y; r2 stands at (9, 5).
    """
    t = np.round(np.arange(0, 5.01, 0.5), 6)
    x = 1.0 + np.minimum(t, 3.0)
    x[(t >= 1.5) & (t <= 2.0)] = 2.5
    x[t > 2.0] -= 0.5
    r1 = np.column_stack([x, 1.0 + np.maximum(t - 3.0, 0.0)])
    r2 = np.tile([9.0, 5.0], (len(t), 1))
    xy = np.stack([r1, r2], axis=1)
    human = np.full((len(t), 1, 2), np.nan)
    human[4:, 0] = [5.0, 3.0]
    record = {"scenario": "synthetic", "strategy": "x", "perception": "conic", "robots": []}
    return RunFiles(Path("."), record, events, t, ["r1", "r2"], xy, ["h1"], human)


def test_goals_waiting_halts_and_task_holders_follow_the_events(tiny_world: World) -> None:
    events = [
        {"t": 0.0, "kind": "plan", "robot": "r1", "tasks": ["a", "b"]},
        {"t": 0.0, "kind": "go", "robot": "r1", "task": "a"},
        {"t": 0.0, "kind": "plan", "robot": "r2", "tasks": ["b"]},
        {"t": 0.75, "kind": "yield", "robot": "r1", "task": "b"},
        {"t": 1.0, "kind": "stop", "robot": "r1", "task": "a"},
        {"t": 1.25, "kind": "resume", "robot": "r1", "task": "a"},
        {"t": 2.5, "kind": "sold", "robot": "r2", "task": "b", "buyer": "r1"},
        {"t": 2.75, "kind": "contract", "robot": "r1", "task": "b", "seller": "r2"},
        {"t": 3.0, "kind": "task_done", "task": "a", "robot": "r1"},
        {"t": 3.0, "kind": "go", "robot": "r1", "task": "b"},
    ]
    scene = Scene(
        world=tiny_world,
        task_ids=["a", "b"],
        task_xy={"a": (3.5, 1.0), "b": (3.5, 5.0)},
        initial_heading_rad=[None, 1.0],
        cone=None,
        sigma_m=0.5,
        robot_radius_m=0.3,
    )
    t = np.array([0.0, 0.5, 1.0, 1.75, 2.6, 2.9, 3.5])
    tl = build_timeline(synthetic_run(events), scene, t)
    assert tl.state[:, 0].tolist() == [MOVING, MOVING, WAITING, HALTED, MOVING, MOVING, MOVING]
    assert tl.state[:, 1].tolist() == [IDLE] * 7
    assert tl.goal[:, 0].tolist() == [0, 0, 0, 0, 0, 0, 1]
    # b: in both plans (contested; a tie in time goes to the lower index), yielded to r2,
    # sold (nobody's until the contract), then r1's
    assert tl.task_owner[:, 1].tolist() == [0, 0, 1, 1, -1, 0, 0]
    assert tl.task_state[:, 1].tolist() == [CONTESTED, CONTESTED] + [OPEN] * 5
    assert tl.task_owner[-1, 0] == 0 and tl.task_state[-1, 0] == DONE
    # the drive to a ends at its arrival (sample 6, t = 3.0); to b, at the end of the trace
    assert tl.ahead_end[0, 0] == 6 and tl.ahead_end[-1, 0] == 10
    assert tl.ahead_end[0, 1] == -1
    # heading: the direction of travel; r2 never moves and keeps its initial heading
    assert tl.heading[0, 0] == pytest.approx(0.0)
    assert tl.heading[-1, 0] == pytest.approx(np.pi / 2)
    assert tl.heading[0, 1] == pytest.approx(1.0)
    assert np.isnan(tl.human_xy[:2, 0]).all() and tl.human_xy[-1, 0].tolist() == [5.0, 3.0]
    assert tl.cone_reach is None


def test_halts_and_headings_come_from_the_trace_when_it_has_them(tiny_world: World) -> None:
    events = [
        {"t": 0.0, "kind": "go", "robot": "r1", "task": "a"},
        {"t": 0.5, "kind": "halt", "robot": "r1", "task": "a"},
        {"t": 1.0, "kind": "halt_end", "robot": "r1", "task": "a"},
    ]
    scene = Scene(tiny_world, ["a"], {"a": (3.5, 1.0)}, [None, 1.0], None, 0.5, 0.3)
    base = synthetic_run(events)
    heading = np.full(base.robot_xy.shape[:2], 0.25)
    heading[:, 1] = np.nan  # r2's samples carry none: inferred (its initial heading)
    run = RunFiles(
        base.folder, base.record, events, base.t, base.robot_ids, base.robot_xy,
        base.human_ids, base.human_xy, heading, [],
    )  # fmt: skip
    tl = build_timeline(run, scene, np.array([0.25, 0.75, 1.75]))
    # halted from halt to halt_end; standing still at 1.75 s is not a halt in such a trace
    assert tl.state[:, 0].tolist() == [MOVING, HALTED, MOVING]
    assert tl.heading[:, 0].tolist() == [0.25] * 3
    assert tl.heading[:, 1].tolist() == [1.0] * 3
    assert tl.tracks == [[], [], []]


def test_cones_are_cut_by_walls(walled_world: World) -> None:
    run = synthetic_run([])
    run.robot_xy[:, 0] = [3.0, 1.0]  # r1 stands 2 m before the wall at x = 5, facing it
    t = np.array([0.0])
    walls = Scene(walled_world, [], {}, [0.0, None], Cone(60.0, 4.0, True), 0.5, 0.3)
    reach = build_timeline(run, walls, t).cone_reach
    assert reach is not None
    assert reach[0, 0].min() == pytest.approx(2.0)
    assert reach[0, 0].max() == pytest.approx(2.0 / np.cos(np.radians(30.0)))
    seethrough = Scene(walled_world, [], {}, [0.0, None], Cone(60.0, 4.0, False), 0.5, 0.3)
    reach = build_timeline(run, seethrough, t).cone_reach
    assert reach is not None and (reach == 4.0).all()


def test_frame_times_end_on_the_window_end() -> None:
    assert frame_times(0.0, 1.0, 0.25).tolist() == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert frame_times(1.0, 1.7, 0.5).tolist() == [1.0, 1.5, 1.7]


# --- finding the world -----------------------------------------------------------------


def test_an_old_record_needs_world_and_then_guesses_tasks_from_spots(
    r1_run: Path, tmp_path: Path
) -> None:
    run = copy_run(r1_run, tmp_path / "old")
    rec = json.loads((run / "run.json").read_text(encoding="utf-8"))
    del rec["scenario_file"], rec["world_path"]
    (run / "run.json").write_text(json.dumps(rec), encoding="utf-8")
    out = tmp_path / "old.html"
    result = invoke("replay", run, "--out", out)
    assert result.exit_code == 2
    assert "pass --world PATH or --scenario FILE" in result.stderr
    assert not out.exists()
    result = invoke("replay", run, "--out", out, "--world", R1.parent, "--to", "1")
    assert result.exit_code == 0, result.output
    assert page_data(out.read_text(encoding="utf-8"))["tasks"] == [
        {"id": "task1", "xy": [3.6, 5.0]}
    ]


# --- bad input -------------------------------------------------------------------------


def assert_refused(result: Result, *needles: str) -> None:
    assert result.exit_code == 2, result.output
    assert result.stdout == ""
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    for needle in needles:
        assert needle in lines[0]
