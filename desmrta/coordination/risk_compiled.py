"""The risk of eq. 2 as one compiled loop (``market.risk_backend = "numba"``).

:func:`desmrta.coordination.risk.path_risks` evaluates people × waypoints in about twenty
numpy passes, each writing a (N, W) temporary: at a hospital fleet's 20–60 tracks and
3 000–5 000 waypoints per planning step that is most of a run. Here the constant-velocity
prediction (the formulas of ``Tracker.predict_blocks``) and the closed-form overlap run
per (person, waypoint) in registers, summed into (path, person) as they go: the same
model, about half the CPU time of a 32-robot hospital run (docs/performance.md).

Per person the overlaps of all waypoints are computed first, four at a time in the CPU's
vector registers: that needs an ``exp`` the compiler can vectorise, so :func:`_exp` is one
(Cody–Waite reduction and a degree-13 polynomial, within 1 ulp of the C library's; the
library call is a scalar call per pair and was half the loop), and zero division is left
to IEEE arithmetic (``error_model="numpy"``: the Python model's check is a branch per
division). The sums then run over each path in waypoint order. They are sequential where
numpy's are pairwise, so results equal the numpy path's to ~1e-13 relative, not to the
last bit (tested); numpy stays the default and the reference.

numba compiles the loop on first use (about 2 s) and caches the machine code on disk
(``NUMBA_CACHE_DIR``, else next to this file or in the user's cache folder), so a study's
workers compile it once per machine.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from desmrta.interfaces import FloatArray

_KERNEL: Any = None

_LOG2E = 1.4426950408889634
#: ln 2 in two parts: n·_LN2_HI is exact for the |n| ≤ 1022 that occur (Cody–Waite)
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
#: 1.5·2⁵²: adding it rounds to an integer held in the low mantissa bits
_ROUND = 6755399441055744.0
_ROUND_BITS = 0x4338000000000000
#: the loop's exp is 0 below this (exp(-708) is 3.3e-308; below -708.4 it is subnormal)
_EXP_MIN = -708.0
#: and saturates above this (x = -m/2 ≤ 0 in the loop; a larger x would overflow 2ⁿ)
_EXP_MAX = 709.0
_C = tuple(1.0 / math.factorial(k) for k in range(14))


def _bits(x: float) -> int:
    """The IEEE 754 bits of ``x`` as a signed integer (compiled: a bit cast)."""
    return int(np.float64(x).view(np.int64))


def _from_bits(k: int) -> float:
    """The float whose IEEE 754 bits are ``k``'s low 64 (compiled: a bit cast of an int64,
    whose shifts wrap)."""
    return float(np.uint64(k & 0xFFFF_FFFF_FFFF_FFFF).view(np.float64))


def _exp(x: float) -> float:
    """exp(x) in operations a compiler vectorises (selects, no branches): 0 below
    ``_EXP_MIN``, NaN for NaN (as the C library's), exp(``_EXP_MAX``) above it."""
    ok = not x < _EXP_MIN  # NaN passes, and propagates through the arithmetic below
    x = x if ok else _EXP_MIN
    x = _EXP_MAX if x > _EXP_MAX else x
    t = x * _LOG2E + _ROUND
    n = t - _ROUND  # the nearest integer to x / ln 2
    r = (x - n * _LN2_HI) - n * _LN2_LO  # |r| ≤ ln 2 / 2
    y = _C[13]
    for k in range(12, -1, -1):  # Horner; a constant count, unrolled by the compiler
        y = y * r + _C[k]
    scale = _from_bits((_bits(t) - _ROUND_BITS + 1023) << 52)  # 2ⁿ
    return y * scale if ok else 0.0


def _compilable() -> None:
    """Teach numba the bit casts and the helpers (once, before the first compile)."""
    from llvmlite import ir  # type: ignore[import-untyped]
    from numba import types
    from numba.extending import intrinsic, overload, register_jitable

    @intrinsic
    def _cast_to_int(typingctx: Any, x: Any) -> Any:
        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            return builder.bitcast(args[0], ir.IntType(64))

        return types.int64(types.float64), codegen

    @intrinsic
    def _cast_to_float(typingctx: Any, k: Any) -> Any:
        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            return builder.bitcast(args[0], ir.DoubleType())

        return types.float64(types.int64), codegen

    # an intrinsic's typing context is numba's own argument (mypy counts it)
    overload(_bits)(lambda x: lambda x: _cast_to_int(x))  # type: ignore[call-arg]
    overload(_from_bits)(lambda k: lambda k: _cast_to_float(k))  # type: ignore[call-arg]
    register_jitable(inline="always")(_exp)


def available() -> bool:
    """Whether numba can be imported here."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def _kernel() -> Any:
    global _KERNEL
    if _KERNEL is None:
        import numba

        _compilable()
        _KERNEL = numba.njit(cache=True, nogil=True, error_model="numpy")(_loop)
    return _KERNEL


def _loop(
    x: FloatArray,
    p: FloatArray,
    t: FloatArray,
    q: float,
    ts: FloatArray,
    px: FloatArray,
    py: FloatArray,
    starts: np.ndarray,
    social: FloatArray,
    per_human: FloatArray,
    peak: FloatArray,
    v: FloatArray,
) -> None:  # pragma: no cover - run compiled; the same code in Python is tested below
    for h in range(x.shape[0]):
        s00, s01, s11 = social[h, 0, 0], social[h, 0, 1], social[h, 1, 1]
        det_s = s00 * s11 - s01 * s01
        x0, x1, x2, x3 = x[h, 0], x[h, 1], x[h, 2], x[h, 3]
        th = t[h]
        p00, p01, p11 = p[h, 0, 0], p[h, 0, 1], p[h, 1, 1]
        c02, c03, c13 = p[h, 0, 2] + p[h, 2, 0], p[h, 0, 3] + p[h, 2, 1], p[h, 1, 3] + p[h, 3, 1]
        p22, p23, p33 = p[h, 2, 2], p[h, 2, 3], p[h, 3, 3]
        # every waypoint's overlap: no branch, no call, no reduction, so it vectorises
        for w in range(ts.shape[0]):
            dt = ts[w] - th
            dt = dt if dt > 0.0 else 0.0
            mx = x0 + dt * x2
            my = x1 + dt * x3
            qd = q * (dt * dt * dt) / 3.0
            xx = p00 + dt * c02 + dt * dt * p22 + qd
            xy = p01 + dt * c03 + dt * dt * p23
            yy = p11 + dt * c13 + dt * dt * p33 + qd
            a, b, d = s00 + xx, s01 + xy, s11 + yy
            det_c = a * d - b * b
            dx, dy = px[w] - mx, py[w] - my
            m = (d * dx * dx - 2.0 * b * dx * dy + a * dy * dy) / det_c
            v[w] = math.sqrt(det_s / det_c) * _exp(-0.5 * m)
        # per path, its sum and peak in waypoint order
        for k in range(starts.shape[0] - 1):
            acc = 0.0
            top = 0.0
            for w in range(starts[k], starts[k + 1]):
                acc += v[w]
                if v[w] > top:
                    top = v[w]
            per_human[k, h] = acc
            peak[k, h] = top


def overlaps(
    counts: np.ndarray,
    pts: FloatArray,
    ts: FloatArray,
    state: tuple[FloatArray, FloatArray, FloatArray, float],
    social: FloatArray,
    *,
    compiled: bool = True,
) -> tuple[FloatArray, FloatArray]:
    """Summed and largest overlap (P, N) of each (path, person).

    Args:
        counts: (P,) waypoints per path; ``pts`` (W, 2) and ``ts`` (W,) are the paths'
            waypoints and arrival times, concatenated.
        state: the tracks' constant-velocity state: means (N, 4), covariances (N, 4, 4),
            times (N,) and the process noise q (a tracker's ``cv_state()``).
        social: (N, 2, 2) social covariance of each person.
        compiled: run the loop compiled (False: the same loop in Python, for the tests).
    """
    x, p, t, q = state
    n_paths, n_h = len(counts), len(x)
    per_human = np.zeros((n_paths, n_h))
    peak = np.zeros((n_paths, n_h))
    starts = np.concatenate(([0], np.cumsum(counts))).astype(np.int64)
    loop = _kernel() if compiled else _loop
    loop(
        np.ascontiguousarray(x, dtype=float),
        np.ascontiguousarray(p, dtype=float),
        np.ascontiguousarray(t, dtype=float),
        float(q),
        np.ascontiguousarray(ts, dtype=float),
        np.ascontiguousarray(pts[:, 0], dtype=float),
        np.ascontiguousarray(pts[:, 1], dtype=float),
        starts,
        np.ascontiguousarray(social, dtype=float),
        per_human,
        peak,
        np.empty(len(ts)),
    )
    return per_human, peak
