"""Reliability under injected faults: writes docs/reliability.md and its figures.

    python benchmarks/reliability.py [--jobs 2] [--runs N] [--work DIR] [--no-write]

Runs the studies ``studies/reliability-*.toml`` with the study runner (message loss,
latency with jitter and reordering, robot death, partitions that heal), reads the
invariants each run reports and its trace, and writes ``docs/reliability.md`` with
``docs/img/reliability-*.png``, printing every figure it measured. ``--runs N`` replaces
the studies' runs per cell (a quick look: ``--runs 2 --no-write``); ``--work DIR`` keeps
the study folders (and resumes them) instead of a temporary folder.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import statistics
import sys
import tempfile
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
STUDIES = ROOT / "studies"
T = TypeVar("T")
DOC = ROOT / "docs" / "reliability.md"
IMG = ROOT / "docs" / "img"
STRATEGIES = ("non-adaptive", "arbr", "greedy")
COLOURS = {"non-adaptive": "#4c72b0", "arbr": "#dd8452", "greedy": "#55a868"}
SCENARIOS = {"R-I": "R-I", "R-II": "R-II", "IPOL A-3-1-5": "IPOL 5 tasks"}
#: grace, heartbeat period and planning period of the shipped scenarios (docs/scenarios.md)
GRACE_S, HEARTBEAT_S, PLANNING_S = 1.5, 1.0, 0.5
SETTLE_S = GRACE_S + HEARTBEAT_S + PLANNING_S

Row = dict[str, Any]


# --- running ------------------------------------------------------------------------------------


def run(name: str, work: Path, jobs: int, runs: int | None) -> tuple[list[Row], Path, float]:
    """Run (or resume) ``studies/reliability-NAME.toml``: its journal rows, its folder, and
    the wall time its sessions took (from its manifest, so a resumed study counts once)."""
    from desmrta.study.journal import read_rows
    from desmrta.study.runner import read_manifest, run_study

    out = work / name
    result = run_study(
        STUDIES / f"reliability-{name}.toml", out, jobs=jobs, runs=runs, progress=False
    )
    manifest = read_manifest(out) or {}
    wall = sum(
        (
            dt.datetime.fromisoformat(s["ended"]) - dt.datetime.fromisoformat(s["started"])
        ).total_seconds()
        for s in manifest.get("sessions", [])
        if s.get("ran")
    )
    rows, _ = read_rows(out / "runs.jsonl")
    bad = [r for r in rows if r.get("status") != "ok"]
    if bad:
        raise SystemExit(f"{name}: {len(bad)} runs failed, e.g. {bad[0]['error'][-400:]}")
    print(f"  {name}: {result.planned} runs ({result.ran} now), {wall:.0f} s of runs", flush=True)
    return rows, out, wall


def trace_of(folder: Path, row: Row) -> list[dict[str, Any]]:
    import json

    path = folder / "traces" / f"{row['run_id']}.jsonl"
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines()]


def grouped(rows: Iterable[Row], *keys: Callable[[Row], Any]) -> dict[tuple[Any, ...], list[Row]]:
    out: dict[tuple[Any, ...], list[Row]] = defaultdict(list)
    for r in rows:
        out[tuple(k(r) for k in keys)].append(r)
    return dict(out)


def present(order: Iterable[T], cells: Iterable[tuple[Any, ...]], i: int) -> list[T]:
    """The values of ``order`` that stand at position ``i`` of some cell key, in order."""
    keys = {c[i] for c in cells}
    return [v for v in order if v in keys]


def param(key: str) -> Callable[[Row], Any]:
    return lambda r: r["params"][key]


def scen(r: Row) -> str:
    return SCENARIOS.get(r["scenario"], str(r["scenario"]))


def strat(r: Row) -> str:
    return str(r["strategy"])


# --- measures -----------------------------------------------------------------------------------


def summary(rows: Sequence[Row]) -> dict[str, Any]:
    """What every sweep reports of a cell."""
    inv = [r["invariants"] for r in rows]
    m2 = [r["metrics"]["M2"] for r in rows if r["finished"]]
    return {
        "n": len(rows),
        "completed": sum(r["finished"] for r in rows),
        "deadlocks": sum(i["deadlock"] for i in inv),
        "livelocks": sum(i["livelock"] for i in inv),
        "dup_runs": sum(not i["no_duplicate_execution"] for i in inv),
        "dups": sum(r["counters"]["duplicate_executions"] for r in rows),
        "owner_runs": sum(not i["unique_owner"] for i in inv),
        "conflicts": sum(len(r["invariant_details"]["owner_conflicts"]) for r in rows),
        "longest": max((r["invariant_details"]["longest_conflict_s"] for r in rows), default=0.0),
        "grace": max((r["invariant_details"]["grace_s"] for r in rows), default=float("nan")),
        "lost_runs": sum(not i["no_lost_task"] for i in inv),
        "m2_median": statistics.median(m2) if m2 else float("nan"),
        "m2": m2,
    }


def held_at_failure(trace: Sequence[Mapping[str, Any]], robot: str, t_fail: float) -> set[str]:
    """The tasks ``robot`` held when it failed: its last plan (market strategies) or its last
    claim (greedy) before the failure, less the tasks done by then."""
    held: set[str] = set()
    for e in trace:
        if e["t"] > t_fail:
            break
        if e.get("robot") != robot:
            continue
        if e["kind"] == "plan":
            held = set(e["tasks"])
        elif e["kind"] == "claim":
            held = {e["task"]}
        elif e["kind"] == "claim_lost":
            held.discard(e["task"])
    done = {e["task"] for e in trace if e["kind"] == "task_done" and e["t"] <= t_fail}
    return held - done


def reallocation(trace: Sequence[Mapping[str, Any]]) -> dict[str, Any] | None:
    """From ``robot_failed`` to the first ``go`` of a survivor to a task the dead robot
    held (and to the last such task being taken up); None if it held none."""
    fail = next(e for e in trace if e["kind"] == "robot_failed")
    dead, t_fail = fail["robot"], float(fail["t"])
    held = held_at_failure(trace, dead, t_fail)
    if not held:
        return None
    first_go: dict[str, float] = {}
    planned: list[float] = []
    for e in trace:
        if e["t"] < t_fail or e.get("robot") in (None, dead):
            continue
        if e["kind"] == "go" and e["task"] in held:
            first_go.setdefault(e["task"], float(e["t"]) - t_fail)
        elif (e["kind"] == "plan" and held & set(e["tasks"])) or (
            e["kind"] == "claim" and e["task"] in held
        ):
            planned.append(float(e["t"]) - t_fail)
    taken = sorted(first_go.values())
    return {
        "held": len(held),
        "planned_s": min(planned, default=None),
        "first_s": taken[0] if taken else None,
        "all_s": taken[-1] if len(taken) == len(held) else None,
        "by_dead_after": sum(
            1
            for e in trace
            if e["kind"] in ("task_done", "task_redone") and e["robot"] == dead and e["t"] > t_fail
        ),
    }


def convergence(trace: Sequence[Mapping[str, Any]], heal: float) -> float:
    """How long after the heal two robots still pursued one task (0: none did)."""
    from desmrta.study.fuzz import pursuits

    spans: dict[str, list[tuple[str, float, float]]] = defaultdict(list)
    for rid, task, a, b in pursuits(trace):
        spans[task].append((rid, a, b))
    late = 0.0
    for items in spans.values():
        for i, (r1, a1, b1) in enumerate(items):
            for r2, a2, b2 in items[i + 1 :]:
                lo, hi = max(a1, a2), min(b1, b2)
                if r1 != r2 and lo < hi and hi > heal:
                    late = max(late, hi - max(lo, heal))
    return late


def q(values: Sequence[float], p: float) -> float:
    return float(np.percentile(values, p)) if values else float("nan")


def fmt(x: float | None, digits: int = 1) -> str:
    return "—" if x is None or (isinstance(x, float) and np.isnan(x)) else f"{x:.{digits}f}"


# --- figures ------------------------------------------------------------------------------------


def boxes(
    ax: Any, groups: Sequence[Any], series: Mapping[str, Sequence[Sequence[float]]], label: str
) -> None:
    """Box plots of each strategy's values per group, side by side."""
    n = len(series)
    width = 0.8 / n
    for k, (name, values) in enumerate(series.items()):
        pos = [g + (k - (n - 1) / 2) * width for g in range(len(groups))]
        data = [v if v else [np.nan] for v in values]
        bp = ax.boxplot(data, positions=pos, widths=width * 0.9, patch_artist=True, showfliers=True)
        for patch in bp["boxes"]:
            patch.set_facecolor(COLOURS.get(name, "grey"))
            patch.set_alpha(0.8)
        for flier in bp["fliers"]:
            flier.set(marker=".", markersize=3)
    ax.set_xticks(range(len(groups)), [str(g) for g in groups])
    ax.set_xlabel(label)
    ax.grid(axis="y", alpha=0.3)


