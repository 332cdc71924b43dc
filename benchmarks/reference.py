"""A fixed reference workload, timed in the same run as every benchmark figure.

These machines differ by 2-4x from one session to the next, so a wall time alone says
little. The reference does what a desmrta run does most of, in fixed amounts: SimPy
events (a process waking on timeouts), small numpy calls (4x4 and 12-element arrays, as
the tracker and the risk kernel make), and plain Python (dict and list work, as the
market's bookkeeping). It never changes with desmrta's code, so a figure divided by it
compares across sessions and machines. About 0.1 s on the development machine.

    python benchmarks/reference.py      # prints its median time
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Generator

import numpy as np
import simpy

#: Bump only if the workload itself changes; ratios across versions do not compare.
VERSION = 1


def _simpy_part() -> None:
    env = simpy.Environment()

    def ticker(env: simpy.Environment, dt: float) -> Generator[simpy.Event, None, None]:
        for _ in range(4000):
            yield env.timeout(dt)

    for k in range(4):
        env.process(ticker(env, 0.1 + 0.01 * k))
    env.run()


def _numpy_part() -> None:
    rng = np.random.default_rng(12345)
    f = np.eye(4) + 0.1 * np.diag(np.ones(2), 2)
    p = np.eye(4)
    x = rng.normal(size=(12, 4))
    for _ in range(2500):
        p = f @ p @ f.T + 0.01 * np.eye(4)
        s = p[:2, :2] + 0.05 * np.eye(2)
        k = p[:, :2] @ np.linalg.inv(s)
        x = x + (x[:, :2] @ k.T) * 1e-3
        p = p - k @ p[:2, :]
    if not np.isfinite(x).all():  # keep the work from being optimised into nothing
        raise RuntimeError("reference workload diverged")


def _python_part() -> None:
    table: dict[tuple[int, int], float] = {}
    for i in range(300):
        for j in range(100):
            table[(i, j)] = (i * 31 + j * 7) % 97 / 97.0
    best = sorted(table.items(), key=lambda kv: kv[1])[:50]
    if len(best) != 50:
        raise RuntimeError("reference workload broken")


def run_once() -> float:
    """Wall time of one pass of the reference workload, in seconds."""
    t0 = time.perf_counter()
    _simpy_part()
    _numpy_part()
    _python_part()
    return time.perf_counter() - t0


def reference_s(repeat: int = 7) -> float:
    """Median wall time of the reference workload over ``repeat`` passes, after one
    warm-up pass."""
    run_once()
    return statistics.median(run_once() for _ in range(repeat))


def reference_cpu_s(repeat: int = 7) -> float:
    """:func:`reference_s` in process time: for figures timed in process time."""
    run_once()
    samples = []
    for _ in range(repeat):
        t0 = time.process_time()
        run_once()
        samples.append(time.process_time() - t0)
    return statistics.median(samples)


if __name__ == "__main__":
    print(f"reference workload v{VERSION}: {reference_s() * 1e3:.1f} ms (median of 7)")
