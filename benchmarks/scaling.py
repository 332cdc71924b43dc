"""Scaling of desmrta with team size, crowd size and task count, one factor at a time.

    python benchmarks/scaling.py [--world worlds/aws-hospital] [--quick] [--limit S]
                                 [--json FILE] [--big] [--fleet FILE --fleet-limit S]
                                 [--set KEY=VALUE ...]

Scenarios are generated on the fly in a real world (the AWS RoboMaker hospital by
default): robots and tasks at random navigable places, people walking back and forth
along random routes of the world's navigation graph (so nobody stands on a path for good).
Everything is drawn from a fixed seed. The runs use the settings the fleet scenarios use
(``worlds/aws-hospital/fleet-*.toml``: the compiled risk, a tick's shared detections fused
in one update) and the defaults otherwise (waypoints at the grid's 0.05 m, ``fmm``
navigation); ``--set`` overrides a field in every run. Reported: CPU time per simulated
second (caches warm), the same as a ratio to the fixed reference workload
(``benchmarks/reference.py``) timed in the same run, and the exponent of a power-law fit
per factor over issue 15's ranges (robots 2 → 32, people 12 → 200, tasks 5 → 64). The
machine's speed drifts by 2× within minutes: with ``--repeat N`` each point is the least
CPU time of N runs, the repeats going round the sweep's points.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
BASE = {"robots": 2, "people": 12, "tasks": 5}
SWEEPS = {
    "people": [1, 12, 50, 100, 200],
    "robots": [2, 4, 10, 20, 32],
    "tasks": [1, 5, 20, 64],
}
#: issue 15's ranges for the fitted exponents, and its bound on each
FIT_RANGE = {"people": (12, 200), "robots": (2, 32), "tasks": (5, 64)}
TARGET = {"people": 0.5, "robots": 1.0, "tasks": 0.5}


def places(world_dir: Path, n: int, rng: np.random.Generator) -> list[tuple[float, float]]:
    """``n`` random points where a robot fits, all in the largest connected free region."""
    from scipy import ndimage

    from desmrta.maps.grid import rasterise
    from desmrta.plugins import default_registries
    from desmrta.scenario.load import load_world

    world = load_world(world_dir, default_registries(), file=None, field="--world")
    grid = rasterise(world, 0.05, 0.375)
    ok = grid.spare_m >= 0.15
    labels, count = ndimage.label(grid.navigable)
    sizes = ndimage.sum(grid.navigable, labels, range(1, count + 1))
    main = labels == (int(np.argmax(sizes)) + 1)
    rows, cols = np.nonzero(ok & main)
    pick = rng.choice(len(rows), size=n, replace=False)
    res = grid.resolution_m
    return [
        (
            round(grid.origin[0] + (cols[k] + 0.5) * res, 3),
            round(grid.origin[1] + (rows[k] + 0.5) * res, 3),
        )
        for k in pick
    ]


def scenario(
    world_dir: Path, robots: int, people: int, tasks: int, limit_s: float, seed: int
) -> str:
    rng = np.random.default_rng(seed)
    pts = places(world_dir, robots + tasks, rng)
    lines = [
        f'name = "scale r{robots} h{people} t{tasks}"',
        f'world = "{world_dir.resolve()}"',
        'strategy = "arbr"',
        'perception = "conic"',
        f"time_limit_s = {limit_s}",
        "[invariants]",
        "deadlock_window_s = 1e6",  # a scaling run measures time; it must not stop early
        # the fleet scenarios' settings (worlds/aws-hospital/fleet-*.toml)
        "[market]",
        'risk_backend = "numba"',
        "[tracking]",
        'fuse_shared = "per_tick"',
    ]
    for i in range(robots):
        lines += ["[[robots]]", f'id = "robot{i + 1}"', f"start = [{pts[i][0]}, {pts[i][1]}]"]
    for j in range(tasks):
        x, y = pts[robots + j]
        lines += ["[[tasks]]", f'id = "task{j + 1}"', f"location = [{x}, {y}]"]
    for h in range(people):
        lines += [
            "[[humans]]",
            f'id = "human{h + 1}"',
            'dynamics = "A"',
            'routing = "graph"',
            "route = []",
            "random_stops = 3",
            "speed_mps = [0.6, 1.3]",
        ]
    return "\n".join(lines) + "\n"


def _timed(path: Path, warm_s: float, overrides: list[str]) -> tuple[dict[str, Any], Any]:
    """One run of ``path`` (seed 1) after a ``warm_s`` warm-up run that fills the fields and
    caches: its simulated, wall and CPU seconds, and its record."""
    from desmrta.api import run_scenario

    run_scenario(path, seed=1, overrides=[*overrides, f"time_limit_s={warm_s}"])
    t0, c0 = time.perf_counter(), time.process_time()
    o = run_scenario(path, seed=1, overrides=overrides)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    sim = float(o.record["sim_time_s"])
    return {
        "sim_s": sim,
        "wall_s": wall,
        "cpu_s": cpu,
        "wall_per_sim_s": wall / sim,
        "cpu_per_sim_s": cpu / sim,
        "tasks_done": sum(t["done"] for t in o.record["tasks"]),
    }, o.record


def measure(
    world_dir: Path,
    robots: int,
    people: int,
    tasks: int,
    limit_s: float,
    overrides: Sequence[str] = (),
) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "scale.toml"
        path.write_text(
            scenario(world_dir, robots, people, tasks, limit_s, seed=7), encoding="utf-8"
        )
        timed, _ = _timed(path, 5.0, list(overrides))
    return {"robots": robots, "people": people, "tasks": tasks, **timed}


def measure_file(path: Path, limit_s: float, overrides: Sequence[str] = ()) -> dict[str, Any]:
    """A shipped scenario (e.g. ``fleet-32.toml``) for ``limit_s`` simulated seconds."""
    timed, record = _timed(path, 2.0, [*overrides, f"time_limit_s={limit_s}"])
    return {"scenario": str(path), **timed, "tasks": len(record["tasks"])}


def _check_overrides(world_dir: Path, fleet: Path | None, overrides: Sequence[str]) -> str | None:
    """What is wrong with ``--set`` (or the ``--fleet`` file), before any run: a base sweep
    scenario and the fleet file loaded with the overrides, as a run would load them."""
    from desmrta.api import default_session
    from desmrta.errors import UserError

    try:
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "sweep-scenario.toml"
            path.write_text(
                scenario(world_dir, BASE["robots"], BASE["people"], BASE["tasks"], 1.0, seed=7),
                encoding="utf-8",
            )
            default_session().load(path, overrides=overrides)
        if fleet is not None:
            default_session().load(fleet, overrides=overrides)
    except UserError as e:
        return str(e)
    return None


def exponent(xs: list[float], ys: list[float]) -> float:
    lx, ly = np.log(xs), np.log(ys)
    return float(np.polyfit(lx, ly, 1)[0])


def main(argv: list[str] | None = None) -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from reference import reference_s

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", type=Path, default=ROOT / "worlds" / "aws-hospital")
    ap.add_argument("--quick", action="store_true", help="30 simulated s per run")
    ap.add_argument("--limit", type=float, help="simulated seconds per run (default 120)")
    ap.add_argument("--only", choices=sorted(SWEEPS), action="append", help="sweep(s) to run")
    ap.add_argument("--no-sweeps", action="store_true", help="only --big / --fleet")
    ap.add_argument("--repeat", type=int, default=1, help="runs per point, the least kept")
    ap.add_argument("--json", type=Path)
    ap.add_argument(
        "--big", action="store_true", help="also 32 robots, 200 people, 64 tasks, 600 s"
    )
    ap.add_argument("--fleet", type=Path, help="also run this scenario file (fleet-32.toml)")
    ap.add_argument("--fleet-limit", type=float, default=600.0, help="its simulated seconds")
    ap.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario field in every run, as desmrta run --set "
        "(e.g. tracking.backend=compiled, to measure the compiled tracker)",
    )
    args = ap.parse_args(argv)
    limit = args.limit or (30.0 if args.quick else 120.0)
    problem = _check_overrides(args.world, args.fleet, args.overrides)
    if problem is not None:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    ref = reference_s()
    out: dict[str, Any] = {
        "world": str(args.world),
        "limit_s": limit,
        "reference_s": ref,
        "overrides": args.overrides,
        "sweeps": {},
    }
    print(f"reference workload: {ref * 1e3:.1f} ms", flush=True)
    for factor, values in SWEEPS.items():
        if args.no_sweeps or (args.only and factor not in args.only):
            continue
        # the machine's speed drifts by 2x within minutes here: each run is repeated and
        # the least CPU time kept (a slow spell only ever adds time; the reference, too
        # short to follow the drift, is no divisor to pick by), with the reference timed
        # right before it for the units. The repeats go round the sweep's points (all
        # points once, then all again), so a drift slows every point alike instead of
        # tilting the fit
        tries: dict[int, list[dict[str, Any]]] = {v: [] for v in values}
        for _ in range(args.repeat):
            for v in values:
                cfg = dict(BASE, **{factor: v})
                row_ref = reference_s(repeat=3)
                row = measure(
                    args.world, cfg["robots"], cfg["people"], cfg["tasks"], limit, args.overrides
                )
                row["reference_s"] = row_ref
                row["cpu_per_sim_s_in_reference"] = row["cpu_per_sim_s"] / row_ref
                tries[v].append(row)
        rows = []
        for v in values:
            row = min(tries[v], key=lambda r: r["cpu_per_sim_s"])
            row["repeats"] = len(tries[v])
            rows.append(row)
            print(json.dumps(row), flush=True)
        lo, hi = FIT_RANGE[factor]
        fit_rows = [r for r in rows if lo <= r[factor] <= hi]
        fit = exponent([r[factor] for r in fit_rows], [r["cpu_per_sim_s"] for r in fit_rows])
        out["sweeps"][factor] = {"rows": rows, "exponent": fit, "fit_range": [lo, hi]}
        verdict = "met" if fit <= TARGET[factor] else "NOT met"
        print(
            f"{factor} {lo} -> {hi}: CPU per simulated second ~ {factor}^{fit:.2f} "
            f"(target <= {TARGET[factor]}: {verdict})",
            flush=True,
        )
    if args.big:
        row = measure(args.world, 32, 200, 64, 600.0, args.overrides)
        out["big"] = row
        print(json.dumps(row), flush=True)
    if args.fleet:
        row_ref = reference_s(repeat=3)
        row = measure_file(args.fleet, args.fleet_limit, args.overrides)
        row["reference_s"] = row_ref
        row["cpu_per_sim_s_in_reference"] = row["cpu_per_sim_s"] / row_ref
        out["fleet"] = row
        print(json.dumps(row), flush=True)
    # the reference again at the end: a machine whose speed drifted during the run shows
    out["reference_end_s"] = reference_s()
    print(f"reference workload at the end: {out['reference_end_s'] * 1e3:.1f} ms", flush=True)
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
