"""The risk of eq. 2 as one compiled loop (``market.risk_backend = "numba"``).

:func:`desmrta.coordination.risk.path_risks` evaluates people × waypoints in about twenty
numpy passes, each writing a (N, W) temporary: at a hospital fleet's 20–60 tracks and
3 000–5 000 waypoints per planning step that is most of a run. Here the constant-velocity
prediction (the formulas of ``Tracker.predict_blocks``) and the closed-form overlap run
per (person, waypoint) in registers, summed into (path, person) as they go: the same
model, about half the CPU time of a 32-robot hospital run (docs/performance.md). The sums
are sequential where numpy's are pairwise and the compiled ``exp`` is LLVM's, so results equal
the numpy path's to ~1e-13 relative, not to the last bit (tested); numpy stays the default
and the reference.

numba compiles the loop on first use (about 2 s) and caches the machine code on disk
(``NUMBA_CACHE_DIR``, else next to this file or in the user's cache folder), so a study's
workers compile it once per machine.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from desmrta.interfaces import FloatArray

_KERNEL: Any = None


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

        _KERNEL = numba.njit(cache=True, nogil=True)(_loop)
    return _KERNEL


def _loop(
    x: FloatArray,
    p: FloatArray,
    t: FloatArray,
    q: float,
    ts: FloatArray,
    pts: FloatArray,
    starts: np.ndarray,
    social: FloatArray,
    per_human: FloatArray,
    peak: FloatArray,
) -> None:  # pragma: no cover - run compiled; the same code in Python is tested below
    # per (person, path) the sum and the peak run in registers over the path's waypoints,
    # in waypoint order (the sums of a scatter into per_human by waypoint, bit for bit):
    # with no store in the inner loop the person's state stays in registers too (16 %
    # less time than the scatter, on a fleet-32 run's calls)
    for h in range(x.shape[0]):
        s00, s01, s11 = social[h, 0, 0], social[h, 0, 1], social[h, 1, 1]
        det_s = s00 * s11 - s01 * s01
        x0, x1, x2, x3 = x[h, 0], x[h, 1], x[h, 2], x[h, 3]
        th = t[h]
        p00, p01, p11 = p[h, 0, 0], p[h, 0, 1], p[h, 1, 1]
        c02, c03, c13 = p[h, 0, 2] + p[h, 2, 0], p[h, 0, 3] + p[h, 2, 1], p[h, 1, 3] + p[h, 3, 1]
        p22, p23, p33 = p[h, 2, 2], p[h, 2, 3], p[h, 3, 3]
        for k in range(starts.shape[0] - 1):
            acc = 0.0
            top = 0.0
            for w in range(starts[k], starts[k + 1]):
                dt = max(ts[w] - th, 0.0)
                mx = x0 + dt * x2
                my = x1 + dt * x3
                qd = q * dt**3 / 3.0
                xx = p00 + dt * c02 + dt * dt * p22 + qd
                xy = p01 + dt * c03 + dt * dt * p23
                yy = p11 + dt * c13 + dt * dt * p33 + qd
                a, b, d = s00 + xx, s01 + xy, s11 + yy
                det_c = a * d - b * b
                dx, dy = pts[w, 0] - mx, pts[w, 1] - my
                m = (d * dx * dx - 2.0 * b * dx * dy + a * dy * dy) / det_c
                v = np.sqrt(det_s / det_c) * np.exp(-0.5 * m)
                acc += v
                if v > top:
                    top = v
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
        np.ascontiguousarray(pts, dtype=float),
        starts,
        np.ascontiguousarray(social, dtype=float),
        per_human,
        peak,
    )
    return per_human, peak
