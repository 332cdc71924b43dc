"""Instruction counts of the hot paths under valgrind's callgrind: load-independent figures
CI can gate on (wall-clock time is reported, never gated).

    python benchmarks/icount.py [--check] [--update-baseline] [--json FILE]

Each workload runs in its own ``valgrind --tool=callgrind`` process after the same set-up
(imports, inputs, one warm-up call); a set-up-only process is subtracted, so the count is
the workload's own. With ``--check`` the counts are compared with
``benchmarks/icount-baseline.json`` and a growth beyond 3 % fails (exit 1); the gate is
skipped, with a note, when the baseline was recorded with other versions of Python or the
numeric libraries (their code is in the count too).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
BASELINE = Path(__file__).with_name("icount-baseline.json")
TOLERANCE = 0.03
WORKLOADS = {"risk": 60, "tracking": 100, "fmm": 1, "run": 2}

CHILD = r"""
import sys
import numpy as np
name, n = sys.argv[1], int(sys.argv[2])
root = sys.argv[3]
sys.path.insert(0, root)
from pathlib import Path
import shapely
from desmrta.api import run_scenario
from desmrta.maps.fields import compute_field
from desmrta.maps.grid import rasterise
from desmrta.coordination.risk import path_risks
from desmrta.spec.model import TrackingSpec
from desmrta.people.tracking import Tracker
from desmrta.spec.world import World

rng = np.random.default_rng(0)
paths = [rng.uniform(0, 40, (160, 2)) for _ in range(5)]
times = [np.linspace(0, 80, 160) for _ in range(5)]
m0 = rng.uniform(0, 40, (12, 2)); vel = rng.normal(0, 1, (12, 2))
s = np.broadcast_to(np.eye(2) * 0.25, (12, 2, 2)).copy()
speeds = np.hypot(vel[:, 0], vel[:, 1])
def predict(ts):
    return (m0[:, None, :] + ts[None, :, None] * vel[:, None, :],
            np.broadcast_to(np.eye(2) * 0.1, (12, len(ts), 2, 2)) * (1 + ts[None, :, None, None]))
tr = Tracker(TrackingSpec()); ids = [f"h{i}" for i in range(12)]
zs = rng.normal(0, 1, (1000, 12, 2)); tr.update(0.0, ids, zs[0])
box = shapely.box(0, 0, 40, 20)
grid = rasterise(World("b", Path("."), box, box.boundary, content_hash="b"), 0.05, 0.375)
scenario = Path(root) / "worlds" / "arena-r1" / "r-i.toml"
work = {
    "risk": lambda i: path_risks(paths, times, predict, s, speeds, impact_level=10 / 77),
    "tracking": lambda i: tr.update(0.1 * (i + 1), ids, zs[i + 1]),
    "fmm": lambda i: compute_field(grid, (35.0, 15.0)),
    "run": lambda i: run_scenario(scenario, strategy="arbr", perception="conic", seed=1),
}
# the same set-up for every workload (all warm-ups: lazy imports, caches), so one
# set-up-only process serves as the base of them all
for key, fn in work.items():
    fn(998 if key == "tracking" else 0)
if name != "setup":
    for i in range(n):
        work[name](i)
"""


def versions() -> dict[str, str]:
    import numpy
    import scipy
    import shapely
    import simpy

    return {
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "shapely": shapely.__version__,
        "simpy": simpy.__version__,
        "machine": platform.machine(),
        # numpy picks its SIMD kernels by CPU: another model may run other code
        "cpu": _cpu_model(),
    }


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def count(name: str, n: int) -> int:
    # OpenBLAS worker threads spin while they wait for work, and under valgrind how long
    # they spin depends on the thread scheduling: tens of millions of instructions that
    # differ from one process to the next; one thread makes the count deterministic
    env = dict(
        os.environ,
        PYTHONHASHSEED="0",
        DESMRTA_CACHE_DIR="",
        OPENBLAS_NUM_THREADS="1",
        OMP_NUM_THREADS="1",
    )
    env.pop("OPENBLAS_CORETYPE", None)
    # address-space randomisation moves the interpreter's allocations, and with them a few
    # hundred thousand instructions per process; without it two set-ups agree to 0.04 %
    norand = ["setarch", platform.machine(), "-R"] if shutil.which("setarch") else []
    proc = subprocess.run(
        [
            *norand,
            "valgrind",
            "--tool=callgrind",
            "--callgrind-out-file=/dev/null",
            sys.executable,
            "-c",
            CHILD,
            name,
            str(n),
            str(ROOT),
        ],
        capture_output=True,
        text=True,
        env=env,
        check=False,
        timeout=900,
    )
    m = re.search(r"Collected\s*:\s*(\d+)", proc.stderr)
    if proc.returncode != 0 or m is None:
        raise RuntimeError(f"callgrind run of {name} failed:\n{proc.stderr[-2000:]}")
    return int(m.group(1))


def measure() -> dict[str, int]:
    out = {}
    base = count("setup", 0)
    for name, n in WORKLOADS.items():
        out[name] = round((count(name, n) - base) / n)
        print(f"{name}: {out[name]:,} instructions per call", flush=True)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="fail on > 3 % growth over the baseline")
    ap.add_argument("--update-baseline", action="store_true")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    if shutil.which("valgrind") is None:
        print("icount: valgrind is not installed; instruction counts skipped")
        return 0
    counts = measure()
    result: dict[str, Any] = {"versions": versions(), "counts": counts}
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    if args.update_baseline:
        BASELINE.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
        print(f"icount: baseline written to {BASELINE}")
        return 0
    if not args.check:
        return 0
    if not BASELINE.exists():
        print("icount: no baseline; run with --update-baseline")
        return 0
    base = json.loads(BASELINE.read_text(encoding="utf-8"))
    if base.get("versions") != result["versions"]:
        print(
            f"icount: baseline recorded with {base.get('versions')}, now {result['versions']}: "
            "not gating (rerun --update-baseline on this environment)"
        )
        return 0
    grown = _report(counts, base["counts"])
    if grown:
        # a regression must show twice: the interpreter's own bookkeeping (allocator
        # arenas, GC timing) moves a count a little from one process to the next
        print("icount: measuring again to confirm " + ", ".join(grown))
        again = measure()
        grown = [n for n in _report(again, base["counts"]) if n in grown]
    return 1 if grown else 0


def _report(counts: dict[str, int], ref_counts: dict[str, int]) -> list[str]:
    grown = []
    for name, value in counts.items():
        ref = ref_counts.get(name)
        if not ref:
            continue
        growth = value / ref - 1.0
        flag = "REGRESSION" if growth > TOLERANCE else "ok"
        print(f"icount: {name}: {value:,} vs baseline {ref:,} ({growth:+.1%}) {flag}")
        if growth > TOLERANCE:
            grown.append(name)
    return grown


if __name__ == "__main__":
    sys.exit(main())
