"""The ``fmm-dwa`` navigation model: free space, goals reached, people passed or waited for."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely
from desmrta_builtins.dwa import DWAParams

from desmrta import LocalView, NavigationSpec, default_registries
from desmrta.api import prepare, run_scenario
from desmrta.people.tracking import make_tracker
from desmrta.spec.model import TrackingSpec
from desmrta.testing.tiny import map_text

ROOT = Path(__file__).resolve().parent.parent
IPOL = ROOT / "worlds" / "ipol"
HOSPITAL = ROOT / "worlds" / "aws-hospital"
ROBOT_R = 0.325
PERSON_R = 0.25
#: the done-when clearance: robot radius + person radius + 0.2 m between centres
PASS_CLEARANCE_M = ROBOT_R + PERSON_R + 0.2


def _poses(trace: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [e for e in trace if e["kind"] == "poses"]


def _closest_person(trace: list[dict[str, Any]]) -> float:
    best = math.inf
    for e in _poses(trace):
        for xy in e["robots"].values():
            for h in e["humans"].values():
                best = min(best, math.dist(xy, h))
    return best


def _drive(nav: Any, goal: str, start: tuple[float, float], limit_s: float) -> np.ndarray:
    """The DWA's own loop, without the kernel: hold each command one period, no people."""
    period = 0.1
    xy = np.array(start, dtype=float)
    vel = np.zeros(2)
    tracker = make_tracker(TrackingSpec())
    none = np.zeros((0, 2))
    out = [xy.copy()]
    t = 0.0
    path = nav.path(goal, start)
    while t < limit_s:
        # the rest of the global path from the nearest waypoint on (as the robot projects)
        i = int(np.argmin(np.hypot(*(path - xy).T)))
        rest = np.vstack([xy[None], path[i + 1 :]]) if i + 1 < len(path) else xy[None]
        view = LocalView(t, "r", xy, vel, 0.5, goal, rest, none, none, tracker, period)
        cmd = nav.command(view)
        if cmd is None:
            return np.array(out)
        vel = np.array(cmd)
        xy = xy + vel * period
        out.append(xy.copy())
        t += period
    raise AssertionError(f"no arrival at {goal} from {start} within {limit_s} s")


def _sweep(world_dir: Path, n_pairs: int, seed: int) -> int:
    """Drive ``n_pairs`` random start/goal pairs of navigable cells of a shipped map: every
    goal the empty-map FMM reaches, the DWA reaches too, and its centre never comes closer
    to a wall than its radius. Returns how many pairs were driven."""
    regs = default_registries()
    scenario_file = next(iter(sorted(world_dir.glob("*.toml"))))
    if world_dir == HOSPITAL:
        scenario_file = world_dir / "delivery.toml"
    scenario, _ = prepare(scenario_file)
    world = scenario.world
    spec = NavigationSpec()
    rng = np.random.default_rng(seed)
    fmm = regs.navigation.get("fmm").build(None, world, {}, spec)
    grid = fmm.grid
    rows, cols = np.nonzero(grid.navigable)
    cells = rng.choice(len(rows), size=2 * n_pairs, replace=False)
    pts = [
        (
            grid.origin[0] + (cols[k] + 0.5) * grid.resolution_m,
            grid.origin[1] + (rows[k] + 0.5) * grid.resolution_m,
        )
        for k in cells
    ]
    goals = {f"g{i}": pts[i] for i in range(0, len(pts), 2)}
    dwa = regs.navigation.get("fmm-dwa").build(None, world, goals, spec)
    fmm = regs.navigation.get("fmm").build(None, world, goals, spec)
    reached = 0
    for i in range(0, len(pts), 2):
        goal, start = f"g{i}", pts[i + 1]
        d = fmm.distance(goal, start)
        if not math.isfinite(d):
            continue
        track = _drive(dwa, goal, start, limit_s=4.0 * d / 0.5 + 20.0)
        to_wall = shapely.distance(world.obstacles, shapely.points(track))
        assert to_wall.min() >= ROBOT_R, f"{goal} from {start}: {to_wall.min():.3f} m to a wall"
        assert shapely.contains_xy(world.free, track[:, 0], track[:, 1]).all()
        assert math.dist(track[-1], goals[goal]) <= 0.4
        reached += 1
    return reached


@pytest.mark.parametrize("world_dir", [IPOL, HOSPITAL], ids=["ipol", "hospital"])
def test_dwa_stays_in_free_space_and_reaches_what_fmm_reaches(world_dir: Path) -> None:
    """A small sweep (6 pairs per map) for the default suite; 30 in the slow one."""
    assert _sweep(world_dir, n_pairs=6, seed=13) >= 3  # the sweep must test something


