"""The tracker's predict and update as one compiled loop (``tracking.backend = "compiled"``).

The batched filter (:func:`desmrta.people.tracking._predict` and ``_update``) runs about
twenty numpy operations per batch, and a fleet's batches are small: one per robot per
perception tick, a round of a few to a few dozen tracks. Each operation costs about a
microsecond whatever it computes, so they were 13 % of a 32-robot hospital run and 22 %
of the 32-robot scaling point (timed in the run, docs/performance.md). Here the same
formulas run per track in registers: the constant-velocity prediction in its block form
(x ← x + dt·v; P ← F P Fᵀ + Q written out by 2 × 2 blocks, as ``_predict`` does when the
steps differ), then the position update with the written-out 2 × 2 inverse, the short
form and the symmetrisation of ``_update``.

Sums run in a fixed order where numpy's matrix products (BLAS, with fused multiply-adds)
choose theirs, so the results equal the batched filter's to rounding (tested to 1e-13 of
a batch's largest entry), not always to the last bit; the batched filter stays the
default and the reference. numba compiles the loop on first use (about a second) and
caches it on disk, as :mod:`desmrta.coordination.risk_compiled` does.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from desmrta.interfaces import FloatArray

_KERNEL: Any = None


def _loop(
    x: FloatArray, p: FloatArray, dt: FloatArray, z: FloatArray, q: float, r: float
) -> tuple[FloatArray, FloatArray]:
    n = x.shape[0]
    xo = np.empty((n, 4))
    po = np.empty((n, 4, 4))
    pp = np.empty((4, 4))
    k0 = np.empty(4)
    k1 = np.empty(4)
    for k in range(n):
        d = dt[k]
        # predict: x ← F x; P ← F P Fᵀ + Q by 2 × 2 blocks [[a, b], [c, e]], per axis pair
        x0 = x[k, 0] + d * x[k, 2]
        x1 = x[k, 1] + d * x[k, 3]
        x2 = x[k, 2]
        x3 = x[k, 3]
        qa = q * d**3 / 3.0
        qb = q * d**2 / 2.0
        qc = q * d
        for i in range(2):
            for j in range(2):
                a = p[k, i, j]
                b = p[k, i, j + 2]
                c = p[k, i + 2, j]
                e = p[k, i + 2, j + 2]
                eye = 1.0 if i == j else 0.0
                pp[i, j] = a + d * (b + c) + d * d * e + qa * eye
                pp[i, j + 2] = b + d * e + qb * eye
                pp[i + 2, j] = c + d * e + qb * eye
                pp[i + 2, j + 2] = e + qc * eye
        # update with the position (z, noise r·I): S = P[:2, :2] + r·I, K = P[:, :2] S⁻¹
        s00 = pp[0, 0] + r
        s01 = pp[0, 1]
        s11 = pp[1, 1] + r
        det = s00 * s11 - s01 * s01
        i00 = s11 / det
        i01 = -s01 / det
        i11 = s00 / det
        y0 = z[k, 0] - x0
        y1 = z[k, 1] - x1
        for i in range(4):
            k0[i] = pp[i, 0] * i00 + pp[i, 1] * i01
            k1[i] = pp[i, 0] * i01 + pp[i, 1] * i11
        xo[k, 0] = x0 + (k0[0] * y0 + k1[0] * y1)
        xo[k, 1] = x1 + (k0[1] * y0 + k1[1] * y1)
        xo[k, 2] = x2 + (k0[2] * y0 + k1[2] * y1)
        xo[k, 3] = x3 + (k0[3] * y0 + k1[3] * y1)
        # P ← P − K P[:2, :], then symmetrised
        for i in range(4):
            for j in range(4):
                po[k, i, j] = pp[i, j] - (k0[i] * pp[0, j] + k1[i] * pp[1, j])
        for i in range(4):
            for j in range(i + 1, 4):
                s = 0.5 * (po[k, i, j] + po[k, j, i])
                po[k, i, j] = s
                po[k, j, i] = s
    return xo, po


def kernel() -> Any:
    """The compiled loop (compiled, or loaded from numba's cache, on first call)."""
    global _KERNEL
    if _KERNEL is None:
        import numba

        _KERNEL = numba.njit(cache=True, nogil=True, error_model="numpy")(_loop)
    return _KERNEL


def predict_update(
    x: FloatArray, p: FloatArray, dt: FloatArray, z: FloatArray, q: float, r: float
) -> tuple[FloatArray, FloatArray]:
    """``_update(*_predict(x, p, dt, q), z, r)`` of :mod:`desmrta.people.tracking`, compiled."""
    out: tuple[FloatArray, FloatArray] = kernel()(
        np.ascontiguousarray(x, dtype=float),
        np.ascontiguousarray(p, dtype=float),
        np.ascontiguousarray(dt, dtype=float),
        np.ascontiguousarray(z, dtype=float),
        float(q),
        float(r),
    )
    return out
