"""Social cost models: the proxemic Gaussian of each person (SPEC §6).

Both models share the ground-truth costmap of the ROS proxemic layer (A = 77, σ² = 0.25 m²,
cutoff 10, velocity factor 5: social_navigation_layers' defaults, which the paper's
"costmaps similar to [11]" on a ROS stack imply; docs/model.md); they differ in the Gaussian
the risk integrates: round, or stretched along the walking direction.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from desmrta import FloatArray, Registry, SocialCostModel, hookimpl, proxemic_costmap, spec_field


@dataclass(frozen=True)
class IsotropicParams:
    amplitude: float = spec_field(77.0, gt=0.0, doc="peak costmap value A (proxemic layer)")
    sigma_m: float = spec_field(0.5, gt=0.0, doc="σ_s of the personal-space Gaussian")
    cutoff: float = spec_field(10.0, gt=0.0, doc="costmap values below this are dropped")
    velocity_factor: float = spec_field(
        5.0, ge=0.0, doc="costmap: front variance σ²·(1 + factor·speed) of a walking person"
    )


@dataclass(frozen=True)
class ElongatedParams:
    amplitude: float = spec_field(77.0, gt=0.0, doc="peak costmap value A (proxemic layer)")
    sigma_m: float = spec_field(0.5, gt=0.0, doc="σ across the heading, and of a still person")
    sigma_front_m: float = spec_field(1.0, gt=0.0, doc="risk: σ along the heading when walking")
    speed_full_mps: float = spec_field(
        1.0, gt=0.0, doc="risk: speed at which the elongation is full"
    )
    cutoff: float = spec_field(10.0, gt=0.0, doc="costmap values below this are dropped")
    velocity_factor: float = spec_field(
        5.0, ge=0.0, doc="costmap: front variance σ²·(1 + factor·speed) of a walking person"
    )


@dataclass(frozen=True)
class _Proxemic:
    """The ground-truth costmap both models share (fields of the shapes below)."""

    amplitude: float
    sigma_m: float
    cutoff: float
    velocity_factor: float

    def costmap(
        self, points: FloatArray, humans_xy: FloatArray, humans_vel: FloatArray
    ) -> FloatArray:
        return proxemic_costmap(
            points,
            humans_xy,
            humans_vel,
            amplitude=self.amplitude,
            variance_m2=self.sigma_m**2,
            cutoff=self.cutoff,
            velocity_factor=self.velocity_factor,
        )


@dataclass(frozen=True)
class IsotropicShape(_Proxemic):
    def covariances(self, humans_vel: FloatArray) -> FloatArray:
        n = humans_vel.shape[0]
        return np.broadcast_to(np.eye(2) * self.sigma_m**2, (n, 2, 2)).copy()


@dataclass(frozen=True)
class ElongatedShape(_Proxemic):
    sigma_front_m: float = 1.0
    speed_full_mps: float = 1.0

    def covariances(self, humans_vel: FloatArray) -> FloatArray:
        speed = np.hypot(humans_vel[:, 0], humans_vel[:, 1])
        frac = np.clip(speed / self.speed_full_mps, 0.0, 1.0)
        s_along = self.sigma_m + frac * (self.sigma_front_m - self.sigma_m)
        theta = np.arctan2(humans_vel[:, 1], humans_vel[:, 0])
        c, s = np.cos(theta), np.sin(theta)
        rot = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
        diag = np.zeros((len(speed), 2, 2))
        diag[:, 0, 0] = s_along**2
        diag[:, 1, 1] = self.sigma_m**2
        return rot @ diag @ np.swapaxes(rot, -1, -2)


class Isotropic:
    Params = IsotropicParams

    def build(self, params: Any) -> IsotropicShape:
        p = params or IsotropicParams()
        return IsotropicShape(p.amplitude, p.sigma_m, p.cutoff, p.velocity_factor)


class Elongated:
    Params = ElongatedParams

    def build(self, params: Any) -> ElongatedShape:
        p = params or ElongatedParams()
        return ElongatedShape(
            p.amplitude, p.sigma_m, p.cutoff, p.velocity_factor, p.sigma_front_m, p.speed_full_mps
        )


@hookimpl
def desmrta_register_social_cost(registry: Registry[SocialCostModel]) -> None:
    registry.register("isotropic", Isotropic(), description="round personal space, σ_s = 0.5 m")
    registry.register(
        "elongated", Elongated(), description="personal space stretched along the walking direction"
    )
