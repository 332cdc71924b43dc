"""Social cost models: the proxemic Gaussian of each person (SPEC §6)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from desmrta import hookimpl
from desmrta.interfaces import FloatArray, SocialCostModel
from desmrta.registry import Registry
from desmrta.schema import spec_field


@dataclass(frozen=True)
class IsotropicParams:
    amplitude: float = spec_field(254.0, gt=0.0, doc="peak cost A (ROS costmap units)")
    sigma_m: float = spec_field(0.5, gt=0.0, doc="σ_s of the personal-space Gaussian")


@dataclass(frozen=True)
class ElongatedParams:
    amplitude: float = spec_field(254.0, gt=0.0, doc="peak cost A (ROS costmap units)")
    sigma_m: float = spec_field(0.5, gt=0.0, doc="σ across the heading, and of a still person")
    sigma_front_m: float = spec_field(1.0, gt=0.0, doc="σ along the heading when walking")
    speed_full_mps: float = spec_field(1.0, gt=0.0, doc="speed at which the elongation is full")


@dataclass(frozen=True)
class IsotropicShape:
    amplitude: float
    sigma_m: float

    def covariances(self, humans_vel: FloatArray) -> FloatArray:
        n = humans_vel.shape[0]
        return np.broadcast_to(np.eye(2) * self.sigma_m**2, (n, 2, 2)).copy()


@dataclass(frozen=True)
class ElongatedShape:
    amplitude: float
    sigma_m: float
    sigma_front_m: float
    speed_full_mps: float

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
        return IsotropicShape(p.amplitude, p.sigma_m)


class Elongated:
    Params = ElongatedParams

    def build(self, params: Any) -> ElongatedShape:
        p = params or ElongatedParams()
        return ElongatedShape(p.amplitude, p.sigma_m, p.sigma_front_m, p.speed_full_mps)


@hookimpl
def desmrta_register_social_cost(registry: Registry[SocialCostModel]) -> None:
    registry.register("isotropic", Isotropic(), description="round personal space, σ_s = 0.5 m")
    registry.register(
        "elongated", Elongated(), description="personal space stretched along the walking direction"
    )
