"""Prediction check: ADE/FDE of the tracker's prediction, its windows, and the CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from desmrta.cli.main import cli
from desmrta.interfaces import Trajectory
from desmrta.people.prediction import evaluate, sampling_step, windows
from desmrta.people.recorded import export_csv, read_eth_ucy
from desmrta.spec.model import TrackingSpec

EXCERPT = Path(__file__).resolve().parent / "data" / "eth-ucy" / "eth-excerpt.txt"
STEP = 0.4


def _walker(xy: np.ndarray, pid: str = "p", t0: float = 0.0) -> Trajectory:
    t = t0 + STEP * np.arange(len(xy))
    return Trajectory(pid, t, xy, t_enter=float(t[0]), t_exit=float(t[-1]))


def _straight(n: int, speed: float = 1.3, heading: float = 0.5) -> np.ndarray:
    s = speed * STEP * np.arange(n)
    return np.column_stack([s * np.cos(heading), s * np.sin(heading)])


def test_a_noise_free_constant_velocity_walker_is_predicted_exactly() -> None:
    result = evaluate([_walker(_straight(40))])
    assert result.windows == 40 - 19
    assert result.tracker.ade_m < 0.01 and result.tracker.fde_m < 0.02
    assert result.last_velocity.ade_m == pytest.approx(0.0, abs=1e-9)


def test_a_noisy_walker_scores_about_the_noise_level(rng: np.random.Generator) -> None:
    sigma = 0.05
    headings = np.linspace(0, 3, 20)
    tracks = [
        _walker(_straight(60, heading=h) + rng.normal(0, sigma, (60, 2)), f"p{k}")
        for k, h in enumerate(headings)
    ]
    # a filter that trusts the constant velocity: the error of the noisy truth itself
    # (σ√(π/2) ≈ 0.063 m) plus a little, within 3σ
    steady = evaluate(tracks, tracking=TrackingSpec(process_noise=1e-4))
    assert sigma < steady.tracker.ade_m < 3 * sigma
    # the scenario default (q = 0.1) lets speed wander, so it leans on recent samples and
    # scores worse here, yet smooths what the raw last displacement does not
    default = evaluate(tracks)
    assert steady.tracker.ade_m < default.tracker.ade_m < default.last_velocity.ade_m


def test_a_turning_walker_scores_far_worse() -> None:
    radius, speed = 3.0, 1.2
    a = speed * STEP * np.arange(60) / radius
    turning = evaluate([_walker(radius * np.column_stack([np.cos(a), np.sin(a)]))])
    straight = evaluate([_walker(_straight(60, speed=speed))])
    assert turning.tracker.ade_m > 0.5
    assert turning.tracker.fde_m > 2 * turning.tracker.ade_m
    assert turning.tracker.ade_m > 50 * max(straight.tracker.ade_m, 1e-3)


def test_windows_slide_by_one_and_skip_gaps() -> None:
    xy = _straight(30)
    t = STEP * np.arange(30)
    t[15:] += STEP  # one missing sample between 14 and 15
    gappy = Trajectory("g", t, xy)
    got, owner = windows([gappy, _walker(_straight(25), "q")], 20, STEP)
    # gappy: no run of 20 regular samples on either side (15 and 15); q: 25 - 19 windows
    assert len(got) == 6 and owner == [1] * 6
    np.testing.assert_array_equal(got[0], _straight(25)[:20])
    assert sampling_step([gappy]) == pytest.approx(STEP)


def test_the_tracker_is_the_scenario_tracker() -> None:
    tracks = [_walker(_straight(30))]
    noisy_prior = evaluate(tracks, tracking=TrackingSpec(process_noise=5.0))
    assert noisy_prior.tracking.process_noise == 5.0
    assert evaluate(tracks).tracking == TrackingSpec()


def test_cli_on_the_real_excerpt() -> None:
    runner = CliRunner()
    text = runner.invoke(
        cli, ["tracking", "evaluate", str(EXCERPT), "--observe", "8", "--predict", "12"]
    )
    assert text.exit_code == 0, text.output
    assert "windows of 8 observed + 12 predicted steps 0.4 s apart" in text.output
    assert "tracker (CV Kalman filter)" in text.output
    out = runner.invoke(cli, ["tracking", "evaluate", str(EXCERPT), "--json"])
    data = json.loads(out.output)
    assert data["format"] == "eth-ucy" and data["step_s"] == pytest.approx(0.4)
    assert data["people"] == 38 and data["windows"] > 0
    assert 0.1 < data["tracker"]["ade_m"] < data["tracker"]["fde_m"] < 5.0
    assert data["tracking"] == {
        "lost_timeout_s": 3.0,
        "noise_m": 0.05,
        "process_noise": 0.1,
        "initial_speed_std_mps": 1.0,
        "motion_confidence": 0.99,
        "fuse_shared": "on_arrival",
        "backend": "batched",
    }
    assert data["step_inferred"] is True and data["frame_step"] == 10 and data["fps"] == 25
    assert data["warnings"] == [] and 0.5 < data["median_speed_mps"] < 3.0
    assert out.stderr == ""  # real pedestrians in metres: nothing to warn about
    assert (
        "sampling step 0.4 s, inferred from the data (the most common time between a "
        "person's samples: every 10 frame ids at --fps 25)" in text.stdout
    )


def test_cli_csv_gives_the_same_numbers(tmp_path: Path) -> None:
    csv = tmp_path / "eth.csv"
    export_csv(read_eth_ucy(EXCERPT), csv)
    runner = CliRunner()
    a = json.loads(runner.invoke(cli, ["tracking", "evaluate", str(EXCERPT), "--json"]).output)
    b = json.loads(runner.invoke(cli, ["tracking", "evaluate", str(csv), "--json"]).output)
    assert b["format"] == "csv"
    assert (a["windows"], a["tracker"], a["last_velocity"]) == (
        b["windows"],
        b["tracker"],
        b["last_velocity"],
    )


def test_cli_fps_changes_the_step_and_bad_counts_exit_2() -> None:
    runner = CliRunner()
    out = runner.invoke(cli, ["tracking", "evaluate", str(EXCERPT), "--fps", "50", "--json"])
    assert json.loads(out.stdout)["step_s"] == pytest.approx(0.2)
    # twice the frame rate, twice the speeds: 4.6 m/s, which the warning catches
    assert "median speed between samples is 4.6 m/s, implausible" in out.stderr
    bad = runner.invoke(cli, ["tracking", "evaluate", str(EXCERPT), "--observe", "1"])
    assert bad.exit_code == 2 and "--observe ≥ 2" in bad.output
    long = runner.invoke(cli, ["tracking", "evaluate", str(EXCERPT), "--observe", "200"])
    assert long.exit_code == 2 and "found nobody" in long.output
    missing = runner.invoke(cli, ["tracking", "evaluate", "no-such.txt"])
    assert missing.exit_code == 2 and "no-such.txt: file not found" in missing.output


def test_cli_as_a_real_process() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "desmrta", "tracking", "evaluate", str(EXCERPT), "--json"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["windows"] > 0


def _scaled(tmp_path: Path, factor: float) -> Path:
    """The excerpt with positions multiplied by ``factor`` (pixels: 40 px a metre)."""
    out = tmp_path / f"scaled-{factor:g}.txt"
    lines = []
    for line in EXCERPT.read_text().splitlines():
        frame, pid, x, y = line.split()
        lines.append(f"{frame}\t{pid}\t{float(x) * factor}\t{float(y) * factor}")
    out.write_text("\n".join(lines) + "\n")
    return out


def test_a_file_in_pixels_is_scored_with_a_warning(tmp_path: Path) -> None:
    px = _scaled(tmp_path, 40.0)
    runner = CliRunner()
    text = runner.invoke(cli, ["tracking", "evaluate", str(px)])
    assert text.exit_code == 0, text.output
    warning = (
        f"warning: {px}: the people's median speed between samples is 92 m/s, implausible for "
        "walking people (0.5–2 m/s, running from 3): are the positions in metres (not "
        "pixels) and the sampling step right (--fps)? The errors below are in the file's units\n"
    )
    assert text.stderr == warning
    assert "every 10 frame ids at --fps 25" in text.stdout
    out = runner.invoke(cli, ["tracking", "evaluate", str(px), "--json"])
    assert out.exit_code == 0 and out.stderr == warning
    data = json.loads(out.stdout)  # still exactly one object on stdout
    assert data["warnings"] == [warning.split(": ", 2)[2].rstrip("\n")]
    assert data["median_speed_mps"] == pytest.approx(92.0, abs=0.1)
    # the same walks in metres: 40 times smaller errors, no warning
    metres = json.loads(runner.invoke(cli, ["tracking", "evaluate", str(EXCERPT), "--json"]).stdout)
    assert data["tracker"]["ade_m"] == pytest.approx(40 * metres["tracker"]["ade_m"])


def test_people_who_hardly_move_get_a_warning_too(tmp_path: Path) -> None:
    km = _scaled(tmp_path, 0.001)
    result = CliRunner().invoke(cli, ["tracking", "evaluate", str(km)])
    assert result.exit_code == 0, result.output
    assert "median speed between samples is 0.0023 m/s: nobody walks" in result.stderr


def test_a_given_step_is_not_inferred() -> None:
    walker = [_walker(_straight(30))]
    assert evaluate(walker).step_inferred is True
    given = evaluate(walker, step_s=STEP)
    assert given.step_inferred is False and given.warnings == ()
    assert given.median_speed_mps == pytest.approx(1.3)
