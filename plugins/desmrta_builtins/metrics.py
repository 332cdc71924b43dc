"""Metric ``paper``: M1–M5 of the paper (SPEC §9), from ground truth.

M3–M5 count only samples at which the robot is moving ("computed for the moving robots to
avoid penalizing a static robot when a human decides to approach it"), whatever stopped it:
one rule for every code. ``M3_held``–``M5_held`` are the robustness column: the same
metrics over every sample at which the robot holds a task, moving or not.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

import numpy as np

from desmrta import (
    BoolArray,
    FloatArray,
    Metric,
    MetricInfo,
    MetricInputs,
    Registry,
    costmap_values,
    hookimpl,
)

#: samples per chunk: bounds the (R, T, H) arrays of long runs with many people
_CHUNK_ELEMENTS = 2_000_000


class PaperMetrics:
    Params = None
    names = ("M1", "M2", "M3", "M4", "M5", "M3_held", "M4_held", "M5_held")
    info: Mapping[str, MetricInfo] = MappingProxyType(
        {
            "M1": MetricInfo("total distance travelled", "m"),
            "M2": MetricInfo("mission time", "s"),
            # a sum of costmap values (the ROS proxemic layer's, peak 77) over metric steps
            "M3": MetricInfo("max accumulated social cost"),
            "M4": MetricInfo("max metric steps in a social area", "steps"),
            "M5": MetricInfo("min distance to a person", "m"),
            "M3_held": MetricInfo("max accumulated social cost (robots holding a task)"),
            "M4_held": MetricInfo("max steps in a social area (robots holding a task)", "steps"),
            "M5_held": MetricInfo("min distance to a person (robots holding a task)", "m"),
        }
    )

    def compute(self, inputs: MetricInputs) -> Mapping[str, float | int | None]:
        m1 = float(inputs.distance_m.sum())
        m2 = float(inputs.mission_time_s)
        n_r = len(inputs.robot_ids)
        holding = inputs.robot_holding
        if holding is None:
            holding = inputs.robot_moving
        out: dict[str, float | int | None] = {"M1": m1, "M2": m2}
        if inputs.human_xy.shape[1] == 0 or n_r == 0:
            for suffix in ("", "_held"):
                out.update({f"M3{suffix}": 0.0, f"M4{suffix}": 0, f"M5{suffix}": None})
            return out
        for suffix, mask in (("", inputs.robot_moving), ("_held", holding)):
            m3, m4, m5 = _social(inputs, np.asarray(mask, dtype=bool))
            out.update({f"M3{suffix}": m3, f"M4{suffix}": m4, f"M5{suffix}": m5})
        return out


def _social(inputs: MetricInputs, mask: BoolArray) -> tuple[float, int, float | None]:
    """M3, M4, M5 over the samples where ``mask`` (R, T) holds."""
    n_r, n_t = mask.shape
    n_h = inputs.human_xy.shape[1]
    step = max(1, _CHUNK_ELEMENTS // max(1, n_r * n_h))
    cost_sum = np.zeros(n_r)
    area_steps = np.zeros(n_r, dtype=np.int64)
    closest = np.inf
    cutoff = inputs.social_cost.cutoff
    for lo in range(0, n_t, step):
        sl = slice(lo, lo + step)
        m = mask[:, sl]
        if not m.any():
            continue
        xy = inputs.robot_xy[:, sl]
        hx = inputs.human_xy[sl]
        # (R, t): costmap value at each robot's true position at each sample
        cost: FloatArray = costmap_values(
            inputs.social_cost, xy, hx[None, ...], inputs.human_vel[sl][None, ...]
        )
        cost_sum += np.where(m, cost, 0.0).sum(axis=1)
        area_steps += (m & (cost >= cutoff)).sum(axis=1)
        d = xy[:, :, None, :] - hx[None, :, :, :]
        dist = np.hypot(d[..., 0], d[..., 1])  # (R, t, H), NaN for absent people
        dist = np.where(m[:, :, None], dist, np.nan)
        if np.isfinite(dist).any():
            closest = min(closest, float(np.nanmin(dist)))
    return (
        float(cost_sum.max()),
        int(area_steps.max()),
        closest if np.isfinite(closest) else None,
    )


@hookimpl
def desmrta_register_metrics(registry: Registry[Metric]) -> None:
    registry.register(
        "paper",
        PaperMetrics(),
        description="M1–M5 of Talebpour & Martinoli 2019 (moving robots), and M3–M5 over "
        "every robot holding a task (the robustness column)",
    )
