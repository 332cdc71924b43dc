"""The social cost check: a positive amplitude and SPD covariances of shape (H, 2, 2)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from desmrta.plugins import Registries
from desmrta.testing.base import Subject, check_params, check_runs, is_real, with_plugin
from desmrta.testing.tiny import scenario_file


def check_social_cost(
    model: Any,
    name: str = "social-cost-under-check",
    *,
    params: Mapping[str, Any] | None = None,
    registries: Registries | None = None,
    run: bool = True,
    provider: str = "",
) -> None:
    """Check a :class:`~desmrta.interfaces.SocialCostModel`.

    Verifies ``Params``; that ``build(params)`` gives a shape with a finite ``amplitude``
    > 0, a ``cutoff`` in (0, amplitude], a ``costmap`` that is 0 or within [cutoff,
    amplitude] everywhere, ``amplitude`` at a standing person's centre and 0 for absent
    people, and ``covariances(humans_vel)`` returning finite, symmetric, positive definite
    (H, 2, 2) arrays for H = 0, 1 and several people, still or walking, without modifying
    its input, deterministically; and, with ``run``, that a run of the tiny scenario with it
    (strategy ``arbr`` if installed, which computes risk from it) is sound and deterministic.

    Raises:
        ConformanceError: the first thing that failed.
    """
    s = Subject("social cost model", name, provider)
    parsed = check_params(s, model, params)
    build = s.method(model, "build", "the model")
    vel = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, -0.4], [-1.2, 0.9], [1e-9, 0.0]])
    for p in (parsed, None):
        shape = s.call("build(params)", build, p)
        amplitude = s.call("shape.amplitude", getattr, shape, "amplitude")
        if not is_real(amplitude) or not math.isfinite(amplitude) or amplitude <= 0:
            s.fail(f"amplitude = {amplitude!r}: expected a finite number > 0")
        cutoff = s.call("shape.cutoff", getattr, shape, "cutoff")
        if not is_real(cutoff) or not math.isfinite(cutoff) or not 0 < cutoff <= amplitude:
            s.fail(f"cutoff = {cutoff!r}: expected a finite number in (0, amplitude]")
        _check_costmap(s, shape, float(cutoff), float(amplitude), vel)
        covariances = s.method(shape, "covariances", "the shape build() returned")
        for v in (vel, vel[:1], np.zeros((0, 2))):
            given = v.copy()
            call = f"covariances(humans_vel of shape {v.shape})"
            cov = s.call(call, covariances, given)
            if not isinstance(cov, np.ndarray) or cov.shape != (len(v), 2, 2):
                s.fail(
                    f"{call} returned {getattr(cov, 'shape', type(cov).__name__)}: "
                    f"expected ({len(v)}, 2, 2)"
                )
            if not np.array_equal(given, v):
                s.fail(f"{call} modified humans_vel")
            if not np.isfinite(cov).all():
                s.fail(f"{call} has non-finite entries")
            if not np.allclose(cov, np.swapaxes(cov, -1, -2), rtol=1e-9, atol=1e-12):
                s.fail(f"{call} is not symmetric")
            if len(v) and (np.linalg.eigvalsh(cov).min(axis=-1) <= 0).any():
                s.fail(f"{call} is not positive definite")
            again = covariances(v.copy())
            if not np.array_equal(cov, again):
                s.fail(f"{call} is not deterministic")
    if run:
        regs = with_plugin(registries, "social_cost", name, model)
        strategy = "arbr" if "arbr" in regs.strategies else "greedy"
        tables = {name: params} if params else None
        with scenario_file(None, social_cost=name, strategy=strategy, params=tables) as path:
            check_runs(s, path, regs)


def _check_costmap(
    s: Subject, shape: Any, cutoff: float, amplitude: float, vel: np.ndarray
) -> None:
    costmap = s.method(shape, "costmap", "the shape build() returned")
    rng = np.random.default_rng(0)
    people = rng.uniform(-2.0, 2.0, (len(vel), 2))
    people[-1] = np.nan  # an absent person
    points = np.vstack([rng.uniform(-3.0, 3.0, (50, 2)), people[:1]])
    call = f"costmap(points of shape {points.shape}, people {people.shape})"
    vals = s.call(call, costmap, points, people, vel)
    if not isinstance(vals, np.ndarray) or vals.shape != (len(points),):
        got = getattr(vals, "shape", type(vals).__name__)
        s.fail(f"{call} returned {got}: expected ({len(points)},)")
    if not np.isfinite(vals).all():
        s.fail(f"{call} has non-finite values")
    inside = vals[vals != 0]
    if (inside < cutoff - 1e-9).any() or (inside > amplitude + 1e-9).any():
        s.fail(f"{call} has values outside {{0}} ∪ [cutoff, amplitude]")
    still = s.call("costmap at a standing person", costmap, people[:1], people[:1], 0 * vel[:1])
    if not np.allclose(still, amplitude, rtol=0.02):
        s.fail(f"costmap at a standing person's centre is {still!r}: expected about {amplitude}")
    absent = s.call("costmap of an absent person", costmap, points[:3], people[-1:], vel[:1])
    if np.any(absent != 0):
        s.fail("costmap of an absent (NaN) person is not 0")
