"""desmrta's benchmark suite: one entry point, medians over repeats after a warm-up.

    python benchmarks/run.py [--quick | --ci] [--json FILE] [--markdown docs/performance.md]

Measures the hot paths against their reference implementations in the same run, whole
runs of every shipped scenario and code, and study throughput. It fails (exit 1) only
when a benchmark itself breaks, never because the machine is slow.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
import json
import os
import platform
import resource
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def timeit(fn: Callable[[], Any], *, repeat: int, warmup: int = 1) -> float:
    """Median wall time of ``fn`` over ``repeat`` calls, after ``warmup`` calls."""
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples)


# --- hot paths ------------------------------------------------------------------------------


def bench_risk(quick: bool) -> dict[str, Any]:
    from desmrta.coordination.risk import gaussian_overlap, path_risks

    rng = np.random.default_rng(0)
    n_tasks, n_wp, n_h = 5, 160, 12
    paths = [rng.uniform(0, 40, (n_wp, 2)) for _ in range(n_tasks)]
    times = [np.linspace(0, 80, n_wp) for _ in range(n_tasks)]
    means0 = rng.uniform(0, 40, (n_h, 2))
    vel = rng.normal(0, 1, (n_h, 2))
    s = np.broadcast_to(np.eye(2) * 0.25, (n_h, 2, 2)).copy()

    def predict(ts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        mean = means0[:, None, :] + ts[None, :, None] * vel[:, None, :]
        cov = np.broadcast_to(np.eye(2) * 0.1, (n_h, len(ts), 2, 2)) * (1 + ts[None, :, None, None])
        return mean, cov

    speeds = np.hypot(vel[:, 0], vel[:, 1])
    triples = n_tasks * n_wp * n_h
    repeat = 20 if quick else 200
    full = timeit(
        lambda: path_risks(paths, times, predict, s, speeds, impact_level=10 / 77), repeat=repeat
    )
    pts = np.concatenate(paths)
    ts = np.concatenate(times)
    mean, cov = predict(ts)

    def reference() -> None:
        # the floor: the closed form alone, inputs already gathered, batched inverse
        c = s[:, None] + cov
        inv = np.linalg.inv(c)
        d = pts[None] - mean
        m = np.einsum("nwi,nwij,nwj->nw", d, inv, d)
        np.sqrt(np.linalg.det(s)[:, None] / np.linalg.det(c)) * np.exp(-0.5 * m)

    ref = timeit(reference, repeat=repeat)
    kernel = timeit(lambda: gaussian_overlap(pts, mean, cov, s), repeat=repeat)
    return {
        "triples": triples,
        "path_risks_ns_per_triple": full / triples * 1e9,
        "kernel_ns_per_triple": kernel / triples * 1e9,
        "reference_ns_per_triple": ref / triples * 1e9,
        "ratio_full_to_reference": full / ref,
    }


def bench_tracking(quick: bool) -> dict[str, Any]:
    from filterpy.kalman import KalmanFilter

    from desmrta.people.tracking import Tracker, process_noise, transition
    from desmrta.spec.model import TrackingSpec

    n = 12
    spec = TrackingSpec()
    rng = np.random.default_rng(1)
    ids = [f"h{i}" for i in range(n)]

    def stepper(tr: Tracker) -> Callable[[], None]:
        """One perception tick of ``tr`` per call, everyone seen (after a first tick)."""
        tr.update(0.0, ids, rng.normal(0, 1, (n, 2)))
        t = [0.0]

        def step() -> None:
            t[0] += 0.1
            tr.update(t[0], ids, rng.normal(0, 1, (n, 2)))

        return step

    step = stepper(Tracker(spec))
    # the same tracker with its predict and update compiled (tracking.backend = "compiled")
    step_compiled = stepper(Tracker(dataclasses.replace(spec, backend="compiled")))

    filters = []
    for _ in range(n):
        kf = KalmanFilter(dim_x=4, dim_z=2)
        kf.x = np.zeros(4)
        kf.P = np.diag([spec.noise_m**2] * 2 + [1.0, 1.0])
        kf.F = transition(np.array([0.1]))[0]
        kf.Q = process_noise(np.array([0.1]), spec.process_noise)[0]
        kf.H = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
        kf.R = np.eye(2) * spec.noise_m**2
        filters.append(kf)
    zs = rng.normal(0, 1, (n, 2))

    def step_filterpy() -> None:
        for kf, z in zip(filters, zs, strict=True):
            kf.predict()
            kf.update(z)

    repeat = 50 if quick else 500
    step_compiled()  # compiled (or loaded from numba's cache) before timing
    batched = timeit(step, repeat=repeat)
    compiled = timeit(step_compiled, repeat=repeat)
    reference = timeit(step_filterpy, repeat=repeat)
    return {
        "people": n,
        "batched_us_per_tick": batched * 1e6,
        "compiled_us_per_tick": compiled * 1e6,
        "filterpy_us_per_tick": reference * 1e6,
        "speedup": reference / batched,
        "compiled_speedup": reference / compiled,
    }


def bench_fmm(quick: bool) -> dict[str, Any]:
    import shapely

    from desmrta.maps.fields import FieldCache, compute_field
    from desmrta.maps.grid import rasterise
    from desmrta.spec.world import World

    box = shapely.box(0, 0, 40, 20)
    world = World("bench", Path("."), box, box.boundary, content_hash="bench")
    grid = rasterise(world, 0.05, 0.375)
    solve = timeit(lambda: compute_field(grid, (35.0, 15.0)), repeat=3 if quick else 10)
    with tempfile.TemporaryDirectory() as d:
        cache = FieldCache(directory=d)
        cache.get(grid, (35.0, 15.0))
        cold = FieldCache(directory=d)
        disk = timeit(lambda: FieldCache(directory=d).get(grid, (35.0, 15.0)), repeat=5)
        mem = timeit(lambda: cold.get(grid, (35.0, 15.0)), repeat=100)
    return {
        "grid_cells": int(grid.navigable.size),
        "solve_ms": solve * 1e3,
        "disk_hit_ms": disk * 1e3,
        "memory_hit_us": mem * 1e6,
    }


def bench_event_loop(quick: bool) -> dict[str, Any]:
    import simpy

    n = 20_000 if quick else 200_000

    def proc(env: simpy.Environment) -> Any:
        for _ in range(n):
            yield env.timeout(0.1)

    def run() -> None:
        env = simpy.Environment()
        env.process(proc(env))
        env.run()

    dt_s = timeit(run, repeat=3)
    return {"events": n, "events_per_s": n / dt_s}


# --- whole runs and studies --------------------------------------------------------------------


def scenario_files(quick: bool = False) -> list[Path]:
    """Every shipped scenario (a TOML file with robots); ``quick``: the paper's only."""
    import tomllib

    out = []
    for p in sorted((ROOT / "worlds").glob("*/*.toml")):
        with p.open("rb") as fh:
            if "robots" not in tomllib.load(fh):
                continue  # a world's own metadata (world.toml, spots.toml)
        if quick and p.parent.name not in ("arena-r1", "arena-r2", "ipol"):
            continue
        out.append(p)
    return out


