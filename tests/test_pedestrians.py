"""The ``jupedsim`` human motion model: people who give way, and never overlap (issue 13)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from desmrta.api import prepare
from desmrta.cli.main import cli
from desmrta.people.reactive import ReactiveCrowd
from desmrta.sim.context import build_context
from desmrta.sim.kernel import simulate

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(__file__).parent / "data" / "reactive"
PERSON_RADIUS_M = 0.25  # params.jupedsim.radius_m's default
ROBOT_RADIUS_M = 0.325  # navigation.robot_radius_m's default


def _run(path: Path, seed: int = 0) -> tuple[dict, list[dict], object]:
    scenario, regs = prepare(path, seed=seed)
    ctx = build_context(scenario, regs)
    out = simulate(ctx)
    return dict(out.record), out.trace, ctx


def _poses(trace: list[dict], key: str) -> tuple[np.ndarray, list[str], np.ndarray]:
    poses = [e for e in trace if e["kind"] == "poses"]
    ids = sorted(poses[0][key])
    return (
        np.array([e["t"] for e in poses]),
        ids,
        np.array([[e[key][i] for i in ids] for e in poses]),
    )


def _offset_at_crossing(path: Path) -> float:
    """The walker's sideways distance from its straight line (x = 3) where it passes the
    robot's y, read from the trace."""
    _, trace, _ = _run(path)
    _, _, humans = _poses(trace, "humans")
    _, _, robots = _poses(trace, "robots")
    walker = humans[:, 0]
    k = int(np.argmin(np.abs(walker[:, 1] - robots[:, 0, 1])))
    return float(abs(walker[k, 0] - 3.0))


def test_a_reactive_person_walking_head_on_steps_aside_where_the_scripted_one_does_not():
    assert _offset_at_crossing(DATA / "head-on.toml") >= 0.3
    assert _offset_at_crossing(DATA / "head-on-scripted.toml") < 0.05


def test_a_person_off_their_leg_who_cannot_see_its_end_goes_back_to_where_they_last_did():
    """JuPedSim walks a person straight at their target: one pushed behind a wall would
    walk into it for good (the hospital's standoffs), so they steer back to the last place
    they saw the target from until they see it again."""
    scenario, regs = prepare(DATA / "behind-crate.toml", seed=0)
    crowd = build_context(scenario, regs).crowd.stepper  # type: ignore[attr-defined]
    end = (3.0, 1.0)
    assert crowd._in_sight(np.array([[2.0, 3.0]]), [end]) == [(1.0, 1.0)]  # the start
    assert crowd._in_sight(np.array([[2.0, 1.1]]), [end]) == [end]  # on the leg
    assert crowd._in_sight(np.array([[2.0, 3.0]]), [end]) == [(2.0, 1.1)]
    assert crowd._in_sight(np.array([[3.0, 2.5]]), [end]) == [end]  # off it, in sight
    assert crowd._in_sight(np.array([[2.0, 3.0]]), [end]) == [(3.0, 2.5)]
    assert crowd._in_sight(np.array([[2.0, 3.0]]), [None]) == [None]  # standing
    # a new leg forgets where the last one's end was seen: the way back starts at (3, 1)
    walk = crowd._walks[0]
    walk.legs, walk.j, walk.step = walk.legs + 1, 0, -1
    back = (1.0, 1.0)
    assert crowd._in_sight(np.array([[2.0, 3.0]]), [back]) == [(3.0, 1.0)]  # not (3.0, 2.5)
    assert crowd._in_sight(np.array([[1.5, 3.0]]), [back]) == [back]  # in sight again
    assert crowd._in_sight(np.array([[2.5, 3.0]]), [back]) == [(1.5, 3.0)]


def _clearances(path: Path, seed: int) -> tuple[dict, float, float]:
    record, trace, ctx = _run(path, seed)
    assert isinstance(ctx.crowd, ReactiveCrowd)  # type: ignore[attr-defined]
    _, _, humans = _poses(trace, "humans")
    _, _, robots = _poses(trace, "robots")
    d = np.linalg.norm(humans[:, :, None] - humans[:, None, :], axis=-1)
    iu = np.triu_indices(humans.shape[1], 1)
    people = float(d[:, iu[0], iu[1]].min()) if len(iu[0]) else np.inf
    robot = float(np.linalg.norm(humans[:, :, None] - robots[:, None, :], axis=-1).min())
    return record, people, robot


def _assert_sound(path: Path, seed: int) -> None:
    record, people, robot = _clearances(path, seed)
    assert record["finished"], (seed, record["invariant_details"])
    inv = record["invariants"]
    assert inv["unique_owner"] and inv["no_duplicate_execution"] and inv["no_lost_task"]
    assert not inv["deadlock"] and not inv["livelock"]
    assert people >= 2 * PERSON_RADIUS_M - 0.01, (seed, people)
    assert robot >= PERSON_RADIUS_M + ROBOT_RADIUS_M - 0.01, (seed, robot)


W_2_12_1 = ROOT / "worlds" / "ipol" / "w-2-12-1-reactive.toml"
HOSPITAL = ROOT / "worlds" / "aws-hospital" / "crowd-50-reactive.toml"


