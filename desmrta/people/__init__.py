"""People and tracking: ground-truth crowds, the social costmap, Kalman tracking, recorded walks.

A public subpackage: human-motion plugins that replay recorded walks build on the readers
exported here (the built-in ``recorded`` model uses nothing else of it); the modules behind
them are internal and may move.
"""

from __future__ import annotations

from desmrta.people.recorded import (
    Placement,
    export_csv,
    normalise_id,
    place,
    read_csv,
    read_eth_ucy,
    read_rosbag,
)

__all__ = [
    "Placement",
    "export_csv",
    "normalise_id",
    "place",
    "read_csv",
    "read_eth_ucy",
    "read_rosbag",
]
