"""Navigation and maps: occupancy grids, FMM distance fields, the human-route graph, ROS maps.

A public subpackage: navigation and world-loader plugins build on the names exported here
(the built-in ``fmm`` navigation and ``rosmap`` loader use nothing else of it); the modules
behind them are internal and may move.
"""

from __future__ import annotations

from desmrta.maps.fields import DistanceField, FieldCache, Trails, descend, resample
from desmrta.maps.grid import OccupancyGrid, rasterise
from desmrta.maps.polygonise import world_from_map
from desmrta.maps.rosmap import load_map

__all__ = [
    "DistanceField",
    "FieldCache",
    "OccupancyGrid",
    "Trails",
    "descend",
    "load_map",
    "rasterise",
    "resample",
    "world_from_map",
]
