"""Write the hospital fleet scenarios: ``fleet-8.toml``, ``fleet-32.toml`` and ``fleet-sizing/``.

The question a hospital asks of a fleet is "how many robots for this floor at this crowd
level?", so these scenarios are the delivery round (``delivery.toml``) scaled up: 8 or 32
robots, 200 people walking the corridors and rooms, 64 deliveries, 10 simulated minutes.
Everything is drawn here, once, from a fixed seed and written out, so a scenario file is
the whole scenario (nothing is drawn when it is loaded) and reviewing it is reading it:

- **robots** start at the four docks of the service corridor and at places along the
  corridors (a navigable cell with 0.3 m to spare beyond the robot's inflation), at least
  2 m from each other and from every place a person starts;
- **tasks**: 16 known at the start, 48 called in over the first 8 minutes (``release_s``),
  the rooms deliveries go to (the ``task`` spots but the lifts and the entrance) taken in
  turn, each up to 1.5 m from the room's spot and 0.5 m from every other delivery (a
  small room is skipped once it is full);
- **people** walk the navigation graph (``routing = "graph"``): three in four go back and
  forth (``A``) between three of the floor's places, the others walk once (``W``) to a
  place off the robots' ways (the lifts, the entrance, the north corridor ends), each to
  their own point near it, so nobody stands for good where robots deliver.

The fleet-sizing study (``studies/hospital-fleet.toml``) needs every fleet size at every
crowd level: the robots and people are drawn once, for 32 robots and 200 people, and a
smaller cell takes the first robots (the docks first) and the first people, so two cells
of a crowd level differ in their robots only. ``fleet-8`` and ``fleet-32`` are the
200-person cells; the others are in ``fleet-sizing/``.

Run it from anywhere: ``python worlds/aws-hospital/make_fleet.py [OUT_DIR] [--no-check]``
(default: this folder). It loads each file it wrote with desmrta's own checks (``desmrta
validate``'s) and exits 1 if one fails; ``--no-check`` skips that (for the test that the
files are its output).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SEED = 2026
PEOPLE = 200
TASKS = 64
KNOWN = 16  # deliveries known at the start; the rest are called in
CALL_IN_S = (30.0, 480.0)
TIME_LIMIT_S = 600.0
#: invariants.wall_limit_s: a 32-robot, 200-person run computes for about 15 min
WALL_LIMIT_S = 7200.0
#: people who walk once end near one of these: places no delivery needs to pass
QUIET = ["entrance", "lift_w", "lift_e", "c_corr_nw", "c_corr_ne"]
DOCKS = ["dock1", "dock2", "dock3", "dock4"]


def _spots() -> dict[str, tuple[tuple[float, float], str]]:
    import tomllib

    raw = tomllib.loads((HERE / "spots.toml").read_text(encoding="utf-8"))["spots"]
    return {
        name: ((float(s["xy"][0]), float(s["xy"][1])), str(s["role"])) for name, s in raw.items()
    }


def _world():  # type: ignore[no-untyped-def]
    from desmrta.plugins import default_registries
    from desmrta.scenario.load import load_world

    return load_world(HERE, default_registries(), file=None, field="world")


def _connected(names: list[str]) -> set[str]:
    """Those of ``names`` in the part of the navigation graph people walk that holds the
    most of them (a room whose spot sits close to a wall joins no leg)."""
    import networkx as nx

    from desmrta.maps.navgraph import build_graph

    graph = build_graph(_world())
    return max((set(names) & part for part in nx.connected_components(graph)), key=len)


def _free_points(spare_m: float) -> np.ndarray:
    """Centres (K, 2) of the navigable cells with ``spare_m`` beyond the inflation, in the
    largest connected free region (the floor; small islands are furniture gaps)."""
    from scipy import ndimage

    from desmrta.maps.grid import rasterise

    grid = rasterise(_world(), 0.05, 0.375)
    labels, count = ndimage.label(grid.navigable)
    sizes = ndimage.sum(grid.navigable, labels, range(1, count + 1))
    main = labels == (int(np.argmax(sizes)) + 1)
    rows, cols = np.nonzero(main & (grid.spare_m >= spare_m))
    res = grid.resolution_m
    return np.column_stack(
        (grid.origin[0] + (cols + 0.5) * res, grid.origin[1] + (rows + 0.5) * res)
    )


def _near(
    free: np.ndarray,
    xy: tuple[float, float],
    radius: float,
    rng: np.random.Generator,
    avoid: list[list[float]] | None = None,
) -> list[float]:
    """A free point within ``radius`` of ``xy`` (drawn) and 0.5 m from every point of
    ``avoid``, as [x, y] rounded to the cm; [] if there is none."""
    ok = np.hypot(free[:, 0] - xy[0], free[:, 1] - xy[1]) <= radius
    for a in avoid or []:
        ok &= np.hypot(free[:, 0] - a[0], free[:, 1] - a[1]) >= 0.5
    pool = np.nonzero(ok)[0]
    if not len(pool):
        return []
    p = free[int(rng.choice(pool))]
    return [round(float(p[0]), 2), round(float(p[1]), 2)]


def task_lines(
    rng: np.random.Generator,
    spots: dict[str, tuple[tuple[float, float], str]],
    free: np.ndarray,
    rooms: list[str],
    tasks: int,
    known: int,
    call_in_s: tuple[float, float],
) -> list[str]:
    """``[[tasks]]`` tables: ``known`` at the start, the rest called in over ``call_in_s``
    (also the crowd scenarios', ``make_crowd.py``)."""
    out: list[str] = []
    calls = np.sort(rng.uniform(*call_in_s, size=tasks - known))
    # the rooms in turn, in a drawn order; a room with no place left is skipped (a small
    # theatre holds two or three deliveries)
    turn = [rooms[k] for k in rng.permutation(len(rooms))]
    used: list[list[float]] = []
    k = 0
    for j in range(tasks):
        for _ in range(len(turn)):
            room = turn[k % len(turn)]
            k += 1
            xy = _near(free, spots[room][0], 1.5, rng, avoid=used)
            if xy:
                break
        else:
            raise SystemExit("no room has a free place left for a delivery")
        used.append(xy)
        out += ["[[tasks]]", f'id = "task{j + 1}"', f"location = [{xy[0]}, {xy[1]}]"]
        if j >= known:
            out.append(f"release_s = {round(float(calls[j - known]), 1)}")
        out.append("")
    return out


def draw(rng: np.random.Generator, robots: int = 32) -> dict[str, list]:
    """Everything drawn, for the largest fleet and crowd: the robots' start places, the
    deliveries and the people, each a list of TOML lines; smaller fleets and crowds are
    their first robots and people (so fleet sizes differ in robots only)."""
    spots = _spots()
    free = _free_points(0.3)
    rooms = [n for n, (_, role) in spots.items() if role == "task" and n not in QUIET]
    walkable = _connected([n for n, (_, role) in spots.items() if role in ("task", "waypoint")])
    places = sorted(walkable)

    # people first: the robots keep clear of where they start
    humans: list[list[str]] = []
    starts: list[tuple[float, float]] = []
    for h in range(PEOPLE):
        lines = [f'id = "human{h + 1}"', 'routing = "graph"', "speed_mps = [0.6, 1.3]"]
        if h % 4 != 3:
            route = list(rng.choice(places, size=3, replace=False))
            lines += [
                'dynamics = "A"',
                "route = [" + ", ".join(f'"{p}"' for p in route) + "]",
                "pauses_s = [5.0, 5.0, 5.0]",
                'start_delay_s = { kind = "uniform", low = 0.0, high = 20.0 }',
            ]
        else:
            first = str(rng.choice([p for p in places if p not in QUIET]))
            end = _near(free, spots[str(rng.choice(QUIET))][0], 1.5, rng)
            assert end, "the quiet places are halls"
            route = [first]
            lines += [
                'dynamics = "W"',
                f'route = ["{first}", [{end[0]}, {end[1]}]]',
                'start_delay_s = { kind = "uniform", low = 0.0, high = 400.0 }',
            ]
        starts.append(spots[route[0]][0])
        humans.append(lines)

    taken = np.array(starts)
    robot_at: list[str] = []
    chosen: list[tuple[float, float]] = []
    for dock in DOCKS[:robots]:
        robot_at.append(f'"{dock}"')
        chosen.append(spots[dock][0])
    order = rng.permutation(len(free))
    for k in order:
        if len(robot_at) >= robots:
            break
        p = (float(free[k, 0]), float(free[k, 1]))
        others = np.vstack([taken, np.array(chosen)])
        if np.min(np.hypot(others[:, 0] - p[0], others[:, 1] - p[1])) < 2.0:
            continue
        chosen.append(p)
        robot_at.append(f"[{round(p[0], 2)}, {round(p[1], 2)}]")

    robot_lines = [
        ["[[robots]]", f'id = "robot{i + 1}"', f"start = {at}", "heading_deg = 90.0", ""]
        for i, at in enumerate(robot_at)
    ]
    tasks = task_lines(rng, spots, free, rooms, TASKS, KNOWN, CALL_IN_S)
    return {
        "robots": robot_lines,
        "tasks": [tasks],
        "humans": [["[[humans]]", *lines, ""] for lines in humans],
    }


def render(drawn: dict[str, list], name: str, robots: int, people: int, world: str) -> str:
    """The scenario of the first ``robots`` robots and ``people`` people of ``drawn``, in
    the world at ``world`` (relative to the file)."""
    out = [
        f"# Written by make_fleet.py (seed {SEED}): do not edit by hand; change the script",
        "# and run it again. What is drawn and why: the script's docstring.",
        f'name = "{name}"',
        f'world = "{world}"',
        'strategy = "arbr"',
        'perception = "conic"',
        f"time_limit_s = {TIME_LIMIT_S}",
        "",
        "# the risk of eq. 2 as one compiled loop: the same model, half the time of a run",
        "[market]",
        'risk_backend = "numba"',
        "",
        "# a tick's shared detections (R − 1 teammates' messages) in one batched update",
        "[tracking]",
        'fuse_shared = "per_tick"',
        "",
        "# the wall-clock guard well above a long fleet run's computing time (the default",
        "# 300 s stopped a 32-robot run at 175 of its 600 simulated seconds)",
        "[invariants]",
        f"wall_limit_s = {WALL_LIMIT_S}",
        "",
    ]
    for block in drawn["robots"][:robots] + drawn["tasks"] + drawn["humans"][:people]:
        out += block
    return "\n".join(out)


#: the fleet-sizing study's grid (studies/hospital-fleet.toml): robots × people
FLEETS = (2, 4, 8, 16, 32)
CROWDS = (20, 100, 200)


def files() -> dict[str, tuple[str, int, int]]:
    """Every file this script writes (relative to this folder): (name, robots, people).
    The two full-crowd fleets the issue names are ``fleet-8`` and ``fleet-32``; the other
    cells of the sizing grid are in ``fleet-sizing/``."""
    out: dict[str, tuple[str, int, int]] = {}
    for r in FLEETS:
        for n in CROWDS:
            if n == PEOPLE and r in (8, 32):
                out[f"fleet-{r}.toml"] = (f"aws-hospital fleet-{r}", r, n)
            else:
                out[f"fleet-sizing/r{r}-p{n}.toml"] = (f"aws-hospital r{r} p{n}", r, n)
    return out


def write_checked(path: Path, text: str, label: str, check_in: Path | None = None) -> bool:
    """Write ``text`` to ``path`` and load it with desmrta's own checks; print what was
    written or, naming ``label``, what is wrong. A file written away from its world is
    checked as a copy in ``check_in`` (where it will live), removed afterwards."""
    from desmrta.api import prepare
    from desmrta.errors import UserError

    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    check = path if check_in is None else _beside(path, check_in)
    try:
        prepare(check)
    except UserError as exc:
        print(f"{label}: {exc}", file=sys.stderr)
        return False
    else:
        print(f"wrote {path}")
        return True
    finally:
        if check != path:
            check.unlink()


def main(argv: list[str]) -> int:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", type=Path, default=HERE, help="where to write")
    ap.add_argument("--no-check", action="store_true", help="write without loading")
    args = ap.parse_args(argv)
    check_files, out = not args.no_check, args.out
    drawn = draw(np.random.default_rng(SEED))
    failed = 0
    for rel, (name, robots, people) in files().items():
        path = out / rel
        # the world is this folder, seen from where the file lives
        world = Path(*[".."] * (len(Path(rel).parts) - 1)).as_posix()
        text = render(drawn, name, robots, people, world)
        if not check_files:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding="utf-8")
            continue
        check_in = None if out == HERE else (HERE / rel).parent
        failed += not write_checked(path, text, rel, check_in)
    return 1 if failed else 0


def _beside(path: Path, folder: Path) -> Path:
    """A copy of ``path`` in ``folder`` (where the file lives), to check one written
    elsewhere against the world it names."""
    import tempfile

    folder.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(suffix=".toml", prefix=".check-", dir=folder)
    with open(fd, "w", encoding="utf-8") as f:
        f.write(path.read_text(encoding="utf-8"))
    return Path(name)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
