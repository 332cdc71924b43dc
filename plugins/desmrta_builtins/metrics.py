"""Metric ``paper``: M1–M5 of the paper (SPEC §9), from ground truth.

M3–M5 count only samples at which the robot is moving: a stopped robot that a person walks
up to is not penalised.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import numpy as np

from desmrta import hookimpl
from desmrta.interfaces import MetricInfo, MetricInputs
from desmrta.registry import Registry
from desmrta.social import costmap_values


class PaperMetrics:
    Params = None
    names = ("M1", "M2", "M3", "M4", "M5")
    info: Mapping[str, MetricInfo] = MappingProxyType(
        {
            "M1": MetricInfo("total distance travelled", "m"),
            "M2": MetricInfo("mission time", "s"),
            # a sum of costmap values (amplitude 254, as a ROS costmap's) over metric steps
            "M3": MetricInfo("max accumulated social cost"),
            "M4": MetricInfo("max metric steps in a social area", "steps"),
            "M5": MetricInfo("min distance to a person", "m"),
        }
    )

    def compute(self, inputs: MetricInputs) -> Mapping[str, float | int | None]:
        m1 = float(inputs.distance_m.sum())
        m2 = float(inputs.mission_time_s)
        n_r = len(inputs.robot_ids)
        if inputs.human_xy.shape[1] == 0 or n_r == 0:
            return {"M1": m1, "M2": m2, "M3": 0.0, "M4": 0, "M5": None}
        # (R, T): costmap value at each robot's true position at each sample
        cost = costmap_values(
            inputs.social_cost,
            inputs.robot_xy,
            inputs.human_xy[None, ...],
            inputs.human_vel[None, ...],
        )
        moving = inputs.robot_moving
        m3 = float(np.max(np.sum(np.where(moving, cost, 0.0), axis=1)))
        m4 = int(np.max(np.sum(moving & (cost >= 1.0), axis=1)))
        d = inputs.robot_xy[:, :, None, :] - inputs.human_xy[None, :, :, :]
        dist = np.hypot(d[..., 0], d[..., 1])  # (R, T, H), NaN for absent people
        dist = np.where(moving[:, :, None], dist, np.nan)
        m5 = float(np.nanmin(dist)) if np.isfinite(dist).any() else None
        return {"M1": m1, "M2": m2, "M3": m3, "M4": m4, "M5": m5}


@hookimpl
def desmrta_register_metrics(registry: Registry[Any]) -> None:
    registry.register("paper", PaperMetrics(), description="M1–M5 of Talebpour & Martinoli 2019")
