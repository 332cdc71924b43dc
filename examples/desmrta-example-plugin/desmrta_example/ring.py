# file: desmrta_example/ring.py
"""Perception model ``ring``: a 360° lidar-like sensor, people within range and in sight."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from desmrta import BoolArray, FloatArray, PerceptionModel, Registry, World, hookimpl, spec_field


@dataclass(frozen=True)
class RingParams:
    """Parameters of ``ring`` (``[params.ring]``)."""

    range_m: float = spec_field(3.0, gt=0.0, doc="detection radius all around the robot")
    occlusion: bool = spec_field(True, doc="walls and obstacles block the line of sight")


class RingPerceiver:
    """Range first, vectorised over people; line of sight only for those in range."""

    def __init__(self, params: RingParams, world: World):
        self.range2 = params.range_m**2
        self.occlusion = params.occlusion
        self.blockers = world.obstacles
        shapely.prepare(self.blockers)

    def visible(self, xy: FloatArray, heading_rad: float, humans_xy: FloatArray) -> BoolArray:
        d = humans_xy - xy
        mask = d[:, 0] ** 2 + d[:, 1] ** 2 <= self.range2  # NaN rows (absent) compare False
        if not self.occlusion or not mask.any():
            return mask
        idx = np.flatnonzero(mask)
        rays = np.empty((len(idx), 2, 2))
        rays[:, 0] = xy
        rays[:, 1] = humans_xy[idx]
        mask[idx[shapely.intersects(shapely.linestrings(rays), self.blockers)]] = False
        return mask


class Ring:
    """The factory desmrta registers: one :class:`RingPerceiver` per run."""

    Params = RingParams

    def build(self, params: RingParams | None, world: World) -> RingPerceiver:
        return RingPerceiver(params or RingParams(), world)


@hookimpl
def desmrta_register_perception(registry: Registry[PerceptionModel]) -> None:
    registry.register(
        "ring", Ring(), description="360° ring sensor (3 m), occluded by walls and obstacles"
    )
