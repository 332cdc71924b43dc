"""Social cost: the ground-truth proxemic costmap of people at points, vectorised.

The paper's costs are "proxemics-based social costs encoded as costmaps similar to [11]"
on a ROS navigation stack; :func:`proxemic_costmap` is the rule of the ROS proxemic costmap
layer (social_navigation_layers' ``ProxemicLayer``): a Gaussian of peak A and variance σ²,
stretched in front of a walking person (within ±90° of the heading the variance along the
heading is σ²·(1 + factor·speed)), values below the cutoff dropped, people combined by the
maximum, and each value truncated to a whole costmap unit (cells hold bytes).
"""

from __future__ import annotations

import numpy as np

from desmrta.interfaces import FloatArray, SocialCostShape


def proxemic_costmap(
    points: FloatArray,
    humans_xy: FloatArray,
    humans_vel: FloatArray,
    *,
    amplitude: float,
    variance_m2: float,
    cutoff: float,
    velocity_factor: float,
) -> FloatArray:
    """The ROS proxemic layer's costmap value at each point.

    Args:
        points: (..., 2) query points; leading axes broadcast against the people's.
        humans_xy: (..., H, 2) positions, NaN rows for absent people.
        humans_vel: (..., H, 2) velocities.
        amplitude: peak A (costmap units).
        variance_m2: σ² of a standing person (and across the heading, and behind).
        cutoff: values below this are not written (0).
        velocity_factor: the front variance grows by this factor per m/s of speed.

    Returns:
        (...,) costmap values: 0 or a whole number in [cutoff, A].
    """
    humans_xy = np.asarray(humans_xy, dtype=float)
    if humans_xy.shape[-2] == 0:
        return np.zeros(np.asarray(points).shape[:-1])
    vel = np.asarray(humans_vel, dtype=float)
    d = np.asarray(points, dtype=float)[..., None, :] - humans_xy  # (..., H, 2)
    speed = np.hypot(vel[..., 0], vel[..., 1])
    # a standing person's area is round: any unit axis will do
    walking = speed > 0
    safe = np.where(walking, speed, 1.0)
    ux = np.where(walking, vel[..., 0] / safe, 1.0)
    uy = np.where(walking, vel[..., 1] / safe, 0.0)
    along = d[..., 0] * ux + d[..., 1] * uy
    across = d[..., 1] * ux - d[..., 0] * uy
    # in front of a walking person (|angle| < 90°): stretched along the heading; behind, or
    # standing: round (the layer's two branches)
    front = (along > 0) & walking
    var_along = np.where(front, variance_m2 * (1.0 + velocity_factor * speed), variance_m2)
    m = along * along / (2.0 * var_along) + across * across / (2.0 * variance_m2)
    vals = amplitude * np.exp(-m)
    # an absent person's NaN compares False: no cost
    vals = np.where(vals >= cutoff, np.floor(vals), 0.0)
    return vals.max(axis=-1)


def costmap_values(
    shape: SocialCostShape, points: FloatArray, humans_xy: FloatArray, humans_vel: FloatArray
) -> FloatArray:
    """Ground-truth costmap value at each point, by the social cost model's own rule.

    Args:
        shape: the social cost model.
        points: (..., 2) query points; leading axes broadcast against the people's.
        humans_xy: (..., H, 2) positions, NaN rows for absent people.
        humans_vel: (..., H, 2) velocities (for heading-dependent shapes).

    Returns:
        (...,) costmap values in costmap units (0 outside every social area).
    """
    return shape.costmap(points, humans_xy, humans_vel)