def bench_runs(quick: bool) -> list[dict[str, Any]]:
    from desmrta.api import run_scenario

    codes = [
        ("non-adaptive", "global"),
        ("non-adaptive", "conic"),
        ("arbr", "global"),
        ("arbr", "conic"),
    ]
    out = []
    for path in scenario_files(quick):
        for strategy, perception in codes[:2] if quick else codes:
            seeds = range(2 if quick else 5)
            run_scenario(path, strategy=strategy, perception=perception, seed=0)  # warm caches
            walls, sims = [], []
            for seed in seeds:
                t0 = time.perf_counter()
                o = run_scenario(path, strategy=strategy, perception=perception, seed=seed)
                walls.append(time.perf_counter() - t0)
                sims.append(o.record["sim_time_s"])
            wall = statistics.median(walls)
            out.append(
                {
                    "scenario": str(path.relative_to(ROOT)),
                    "strategy": strategy,
                    "perception": perception,
                    "wall_ms": wall * 1e3,
                    "sim_s": statistics.median(sims),
                    "real_time_factor": statistics.median(sims) / wall,
                    "runs_per_s": 1.0 / wall,
                }
            )
    return out


def bench_navigation(quick: bool) -> dict[str, Any]:
    """W-2-12-1 under ``fmm`` (halt only, the reference) and ``fmm-dwa`` (a DWA tick per
    robot at 10 Hz), same seeds and codes, in one run: the ratio is what issue 13 gates on
    (≤ 2×). Each seed and code runs under both models back to back (a change of load hits
    both alike), timed in wall and process time; the reference workload
    (``benchmarks/reference.py``) is timed before and after, for figures that compare
    across sessions; and the compiled tick's compile time is measured in fresh processes:
    one run with an empty numba cache, then one with the cache it filled."""
    import subprocess

    # this script's folder is on sys.path when it runs; mypy does not search it
    from reference import reference_cpu_s, reference_s  # type: ignore[import-not-found]

    from desmrta.api import run_scenario

    path = ROOT / "worlds" / "ipol" / "w-2-12-1.toml"
    seeds = range(2 if quick else 5)
    codes = [("non-adaptive", "global"), ("arbr", "conic")]
    models = ("fmm", "fmm-dwa")
    out: dict[str, Any] = {"scenario": str(path.relative_to(ROOT))}

    ref_wall = [reference_s()]
    ref_cpu = [reference_cpu_s()]
    walls: dict[str, list[float]] = {m: [] for m in models}
    cpus: dict[str, list[float]] = {m: [] for m in models}
    sims: dict[str, list[float]] = {m: [] for m in models}
    for strategy, perception in codes:
        for model in models:  # warm-up: fields, the compiled tick (from its disk cache)
            over = [f'navigation.model="{model}"']
            run_scenario(path, strategy=strategy, perception=perception, overrides=over)
        for seed in seeds:
            for model in models:
                over = [f'navigation.model="{model}"']
                t0, c0 = time.perf_counter(), time.process_time()
                o = run_scenario(
                    path, strategy=strategy, perception=perception, seed=seed, overrides=over
                )
                walls[model].append(time.perf_counter() - t0)
                cpus[model].append(time.process_time() - c0)
                sims[model].append(o.record["sim_time_s"])
    ref_wall.append(reference_s())
    ref_cpu.append(reference_cpu_s())
    out["reference_ms"] = statistics.median(ref_wall) * 1e3
    out["reference_cpu_ms"] = statistics.median(ref_cpu) * 1e3
    for model in models:
        wall_ms = statistics.median(walls[model]) * 1e3
        cpu_ms = statistics.median(cpus[model]) * 1e3
        out[model] = {
            "wall_ms": wall_ms,
            "cpu_ms": cpu_ms,
            "sim_s": statistics.median(sims[model]),
            "wall_per_sim_s_ms": 1e3 * sum(walls[model]) / sum(sims[model]),
            "wall_to_reference": wall_ms / out["reference_ms"],
            "cpu_to_reference": cpu_ms / out["reference_cpu_ms"],
        }
    out["ratio"] = out["fmm-dwa"]["wall_ms"] / out["fmm"]["wall_ms"]
    out["ratio_cpu"] = out["fmm-dwa"]["cpu_ms"] / out["fmm"]["cpu_ms"]
    # per simulated second: fmm-dwa's missions differ in length (detours, no halts)
    out["ratio_per_sim_s"] = out["fmm-dwa"]["wall_per_sim_s_ms"] / out["fmm"]["wall_per_sim_s_ms"]
    # the compiled tick's compile time: a run in a fresh process with an empty numba cache
    # against one with the cache that run filled
    code = (
        "from desmrta.api import run_scenario; "
        f"run_scenario({str(path)!r}, seed=0, overrides=['navigation.model=\"fmm-dwa\"'])"
    )
    with tempfile.TemporaryDirectory() as d:
        env = {**os.environ, "NUMBA_CACHE_DIR": d}
        fresh = []
        for _ in range(2):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-c", code], env=env, check=True)
            fresh.append(time.perf_counter() - t0)
    out["compile_s"] = fresh[0] - fresh[1]
    out["process_cached_s"] = fresh[1]
    return out


