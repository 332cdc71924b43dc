"""``desmrta world import-ros``: write a desmrta world folder from a ROS map_server map.

The folder holds:

- ``map.geojson``: a ``boundary`` (the image's extent), one ``wall`` per polygon of
  occupied and unknown cells (they block line of sight; free space is the rest), and the
  named ``spot`` features of ``--spots``;
- the YAML and its image, copied byte for byte: the occupancy grid itself, kept for
  provenance and for grid-based navigation (the YAML is rewritten only when its ``image``
  is not a bare file name, so that the copy loads with the ``rosmap`` loader);
- ``spots.toml``, a copy of ``--spots`` (the source of the named places);
- ``world.toml``: where it came from (file names and digests), the thresholds and options
  used, the cell counts, and the command that regenerates the folder.

Every input is checked before anything is written; the folder is written next to ``--out``
and moved into place, then loaded back through the world loaders as a scenario would.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import tempfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import shapely
from shapely.geometry import mapping
from shapely.geometry.base import BaseGeometry

from desmrta._version import __version__
from desmrta.errors import InternalError, SpecError, UnknownNameError, UserError
from desmrta.maps.polygonise import map_geometry
from desmrta.maps.rosmap import OccupancyMap, load_map
from desmrta.spec.world import Spot, World

ROLES = ("dock", "task", "waypoint", "spot")
GENERATED = ("map.geojson", "world.toml", "spots.toml")


@dataclass(frozen=True)
class ImportOptions:
    """How to import a map (the command's flags).

    Attributes:
        name: the world's name (the output folder's name by default).
        free_thresh: replaces the YAML's ``free_thresh``.
        occupied_thresh: replaces the YAML's ``occupied_thresh``.
        lethal: cells at or above this occupancy are walls (unknown always is).
        simplify_m: outline tolerance (half a cell by default; 0 keeps every cell edge).
        min_island_m2: drop free regions smaller than this.
        min_hole_m2: treat enclosed wall/unknown specks smaller than this as free.
        spots: a TOML file of named places.
        force: overwrite the generated files of an existing, non-empty folder.
    """

    name: str | None = None
    free_thresh: float | None = None
    occupied_thresh: float | None = None
    lethal: int = 100
    simplify_m: float | None = None
    min_island_m2: float = 0.0
    min_hole_m2: float = 0.0
    spots: Path | None = None
    force: bool = False


@dataclass(frozen=True)
class ImportResult:
    """What was written: the folder, its files, the loaded world and any warnings."""

    out: Path
    files: tuple[str, ...]
    world: World
    occupancy: OccupancyMap
    walls: int
    warnings: tuple[str, ...] = field(default=())


def import_ros_map(
    yaml_file: Path, out: Path, options: ImportOptions, *, load: Callable[[Path], World]
) -> ImportResult:
    """Import ``yaml_file`` into the folder ``out``.

    Args:
        yaml_file: the map_server YAML.
        out: the world folder to write.
        options: the flags.
        load: ``load(path) -> World``, the world loaders a scenario uses (the folder is
            loaded back with it before it is moved into place).

    Raises:
        UserError: a bad input (the YAML, its image, the spots file, a flag, ``--out``);
            nothing is written then.
    """
    out = Path(out)
    _check_out(out, options.force)
    for flag, value in (
        ("--min-island-m2", options.min_island_m2),
        ("--min-hole-m2", options.min_hole_m2),
    ):
        if value < 0:
            raise SpecError(file=None, field=flag, expected="a number ≥ 0", found=value)
    if options.simplify_m is not None and options.simplify_m < 0:
        raise SpecError(
            file=None, field="--simplify-m", expected="a number ≥ 0", found=options.simplify_m
        )
    if not 1 <= options.lethal <= 100:
        raise SpecError(
            file=None, field="--lethal", expected="an integer from 1 to 100", found=options.lethal
        )
    occ = load_map(
        yaml_file, free_thresh=options.free_thresh, occupied_thresh=options.occupied_thresh
    )
    spots = read_spots(options.spots) if options.spots is not None else {}
    extent, free, walls = map_geometry(
        occ,
        lethal=options.lethal,
        simplify_m=options.simplify_m,
        min_island_m2=options.min_island_m2,
        min_hole_m2=options.min_hole_m2,
    )
    shapely.prepare(free)
    for name, spot in spots.items():
        if not free.covers(shapely.Point(spot.xy)):
            raise SpecError(
                file=options.spots,
                field=f"spots.{name}.xy",
                expected="a point in the map's free space",
                found=list(spot.xy),
                hint=f"the point is {free.distance(shapely.Point(spot.xy)):.2f} m from it",
            )
    name = options.name or out.resolve().name
    meta = occ.meta
    image_name = meta.image.name
    yaml_name = meta.file.name
    names = [yaml_name, image_name, *GENERATED]
    clash = {n for n in names if names.count(n) > 1}
    if clash:
        raise UserError(
            f"the source's file names clash with the files the import writes: {sorted(clash)}",
            file=meta.file,
            field="image" if image_name in clash else None,
        )
    wall_polys = [p for p in getattr(walls, "geoms", [walls]) if not p.is_empty]
    collection = _collection(name, extent, wall_polys, spots, meta.file.name)
    yaml_bytes = meta.file.read_bytes()
    if meta.image_field != image_name:
        yaml_bytes = _rewrite_image(yaml_bytes, image_name, meta.file)
    world_toml = _world_toml(name, occ, options, free, len(wall_polys), spots, yaml_bytes)
    contents: dict[str, bytes] = {
        "map.geojson": _dump(collection).encode(),
        "world.toml": world_toml.encode(),
        yaml_name: yaml_bytes,
    }
    copies = {image_name: meta.image}
    if options.spots is not None:
        copies["spots.toml"] = options.spots
    files = _write(out, contents, copies, load)
    world = load(out)
    return ImportResult(out, files, world, occ, len(wall_polys), tuple(_warnings(occ, options)))


def read_spots(file: Path) -> dict[str, Spot]:
    """Named places from a TOML file: ``[spots.NAME]`` tables with ``xy`` and ``role``."""
    import tomllib

    file = Path(file)
    try:
        with file.open("rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise UserError("spots file not found", file=file, field="--spots") from None
    except IsADirectoryError:
        raise UserError("expected a TOML file, found a folder", file=file) from None
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"not valid TOML: {exc}", file=file) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"cannot read: {exc}", file=file) from None
    for key in data:
        if key != "spots":
            raise UnknownNameError("key", key, ["spots"], file=file, field=key)
    table = data.get("spots", {})
    if not isinstance(table, dict):
        raise SpecError(file=file, field="spots", expected="a table of spots", found=table)
    spots: dict[str, Spot] = {}
    for name, entry in table.items():
        where = f"spots.{name}"
        if not isinstance(entry, dict):
            raise SpecError(
                file=file, field=where, expected="a table with xy and role", found=entry
            )
        for key in entry:
            if key not in ("xy", "role"):
                raise UnknownNameError(
                    "key", key, ["xy", "role"], file=file, field=f"{where}.{key}"
                )
        xy = entry.get("xy")
        if (
            not isinstance(xy, list)
            or len(xy) != 2
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in xy)
        ):
            raise SpecError(file=file, field=f"{where}.xy", expected="[x, y] in metres", found=xy)
        role = entry.get("role", "spot")
        if role not in ROLES:
            if isinstance(role, str):
                raise UnknownNameError("spot role", role, ROLES, file=file, field=f"{where}.role")
            raise SpecError(
                file=file, field=f"{where}.role", expected="one of " + ", ".join(ROLES), found=role
            )
        spots[name] = Spot(name, (float(xy[0]), float(xy[1])), role)
    return spots


def _check_out(out: Path, force: bool) -> None:
    if out.exists() and not out.is_dir():
        raise SpecError(
            file=None,
            field="--out",
            expected="a folder to write the world to",
            found=str(out),
            hint="it is a file",
        )
    if not out.exists() and not out.parent.exists():
        raise SpecError(
            file=None, field="--out", expected="a folder whose parent exists", found=str(out)
        )
    if out.is_dir() and any(out.iterdir()) and not force:
        raise UserError(
            f"{out} exists and is not empty; pass --force to overwrite the files the import "
            f"writes ({', '.join(GENERATED)} and the map's YAML and image)",
            field="--out",
        )


def _collection(
    name: str,
    extent: BaseGeometry,
    walls: list[BaseGeometry],
    spots: Mapping[str, Spot],
    source: str,
) -> dict[str, Any]:
    features: list[dict[str, Any]] = [
        _feature({"kind": "boundary", "name": "extent"}, extent),
    ]
    for i, wall in enumerate(walls):
        features.append(
            _feature({"kind": "wall", "name": f"wall{i + 1}", "cells": "occupied+unknown"}, wall)
        )
    for spot in spots.values():
        features.append(
            _feature({"kind": "spot", "name": spot.name, "role": spot.role}, shapely.Point(spot.xy))
        )
    return {
        "type": "FeatureCollection",
        "name": name,
        "source": f"imported from the ROS map {source} by desmrta world import-ros (world.toml)",
        "features": features,
    }


def _feature(props: dict[str, Any], geom: BaseGeometry) -> dict[str, Any]:
    return {"type": "Feature", "properties": props, "geometry": mapping(geom)}


def _dump(collection: dict[str, Any]) -> str:
    """One feature per line: compact, yet a change of one wall is a one-line diff."""
    head = {k: v for k, v in collection.items() if k != "features"}
    lines = [json.dumps(f, separators=(",", ":")) for f in collection["features"]]
    body = json.dumps(head, ensure_ascii=False)[:-1]
    return body + ', "features": [\n' + ",\n".join(lines) + "\n]}\n"


def _rewrite_image(yaml_bytes: bytes, image_name: str, file: Path) -> bytes:
    text = yaml_bytes.decode("utf-8", errors="replace")
    new, n = re.subn(
        r"^image\s*:.*$", f"image: {json.dumps(image_name)}", text, count=1, flags=re.MULTILINE
    )
    if n != 1:  # a flow mapping or another layout: write a plain one
        raise UserError(
            "the YAML's image field is not a plain 'image: NAME' line, and its image is not in "
            "the same folder; move the image next to the YAML and import again",
            file=file,
            field="image",
        )
    return new.encode()


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v) if isinstance(v, int) else repr(float(v))
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(type(v))  # pragma: no cover


def _world_toml(
    name: str,
    occ: OccupancyMap,
    options: ImportOptions,
    free: BaseGeometry,
    walls: int,
    spots: Mapping[str, Spot],
    yaml_bytes: bytes,
) -> str:
    meta = occ.meta
    flags = ["--force"]
    if options.spots is not None:
        flags.append("--spots spots.toml")
    for flag, value in (
        ("--name", options.name),
        ("--free-thresh", options.free_thresh),
        ("--occupied-thresh", options.occupied_thresh),
        ("--simplify-m", options.simplify_m),
    ):
        if value is not None:
            flags.append(f"{flag} {value}")
    if options.lethal != 100:
        flags.append(f"--lethal {options.lethal}")
    if options.min_island_m2:
        flags.append(f"--min-island-m2 {options.min_island_m2}")
    if options.min_hole_m2:
        flags.append(f"--min-hole-m2 {options.min_hole_m2}")
    command = f"desmrta world import-ros {meta.file.name} --out . {' '.join(flags)}"
    rows, cols = occ.shape
    regions = len(getattr(free, "geoms", [free]))
    source: dict[str, Any] = {
        "yaml": meta.file.name,
        "image": meta.image.name,
        "yaml_sha256": hashlib.sha256(yaml_bytes).hexdigest(),
        "image_sha256": hashlib.sha256(meta.image.read_bytes()).hexdigest(),
        "image_format": occ.image_format,
        "size_px": [cols, rows],
        "resolution_m": meta.resolution_m,
        "origin": list(meta.origin),
        "mode": meta.mode,
        "negate": meta.negate,
        "occupied_thresh": meta.occupied_thresh,
        "free_thresh": meta.free_thresh,
    }
    lines = [
        "# Written by `desmrta world import-ros`: do not edit by hand. Change the source,",
        "# spots.toml or the options, and regenerate from this folder with `command`.",
        f"name = {_toml_value(name)}",
        f"generator = {_toml_value(f'desmrta {__version__} world import-ros')}",
        f"command = {_toml_value(command)}",
        "",
        "# the ROS map (copied here), read with Nav2's map_server rules (docs/worlds.md)",
        "[source]",
        *(f"{k} = {_toml_value(v)}" for k, v in source.items()),
    ]
    if meta.overridden:
        lines.append("# the YAML's own values, replaced on the command line:")
        lines.append(f"yaml_values = {_toml_value(dict(meta.overridden))}")
    if meta.image_field != meta.image.name:
        lines.append(f"yaml_image_field = {_toml_value(meta.image_field)}  # rewritten in the copy")
    counts = occ.counts()
    simplify_m = options.simplify_m if options.simplify_m is not None else meta.resolution_m / 2
    lines += [
        "",
        "# cells of the grid: 0 free, 100 occupied, −1 unknown, 1–99 between (scale/raw)",
        "[cells]",
        *(f"{k} = {v}" for k, v in counts.items()),
        "",
        "# walls = occupied (≥ lethal) and unknown cells; free space = the rest",
        "[geometry]",
        f"lethal = {options.lethal}",
        f"simplify_m = {_toml_value(simplify_m)}",
        f"min_island_m2 = {_toml_value(float(options.min_island_m2))}",
        f"min_hole_m2 = {_toml_value(float(options.min_hole_m2))}",
        f"free_area_m2 = {_toml_value(round(float(free.area), 3))}",
        f"free_regions = {regions}",
        f"wall_features = {walls}",
        f"spots = {len(spots)}",
        "",
    ]
    return "\n".join(lines)


def _write(
    out: Path,
    contents: Mapping[str, bytes],
    copies: Mapping[str, Path],
    load: Callable[[Path], World],
) -> tuple[str, ...]:
    """Write into a folder beside ``out``, load it back, then move the files into place."""
    parent = out.parent if out.parent != Path("") else Path(".")
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.import-", dir=parent))
    umask = os.umask(0)
    os.umask(umask)
    tmp.chmod(0o777 & ~umask)  # mkdtemp makes it private; the world folder is not
    try:
        for name, data in contents.items():
            (tmp / name).write_bytes(data)
        for name, src in copies.items():
            shutil.copyfile(src, tmp / name)
        try:
            load(tmp)
        except UserError as exc:  # the import wrote a map that does not load: our bug
            raise InternalError(f"the imported world does not load back: {exc}") from exc
        names = tuple(sorted([*contents, *copies]))
        if not out.exists():
            os.rename(tmp, out)
            return names
        for name in names:
            target = out / name
            source = copies.get(name)
            if source is not None and target.exists() and os.path.samefile(source, target):
                continue  # importing a folder's own copy in place
            os.replace(tmp / name, target)
        return names
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def _warnings(occ: OccupancyMap, options: ImportOptions) -> list[str]:
    out = []
    if occ.saver_unknown_free:
        out.append(
            f"{occ.saver_unknown_free} pixel(s) have the grey 205 that map_saver writes for "
            f"unknown cells, and free_thresh {occ.meta.free_thresh:g} makes them free (Nav2 "
            "loads them as free too); if they are unexplored space, import with "
            "--free-thresh 0.196 (map_saver's own default)"
        )
    return out
