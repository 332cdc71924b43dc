"""How close must a robot come to a person who walks back and forth across its way?

For every run of a study whose scenario has one person walking a two-spot route back and
forth (``dynamics = "A"``, as IPOL A-3-1-5's walker), this re-runs the run with a pose
trace, reads the walker's speed and each robot's crossing of her line (where along it, in
which direction, at what speed the robot may drive), and computes the **straight-crossing
bound**: the largest smallest distance to her that a robot crossing her line on that
straight line at its full speed can keep, over every phase of her walk. It is what perfect
timing of that crossing buys, with the walker known exactly and never reacting; a robot
that leaves the line (towards the wall she turns at) or changes speed can do better, one
that does not time its crossing does worse.

    python tools/crossing_bound.py runs/paper-fmm-dwa [--scenario "IPOL A-3-1-5"]

The re-runs take the study's own overrides from its manifest (``set``; ``--set`` adds
more) and stop (exit 2) if a re-run's M5 is not its journal row's. Prints Markdown
on stdout: per run, then per cell the median M5 beside the median bound.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
from study_rows import RADII_M, code, ok_rows, rerun

from desmrta.api import prepare

#: time grid of the bound's search: ±6 s around the crossing, 5 ms apart
_T = np.linspace(-6.0, 6.0, 2401)


def straight_crossing_bound(
    walker_mps: float, line_m: float, at_m: float, angle_rad: float, robot_mps: float
) -> float:
    """The best, over the walker's phase, of the smallest distance between a walker going
    back and forth on a segment of ``line_m`` at ``walker_mps`` and a robot crossing it
    at ``at_m`` along it, at ``angle_rad`` to it, at ``robot_mps``."""
    period = 2.0 * line_m / walker_mps
    rx = robot_mps * _T * math.cos(angle_rad)  # along her line
    ry = robot_mps * _T * math.sin(angle_rad)  # across it
    best = 0.0
    for phase in np.linspace(0.0, period, 400, endpoint=False):
        s = ((_T + phase) % period) * walker_mps
        along = np.where(s < line_m, s, 2.0 * line_m - s)
        d = np.hypot(at_m + rx - along, ry).min()
        best = max(best, float(d))
    return best


def _crossings(
    poses: list[dict[str, Any]], a: np.ndarray, b: np.ndarray
) -> list[tuple[str, float, float]]:
    """Each robot's crossings of the line through ``a`` and ``b`` within the segment:
    (robot, position along it from ``a`` [m], angle of travel to it [rad])."""
    u = (b - a) / np.linalg.norm(b - a)
    n = np.array([-u[1], u[0]])
    out = []
    for robot in poses[0]["robots"]:
        xy = np.array([p["robots"][robot] for p in poses])
        side = (xy - a) @ n
        along = (xy - a) @ u
        # from one side to the other (a sample on the line counts with the next one off it)
        for i in np.flatnonzero((side[:-1] != 0) & (side[:-1] * side[1:] <= 0)):
            j = i + 1 if side[i + 1] != 0 or i + 2 >= len(side) else i + 2
            if side[i] * side[j] >= 0:
                continue  # touched the line and went back
            step = xy[j] - xy[i]
            w = side[i] / (side[i] - side[j])  # where between the two samples it crossed
            at = float(along[i] + w * (along[j] - along[i]))
            if not 0.0 <= at <= float(np.linalg.norm(b - a)):
                continue
            angle = math.atan2(abs(float(step @ n)), float(step @ u))
            out.append((robot, at, angle))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("study", type=Path, help="a study folder (its runs.jsonl)")
    ap.add_argument("--scenario", default="IPOL A-3-1-5", help="scenario name to read")
    ap.add_argument(
        "--set", dest="sets", action="append", default=[], help="KEY=VALUE beyond the study's"
    )
    args = ap.parse_args(argv)
    all_rows, study_sets = ok_rows(args.study)
    sets = [*study_sets, *args.sets]
    rows = [r for r in all_rows if r["scenario"] == args.scenario]
    if not rows:
        print(f"error: {args.study}: no ok run of scenario {args.scenario!r}", file=sys.stderr)
        return 2
    scenario, _ = prepare(rows[0]["scenario_file"], overrides=sets)
    walkers = [h for h in scenario.spec.humans if h.dynamics == "A" and len(h.route) == 2]
    if len(scenario.spec.humans) != 1 or not walkers:
        print(f"error: {args.scenario}: not one back-and-forth walker", file=sys.stderr)
        return 2
    walker = walkers[0]
    spots = scenario.world.spots
    a, b = (np.asarray(spots[s].xy, dtype=float) for s in walker.route)
    line_m = float(np.linalg.norm(b - a))
    robot_mps = max(r.speed_mps for r in scenario.spec.robots)
    print(
        "| code | seed | M5 [m] | walker [m/s] | crossing (robot, along her line [m]) | bound [m] |"
    )
    print("|---|---|---|---|---|---|")
    cells: dict[str, list[tuple[float, float]]] = defaultdict(list)
    for r in rows:
        out = rerun(r, sets)
        poses = [e for e in out.trace if e["kind"] == "poses"]
        her = np.array([p["humans"][walker.id] for p in poses], dtype=float)
        t = np.array([p["t"] for p in poses])
        speed = float((np.hypot(*np.diff(her, axis=0).T) / np.diff(t)).max())
        crossings = _crossings(poses, a, b)
        bounds = [
            straight_crossing_bound(speed, line_m, at, ang, robot_mps) for _, at, ang in crossings
        ]
        m5 = out.record["metrics"]["M5"]
        cd = code(r)
        bound = min(bounds) if bounds else math.inf
        cells[cd].append((m5 if m5 is not None else math.inf, bound))
        where = ", ".join(f"{rb} {at:.2f}" for rb, at, _ in crossings) or "none"
        shown = "–" if m5 is None else f"{m5:.3f}"
        print(f"| {cd} | {r['seed']} | {shown} | {speed:.2f} | {where} | {bound:.3f} |")
    print()
    print(
        f"| code | median M5 [m] | median bound [m] | runs with bound < {RADII_M:.3f} m "
        "| runs with M5 above the bound |"
    )
    print("|---|---|---|---|---|")
    for cell, vals in cells.items():
        m5s, bs = zip(*vals, strict=True)
        below = sum(x < RADII_M for x in bs)
        beat = sum(a > b for a, b in zip(m5s, bs, strict=True))
        print(
            f"| {cell} | {statistics.median(m5s):.2f} | {statistics.median(bs):.2f} "
            f"| {below} of {len(bs)} | {beat} of {len(bs)} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
