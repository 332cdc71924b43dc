"""Write ``crowd-50.toml`` and its reactive twin ``crowd-50-reactive.toml`` (issue 13).

A delivery round among a crowd of 50, once with scripted people and once with the same
people walking under JuPedSim (``motion = "jupedsim"``): the pair that measures how much
people who give way change the metrics. Everything is drawn here, once, from a fixed
seed, and written out (as ``make_fleet.py`` does, whose helpers it uses):

- **robots**: four, at the docks of the service corridor, halting while a person is within
  0.7 m ahead (the default 0.5 m is less than a robot's and a person's radii together, so
  a robot would halt inside a body: see ``docs/model.md``, jupedsim);
- **tasks**: 12, 6 known at the start and 6 called in over the first 3 minutes, in the
  rooms (``task`` spots but the lifts and the entrance) taken in turn, each up to 1.5 m
  from the room's spot and 0.5 m from every other delivery;
- **people** walk the navigation graph from their own start (a free point up to 1.5 m from
  a place, 0.8 m from every other start and 2 m from every dock: two bodies cannot start
  in one place): three in four go back and forth (``A``) between three places with 5 s
  pauses, the others walk once (``W``) to a quiet place (a lift, the entrance, a north
  corridor end).

Run it from anywhere: ``python worlds/aws-hospital/make_crowd.py``. It loads both files
with desmrta's own checks and exits 1 if one fails.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from make_fleet import (  # noqa: E402
    DOCKS,
    QUIET,
    _connected,
    _free_points,
    _near,
    _spots,
    task_lines,
    write_checked,
)

SEED = 1913
PEOPLE = 50
TASKS = 12
KNOWN = 6
CALL_IN_S = (20.0, 180.0)
TIME_LIMIT_S = 400.0
#: the halt rule's reach: above the distance at which a person touches a robot's JuPedSim
#: stand-in (0.25 + 0.325 m and the 5 cm a robot goes in a 0.1 s step: 0.625 m), or a robot
#: drives into the person while its stand-in is held at the contact (docs/model.md)
SAFETY_RADIUS_M = 0.7
#: JuPedSim's step: twice the default's, for speed (a first-order model, stable at 0.1 s)
JUPEDSIM_DT_S = 0.1


def scenario(rng: np.random.Generator, reactive: bool) -> str:
    spots = _spots()
    free = _free_points(0.3)
    rooms = [n for n, (_, role) in spots.items() if role == "task" and n not in QUIET]
    places = sorted(_connected([n for n, (_, r) in spots.items() if r in ("task", "waypoint")]))
    starts: list[list[float]] = [list(spots[d][0]) for d in DOCKS]
    humans: list[list[str]] = []
    for h in range(PEOPLE):
        lines = [f'id = "human{h + 1}"']
        if reactive:
            lines.append('motion = "jupedsim"')
        lines += ['routing = "graph"', "speed_mps = [0.6, 1.3]"]
        while True:
            first = str(rng.choice(places))
            at = _near(free, spots[first][0], 1.5, rng)
            docks = np.array(starts[: len(DOCKS)])
            ok = at and np.min(np.hypot(*(docks - at).T)) >= 2.0
            others = np.array(starts[len(DOCKS) :]) if len(starts) > len(DOCKS) else None
            if ok and (others is None or np.min(np.hypot(*(others - at).T)) >= 0.8):
                break
        starts.append(at)
        start = f"[{at[0]}, {at[1]}]"
        if h % 4 != 3:
            rest = list(rng.choice([p for p in places if p != first], size=2, replace=False))
            lines += [
                'dynamics = "A"',
                f"route = [{start}, " + ", ".join(f'"{p}"' for p in rest) + "]",
                "pauses_s = [5.0, 5.0, 5.0]",
                'start_delay_s = { kind = "uniform", low = 0.0, high = 20.0 }',
            ]
        else:
            end = _near(free, spots[str(rng.choice(QUIET))][0], 1.5, rng)
            lines += [
                'dynamics = "W"',
                f"route = [{start}, [{end[0]}, {end[1]}]]",
                'start_delay_s = { kind = "uniform", low = 0.0, high = 200.0 }',
            ]
        humans.append(lines)
    twin = "crowd-50.toml" if reactive else "crowd-50-reactive.toml"
    out = [
        f"# Written by make_crowd.py (seed {SEED}): do not edit by hand; change the script",
        "# and run it again. What is drawn and why: the script's docstring. Its "
        + ("scripted" if reactive else "reactive")
        + f" twin: {twin}.",
        f'name = "aws-hospital crowd-50{" reactive" if reactive else ""}"',
        'world = "."',
        'strategy = "arbr"',
        'perception = "conic"',
        f"time_limit_s = {TIME_LIMIT_S}",
        "",
    ]
    out += [
        "[navigation]",
        f"safety_radius_m = {SAFETY_RADIUS_M}  # halt before a person touches (0.625 m)",
        "",
    ]
    if reactive:
        out += [
            "[params.jupedsim]",
            'model = "collision-free-speed"',
            f"dt_s = {JUPEDSIM_DT_S}",
            "",
        ]
    for i, dock in enumerate(DOCKS):
        out += ["[[robots]]", f'id = "robot{i + 1}"', f'start = "{dock}"', "heading_deg = 90.0", ""]
    out += task_lines(rng, spots, free, rooms, TASKS, KNOWN, CALL_IN_S)
    for lines in humans:
        out += ["[[humans]]", *lines, ""]
    return "\n".join(out)


def main() -> int:
    failed = 0
    for reactive in (False, True):
        path = HERE / f"crowd-50{'-reactive' if reactive else ''}.toml"
        # one generator per file, from one seed: the twins draw the same people and tasks
        text = scenario(np.random.default_rng(SEED), reactive)
        failed += not write_checked(path, text, path.name)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
