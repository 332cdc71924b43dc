"""World loader ``rosmap``: a ROS map_server map (YAML + PGM/PNG image), loaded directly.

The occupancy grid follows Nav2's map_server rules (``desmrta.maps.rosmap``); occupied and
unknown cells are walls, the rest is free space (``desmrta.maps.polygonise``, outlines simplified
within half a cell). The map has no named spots: a scenario gives locations as ``[x, y]``,
or imports the map into a world folder (``desmrta world import-ros``) to name places.
"""

from __future__ import annotations

from pathlib import Path

from desmrta import Registry, World, WorldLoader, hookimpl
from desmrta.maps import load_map, world_from_map


class RosMapLoader:
    """Reads a map_server YAML file (``.yaml`` / ``.yml``) and its image."""

    Params = None

    def can_load(self, path: Path) -> bool:
        return path.is_file() and path.suffix.lower() in (".yaml", ".yml")

    def load(self, path: Path) -> World:
        return world_from_map(load_map(path), name=path.stem, source=path)


@hookimpl
def desmrta_register_world_loaders(registry: Registry[WorldLoader]) -> None:
    registry.register(
        "rosmap", RosMapLoader(), description="ROS map_server YAML + image (Nav2 semantics)"
    )