def bench_reactive(quick: bool, horizon_s: float | None = None) -> dict[str, Any]:
    """Scripted people against their JuPedSim twins (issue 13), in one run: W-2-12-1 and
    the 50-person hospital crowd, process time per simulated second of whole runs (load,
    build, simulate), beside the reference workload timed in the same run. ``horizon_s``
    cuts the hospital runs short (``--ci``: CI checks that the benchmark runs, and the two
    whole hospital runs were 50 s of its 15 minutes)."""
    from reference import reference_cpu_s

    from desmrta.api import run_scenario

    pairs = [
        ("ipol/w-2-12-1.toml", "ipol/w-2-12-1-reactive.toml", range(2 if quick else 5)),
        (
            "aws-hospital/crowd-50.toml",
            "aws-hospital/crowd-50-reactive.toml",
            range(1 if quick else 3),
        ),
    ]
    before = reference_cpu_s()
    rows = []
    for files in pairs:
        for name in files[:2]:
            path = ROOT / "worlds" / name
            run_scenario(path, seed=0, overrides=["time_limit_s=5.0"])  # warm caches
            cpus, sims = [], []
            cut = [f"time_limit_s={horizon_s}"] if horizon_s and "hospital" in name else []
            for seed in files[2]:
                t0 = time.process_time()
                o = run_scenario(path, seed=seed, overrides=cut)
                cpus.append(time.process_time() - t0)
                sims.append(o.record["sim_time_s"])
            rows.append(
                {
                    "scenario": f"worlds/{name}",
                    "runs": len(cpus),
                    "cpu_per_sim_s": sum(cpus) / sum(sims),
                    "sim_s": statistics.median(sims),
                }
            )
    ref = (before + reference_cpu_s()) / 2
    for row in rows:
        row["real_time_factor"] = 1.0 / row["cpu_per_sim_s"]
        row["per_reference"] = row["cpu_per_sim_s"] / ref
    return {"reference_cpu_s": ref, "rows": rows}


