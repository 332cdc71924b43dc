"""Tables of docs/reproduction.md from study journals: the paper's Table II next to ours,
and each of the paper's findings checked in direction, with run counts.

    python tools/reproduction.py --paper runs/paper [--sensitivity runs/sens-spacing ...]
        [--reactive runs/ipol-reactive runs/hospital-reactive]
        [--navigation runs/paper-fmm-dwa]

Prints Markdown on stdout. Nothing here knows what the answer should be: it reads the
journals and compares.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

from desmrta.sim.invariants import SOUND

#: Table II of the paper (SPEC §10): (median, mean) per metric; rows absent in the text are
#: absent here.
PAPER: dict[tuple[str, str], dict[str, tuple[float, float]]] = {
    ("IPOL W-2-2-1", "NL"): {
        "M1": (15.42, 15.93),
        "M2": (36.01, 36.89),
        "M3": (0, 105),
        "M4": (0, 3.6),
        "M5": (1.12, 1.02),
    },
    ("IPOL W-2-2-1", "AL"): {
        "M1": (14.93, 14.32),
        "M2": (35, 35.11),
        "M3": (0, 0),
        "M4": (0, 0),
        "M5": (1.5, 1.73),
    },
    ("IPOL S-2-1-1", "NG"): {
        "M1": (18, 19.51),
        "M2": (46.07, 47.52),
        "M3": (0, 433),
        "M4": (0, 28.2),
        "M5": (2.63, 2.14),
    },
    ("IPOL S-2-1-1", "NL"): {
        "M1": (19.82, 19.83),
        "M2": (50.05, 51.47),
        "M3": (354, 1865),
        "M4": (10, 68.14),
        "M5": (0.64, 0.71),
    },
    ("IPOL S-2-1-1", "AG"): {
        "M1": (18.21, 18.19),
        "M2": (44.08, 43.89),
        "M3": (0, 0),
        "M4": (0, 0),
        "M5": (2.26, 2.31),
    },
    ("IPOL S-2-1-1", "AL"): {
        "M1": (18.48, 18.45),
        "M2": (50.07, 49.14),
        "M3": (0, 0),
        "M4": (0, 0),
        "M5": (2.27, 2.29),
    },
    ("IPOL W-2-12-1", "NG"): {
        "M1": (11.80, 13.11),
        "M2": (26.24, 30.84),
        "M3": (5800, 7560),
        "M4": (220, 318),
        "M5": (0.51, 0.73),
    },
    ("IPOL W-2-12-1", "NL"): {
        "M1": (14.22, 14.35),
        "M2": (38.57, 38.64),
        "M3": (18000, 17212),
        "M4": (605, 598),
        "M5": (0.46, 0.38),
    },
    ("IPOL W-2-12-1", "AG"): {
        "M1": (10.22, 10.41),
        "M2": (26.31, 35.88),
        "M3": (0, 881),
        "M4": (0, 54),
        "M5": (1.81, 1.55),
    },
    ("IPOL W-2-12-1", "AL"): {
        "M1": (10.11, 13.02),
        "M2": (31.18, 45.54),
        "M3": (4941, 4774),
        "M4": (201, 188),
        "M5": (0.68, 1.07),
    },
    ("IPOL A-3-1-5", "NG"): {
        "M1": (48.12, 52.44),
        "M2": (79.98, 99.71),
        "M3": (48, 112),
        "M4": (3, 11.47),
        "M5": (0.84, 0.97),
    },
    ("IPOL A-3-1-5", "NL"): {
        "M1": (44.87, 47.55),
        "M2": (75.11, 81.73),
        "M3": (0, 72),
        "M4": (0, 12.66),
        "M5": (1.87, 1.17),
    },
    ("IPOL A-3-1-5", "AG"): {
        "M1": (37.05, 36.88),
        "M2": (61.55, 64.61),
        "M3": (0, 5),
        "M4": (0, 0.3),
        "M5": (1.95, 1.83),
    },
    ("IPOL A-3-1-5", "AL"): {
        "M1": (40.21, 40.24),
        "M2": (77.37, 71.48),
        "M3": (0, 31),
        "M4": (0, 7.1),
        "M5": (2.01, 1.92),
    },
}
METRICS = ("M1", "M2", "M3", "M4", "M5")
#: issue 13's M5 criterion: the sum of the robot's and a person's radii [m]
RADII_M = 0.325 + 0.25
SOCIAL = ("M3", "M4", "M5")
CODES = {
    ("non-adaptive", "global"): "NG",
    ("non-adaptive", "conic"): "NL",
    ("arbr", "global"): "AG",
    ("arbr", "conic"): "AL",
}


def load(directory: Path, *, ok_only: bool = True) -> list[dict[str, Any]]:
    """The journal's rows, one per run (a retried run by its last row), as the report
    reads them; with ``ok_only`` the finished runs only."""
    from desmrta.study.journal import latest_rows, read_rows

    rows = latest_rows(read_rows(directory / "runs.jsonl")[0])
    return [r for r in rows if r.get("status") == "ok"] if ok_only else rows


def cells(rows: list[dict[str, Any]]) -> dict[tuple[str, str, str], list[dict[str, Any]]]:
    out: dict[tuple[str, str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        code = CODES.get((r["strategy"], r["perception"]), f"{r['strategy']}/{r['perception']}")
        params = ",".join(f"{k}={v}" for k, v in sorted((r.get("params") or {}).items()))
        out[(r["scenario"], code, params)].append(r)
    return out


def stat(rs: list[dict[str, Any]], m: str) -> tuple[float, float] | None:
    vals = [r["metrics"][m] for r in rs if r["metrics"].get(m) is not None]
    if not vals:
        return None
    return statistics.median(vals), statistics.fmean(vals)


def fmt(v: float | None) -> str:
    if v is None:
        return "–"
    return f"{v:.0f}" if abs(v) >= 100 else f"{v:.2f}"


def side_by_side(c: dict[tuple[str, str, str], list[dict[str, Any]]]) -> str:
    lines = [
        "| configuration | code | runs | "
        + " | ".join(f"{m} paper / ours (median; mean)" for m in METRICS)
        + " |",
        "|---|---|---|" + "---|" * len(METRICS),
    ]
    scenarios = sorted({k[0] for k in c})
    for scen in scenarios:
        for code in ("NG", "NL", "AG", "AL"):
            rs = c.get((scen, code, ""))
            if not rs:
                continue
            paper = PAPER.get((scen, code))
            cols = []
            for m in METRICS:
                ours = stat(rs, m)
                p = paper.get(m) if paper else None
                ptxt = f"{fmt(p[0])}; {fmt(p[1])}" if p else "n/a"
                otxt = f"{fmt(ours[0])}; {fmt(ours[1])}" if ours else "–"
                cols.append(f"{ptxt} / **{otxt}**")
            lines.append(f"| {scen} | {code} | {len(rs)} | " + " | ".join(cols) + " |")
    return "\n".join(lines)


def mean_of(rs: list[dict[str, Any]], m: str) -> float | None:
    s = stat(rs, m)
    return None if s is None else s[1]


def findings(c: dict[tuple[str, str, str], list[dict[str, Any]]], params: str) -> str:
    """Each finding of the paper, per configuration, by the mean over the cell's runs."""
    scenarios = sorted({k[0] for k in c if k[2] == params})
    lines = [
        "| configuration | runs per code | ARBR lower M3 (NG→AG, NL→AL) | ARBR lower M4 | "
        "ARBR higher M5 | ARBR: G at least as good as L (M3) | non-adaptive: L beats G (M3) | "
        "ARBR costs more M2 |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for scen in scenarios:
        ng, nl, ag, al = (
            c.get((scen, code, params)) or c.get((scen, code, "")) for code in CODES.values()
        )
        if not (ng and nl and ag and al):
            continue

        def cmp(a: list[dict[str, Any]], b: list[dict[str, Any]], m: str, better: str) -> str:
            x, y = mean_of(a, m), mean_of(b, m)
            if x is None or y is None:
                return "–"
            if abs(x - y) <= 1e-9 * max(1.0, abs(x)):
                return "="
            ok = y < x if better == "lower" else y > x
            return "yes" if ok else "no"

        row = [
            f"{cmp(ng, ag, 'M3', 'lower')}, {cmp(nl, al, 'M3', 'lower')}",
            f"{cmp(ng, ag, 'M4', 'lower')}, {cmp(nl, al, 'M4', 'lower')}",
            f"{cmp(ng, ag, 'M5', 'higher')}, {cmp(nl, al, 'M5', 'higher')}",
        ]
        g_ok = (mean_of(ag, "M3") or 0) <= (mean_of(al, "M3") or 0) + 1e-9
        row.append("yes" if g_ok else "no")
        row.append(cmp(ng, nl, "M3", "lower"))
        row.append(f"{cmp(ng, ag, 'M2', 'higher')}, {cmp(nl, al, 'M2', 'higher')}")
        lines.append(f"| {scen} | {len(ng)} | " + " | ".join(row) + " |")
    return "\n".join(lines)


def rebids(c: dict[tuple[str, str, str], list[dict[str, Any]]]) -> str:
    lines = [
        "| configuration | code | params | runs | mean rebids | mean active coordinations | "
        "mean waiting time [s] |",
        "|---|---|---|---|---|---|---|",
    ]
    for (scen, code, params), rs in sorted(c.items()):
        rb = statistics.fmean(r["counters"]["rebids"] for r in rs)
        ac = statistics.fmean(r["counters"]["active_coordinations"] for r in rs)
        wt = statistics.fmean(sum(x["waiting_time_s"] for x in r["robots"]) for r in rs)
        lines.append(
            f"| {scen} | {code} | {params or '–'} | {len(rs)} | {rb:.2f} | {ac:.2f} | {wt:.2f} |"
        )
    return "\n".join(lines)


def holds(r: dict[str, Any]) -> bool:
    """Whether a run held every invariant (:data:`desmrta.sim.invariants.SOUND`); a flag
    the record lacks reads as false: a missing guarantee fails, a missing failure does not."""
    inv = r["invariants"]
    return all(inv.get(k, False) is v for k, v in SOUND.items())


def health(directory: Path) -> str:
    """How many runs finished, and how many held every invariant (SPEC §7, docs/reliability)."""
    every = load(directory, ok_only=False)
    ok = [r for r in every if r.get("status") == "ok"]
    finished = sum(bool(r["finished"]) for r in ok)
    holding = sum(holds(r) for r in ok)
    return (
        f"Runs: {len(every)} in the journal, {len(ok)} ok, {finished} finished every task, "
        f"{holding} with every invariant holding."
    )


def story(c: dict[tuple[str, str, str], list[dict[str, Any]]], params: str = "") -> str:
    """The R-I story (§V-A) per code: who completed, how many active coordinations, whether
    Robot2 waited (was stopped by its strategy while holding the task)."""
    lines = [
        "| code | params | runs | task completed by robot1 / robot2 | ≥ 2 active coordinations "
        "| Robot2 waited | Robot1 waited | mean M3 | mean M4 |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for code in CODES.values():
        rs = c.get(("R-I", code, params))
        if not rs:
            continue
        by = [t["completed_by"] for r in rs for t in r["tasks"]]
        two = sum(r["counters"]["active_coordinations"] >= 2 for r in rs)
        wait2 = sum(r["robots"][1]["waiting_time_s"] > 0 for r in rs)
        wait1 = sum(r["robots"][0]["waiting_time_s"] > 0 for r in rs)
        lines.append(
            f"| {code} | {params or '–'} | {len(rs)} | {by.count('robot1')} / {by.count('robot2')}"
            f" | {two} | {wait2} | {wait1} | {fmt(mean_of(rs, 'M3'))} | {fmt(mean_of(rs, 'M4'))} |"
        )
    return "\n".join(lines)


def _paired(
    a: list[dict[str, Any]], b: list[dict[str, Any]], m: str
) -> tuple[list[float], list[float]]:
    ra = {r["run"]: r["metrics"].get(m) for r in a}
    rb = {r["run"]: r["metrics"].get(m) for r in b}
    runs = sorted(k for k in ra.keys() & rb.keys() if ra[k] is not None and rb[k] is not None)
    return [float(ra[k]) for k in runs], [float(rb[k]) for k in runs]


def comparisons(
    c: dict[tuple[str, str, str], list[dict[str, Any]]], params: str = "", suffix: str = ""
) -> list[tuple[str, str, str, float, float, float, float, str]]:
    """IPOL, ARBR against non-adaptive per perception and social metric: (configuration,
    pair, metric, mean N, mean A, median paired difference A − N, Wilcoxon p, verdict)."""
    import numpy as np

    from desmrta.report.stats import signed_rank_p

    out = []
    for scen in sorted({k[0] for k in c if k[0].startswith("IPOL")}):
        for n, a in (("NG", "AG"), ("NL", "AL")):
            rn = c.get((scen, n, "")) or c.get((scen, n, params))
            ra = c.get((scen, a, params))
            if not rn or not ra:
                continue
            for m, better in (("M3", -1), ("M4", -1), ("M5", 1)):
                x, y = _paired(rn, ra, m + suffix)
                if not x:
                    continue
                mx, my = statistics.fmean(x), statistics.fmean(y)
                d = np.array(y) - np.array(x)
                p = signed_rank_p(d) if np.any(d != 0) else 1.0
                if abs(my - mx) <= 1e-9 * max(1.0, abs(mx)):
                    verdict = "equal"
                else:
                    verdict = "better" if (my - mx) * better > 0 else "worse"
                out.append((scen, f"{n}→{a}", m + suffix, mx, my, float(np.median(d)), p, verdict))
    return out


def comparison_table(rows: list[tuple[str, str, str, float, float, float, float, str]]) -> str:
    lines = [
        "| configuration | pair | metric | mean non-adaptive | mean ARBR | median paired "
        "difference | Wilcoxon p (exact, paired by run) | ARBR |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for scen, pair, m, mx, my, med, p, verdict in rows:
        lines.append(
            f"| {scen} | {pair} | {m} | {fmt(mx)} | {fmt(my)} | {fmt(med)} | {p:.3f} | {verdict} |"
        )
    return "\n".join(lines)


def tally(rows: list[tuple[str, str, str, float, float, float, float, str]]) -> str:
    v = [r[-1] for r in rows]
    return (
        f"{v.count('better')} better, {v.count('equal')} equal, {v.count('worse')} worse "
        f"(of {len(v)})"
    )


def robustness(c: dict[tuple[str, str, str], list[dict[str, Any]]]) -> str:
    """The comparisons with M3–M5 counted over every robot holding a task (``_held``), and
    where that changes a direction."""
    moving = comparisons(c)
    held = comparisons(c, suffix="_held")
    lines = [
        "| configuration | pair | metric | ARBR (moving robots) | ARBR (every robot holding a "
        "task) | mean non-adaptive / ARBR (holding) |",
        "|---|---|---|---|---|---|",
    ]
    for a, b in zip(moving, held, strict=True):
        flag = "" if a[-1] == b[-1] else " **(changes)**"
        lines.append(
            f"| {a[0]} | {a[1]} | {a[2]} | {a[-1]} | {b[-1]}{flag} | {fmt(b[3])} / {fmt(b[4])} |"
        )
    lines.append(f"\nMoving robots: {tally(moving)}; every robot holding a task: {tally(held)}.")
    return "\n".join(lines)


def sensitivity(base: list[dict[str, Any]], folders: list[Path]) -> str:
    """One row per varied value: the IPOL tally and the R-I story under it."""
    lines = [
        "| varied | value | IPOL ARBR vs non-adaptive (M3, M4, M5) | R-I: AG/AL robot1 completes "
        "| R-I: AG/AL ≥ 2 ACs | R-I: NG/NL robot2 completes | runs per cell |",
        "|---|---|---|---|---|---|---|",
    ]
    default = cells(base)
    lines.append(_sens_row("(defaults)", "", default, ""))
    studies = [load(folder) for folder in folders]
    runs = {r["run"] for rows in studies for r in rows}
    if runs and len(runs) < len({r["run"] for r in base}):
        # the same runs as the varied cells: a like-for-like baseline
        same = cells([r for r in base if r["run"] in runs])
        lines.append(_sens_row(f"(defaults, runs {min(runs)}–{max(runs)})", "", same, ""))
    for rows in studies:
        varied = cells(rows)
        has_na = any(r["strategy"] == "non-adaptive" for r in rows)
        merged = (
            varied if has_na else cells([r for r in base if r["strategy"] == "non-adaptive"] + rows)
        )
        for params in sorted({k[2] for k in merged if k[2]}):
            key, _, value = params.partition("=")
            lines.append(_sens_row(key, value, merged, params, has_na))
    return "\n".join(lines)


def _sens_row(
    key: str,
    value: str,
    c: dict[tuple[str, str, str], list[dict[str, Any]]],
    params: str,
    own_na: bool = True,
) -> str:
    na = params if own_na else ""
    ipol = _comparisons_with(c, params, na)

    def count(code: str, robot: str, p: str) -> str:
        rs = c.get(("R-I", code, p)) or []
        return f"{sum(t['completed_by'] == robot for r in rs for t in r['tasks'])}/{len(rs)}"

    def acs(code: str) -> str:
        rs = c.get(("R-I", code, params)) or []
        return f"{sum(r['counters']['active_coordinations'] >= 2 for r in rs)}/{len(rs)}"

    runs = len(c.get(("R-I", "AG", params)) or [])
    return (
        f"| {key} | {value or '–'} | {tally(ipol)} | {count('AG', 'robot1', params)}, "
        f"{count('AL', 'robot1', params)} | {acs('AG')}, {acs('AL')} | "
        f"{count('NG', 'robot2', na)}, {count('NL', 'robot2', na)} | {runs} |"
    )


def _comparisons_with(
    c: dict[tuple[str, str, str], list[dict[str, Any]]], params: str, na: str
) -> list[tuple[str, str, str, float, float, float, float, str]]:
    # non-adaptive cells of the same variation when the study varied them too
    view = {k: v for k, v in c.items() if k[2] == params or (k[2] == na and k[1] in ("NG", "NL"))}
    renamed = {(k[0], k[1], "" if k[1] in ("NG", "NL") else k[2]): v for k, v in view.items()}
    return comparisons(renamed, params)


def reactive(c: dict[tuple[str, str, str], list[dict[str, Any]]]) -> str:
    """Each scenario "X reactive" (JuPedSim people) against its scripted twin "X", per code:
    M3–M5 means, the median paired difference (reactive − scripted, paired by run) and its
    Wilcoxon p; unfinished runs (a standoff, a time limit) are counted, not dropped."""
    import numpy as np

    from desmrta.report.stats import signed_rank_p

    lines = [
        "| configuration | code | runs | finished scripted / reactive | "
        + " | ".join(f"{m} scripted → reactive (median paired difference; p)" for m in SOCIAL)
        + " |",
        "|---|---|---|---|" + "---|" * len(SOCIAL),
    ]
    for scen in sorted({k[0] for k in c if k[0].endswith(" reactive")}):
        twin = scen.removesuffix(" reactive")
        for code in ("NG", "NL", "AG", "AL"):
            rs, rr = c.get((twin, code, "")), c.get((scen, code, ""))
            if not rs or not rr:
                continue
            done = f"{sum(r['finished'] for r in rs)} / {sum(r['finished'] for r in rr)}"
            cols = []
            for m in SOCIAL:
                x, y = _paired(rs, rr, m)
                if not x:
                    cols.append("–")
                    continue
                d = np.array(y) - np.array(x)
                p = signed_rank_p(d) if np.any(d != 0) else 1.0
                cols.append(
                    f"{fmt(statistics.fmean(x))} → **{fmt(statistics.fmean(y))}** "
                    f"({fmt(float(np.median(d)))}; {p:.2g})"
                )
            lines.append(f"| {twin} | {code} | {len(x)} | {done} | " + " | ".join(cols) + " |")
    return "\n".join(lines)


def navigation(
    dwa: dict[tuple[str, str, str], list[dict[str, Any]]],
    fmm: dict[tuple[str, str, str], list[dict[str, Any]]] | None,
) -> str:
    """Median M5 per cell under ``fmm-dwa`` beside Table II's (and ``fmm``'s, when given),
    with how many runs came closer than the sum of radii, and the runs' health."""
    order = list(CODES.values())
    scen = sorted({k[0] for k in dwa}, key=_scenario_order)
    head = "| configuration | paper NG / NL / AG / AL |"
    if fmm is not None:
        head += " fmm |"
    head += f" fmm-dwa | runs < {RADII_M:.3f} m | finished / invariants |"
    lines = [head, "|" + "---|" * (head.count("|") - 1)]

    def medians(c: dict[tuple[str, str, str], list[dict[str, Any]]], name: str) -> str:
        return " / ".join(fmt((stat(c.get((name, k, ""), []), "M5") or (None,))[0]) for k in order)

    for name in scen:
        paper = " / ".join(fmt(PAPER.get((name, k), {}).get("M5", (None,))[0]) for k in order)
        row = f"| {name} | {paper} |"
        if fmm is not None:
            row += f" {medians(fmm, name)} |"
        below = [
            sum(
                r["metrics"].get("M5") is not None and r["metrics"]["M5"] < RADII_M
                for r in dwa.get((name, k, ""), [])
            )
            for k in order
        ]
        rs = [r for k in order for r in dwa.get((name, k, ""), [])]
        healthy = sum(holds(r) for r in rs)
        done = sum(bool(r.get("finished")) for r in rs)
        counts = ", ".join(map(str, below))
        row += f" {medians(dwa, name)} | {counts} | {done} / {healthy} of {len(rs)} |"
        lines.append(row)
    return "\n".join(lines)


def _scenario_order(name: str) -> tuple[int, str]:
    known = ["R-I", "R-II", "IPOL W-2-2-1", "IPOL S-2-1-1", "IPOL W-2-12-1", "IPOL A-3-1-5"]
    return (known.index(name) if name in known else len(known), name)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paper", type=Path, help="study folder of studies/paper.toml")
    ap.add_argument(
        "--sensitivity",
        type=Path,
        nargs="*",
        default=[],
        help="study folders of studies/sensitivity/*.toml",
    )
    ap.add_argument(
        "--reactive",
        type=Path,
        nargs="*",
        default=[],
        help="study folders of studies/*-reactive.toml (scripted people beside JuPedSim's)",
    )
    ap.add_argument(
        "--navigation",
        type=Path,
        help="study folder of studies/paper-fmm-dwa.toml (M5 under fmm-dwa; beside "
        "--paper's fmm when given)",
    )
    args = ap.parse_args(argv)
    if args.paper is None and not args.reactive and args.navigation is None:
        ap.error("give --paper, --reactive, --navigation or several")
    if args.paper is not None:
        _paper(args)
    if args.navigation is not None:
        print("\n## M5 under `fmm-dwa` (median per cell, Table I defaults)\n")
        fmm = cells(load(args.paper)) if args.paper is not None else None
        print(navigation(cells(load(args.navigation)), fmm))
    if args.reactive:
        print("\n## Reactive people (JuPedSim) against scripted, paired by run\n")
        print(reactive(cells([r for d in args.reactive for r in load(d)])))
    return 0


def _paper(args: argparse.Namespace) -> None:
    rows = load(args.paper)
    base = cells(rows)
    print(health(args.paper))
    print("## The R-I story (Table I defaults)\n")
    print(story(base))
    print("\n## IPOL: ARBR against non-adaptive, paired by run (Table I defaults)\n")
    ipol = comparisons(base)
    print(comparison_table(ipol))
    print(f"\nARBR against non-adaptive: {tally(ipol)}.")
    print("\n## Robustness: M3–M5 over every robot holding a task\n")
    print(robustness(base))
    print("\n## Table II side by side (Table I defaults)\n")
    print(side_by_side(base))
    print("\n## Findings at Table I defaults (Γ_min = 5)\n")
    print(findings(base, ""))
    print("\n## Rebids, active coordinations and waiting (Table I defaults)\n")
    print(rebids(base))
    if args.sensitivity:
        print("\n## Sensitivity to the free choices\n")
        print(sensitivity(rows, args.sensitivity))


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    sys.exit(main())
