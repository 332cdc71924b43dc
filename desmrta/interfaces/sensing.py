"""Perception models and social cost models."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol

from desmrta.interfaces.base import BoolArray, Factory, FloatArray
from desmrta.spec.world import World

if TYPE_CHECKING:
    pass

# --- perception ---------------------------------------------------------------------------


class Perceiver(Protocol):
    """Decides which people a robot perceives."""

    def visible(self, xy: FloatArray, heading_rad: float, humans_xy: FloatArray) -> BoolArray:
        """Mask (H,) of the people the robot at ``xy`` sees; absent people are NaN rows."""
        ...


class PerceptionModel(Factory, Protocol):
    """Builds a :class:`Perceiver` for one run.

    A model may also declare ``code: str``, a short code (the paper's ``G``, ``L``) that
    reports join with the strategy's into a cell's name (``AG``); without one, a cell is
    named ``strategy/perception``.
    """

    def build(self, params: Any, world: World) -> Perceiver: ...


# --- social cost --------------------------------------------------------------------------


class SocialCostShape(Protocol):
    """A person's social cost: the Gaussian N the risk integrates (peak 1, covariance S
    per person), and the ground-truth costmap the metrics read."""

    @property
    def amplitude(self) -> float:
        """Peak costmap value A, in costmap units."""
        ...

    @property
    def cutoff(self) -> float:
        """Costmap values below this are not written; a point is in a social area when its
        value is at least this (0 < cutoff ≤ amplitude)."""
        ...

    def covariances(self, humans_vel: FloatArray) -> FloatArray:
        """(H, 2, 2) covariance S of each person's social Gaussian, given velocities (H, 2)."""
        ...

    def costmap(
        self, points: FloatArray, humans_xy: FloatArray, humans_vel: FloatArray
    ) -> FloatArray:
        """Ground-truth costmap value at ``points`` (..., 2) given people (..., H, 2) with
        NaN rows for absent people, and their velocities (..., H, 2): (...,) values, 0
        outside every social area."""
        ...


class SocialCostModel(Factory, Protocol):
    """Builds a :class:`SocialCostShape` for one run."""

    def build(self, params: Any) -> SocialCostShape: ...