def bench_study(quick: bool) -> list[dict[str, Any]]:
    from desmrta.study.runner import run_study

    study = ROOT / "studies" / "paper-arenas.toml"
    out = []
    executors = [("local", 1), ("local", 2)] + ([] if quick else [("dask", 2)])
    for executor, jobs in executors:
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            res = run_study(
                study,
                Path(d) / "out",
                jobs=jobs,
                executor=executor,
                runs=2 if quick else None,
                progress=False,
            )
            wall = time.perf_counter() - t0
        out.append(
            {
                "executor": executor,
                "jobs": jobs,
                "runs": res.planned,
                "wall_s": wall,
                "runs_per_s": res.planned / wall,
            }
        )
    return out


def bench_ceiling(quick: bool) -> dict[str, Any]:
    """The local executor against a raw two-process ceiling: the paper study's 240 runs
    split between two forked processes that run them in a loop (no pool, no journal, no
    manifest), after the same warm-up; medians of three."""
    import multiprocessing as mp

    from desmrta.study.runner import run_study
    from desmrta.study.spec import load_study
    from desmrta.study.worker import execute

    study = ROOT / "studies" / "paper.toml"
    tasks = load_study(study).tasks

    def half(k: int) -> None:
        for t in tasks[k::2]:
            execute(t)

    def raw() -> float:
        ctx = mp.get_context("fork")
        t0 = time.perf_counter()
        procs = [ctx.Process(target=half, args=(k,)) for k in (0, 1)]
        for p in procs:
            p.start()
        for p in procs:
            p.join()
        if any(p.exitcode for p in procs):
            raise RuntimeError("a ceiling process failed: its time would flatter the ceiling")
        return time.perf_counter() - t0

    def local() -> float:
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            run_study(study, Path(d) / "out", jobs=2, progress=False)
            return time.perf_counter() - t0

    local()  # warm-up: fields into this process's cache, which the forks inherit
    walls = [(local(), raw()) for _ in range(1 if quick else 3)]
    study_s = statistics.median(w[0] for w in walls)
    raw_s = statistics.median(w[1] for w in walls)
    return {"runs": len(tasks), "local_s": study_s, "raw_s": raw_s, "efficiency": raw_s / study_s}


# --- output -----------------------------------------------------------------------------------