@pytest.mark.parametrize("seed", [0, 1])
def test_reactive_w_2_12_1_people_never_overlap_each_other_or_the_robots(seed):
    _assert_sound(W_2_12_1, seed)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(10))
def test_reactive_w_2_12_1_over_ten_seeds(seed):
    _assert_sound(W_2_12_1, seed)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(10))
def test_reactive_hospital_over_ten_seeds(seed):
    """No overlaps, and every run finishes with its invariants holding: no standoff. Seeds
    0, 4, 8 and 9 used to end on the deadlock guard: a person a robot had pushed off their
    leg walked straight at a waypoint they could no longer see, into the wall, beside the
    robot that waited for them (``JuPedSimCrowd._in_sight``)."""
    _assert_sound(HOSPITAL, seed)


def test_the_same_seed_gives_the_same_record():
    a, _, _ = _run(W_2_12_1, 3)
    b, _, _ = _run(W_2_12_1, 3)
    assert a == b


@pytest.mark.parametrize(
    ("name", "field", "fragment"),
    [
        ("bad-unknown-model", "params.jupedsim.model", "unknown value 'helbing'"),
        ("bad-leg-through-wall", "humans[0].route", "expected every leg in the walkable area"),
    ],
)
@pytest.mark.parametrize("command", ["run", "validate"])
def test_bad_jupedsim_input_exits_2_naming_file_and_field(name, field, fragment, command, tmp_path):
    path = DATA / f"{name}.toml"
    out = tmp_path / "out"
    args = [command, str(path)] + (["--json", "--out", str(out)] if command == "run" else [])
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 2, result.output
    assert result.stdout == ""
    assert "Traceback" not in result.stderr
    assert result.stderr.startswith(f"error: {path}: {field}: "), result.stderr
    assert fragment in result.stderr
    assert not out.exists()


def _hospital(seed: int = 0, limit_s: float = 80.0) -> tuple[dict, list[dict], object]:
    scenario, regs = prepare(HOSPITAL, seed=seed, overrides=[f"time_limit_s={limit_s}"])
    ctx = build_context(scenario, regs)
    out = simulate(ctx)
    return dict(out.record), out.trace, ctx


def test_the_hospital_walkable_keeps_every_place_a_body_fits_with_a_fraction_of_the_walls():
    import shapely
    from desmrta_builtins.pedestrians import SIMPLIFY_M

    scenario, regs = prepare(HOSPITAL, seed=0)
    ctx = build_context(scenario, regs)
    walkable = ctx.crowd.stepper.walkable  # type: ignore[attr-defined]
    free = scenario.world.free
    rng = np.random.default_rng(0)
    x0, y0, x1, y1 = walkable.bounds
    points = shapely.points(rng.uniform(x0, x1, 4000), rng.uniform(y0, y1, 4000))
    inside = points[shapely.covers(free, points) & shapely.covers(walkable.buffer(0.5), points)]
    clearance = shapely.distance(free.boundary, inside)
    fits = inside[clearance >= PERSON_RADIUS_M + SIMPLIFY_M + 1e-6]
    assert len(fits) > 1000
    assert shapely.covers(walkable, fits).all()
    part = max(free.geoms, key=lambda g: g.intersection(walkable).area)
    assert len(shapely.get_coordinates(walkable)) < len(shapely.get_coordinates(part)) / 4


def test_the_reactive_hospital_gives_byte_identical_records_and_traces_for_one_seed():
    import json

    a, ta, _ = _hospital(seed=1, limit_s=40.0)
    b, tb, _ = _hospital(seed=1, limit_s=40.0)
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)
    assert json.dumps(ta, sort_keys=True) == json.dumps(tb, sort_keys=True)


def test_the_stand_ins_follow_their_robots_within_a_step_but_where_robots_cross():
    """A stand-in is where its robot is at each knot, up to a command given within the
    step (≤ one step of motion); only two robots driving through each other (``fmm`` does
    not avoid robots) hold their stand-ins back, until they are put back."""
    _, trace, ctx = _hospital(seed=0, limit_s=80.0)
    at, stand_ins = ctx.crowd.robot_stand_ins()  # type: ignore[attr-defined]
    t, _, robots = _poses(trace, "robots")
    true = (
        np.stack([np.interp(at, t, robots[:, :, 0].T[i]) for i in range(robots.shape[1])]),
        np.stack([np.interp(at, t, robots[:, :, 1].T[i]) for i in range(robots.shape[1])]),
    )
    error = np.hypot(stand_ins[..., 0] - true[0], stand_ins[..., 1] - true[1])
    step_m = 0.5 * ctx.crowd.dt_s  # type: ignore[attr-defined]
    apart = np.hypot(true[0][:, None] - true[0][None], true[1][:, None] - true[1][None])
    apart[np.arange(len(apart)), np.arange(len(apart))] = np.inf
    crossing = apart.min(axis=1) < 2 * (ROBOT_RADIUS_M + step_m)  # two stand-ins touch
    assert np.median(error) < 1e-3
    assert (error[~crossing] > step_m + 1e-6).mean() < 0.02
    assert ctx.crowd.stepper.refused == 0  # type: ignore[attr-defined]