@pytest.mark.slow
@pytest.mark.parametrize("world_dir", [IPOL, HOSPITAL], ids=["ipol", "hospital"])
def test_dwa_free_space_sweep_thirty_pairs(world_dir: Path) -> None:
    assert _sweep(world_dir, n_pairs=30, seed=2019) >= 20


def test_person_standing_mid_corridor_is_passed() -> None:
    """S-blocked: the robot goes round her, keeping 0.775 m between centres (two seeds per
    strategy here; ten each in the slow test)."""
    for strategy in ("non-adaptive", "arbr"):
        for seed in (0, 1):
            out = run_scenario(
                IPOL / "s-blocked.toml",
                strategy=strategy,
                seed=seed,
                overrides=["trace.pose_step_s=0.05"],
            )
            rec = out.record
            assert rec["finished"], (strategy, seed)
            assert not rec["invariants"]["deadlock"]
            assert _closest_person(out.trace) >= PASS_CLEARANCE_M - 0.005, (strategy, seed)


def test_fmm_halts_for_good_where_dwa_passes() -> None:
    """The comparison the scenario exists for: the halt-only rule deadlocks there."""
    out = run_scenario(
        IPOL / "s-blocked.toml",
        seed=0,
        overrides=['navigation.model="fmm"', "invariants.deadlock_window_s=20"],
    )
    assert out.record["invariants"]["deadlock"]


@pytest.mark.slow
@pytest.mark.parametrize("strategy", ["non-adaptive", "arbr"])
def test_person_standing_mid_corridor_is_passed_ten_seeds(strategy: str) -> None:
    for seed in range(10):
        out = run_scenario(
            IPOL / "s-blocked.toml",
            strategy=strategy,
            seed=seed,
            overrides=["trace.pose_step_s=0.05"],
        )
        assert out.record["finished"], seed
        assert _closest_person(out.trace) >= PASS_CLEARANCE_M - 0.005, seed


NARROW = """
name = "narrow"
world = "."
strategy = "greedy"
perception = "global"
time_limit_s = 120.0
seed = 0

[navigation]
model = "fmm-dwa"

[invariants]
deadlock_window_s = 15.0

[trace]
pose_step_s = 0.05

[[robots]]
id = "robot1"
start = "dock_a"

[[tasks]]
id = "task3"
location = "task3"

[[humans]]
id = "blocker"
dynamics = "S"
route = [[4.0, 4.1]]
"""


def test_too_narrow_to_pass_the_robot_waits_and_the_run_says_so(tmp_path: Path) -> None:
    """A person standing in the tiny world's 1.8 m gap leaves no way through (0.9 m each
    side; the robot needs 0.375 from the wall and 0.775 from her): the robot waits in front
    of her, never touching her, never creeping back and forth, and the run ends as a
    reported deadlock naming the halted robot and its goal."""
    (tmp_path / "map.geojson").write_text(map_text(), encoding="utf-8")
    path = tmp_path / "narrow.toml"
    path.write_text(NARROW, encoding="utf-8")
    out = run_scenario(path)
    rec = out.record
    inv = rec["invariants"]
    assert not rec["finished"]
    assert inv["deadlock"] and not inv["livelock"]
    (robot,) = rec["invariant_details"]["deadlock"]["robots"]
    assert robot["halted"] and robot["goal"] == "task3"
    assert _closest_person(out.trace) >= PASS_CLEARANCE_M - 0.005
    end = out.trace[-1]["t"]
    last = np.array([e["robots"]["robot1"] for e in _poses(out.trace) if e["t"] > end - 10.0])
    assert np.ptp(last, axis=0).max() < 0.01


def _corridor_view(
    person_vx: float, gap_m: float | None, robot_vx: float = 0.5
) -> tuple[Any, LocalView]:
    """A robot driving east at ``robot_vx`` [m/s] along the IPOL main corridor (y = 7.5)
    towards (37, 7.5), and a person ``gap_m`` ahead on its line (behind if negative, nobody
    if None) whose track (seen for 1 s, 10 Hz, noise-free) walks at ``person_vx`` [m/s]."""
    scenario, _ = prepare(IPOL / "s-blocked.toml")
    spec = NavigationSpec()
    dwa = (
        default_registries()
        .navigation.get("fmm-dwa")
        .build(None, scenario.world, {"end": (37.0, 7.5)}, spec)
    )
    xy = np.array([20.0, 7.5])
    now = 1.0
    tracker = make_tracker(TrackingSpec())
    person = np.zeros((0, 2))
    if gap_m is not None:
        for k in range(11):
            t = now - 1.0 + 0.1 * k
            tracker.update(t, ["p"], np.array([[xy[0] + gap_m + person_vx * (t - now), 7.5]]))
        person = np.array([[xy[0] + gap_m, 7.5]])
    path = dwa.path("end", (float(xy[0]), float(xy[1])))
    view = LocalView(
        now,
        "r",
        xy,
        np.array([robot_vx, 0.0]),
        0.5,
        "end",
        path,
        person,
        np.zeros((0, 2)),
        tracker,
        0.1,
    )
    return dwa, view


