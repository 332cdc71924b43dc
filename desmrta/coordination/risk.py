"""Risk of planned paths given predicted people (SPEC §6, the paper's eq. 2), closed form.

For waypoint w (arrival time t_w) and person h, with the social Gaussian N of peak 1 and
covariance S, and the person's predicted position distribution 𝒩(μ_h(t_w), Σ_h(t_w)):

    ∬ N(x_w − x) p_h(x, t_w) dx = 2π·√det S · 𝒩(x_w; μ_h(t_w), S + Σ_h(t_w))

All paths of a planning step are flattened into one array of waypoints, so the whole
tasks × waypoints × people evaluation is one numpy pass (no Python loop over triples).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from desmrta.interfaces import BoolArray, FloatArray


@dataclass(frozen=True)
class PathRisk:
    """Risk of each path, and what ARBR needs beside it.

    Attributes:
        gamma: (P,) total risk per path.
        per_human: (P, N) risk contributed by each tracked person.
        sigma: (P,) social uncertainty: the largest speed among the people who impact the
            path (0 if none).
        impacts: (P, N) whether each person impacts each path: its overlap reaches
            ``impact_level`` at some waypoint.
    """

    gamma: FloatArray
    per_human: FloatArray
    sigma: FloatArray
    impacts: BoolArray


#: predicted position covariances: (N, W, 2, 2), or their entries (xx, xy, yy), each (N, W)
Covariances = FloatArray | tuple[FloatArray, FloatArray, FloatArray]


def gaussian_overlap(
    points: FloatArray, means: FloatArray, covs: Covariances, social_cov: FloatArray
) -> FloatArray:
    """Closed-form ∬ N(x_w − x) 𝒩(x; μ, Σ) dx for every (person, waypoint).

    Args:
        points: (W, 2) waypoints.
        means: (N, W, 2) predicted person positions at each waypoint's time.
        covs: predicted position covariances, (N, W, 2, 2) or their entries (xx, xy, yy).
        social_cov: (N, 2, 2) social Gaussian covariance S of each person.

    Returns:
        (N, W) overlaps (dimensionless; 1 when a point sits on a perfectly known person).
    """
    if isinstance(covs, tuple):
        xx, xy, yy = covs
    else:
        xx, xy, yy = covs[..., 0, 0], covs[..., 0, 1], covs[..., 1, 1]
    a = social_cov[:, None, 0, 0] + xx
    b = social_cov[:, None, 0, 1] + xy
    d = social_cov[:, None, 1, 1] + yy
    det_c = a * d - b * b
    dx = points[None, :, 0] - means[..., 0]
    dy = points[None, :, 1] - means[..., 1]
    # (dx, dy) C⁻¹ (dx, dy)ᵀ with the 2×2 inverse written out: no batched inv in the hot path
    m = (d * dx * dx - 2.0 * b * dx * dy + a * dy * dy) / det_c
    det_s = social_cov[:, 0, 0] * social_cov[:, 1, 1] - social_cov[:, 0, 1] ** 2
    return np.sqrt(det_s[:, None] / det_c) * np.exp(-0.5 * m)


def path_risks(
    paths: Sequence[FloatArray],
    times: Sequence[FloatArray],
    predict: object,
    social_cov: FloatArray,
    speeds: FloatArray,
    *,
    impact_level: float,
    compiled_state: tuple[FloatArray, FloatArray, FloatArray, float] | None = None,
) -> PathRisk:
    """Risk of each path (eq. 2), vectorised over paths × waypoints × people.

    Args:
        paths: waypoints (W_p, 2) of each path.
        times: arrival time (W_p,) at each waypoint.
        predict: ``times (T,) -> (means (N, T, 2), covariances)``, the covariances as
            (N, T, 2, 2) or their entries (a tracker's ``predict`` or ``predict_blocks``).
        social_cov: (N, 2, 2) social covariance S per tracked person.
        speeds: (N,) each tracked person's speed as σ reads it.
        impact_level: a person impacts a path when its overlap at one waypoint reaches
            this (the paper's "γ_h > 0", which a full Gaussian always meets: the costmap's
            cutoff over its peak gives it a meaning, docs/model.md).
        compiled_state: the tracks' constant-velocity state (a tracker's ``cv_state()``):
            given, the prediction and overlaps run as one compiled loop
            (:mod:`desmrta.coordination.risk_compiled`, ``market.risk_backend = "numba"``)
            and ``predict`` is not called.
    """
    n_paths = len(paths)
    n_h = len(speeds)
    if n_paths == 0 or n_h == 0:
        return PathRisk(
            np.zeros(n_paths),
            np.zeros((n_paths, n_h)),
            np.zeros(n_paths),
            np.zeros((n_paths, n_h), dtype=bool),
        )
    counts = np.array([len(p) for p in paths])
    pts = np.concatenate(paths)
    ts = np.concatenate(times)
    if compiled_state is not None:
        from desmrta.coordination.risk_compiled import overlaps

        per_human, peak = overlaps(counts, pts, ts, compiled_state, social_cov)
        return _summary(per_human, peak, speeds, impact_level)
    means, covs = predict(ts)  # type: ignore[operator]
    overlap = gaussian_overlap(pts, means, covs, social_cov)  # (N, W_total)
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    # reduceat only over non-empty paths: an empty path's start may equal the total number
    # of waypoints (out of range), and equal consecutive starts would not sum to zero
    nonempty = counts > 0
    per_human = np.zeros((n_paths, n_h))
    peak = np.zeros((n_paths, n_h))
    if nonempty.any():
        per_human[nonempty] = np.add.reduceat(overlap, starts[nonempty], axis=1).T  # (P, N)
        peak[nonempty] = np.maximum.reduceat(overlap, starts[nonempty], axis=1).T
    return _summary(per_human, peak, speeds, impact_level)


def _summary(
    per_human: FloatArray, peak: FloatArray, speeds: FloatArray, impact_level: float
) -> PathRisk:
    """γ, σ and impacts from each (path, person)'s summed and largest overlap (P, N)."""
    gamma = per_human.sum(axis=1)
    impacts = peak >= impact_level
    sigma = np.where(impacts, speeds[None, :], 0.0).max(axis=1)
    return PathRisk(gamma, per_human, sigma, impacts)