def legend(fig: Any, names: Iterable[str]) -> None:
    from matplotlib.patches import Patch

    handles = [Patch(facecolor=COLOURS.get(n, "grey"), label=n) for n in names]
    fig.legend(handles=handles, loc="upper center", ncol=len(handles), frameon=False)


# --- the sweeps ---------------------------------------------------------------------------------


def loss_sweep(rows: list[Row], figs: dict[str, Any]) -> list[str]:
    import matplotlib.pyplot as plt

    key = param("comms.loss_probability")
    ps = sorted({key(r) for r in rows})
    cells = grouped(rows, scen, strat, key)
    scenarios = present(SCENARIOS.values(), cells, 0)
    strategies = present(STRATEGIES, cells, 1)
    out = [
        "| scenario | strategy | p | runs | completed | deadlocks | livelocks | runs with a "
        "duplicate execution (total) | runs with a unique-owner violation | mission time "
        "median [s] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    fig, axes = plt.subplots(1, len(scenarios), figsize=(6 * len(scenarios), 4.2), squeeze=False)
    for ax, sc in zip(axes[0], scenarios, strict=True):
        series = {}
        for st in strategies:
            values = []
            for p in ps:
                s = summary(cells.get((sc, st, p), []))
                values.append(s["m2"])
                out.append(
                    f"| {sc} | {st} | {p:g} | {s['n']} | {s['completed']} | {s['deadlocks']} | "
                    f"{s['livelocks']} | {s['dup_runs']} ({s['dups']}) | {s['owner_runs']} | "
                    f"{fmt(s['m2_median'])} |"
                )
            series[st] = values
        boxes(ax, [f"{p:g}" for p in ps], series, "message loss probability p")
        ax.set_title(sc)
        ax.set_ylabel("mission time M2 [s] (finished runs)")
    legend(fig, strategies)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    figs["reliability-loss.png"] = fig
    return out


def latency_sweep(rows: list[Row], figs: dict[str, Any]) -> list[str]:
    import matplotlib.pyplot as plt

    def lat(r: Row) -> float:
        return float(r["params"]["faults.latency"]["value"])

    ls = sorted({lat(r) for r in rows})
    cells = grouped(rows, scen, strat, lat)
    scenarios = present(SCENARIOS.values(), cells, 0)
    strategies = present(STRATEGIES, cells, 1)
    out = [
        "| scenario | strategy | latency L [s] | runs | completed | runs with a unique-owner "
        "violation | owner conflicts > grace | longest conflict [s] | grace [s] | runs with a "
        "duplicate execution (total) | deadlocks / livelocks | mission time median [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    fig, axes = plt.subplots(2, len(scenarios), figsize=(6 * len(scenarios), 7), squeeze=False)
    for j, sc in enumerate(scenarios):
        series = {}
        for k, st in enumerate(strategies):
            values, longest, graces = [], [], []
            for x in ls:
                s = summary(cells.get((sc, st, x), []))
                values.append(s["m2"])
                longest.append(s["longest"])
                graces.append(s["grace"])
                out.append(
                    f"| {sc} | {st} | {x:g} | {s['n']} | {s['completed']} | {s['owner_runs']} | "
                    f"{s['conflicts']} | {s['longest']:.2f} | {s['grace']:.2f} | "
                    f"{s['dup_runs']} ({s['dups']}) | "
                    f"{s['deadlocks']} / {s['livelocks']} | {fmt(s['m2_median'])} |"
                )
            series[st] = values
            width = 0.8 / len(strategies)
            axes[0][j].bar(
                [i + (k - (len(strategies) - 1) / 2) * width for i in range(len(ls))],
                longest,
                width=width * 0.9,
                color=COLOURS.get(st, "grey"),
            )
        # the grace of each latency, across its group of bars
        xs = range(len(ls))
        axes[0][j].hlines(graces, [x - 0.45 for x in xs], [x + 0.45 for x in xs], color="black")
        axes[0][j].text(0, graces[0], " grace", va="bottom", fontsize=8)
        axes[0][j].set_xticks(range(len(ls)), [f"{x:g}" for x in ls])
        axes[0][j].set_ylabel("longest two-robot pursuit of a task [s]")
        axes[0][j].set_title(sc)
        axes[0][j].grid(axis="y", alpha=0.3)
        xlabel = "latency L [s] (jitter 0–L/2, reordering)"
        boxes(axes[1][j], [f"{x:g}" for x in ls], series, xlabel)
        axes[1][j].set_ylabel("mission time M2 [s]")
    legend(fig, strategies)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    figs["reliability-latency.png"] = fig
    return out


def death_sweep(rows: list[Row], folder: Path, figs: dict[str, Any]) -> list[str]:
    import matplotlib.pyplot as plt

    at = param("faults.robot_failures[0].at_s")
    mode = param("faults.robot_failures[0].mode")
    cells = grouped(rows, mode, at, strat)
    modes = present(("announced", "silent"), cells, 0)
    times = sorted({at(r) for r in rows})
    strategies = present(STRATEGIES, cells, 2)
    out = [
        "| mode | dies at [s] | strategy | runs | every task done by the survivors | tasks it "
        "held (mean) | first held task in a survivor's plan, median / max [s] | reallocation "
        "latency (first go to a held task), median / max [s] | every held task driven to, "
        "median / max [s] | duplicate executions | mission time median [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    fig, axes = plt.subplots(1, len(modes), figsize=(6 * len(modes), 4), squeeze=False)
    for ax, m in zip(axes[0], modes, strict=True):
        series = {}
        for st in strategies:
            values = []
            for t in times:
                cell = cells.get((m, t, st), [])
                s = summary(cell)
                re = [reallocation(trace_of(folder, r)) for r in cell]
                held = [x for x in re if x is not None]
                first = [x["first_s"] for x in held if x["first_s"] is not None]
                planned = [x["planned_s"] for x in held if x["planned_s"] is not None]
                every = [x["all_s"] for x in held if x["all_s"] is not None]
                by_survivors = sum(
                    r["finished"] and not (y and y["by_dead_after"])
                    for r, y in zip(cell, re, strict=True)
                )
                values.append(first)
                mean_held = statistics.mean(x["held"] for x in held) if held else 0.0
                out.append(
                    f"| {m} | {t:g} | {st} | {s['n']} | {by_survivors}/{s['n']} | "
                    f"{mean_held:.1f} | {fmt(q(planned, 50), 2)} / "
                    f"{fmt(max(planned, default=None), 2)} | {fmt(q(first, 50), 2)} / "
                    f"{fmt(max(first, default=None), 2)} | {fmt(q(every, 50), 2)} / "
                    f"{fmt(max(every, default=None), 2)} | "
                    f"{s['dups']} | {fmt(s['m2_median'])} |"
                )
            series[st] = values
        boxes(ax, [f"{t:g}" for t in times], series, "robot3 dies at [s]")
        ax.set_title(f"{m} failure")
        ax.set_ylabel("reallocation latency [s]")
    legend(fig, strategies)
    fig.tight_layout(rect=(0, 0, 1, 0.92))
    figs["reliability-death.png"] = fig
    return out


def partition_sweep(
    parts: Sequence[tuple[list[Row], Path, list[list[str]]]], figs: dict[str, Any]
) -> list[str]:
    import matplotlib.pyplot as plt

    from desmrta.study.fuzz import late_conflicts, unexcused_duplicates

    out = [
        "| scenario | cut | strategy | runs | completed | runs with a unique-owner violation "
        "(while cut) | conflicts beyond the settle time after the heal | still two on one task "
        "after the heal, median / max [s] | duplicate executions (after heal + settle, unexcused)"
        " | mission time median [s] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    fig, axes = plt.subplots(1, len(parts), figsize=(6 * len(parts), 4), squeeze=False)
    for ax, (rows, folder, groups) in zip(axes[0], parts, strict=True):
        heal_of = param("faults.partitions[0].to_s")
        heals = sorted({heal_of(r) for r in rows})
        cells = grouped(rows, heal_of, strat)
        strategies = present(STRATEGIES, cells, 1)
        sc = scen(rows[0])
        series = {}
        for st in strategies:
            values = []
            for heal in heals:
                cell = cells.get((heal, st), [])
                s = summary(cell)
                windows = [(5.0, heal, groups)] if heal > 5.0 else []
                late = unexcused = 0
                conv = []
                while_cut = 0
                for r in cell:
                    trace = trace_of(folder, r)
                    late += len(late_conflicts(trace, windows, GRACE_S, SETTLE_S))
                    unexcused += len(unexcused_duplicates(trace, windows, SETTLE_S))
                    conv.append(convergence(trace, heal) if windows else 0.0)
                    conflicts = r["invariant_details"]["owner_conflicts"]
                    while_cut += any(5.0 <= c["since_s"] < heal for c in conflicts)
                values.append(s["m2"])
                cut = f"5–{heal:g} s" if windows else "none"
                out.append(
                    f"| {sc} | {cut} | {st} | {s['n']} | {s['completed']} | "
                    f"{s['owner_runs']} ({while_cut}) | {late} | {fmt(q(conv, 50), 2)} / "
                    f"{fmt(max(conv, default=None), 2)} | {s['dups']} ({unexcused}) | "
                    f"{fmt(s['m2_median'])} |"
                )
            series[st] = values
        boxes(ax, [f"5–{h:g}" if h > 5 else "none" for h in heals], series, "partition [s]")
        ax.set_title(f"{sc}: {' | '.join(', '.join(g) for g in groups)}")
        ax.set_ylabel("mission time M2 [s]")
    legend(fig, STRATEGIES)
    fig.tight_layout(rect=(0, 0, 1, 0.92))
    figs["reliability-partition.png"] = fig
    return out


# --- the page -----------------------------------------------------------------------------------


def machine() -> str:
    import matplotlib
    import simpy

    import desmrta

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (
        f"{platform.platform()}, {cpu}, {os.cpu_count()} CPUs; Python "
        f"{platform.python_version()}, desmrta {desmrta.__version__}, numpy {np.__version__}, "
        f"simpy {simpy.__version__}, matplotlib {matplotlib.__version__}"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2, help="study workers [2]")
    ap.add_argument("--runs", type=int, help="runs per cell, replacing the studies'")
    ap.add_argument("--work", type=Path, help="keep the study folders here (and resume them)")
    ap.add_argument("--no-write", action="store_true", help="print only; write no doc or PNG")
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    work = args.work or Path(tempfile.mkdtemp(prefix="desmrta-reliability-"))
    print(f"studies into {work} with {args.jobs} jobs", flush=True)
    loss, _, w1 = run("loss", work, args.jobs, args.runs)
    latency, _, w2 = run("latency", work, args.jobs, args.runs)
    death, death_dir, w3 = run("death", work, args.jobs, args.runs)
    p_ipol, ipol_dir, w4 = run("partition-ipol", work, args.jobs, args.runs)
    p_r2, r2_dir, w5 = run("partition-r2", work, args.jobs, args.runs)
    wall = w1 + w2 + w3 + w4 + w5
    figs: dict[str, Any] = {}
    tables = {
        "loss": loss_sweep(loss, figs),
        "latency": latency_sweep(latency, figs),
        "death": death_sweep(death, death_dir, figs),
        "partition": partition_sweep(
            [
                (p_r2, r2_dir, [["robot1"], ["robot2"]]),
                (p_ipol, ipol_dir, [["robot1"], ["robot2", "robot3"]]),
            ],
            figs,
        ),
    }
    n_runs = len(loss) + len(latency) + len(death) + len(p_ipol) + len(p_r2)
    for name, lines in tables.items():
        print(f"\n## {name}\n" + "\n".join(lines))
    print(f"\n{n_runs} runs in {wall:.0f} s")
    if args.no_write:
        return 0
    IMG.mkdir(parents=True, exist_ok=True)
    for name, fig in figs.items():
        fig.savefig(IMG / name, dpi=110)
    stamp = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
    header = (
        f"Measured by `python benchmarks/reliability.py` on {stamp}: {machine()}. "
        f"{n_runs} runs of the studies `studies/reliability-*.toml`, {wall:.0f} s on "
        f"{args.jobs} workers."
    )
    text = (ROOT / "benchmarks" / "reliability.md.in").read_text(encoding="utf-8")
    for key, value in {"header": header, **{k: "\n".join(v) for k, v in tables.items()}}.items():
        text = text.replace("{{" + key + "}}", value)
    DOC.write_text(text, encoding="utf-8")
    print(f"wrote {DOC.relative_to(ROOT)} and {', '.join(sorted(figs))} in docs/img/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