def test_dwa_brakes_for_a_person_walking_at_it_but_not_for_one_walking_ahead() -> None:
    """1.4 m ahead, a person standing or walking away leaves room to drive on; one walking
    at the robot at 1 m/s would be within the clearance before a robot still driving could
    stop (0.6 s: 0.175 m for the robot, 0.6 m for her), so it brakes (a DWA that held
    laser returns still drove on at full speed)."""
    for vx in (0.0, 0.5):
        dwa, view = _corridor_view(vx, 1.4)
        vx_cmd, _ = dwa.command(view)
        assert vx_cmd >= 0.45, (vx, vx_cmd)
    dwa, view = _corridor_view(-1.0, 1.4)
    vx_cmd, vy_cmd = dwa.command(view)
    assert math.hypot(vx_cmd, vy_cmd) < 0.45


@pytest.mark.parametrize(
    ("robot_vx", "gap_m", "person_vx", "sets_off"),
    [
        # a walking person predicted within the clearance of every rollout: stay at rest
        # (passive safety alone let these set off: braking from 0.1 m/s takes 0.1 s)
        (0.0, -2.0, 1.0, False),  # from behind, 0.5 m short of the robot in 1.5 s
        (0.0, 2.0, -1.0, False),  # head-on
        (0.05, -2.0, 1.0, False),  # creeping
        (0.1, 2.0, -1.0, False),
        # nobody, or nobody walking into any rollout: set off
        (0.0, None, 0.0, True),
        (0.0, 2.0, 0.0, True),  # standing 2 m ahead
        (0.0, 1.2, 0.5, True),  # walking away ahead
        (0.05, -3.0, -1.0, True),  # walking away behind
    ],
)
def test_dwa_robot_at_rest_sets_off_only_clear_of_walking_people(
    robot_vx: float, gap_m: float | None, person_vx: float, sets_off: bool
) -> None:
    """A robot at rest or creeping (≤ ``set_off_speed_mps``) moves only on a rollout that
    keeps the clearance from every walking person's predicted positions over the horizon;
    otherwise the command is zero, so a person who walks up meets a robot at rest."""
    dwa, view = _corridor_view(person_vx, gap_m, robot_vx=robot_vx)
    vx_cmd, vy_cmd = dwa.command(view)
    if sets_off:
        assert vx_cmd > 0.05, (vx_cmd, vy_cmd)
    else:
        assert (vx_cmd, vy_cmd) == (0.0, 0.0)


def test_dwa_robot_stopped_off_the_inflated_grid_sets_off() -> None:
    """A robot at rest in a cell just off the inflated grid (W-2-12-1, next to a doorway;
    a study run stood there for 60 s with nobody within laser range) drives back onto it
    towards its goal: progress is measured from the nearest navigable cell's distance."""
    scenario, _ = prepare(IPOL / "w-2-12-1.toml")
    spec = NavigationSpec()
    dwa = (
        default_registries()
        .navigation.get("fmm-dwa")
        .build(None, scenario.world, dict(scenario.task_xy), spec)
    )
    xy = np.array([20.905, 6.5482])
    row, col = dwa.grid.cell_of(xy[None])
    assert not dwa.grid.navigable[row[0], col[0]]
    v = np.zeros(2)
    d0 = dwa.distance("task1", (float(xy[0]), float(xy[1])))
    for _ in range(20):
        path = dwa.path("task1", (float(xy[0]), float(xy[1])))
        view = LocalView(
            60.0,
            "r",
            xy,
            v,
            0.5,
            "task1",
            path,
            np.zeros((0, 2)),
            np.zeros((0, 2)),
            make_tracker(TrackingSpec()),
            0.1,
        )
        v = np.array(dwa.command(view))
        xy = xy + 0.1 * v
    assert dwa.distance("task1", (float(xy[0]), float(xy[1]))) < d0 - 0.3


