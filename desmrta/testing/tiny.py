"""The tiny world and scenario the checks run on, written to a temporary folder.

An 8 m × 5 m room split at x = 4 by a wall with a 1.8 m gap at the top, and a walled-in
pocket (spot ``sealed``) that nothing can reach. Two robots start on the left; four tasks
lie on both sides of the wall (``task4`` released at 3 s); one person walks through the gap.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import shapely

from desmrta.spec.world import World

_FEATURES: list[tuple[str, str, str, Any, dict[str, Any]]] = [
    ("boundary", "room", "Polygon", [[[0, 0], [8, 0], [8, 5], [0, 5], [0, 0]]], {}),
    ("wall", "divider", "LineString", [[4.0, 0.0], [4.0, 3.2]], {"thickness_m": 0.1}),
    (
        "wall",
        "pocket",
        "LineString",
        [[6.0, 0.4], [7.6, 0.4], [7.6, 2.0], [6.0, 2.0], [6.0, 0.4]],
        {"thickness_m": 0.1},
    ),
    ("spot", "dock_a", "Point", [0.8, 0.8], {"role": "dock"}),
    ("spot", "dock_b", "Point", [0.8, 4.2], {"role": "dock"}),
    ("spot", "task1", "Point", [3.0, 1.0], {"role": "task"}),
    ("spot", "task2", "Point", [2.2, 4.0], {"role": "task"}),
    ("spot", "task3", "Point", [6.5, 4.0], {"role": "task"}),
    ("spot", "task4", "Point", [5.0, 1.0], {"role": "task"}),
    ("spot", "sealed", "Point", [6.8, 1.2], {"role": "waypoint"}),
]
#: where a navigation check starts, a goal in sight, one behind the wall, one walled in
START = (0.8, 0.8)
NEAR, AROUND, SEALED = (3.0, 1.0), (6.5, 4.0), (6.8, 1.2)

#: the person of the tiny scenario: walks through the gap and stands in the far corner
WALKER: dict[str, Any] = {
    "id": "human1",
    "dynamics": "W",
    "route": [[2.0, 2.5], [3.4, 4.2], [5.5, 4.4], [7.5, 4.6]],
    "speed_mps": 0.8,
    "start_delay_s": 1.0,
}


def map_text() -> str:
    """The tiny world's ``map.geojson``."""
    features = [
        {
            "type": "Feature",
            "properties": {"kind": kind, "name": name, **extra},
            "geometry": {"type": geom, "coordinates": coords},
        }
        for kind, name, geom, coords, extra in _FEATURES
    ]
    return json.dumps({"type": "FeatureCollection", "name": "tiny", "features": features})


def tiny_world() -> World:
    """The tiny world as a :class:`~desmrta.spec.world.World`, built without a world loader."""
    room = shapely.box(0.0, 0.0, 8.0, 5.0)
    walls = [
        shapely.LineString(coords).buffer(0.05, cap_style="flat", join_style="mitre")
        for kind, _, _, coords, _ in _FEATURES
        if kind == "wall"
    ]
    blocked = shapely.union_all(walls)
    frame = room.envelope.buffer(1.0, join_style="mitre").difference(room)
    obstacles = shapely.union_all([blocked, frame])
    free = room.difference(blocked)
    digest = hashlib.sha256(map_text().encode("utf-8")).hexdigest()
    return World("tiny", Path("tiny"), free, obstacles, content_hash=f"tiny-{digest}"[:32])


def toml_key(key: str) -> str:
    """``key`` bare if TOML allows it, else quoted."""
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else json.dumps(key)


def toml_value(value: Any) -> str:
    """``value`` (str, number, bool, list, dict) as an inline TOML value."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        if isinstance(value, float) and not math.isfinite(value):
            return ("-" if value < 0 else "") + ("nan" if math.isnan(value) else "inf")
        return repr(value)
    if isinstance(value, str | Path):
        return json.dumps(str(value))
    if isinstance(value, Mapping):
        items = ", ".join(f"{toml_key(str(k))} = {toml_value(v)}" for k, v in value.items())
        return "{ " + items + " }" if items else "{}"
    if isinstance(value, Sequence):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} as TOML")


def tiny_scenario(
    folder: str | Path,
    *,
    strategy: str = "greedy",
    perception: str = "global",
    motion: str = "scripted",
    navigation: str = "fmm",
    social_cost: str = "isotropic",
    params: Mapping[str, Mapping[str, Any]] | None = None,
    humans: Sequence[Mapping[str, Any]] | None = None,
    seed: int = 0,
) -> Path:
    """Write the tiny world (``map.geojson``) and a scenario on it (``tiny.toml``) into
    ``folder``; the built-in strategies finish it in 16–21 s of its 120 s time limit.

    Args:
        folder: where to write (created if needed).
        strategy, perception, navigation, social_cost: the plugins the scenario names.
        motion: the motion model of the walking person.
        params: ``[params.NAME]`` tables.
        humans: ``[[humans]]`` tables replacing the walking person (a recorded model's
            entry, with an absolute ``params.file``).
        seed: the run's seed.

    Returns:
        The scenario file.
    """
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    (out / "map.geojson").write_text(map_text(), encoding="utf-8")
    top: dict[str, Any] = {
        "name": "tiny",
        "world": ".",
        "strategy": strategy,
        "perception": perception,
        "social_cost": social_cost,
        "seed": int(seed),
        "time_limit_s": 120.0,
        "navigation": {"model": navigation},
    }
    lines = ["# written by desmrta.testing.tiny_scenario"]
    lines += [f"{key} = {toml_value(value)}" for key, value in top.items()]
    tables: list[tuple[str, Mapping[str, Any]]] = [
        ("robots", {"id": "robot1", "start": "dock_a"}),
        ("robots", {"id": "robot2", "start": "dock_b"}),
        *(("tasks", {"id": f"task{i}", "location": f"task{i}"}) for i in (1, 2, 3)),
        ("tasks", {"id": "task4", "location": "task4", "release_s": 3.0}),
    ]
    people = humans if humans is not None else [{**WALKER, "motion": motion}]
    tables += [("humans", h) for h in people]
    for array, table in tables:
        lines += ["", f"[[{array}]]"]
        lines += [f"{toml_key(k)} = {toml_value(v)}" for k, v in table.items()]
    for plugin, values in (params or {}).items():
        lines += ["", f"[params.{toml_key(plugin)}]"]
        lines += [f"{toml_key(k)} = {toml_value(v)}" for k, v in values.items()]
    path = out / "tiny.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


@contextmanager
def scenario_file(given: str | Path | None, **options: Any) -> Iterator[Path]:
    """``given``, or a tiny scenario with ``options`` in a temporary folder."""
    if given is not None:
        yield Path(given)
        return
    with tempfile.TemporaryDirectory(prefix="desmrta-check-") as tmp:
        yield tiny_scenario(tmp, **options)
