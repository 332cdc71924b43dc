"""The README's main job (the paper study and its report) on two commits, side by side.

    python benchmarks/compare.py --base REF [--head REF] [--repeat 3] [--jobs 2] [--json FILE]

Machines differ 2–4× from one session to the next, so a change's cost is measured against
the commit before it in the same run: each commit is exported (``git archive``) to a
temporary folder and its code run from there (``PYTHONPATH``, with this environment's
packages and plugin entry points, which name the same modules), the two alternating
repeat by repeat so that a busy spell of the machine falls on both. The distance fields
are computed once, in a warm-up pass, and shared. Prints the median wall time of each and
their ratio (head / base), and the same for CPU time (user + system of the job and its
workers): on a machine other jobs share, wall time measures the load as much as the code,
CPU time much less so.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CLI = "from desmrta.cli.main import main; main()"


def export(ref: str, into: Path) -> Path:
    """The tree of ``ref`` (a commit, or "WORKTREE" for the files as they are) in ``into``."""
    if ref == "WORKTREE":
        return ROOT
    into.mkdir(parents=True)
    archive = into.with_suffix(".tar")
    subprocess.run(
        ["git", "-C", str(ROOT), "archive", "--format=tar", "-o", str(archive), ref], check=True
    )
    with tarfile.open(archive) as tar:
        tar.extractall(into, filter="data")
    archive.unlink()
    return into


def _children_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def main_job(tree: Path, out: Path, jobs: int, env: dict[str, str]) -> tuple[float, float]:
    """Wall and CPU time of ``study run studies/paper.toml`` then ``report`` from ``tree``
    (CPU: the commands and every worker they waited for)."""
    e = {**env, "PYTHONPATH": f"{tree}{os.pathsep}{tree / 'plugins'}"}
    cpu0 = _children_cpu()
    t0 = time.perf_counter()
    for args in (
        ["study", "run", "studies/paper.toml", "--out", str(out), "--jobs", str(jobs)],
        ["report", str(out)],
    ):
        subprocess.run(
            [sys.executable, "-c", CLI, *args],
            cwd=tree,
            env=e,
            check=True,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    return time.perf_counter() - t0, _children_cpu() - cpu0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="the commit to compare against")
    ap.add_argument("--head", default="WORKTREE", help="default: the files as they are")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="desmrta-compare-") as tmp:
        d = Path(tmp)
        trees = {"base": export(args.base, d / "base"), "head": export(args.head, d / "head")}
        env = {**os.environ, "DESMRTA_CACHE_DIR": str(d / "fields")}
        for name, tree in trees.items():  # warm-up: fields, byte code
            main_job(tree, d / f"warm-{name}", args.jobs, env)
        times: dict[str, list[float]] = {"base": [], "head": []}
        cpus: dict[str, list[float]] = {"base": [], "head": []}
        for i in range(args.repeat):
            order = ("base", "head") if i % 2 == 0 else ("head", "base")
            for name in order:
                wall, cpu = main_job(trees[name], d / f"{name}-{i}", args.jobs, env)
                times[name].append(wall)
                cpus[name].append(cpu)
                # each figure as it comes: a run cut short still leaves its measurements
                print(
                    f"{name} {i}: {wall:.1f} s wall, {cpu:.1f} s CPU", file=sys.stderr, flush=True
                )
    med = {k: statistics.median(v) for k, v in times.items()}
    med_cpu = {k: statistics.median(v) for k, v in cpus.items()}
    result = {
        "base": args.base,
        "head": args.head,
        "jobs": args.jobs,
        "repeat": args.repeat,
        "wall_s": times,
        "cpu_s": cpus,
        "median_s": med,
        "median_cpu_s": med_cpu,
        "ratio_head_over_base": med["head"] / med["base"],
        "cpu_ratio_head_over_base": med_cpu["head"] / med_cpu["base"],
    }
    print(
        f"paper study + report, {args.jobs} jobs, median of {args.repeat}: "
        f"base {args.base} {med['base']:.1f} s, head {args.head} {med['head']:.1f} s, "
        f"head / base {result['ratio_head_over_base']:.2f}; CPU base {med_cpu['base']:.1f} s, "
        f"head {med_cpu['head']:.1f} s, head / base {result['cpu_ratio_head_over_base']:.2f}"
    )
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