def _untracked_walker(scan_velocity: bool, dt_s: float) -> tuple[Any, LocalView, LocalView]:
    """Two ticks ``dt_s`` apart of a robot driving east at 0.5 m/s along the IPOL main
    corridor, and a person its tracker does not know (out of the camera) walking at it at
    1 m/s, 1.4 m ahead at the second tick: the lasers see her, nothing tracks her."""
    scenario, _ = prepare(IPOL / "s-blocked.toml")
    params = DWAParams(scan_velocity=scan_velocity)
    dwa = (
        default_registries()
        .navigation.get("fmm-dwa")
        .build(params, scenario.world, {"end": (37.0, 7.5)}, NavigationSpec())
    )
    tracker = make_tracker(TrackingSpec())
    views = []
    for now, gap in ((1.0 - dt_s, 1.4 + dt_s * 1.5), (1.0, 1.4)):
        xy = np.array([20.0 + 0.5 * (now - 1.0), 7.5])
        path = dwa.path("end", (float(xy[0]), float(xy[1])))
        person = np.array([[xy[0] + gap, 7.5]])
        vel = np.array([0.5, 0.0])
        none = np.zeros((0, 2))
        views.append(LocalView(now, "r", xy, vel, 0.5, "end", path, person, none, tracker, 0.1))
    return dwa, views[0], views[1]


def test_scan_velocity_predicts_an_untracked_walker_from_the_previous_scan() -> None:
    """With ``scan_velocity`` a return no track explains moves at its velocity between
    two scans one period apart (so the robot brakes for her); without it, or from a scan
    older than 1.5 periods, it stands (and the robot drives on)."""
    for scan, dt_s, moves in ((True, 0.1, True), (False, 0.1, False), (True, 0.3, False)):
        dwa, first, second = _untracked_walker(scan, dt_s)
        dwa.command(first)
        after_first = dict(dwa._scans)
        _, _, drift = dwa._laser(second, None)
        dwa._scans = after_first  # the command below sees the same previous scan
        if moves:
            np.testing.assert_allclose(drift, [[-1.0, 0.0]], atol=1e-9)
        else:
            assert not drift.any()
        vx_cmd, vy_cmd = dwa.command(second)
        assert (math.hypot(vx_cmd, vy_cmd) < 0.45) == moves, (scan, dt_s, vx_cmd)


def _corridor_dwa(params: DWAParams) -> Any:
    scenario, _ = prepare(IPOL / "s-blocked.toml")
    return (
        default_registries()
        .navigation.get("fmm-dwa")
        .build(params, scenario.world, {"end": (37.0, 7.5)}, NavigationSpec())
    )


@pytest.mark.parametrize(
    ("min_speed", "robot_vx", "floor"),
    [
        (0.0, 0.0, 0.0),  # off: the whole window
        (0.1, 0.0, 0.1),  # from rest: standing, or at least 0.1 m/s
        (0.1, 0.3, 0.1),  # driving: the window lies above the floor anyway
        (0.3, 0.0, 0.1),  # above what one period reaches from rest: the window's edge
        (0.3, 0.05, 0.1),
        (0.1, 0.15, 0.1),  # braking hard from 0.15 m/s is a creep of 0.05: candidate 0 stays
    ],
)
def test_dwa_min_speed_samples_no_creep(min_speed: float, robot_vx: float, floor: float) -> None:
    """With ``min_speed_mps`` no candidate is slower than the floor but standing and the
    hardest braking (candidate 0); the floor never exceeds what the window reaches from
    rest in one period along an axis, so a standing robot can always set off."""
    dwa = _corridor_dwa(DWAParams(min_speed_mps=min_speed))
    xy = np.array([20.0, 7.5])
    path = dwa.path("end", (20.0, 7.5))
    none = np.zeros((0, 2))
    tracker = make_tracker(TrackingSpec())
    view = LocalView(
        1.0, "r", xy, np.array([robot_vx, 0.0]), 0.5, "end", path, none, none, tracker, 0.1
    )
    vel = dwa._candidates(view, 0.5)
    # candidate 0 is the hardest braking the window allows, whatever its speed
    np.testing.assert_allclose(vel[0], [max(robot_vx - 0.1, 0.0), 0.0], atol=1e-12)
    speed = np.hypot(vel[1:, 0], vel[1:, 1])
    assert ((speed < 1e-3) | (speed >= floor - 1e-9)).all()
    # near the goal the floor is never above the speed the robot may still drive
    near = dwa._candidates(view, 0.06)
    slow = np.hypot(near[1:, 0], near[1:, 1])
    assert (slow <= 0.06 + 1e-9).all() and (slow >= 0.06 - 1e-9).any()
    if floor > 0:
        # without the floor the window holds creeps, unless the robot is driving fast
        full = _corridor_dwa(DWAParams(min_speed_mps=0.0))._candidates(view, 0.5)
        slow = np.hypot(full[1:, 0], full[1:, 1])
        assert ((slow > 1e-3) & (slow < floor - 1e-9)).any() == (robot_vx < 0.2)
    if robot_vx == 0.0:
        vx_cmd, vy_cmd = dwa.command(view)
        assert math.hypot(vx_cmd, vy_cmd) >= min(floor, 0.1) - 1e-9 and vx_cmd > 0