def machine() -> dict[str, Any]:
    import scipy
    import shapely
    import simpy

    return {
        "date": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "shapely": shapely.__version__,
        "simpy": simpy.__version__,
    }


def markdown(res: dict[str, Any]) -> str:
    m = res["machine"]
    lines = [
        "# Performance",
        "",
        f"Measured by `python benchmarks/run.py{' --quick' if res['quick'] else ''}` on "
        f"{m['date']}: {m['platform']}, {m['cpus']} CPUs, Python {m['python']}, numpy "
        f"{m['numpy']}, scipy {m['scipy']}, shapely {m['shapely']}, simpy {m['simpy']}. "
        "Medians over repeats after a warm-up. Wall-clock figures are reported, never gated.",
        "",
        f"Reference workload (`benchmarks/reference.py`, fixed: SimPy events, small numpy "
        f"calls, plain Python) in this run: {res['reference_s'] * 1e3:.1f} ms at the start, "
        f"{res['reference_end_s'] * 1e3:.1f} ms at the end; figures marked ×ref are in units "
        "of the start's.",
        "",
        "## Hot paths",
        "",
        "| hot path | measured | reference in the same run |",
        "|---|---|---|",
    ]
    r = res["risk"]
    lines.append(
        f"| risk, tasks × waypoints × people ({r['triples']} triples) | "
        f"{r['path_risks_ns_per_triple']:.0f} ns/triple with gathering (kernel alone "
        f"{r['kernel_ns_per_triple']:.0f}) | batched-inverse numpy floor "
        f"{r['reference_ns_per_triple']:.0f} ns/triple; ratio {r['ratio_full_to_reference']:.2f} |"
    )
    k = res["tracking"]
    lines.append(
        f"| tracking step, {k['people']} people | {k['batched_us_per_tick']:.0f} µs/tick "
        f"(compiled backend {k['compiled_us_per_tick']:.0f}) | filterpy, one filter per "
        f"person: {k['filterpy_us_per_tick']:.0f} µs ({k['speedup']:.1f}× faster; compiled "
        f"{k['compiled_speedup']:.1f}×) |"
    )
    f = res["fmm"]
    lines.append(
        f"| FMM field, 40 × 20 m at 0.05 m ({f['grid_cells']} cells) | {f['solve_ms']:.0f} ms "
        f"per solve | cache: disk hit {f['disk_hit_ms']:.1f} ms, memory hit "
        f"{f['memory_hit_us']:.1f} µs |"
    )
    e = res["event_loop"]
    lines.append(f"| SimPy event loop | {e['events_per_s'] / 1e6:.2f} M events/s | — |")
    lines += [
        "",
        "## Whole runs (fields cached)",
        "",
        "| scenario | strategy | perception | wall [ms] | wall [×ref] | simulated [s] "
        "| real-time factor |",
        "|---|---|---|---|---|---|---|",
    ]
    ref_ms = res["reference_s"] * 1e3
    for row in res["runs"]:
        lines.append(
            f"| {row['scenario']} | {row['strategy']} | {row['perception']} | "
            f"{row['wall_ms']:.0f} | {row['wall_ms'] / ref_ms:.2f} | {row['sim_s']:.1f} | "
            f"{row['real_time_factor']:.0f}× |"
        )
    nv = res.get("navigation")
    if nv:
        lines += [
            "",
            f"## Navigation models ({nv['scenario']}, same seeds and codes, interleaved)",
            "",
            "| navigation | median wall [ms] | median process [ms] | simulated [s] | "
            "wall per simulated s [ms] | wall / reference | process / reference |",
            "|---|---|---|---|---|---|---|",
        ]
        for model in ("fmm", "fmm-dwa"):
            row = nv[model]
            lines.append(
                f"| {model} | {row['wall_ms']:.0f} | {row['cpu_ms']:.0f} | {row['sim_s']:.1f} | "
                f"{row['wall_per_sim_s_ms']:.1f} | {row['wall_to_reference']:.2f} | "
                f"{row['cpu_to_reference']:.2f} |"
            )
        lines += [
            "",
            f"fmm-dwa against fmm measured in this run: {nv['ratio']:.2f}× the median wall "
            f"time, {nv['ratio_cpu']:.2f}× the median process time, "
            f"{nv['ratio_per_sim_s']:.2f}× per simulated second (issue 13's bound: 2×). "
            f"Reference workload (`benchmarks/reference.py`) in the same run: "
            f"{nv['reference_ms']:.0f} ms wall, {nv['reference_cpu_ms']:.0f} ms process. "
            f"The compiled tick's compile time (a fresh process with an empty numba cache, "
            f"against one with the cache it filled): {nv['compile_s']:.1f} s, once per "
            f"machine; a process that loads it from the cache ran W-2-12-1 in "
            f"{nv['process_cached_s']:.1f} s wall, imports included.",
        ]
    rv = res.get("reactive")
    if rv:
        lines += [
            "",
            "## Reactive people (JuPedSim) beside their scripted twins, same seeds",
            "",
            "| scenario | runs | simulated [s] | process time per simulated s [ms] | "
            "real-time factor | per simulated s / reference |",
            "|---|---|---|---|---|---|",
        ]
        for row in rv["rows"]:
            lines.append(
                f"| {row['scenario']} | {row['runs']} | {row['sim_s']:.1f} | "
                f"{1e3 * row['cpu_per_sim_s']:.1f} | {row['real_time_factor']:.1f}× | "
                f"{row['per_reference']:.3f} |"
            )
        lines += [
            "",
            f"Whole runs (load, build, simulate), one core. The reference workload "
            f"(`benchmarks/reference.py`) took {1e3 * rv['reference_cpu_s']:.0f} ms of "
            "process time in this run; issue 13 asks the reactive hospital for ≥ 20× real "
            "time (≤ 50 ms per simulated second).",
        ]
    lines += [
        "",
        "## Study throughput (`studies/paper-arenas.toml`)",
        "",
        "| executor | jobs | runs | wall [s] | wall [×ref] | runs/s |",
        "|---|---|---|---|---|---|",
    ]
    for row in res["study"]:
        lines.append(
            f"| {row['executor']} | {row['jobs']} | {row['runs']} | {row['wall_s']:.2f} | "
            f"{row['wall_s'] / res['reference_s']:.1f} | {row['runs_per_s']:.1f} |"
        )
    c = res.get("ceiling")
    if c:
        lines += [
            "",
            f"Local executor against a raw two-process ceiling (`studies/paper.toml`, "
            f"{c['runs']} runs): {c['local_s']:.2f} s against {c['raw_s']:.2f} s, "
            f"{100 * c['efficiency']:.0f} % of the ceiling.",
        ]
    lines += [
        "",
        f"Peak resident memory of the benchmark process: {res['peak_rss_mb']:.0f} MB.",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats and runs")
    ap.add_argument(
        "--ci", action="store_true", help="--quick, with the reactive hospital runs cut to 120 s"
    )
    ap.add_argument("--json", type=Path, help="write the figures as JSON here")
    ap.add_argument("--markdown", type=Path, help="write the tables here (docs/performance.md)")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from reference import reference_s

    args.quick = args.quick or args.ci
    res: dict[str, Any] = {"quick": args.quick, "ci": args.ci, "machine": machine()}
    # machines differ 2-4x between sessions: every figure is also given in units of this
    # fixed workload, timed at the start and again at the end of the same run
    res["reference_s"] = reference_s()
    res["risk"] = bench_risk(args.quick)
    res["tracking"] = bench_tracking(args.quick)
    res["fmm"] = bench_fmm(args.quick)
    res["event_loop"] = bench_event_loop(args.quick)
    res["runs"] = bench_runs(args.quick)
    res["navigation"] = bench_navigation(args.quick)
    res["reactive"] = bench_reactive(args.quick, horizon_s=120.0 if args.ci else None)
    res["study"] = bench_study(args.quick)
    if not args.quick:
        res["ceiling"] = bench_ceiling(args.quick)
    res["reference_end_s"] = reference_s()
    res["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    text = markdown(res)
    print(text)
    if args.json:
        args.json.write_text(json.dumps(res, indent=2) + "\n", encoding="utf-8")
    if args.markdown:
        args.markdown.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
