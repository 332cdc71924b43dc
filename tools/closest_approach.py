"""Who came closest, and how: the closest moving-robot approach of every run below a bound.

For every ok run of a study whose M5 (the smallest robot–person distance while the robot
moves) is below ``--below`` (default: the robot's and a person's radii, 0.575 m), this
re-runs the run with a 0.05 s pose trace and reads, at the closest approach of a moving
robot: the robot's speed then and 1 s before, the person's speed, where she was seen from
(the bearing of the person from the robot's direction of travel) and where she walked
(the angle between her velocity and the line from her to the robot: 0° straight at it),
beside the record's M5 (from the run's 32 ms metric samples; the trace's 0.05 s samples
and its test of motion, a position that changes before the next sample, can differ by
a few centimetres),
and a reason read off those by fixed rules (below). The rules describe; they do not
judge the model.

    python tools/closest_approach.py runs/paper-fmm-dwa [--scenario NAME ...]
        [--set KEY=VALUE ...]

The re-runs take the study's own overrides from its manifest (``set``), and stop (exit 2)
if a re-run's M5 is not its journal row's.

Prints a Markdown table on stdout.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
from study_rows import RADII_M, code, ok_rows, rerun


def reason(robot_mps: float, robot_before_mps: float, person_mps: float, bearing: float) -> str:
    """The class of a closest approach, by fixed thresholds."""
    if robot_mps < 0.1:
        return "robot nearly at rest" + (" (braked)" if robot_before_mps >= 0.2 else "")
    if bearing > 90.0 and person_mps > robot_mps:
        return "overtaken: a faster person from behind"
    if bearing > 90.0:
        return "person behind or beside, robot faster"
    return "person ahead, robot driving"


def closest(trace: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The closest approach of a moving robot to a person in a pose trace."""
    poses = [e for e in trace if e["kind"] == "poses"]
    best: dict[str, Any] | None = None
    for i in range(1, len(poses) - 1):
        a, b, c = poses[i - 1], poses[i], poses[i + 1]
        dt = c["t"] - a["t"]
        for rid, xy in b["robots"].items():
            if c["robots"][rid] == xy:
                continue  # at rest from here on: M5 does not count it (as the metric's
                # moving flag, which holds from each motion command to the next)
            v = (np.subtract(c["robots"][rid], a["robots"][rid])) / dt
            for hid, hxy in b["humans"].items():
                if hxy is None or not np.isfinite(hxy).all():
                    continue
                d = math.dist(xy, hxy)
                if best is None or d < best["d"]:
                    best = {"d": d, "i": i, "robot": rid, "human": hid, "v": v}
    if best is None:
        return None
    i, rid, hid = best["i"], best["robot"], best["human"]
    b = poses[i]
    hv = np.subtract(poses[i + 1]["humans"][hid], poses[i - 1]["humans"][hid]) / (
        poses[i + 1]["t"] - poses[i - 1]["t"]
    )
    rel = np.subtract(b["humans"][hid], b["robots"][rid])  # robot to person
    v = best["v"]
    bearing = math.degrees(abs(math.atan2(v[0] * rel[1] - v[1] * rel[0], float(v @ rel))))
    hs = float(np.hypot(*hv))
    towards = (
        math.degrees(math.acos(max(-1.0, min(1.0, float(-rel @ hv) / (np.hypot(*rel) * hs)))))
        if hs > 1e-6
        else float("nan")
    )
    j = max(0, i - 20)  # 1 s before at 0.05 s
    before = np.subtract(poses[j + 1]["robots"][rid], poses[max(0, j - 1)]["robots"][rid])
    before_mps = float(np.hypot(*before)) / max(poses[j + 1]["t"] - poses[max(0, j - 1)]["t"], 1e-9)
    return {
        "d": best["d"],
        "t": b["t"],
        "robot": rid,
        "human": hid,
        "robot_mps": float(np.hypot(*v)),
        "robot_before_mps": before_mps,
        "person_mps": hs,
        "bearing": bearing,
        "towards": towards,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("study", type=Path, help="a study folder (its runs.jsonl)")
    ap.add_argument("--scenario", action="append", default=[], help="only these scenarios")
    ap.add_argument("--below", type=float, default=RADII_M, help="M5 bound [m]")
    ap.add_argument(
        "--set", dest="sets", action="append", default=[], help="KEY=VALUE beyond the study's"
    )
    args = ap.parse_args(argv)
    all_rows, study_sets = ok_rows(args.study)
    sets = [*study_sets, *args.sets]
    rows = [
        r
        for r in all_rows
        if (not args.scenario or r["scenario"] in args.scenario)
        and r["metrics"].get("M5") is not None
        and r["metrics"]["M5"] < args.below
    ]
    print(
        "| scenario | code | seed | record M5 [m] | trace closest [m] | t [s] | robot, person "
        "| robot [m/s] now / 1 s before | person [m/s] | bearing [°] | her way to the robot [°] "
        "| reason |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        out = rerun(r, sets)
        c = closest(out.trace)
        cd = code(r)
        if c is None:
            print(f"| {r['scenario']} | {cd} | {r['seed']} | {r['metrics']['M5']:.3f} | – |")
            continue
        why = reason(c["robot_mps"], c["robot_before_mps"], c["person_mps"], c["bearing"])
        print(
            f"| {r['scenario']} | {cd} | {r['seed']} | {r['metrics']['M5']:.3f} | {c['d']:.3f} "
            f"| {c['t']:.2f} | "
            f"{c['robot']}, {c['human']} | {c['robot_mps']:.2f} / {c['robot_before_mps']:.2f} | "
            f"{c['person_mps']:.2f} | {c['bearing']:.0f} | {c['towards']:.0f} | {why} |",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
