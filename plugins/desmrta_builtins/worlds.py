"""World loader for GeoJSON maps (``worlds/<name>/map.geojson``, metres, local frame).

Features are told apart by ``properties.kind``:

- ``boundary`` (Polygon): the outer outline of the walkable area (one or more, unioned);
- ``wall`` (Polygon, or LineString with ``thickness_m`` [0.1]) and ``obstacle`` (Polygon):
  removed from free space and blocking line of sight;
- ``room`` (Polygon, ``name``) and ``door`` (LineString or Polygon, ``name``): semantics;
- ``spot`` (Point, ``name``, optional ``role``: dock, task, waypoint): named places.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import shapely
from shapely.geometry import shape
from shapely.geometry.base import BaseGeometry

from desmrta import (
    Registry,
    SpecError,
    Spot,
    UnknownNameError,
    UserError,
    World,
    WorldLoader,
    hookimpl,
)

KINDS = ("boundary", "wall", "obstacle", "room", "door", "spot")


class GeoJSONLoader:
    """Reads a GeoJSON FeatureCollection, or a folder holding ``map.geojson``."""

    Params = None

    def can_load(self, path: Path) -> bool:
        if path.is_dir():
            return (path / "map.geojson").exists()
        return path.suffix.lower() in (".geojson", ".json")

    def load(self, path: Path) -> World:
        folder = path if path.is_dir() else path.parent
        file = path / "map.geojson" if path.is_dir() else path
        try:
            raw = file.read_bytes()
            data = json.loads(raw)
        except FileNotFoundError:
            raise UserError("map file not found", file=file) from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise UserError(f"not valid GeoJSON: {exc}", file=file) from None
        return parse_geojson(
            data, file=file, name=folder.name, digest=hashlib.sha256(raw).hexdigest()
        )


def parse_geojson(data: Any, *, file: Path, name: str, digest: str) -> World:
    """Build a :class:`World` from a decoded FeatureCollection."""
    if not isinstance(data, dict) or data.get("type") != "FeatureCollection":
        raise SpecError(
            file=file,
            field="type",
            expected='"FeatureCollection"',
            found=data.get("type") if isinstance(data, dict) else data,
        )
    features = data.get("features")
    if not isinstance(features, list):
        raise SpecError(
            file=file, field="features", expected="an array of features", found=features
        )
    boundary: list[BaseGeometry] = []
    blocked: list[BaseGeometry] = []
    rooms: dict[str, BaseGeometry] = {}
    doors: dict[str, BaseGeometry] = {}
    spots: dict[str, Spot] = {}
    spot_fields: dict[str, str] = {}
    for i, feat in enumerate(features):
        fpath = f"features[{i}]"
        if not isinstance(feat, dict):
            raise SpecError(file=file, field=fpath, expected="a Feature object", found=feat)
        props = feat.get("properties") or {}
        if not isinstance(props, dict):
            raise SpecError(
                file=file, field=f"{fpath}.properties", expected="an object", found=props
            )
        kind = props.get("kind")
        if kind not in KINDS:
            if isinstance(kind, str):
                raise UnknownNameError(
                    "feature kind", kind, KINDS, file=file, field=f"{fpath}.properties.kind"
                )
            raise SpecError(
                file=file,
                field=f"{fpath}.properties.kind",
                expected="one of " + ", ".join(KINDS),
                found=kind,
            )
        geom = _geometry(feat.get("geometry"), file, f"{fpath}.geometry")
        label = props.get("name")
        if kind in ("room", "door", "spot") and not (isinstance(label, str) and label):
            raise SpecError(
                file=file, field=f"{fpath}.properties.name", expected="a name", found=label
            )
        label = str(label)
        if kind == "boundary":
            _need(geom, ("Polygon", "MultiPolygon"), file, f"{fpath}.geometry")
            boundary.append(geom)
        elif kind == "wall":
            if geom.geom_type in ("LineString", "MultiLineString"):
                thickness = props.get("thickness_m", 0.1)
                if (
                    isinstance(thickness, bool)
                    or not isinstance(thickness, int | float)
                    or thickness <= 0
                ):
                    raise SpecError(
                        file=file,
                        field=f"{fpath}.properties.thickness_m",
                        expected="a number > 0",
                        found=thickness,
                    )
                geom = geom.buffer(thickness / 2.0, cap_style="flat", join_style="mitre")
            _need(geom, ("Polygon", "MultiPolygon"), file, f"{fpath}.geometry")
            blocked.append(geom)
        elif kind == "obstacle":
            _need(geom, ("Polygon", "MultiPolygon"), file, f"{fpath}.geometry")
            blocked.append(geom)
        elif kind == "room":
            _need(geom, ("Polygon", "MultiPolygon"), file, f"{fpath}.geometry")
            rooms[label] = geom
        elif kind == "door":
            doors[label] = geom
        else:
            _need(geom, ("Point",), file, f"{fpath}.geometry")
            if label in spots:
                raise SpecError(
                    file=file,
                    field=f"{fpath}.properties.name",
                    expected="a spot name unique in the map",
                    found=label,
                    hint=f"{spot_fields[label]} is a spot {label!r} too",
                )
            role = props.get("role", "spot")
            spots[label] = Spot(label, (float(geom.x), float(geom.y)), str(role))
            spot_fields[label] = fpath
    if not boundary:
        raise UserError(
            'a map needs at least one feature of kind "boundary"', file=file, field="features"
        )
    outline = shapely.union_all(boundary)
    obstacles = shapely.union_all(blocked) if blocked else shapely.Polygon()
    free = outline.difference(obstacles)
    if free.is_empty or free.area <= 0:
        raise UserError(
            "the map has no free space (walls and obstacles cover the boundary)", file=file
        )
    for label, spot in spots.items():
        if not free.covers(shapely.Point(spot.xy)):
            raise SpecError(
                file=file,
                field=f"{spot_fields[label]}.geometry",
                expected="a point in free space",
                found=list(spot.xy),
                hint=f"spot {label!r} is inside a wall or obstacle, or outside the boundary",
            )
    # line of sight is blocked by walls and obstacles and by everything outside the outline
    frame = outline.envelope.buffer(1.0, join_style="mitre")
    los_block = shapely.union_all([obstacles, frame.difference(outline)])
    name = str(data.get("name", name))
    return World(name, file, free, los_block, rooms, doors, spots, digest[:32])


def _geometry(obj: Any, file: Path, field: str) -> BaseGeometry:
    if not isinstance(obj, dict):
        raise SpecError(file=file, field=field, expected="a GeoJSON geometry object", found=obj)
    try:
        geom = shape(obj)
    except Exception as exc:  # shapely raises several types for malformed coordinates
        raise UserError(
            f"not a valid GeoJSON geometry: {str(exc).strip()}", file=file, field=field
        ) from None
    if geom.is_empty:
        raise UserError("the geometry is empty", file=file, field=field)
    if not geom.is_valid:
        raise UserError(
            f"expected a valid {geom.geom_type}, found an invalid one: "
            f"{shapely.is_valid_reason(geom)}",
            file=file,
            field=field,
        )
    return geom


def _need(geom: BaseGeometry, types: tuple[str, ...], file: Path, field: str) -> None:
    if geom.geom_type not in types:
        raise SpecError(file=file, field=field, expected=" or ".join(types), found=geom.geom_type)


@hookimpl
def desmrta_register_world_loaders(registry: Registry[WorldLoader]) -> None:
    registry.register("geojson", GeoJSONLoader(), description="GeoJSON map (metres, local frame)")
