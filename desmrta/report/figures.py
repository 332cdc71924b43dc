"""The report's figures (matplotlib, Agg), each written as PNG (embedded in the page) and
SVG (linked, for a paper): box plots (the paper's Figs. 5 and 8), maps of the driven and
walked paths with the task timelines under them (Figs. 2–4, 6 and 9) and risk over time
(Fig. 7)."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from desmrta.outputs import atomic_path
from desmrta.report.codes import Codes, study_codes

#: box plots draw every run as a point below this many runs per box
POINTS_BELOW = 10
#: font sizes in points: a figure shown at its natural width reads like the page's text
FONT: dict[str, Any] = {
    "font.size": 10,
    "axes.titlesize": 10,
    "axes.labelsize": 10,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "legend.fontsize": 8,
    "figure.titlesize": 11,
}
DPI = 110
#: at most this many intervals between the value ticks of a panel: a panel reads as well
#: with five, and ticks and their labels are most of the time a figure takes to draw
YTICKS = 5


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rc: Any = plt.rcParams  # typed by literal keys, which a settings table is not
    rc.update(FONT)
    # text stays text in the SVG (searchable, editable), not paths
    rc["svg.fonttype"] = "none"
    # fixed element ids: the same study gives the same SVG
    rc["svg.hashsalt"] = "desmrta"
    # titles at a fixed height: an automatic one measures every panel's tick labels to
    # dodge a top axis these figures never have (a tenth of a report's drawing time)
    rc["axes.titley"] = 1.0
    return plt


def save(fig: Any, png: Path) -> list[Path]:
    """Write ``fig`` as ``png`` and as the SVG beside it; returns both paths."""
    plt = _plt()
    svg = png.with_suffix(".svg")
    try:
        with atomic_path(png) as tmp:
            fig.savefig(tmp, dpi=DPI)
        with atomic_path(svg) as tmp:
            # no creation date in the SVG: the same study gives the same file
            fig.savefig(tmp, metadata={"Date": None})
    finally:
        plt.close(fig)
    return [png, svg]


def boxplots(
    title: str,
    rows: Sequence[Mapping[str, Any]],
    labels: Mapping[str, str],
    png: Path,
    cells: Codes | None = None,
) -> list[Path]:
    """One panel per metric, one box per code (named and ordered by ``cells``, default
    :func:`~desmrta.report.codes.study_codes` of the rows), for one configuration; with
    fewer than :data:`POINTS_BELOW` runs in a box each run is drawn as a point over it."""
    plt = _plt()
    cells = study_codes(rows) if cells is None else cells
    by_code: dict[str, list[Mapping[str, Any]]] = defaultdict(list)
    for r in rows:
        if r.get("status") == "ok":
            by_code[cells.code(r["strategy"], r["perception"])].append(r)
    codes = sorted(by_code, key=cells.code_order)
    names = list(labels)
    cols = min(len(names), 3)
    nrows = -(-len(names) // cols)
    fig_w, fig_h = 4.2 * cols, 3.3 * nrows + 0.4
    fig, axes = plt.subplots(nrows, cols, figsize=(fig_w, fig_h), squeeze=False, dpi=DPI)
    for ax in axes.flat[len(names) :]:
        ax.set_visible(False)
    for ax, m in zip(axes.flat, names, strict=False):
        data = [
            [v for v in (r["metrics"].get(m) for r in by_code[c]) if v is not None] for c in codes
        ]
        ax.boxplot(data, tick_labels=codes, medianprops={"color": "red"}, showfliers=False)
        for k, vals in enumerate(data):
            if 0 < len(vals) < POINTS_BELOW:
                # spread evenly, not at random: the same study draws the same figure
                offsets = np.linspace(-0.12, 0.12, len(vals)) if len(vals) > 1 else [0.0]
                ax.scatter(k + 1 + np.asarray(offsets), vals, s=14, color="black", zorder=3)
        ax.set_title(_wrap(labels[m]))
        ax.locator_params(axis="y", nbins=YTICKS)
    fig.suptitle(f"{title}: {len(rows)} runs")
    # fixed margins (inches), room for two-line panel titles: tight_layout's extra pass
    # cost as much as drawing the figure
    inches(fig, fig_w, fig_h, left=0.8, right=0.15, top=1.0, bottom=0.45, gap_h=0.85, gap_v=1.0)
    return save(fig, png)


#: the fleet figure's panels after tasks done: mission time, then the social cost (the
#: paper's M2 and M3)
FLEET_METRICS = ("M2", "M3")
#: the first panel: the share of the mission's tasks a fleet got done
DONE = "tasks done [%]"


#: metrics that add up over a run (distance, mission time, social cost, steps in a social
#: area): a run stopped early has less of them, which is not a better fleet
SUMMED = ("M1", "M2", "M3", "M4")


def fleet_values(panel: str, runs: Sequence[Mapping[str, Any]]) -> list[float]:
    """The values a fleet figure's panel reads from ``runs``: the share of tasks done of
    every run; a metric that adds up over a run (:data:`SUMMED`) of the finished runs only
    (a run stopped on a deadlock at 80 s is not a fast or a gentle mission); any other
    metric of every run that has it."""
    if panel == DONE:
        return [_done(r) for r in runs if r.get("tasks")]  # a record without tasks: none
    vals = (r["metrics"].get(panel) for r in runs if panel not in SUMMED or r.get("finished"))
    return [float(v) for v in vals if v is not None]


def _done(r: Mapping[str, Any]) -> float:
    tasks = r.get("tasks") or []
    return 100.0 * sum(bool(t.get("done")) for t in tasks) / max(len(tasks), 1)


def fleet_plot(
    title: str,
    rows: Sequence[Mapping[str, Any]],
    labels: Mapping[str, str],
    png: Path,
    codes: Codes,
) -> list[Path]:
    """The figure a hospital planner wants: the share of tasks done, then per metric its
    median (and interquartile range) against the number of robots, one line per crowd
    level (``people``) and code. Mission time and social cost are read from finished runs
    only (:func:`fleet_values`); a hollow marker is a fleet size at which some run did not
    finish."""
    plt = _plt()
    names = [DONE, *(m for m in FLEET_METRICS if m in labels)]
    series: dict[tuple[int, str], dict[int, list[Mapping[str, Any]]]] = defaultdict(
        lambda: defaultdict(list)
    )
    for r in rows:
        key = (int(r.get("people", 0)), codes.code(r["strategy"], r["perception"]))
        series[key][len(r["robots"])].append(r)
    fig_w, fig_h = 4.6 * len(names), 4.4
    fig, axes = plt.subplots(1, len(names), figsize=(fig_w, fig_h), squeeze=False, dpi=DPI)
    colours = plt.get_cmap("tab10")
    crowds = sorted({k[0] for k in series})
    styles = {c: s for c, s in zip(sorted({k[1] for k in series}, key=codes.code_order),
                                    ("-", "--", ":", "-."), strict=False)}  # fmt: skip
    for ax, m in zip(axes[0], names, strict=True):
        for (people, c), by_size in sorted(series.items()):
            sizes = sorted(by_size)
            vals = [fleet_values(m, by_size[n]) for n in sizes]
            keep = [k for k, v in enumerate(vals) if v]
            if not keep:
                continue
            xs = [sizes[k] for k in keep]
            q = np.array([np.percentile(vals[k], (25, 50, 75)) for k in keep])
            colour = colours(crowds.index(people) % 10)
            ax.plot(xs, q[:, 1], color=colour, ls=styles.get(c, "-"),
                    label=f"{people} people, {c}")  # fmt: skip
            whole = np.array([all(r.get("finished") for r in by_size[sizes[k]]) for k in keep])
            for full, face in ((True, colour), (False, "none")):
                pick = whole == full
                if pick.any():
                    ax.scatter(np.asarray(xs)[pick], q[pick, 1], marker="o", s=30,
                               edgecolors=colour, facecolors=face, zorder=3)  # fmt: skip
            ax.fill_between(xs, q[:, 0], q[:, 2], color=colour, alpha=0.12)
        ax.set_xscale("log", base=2)
        ax.set_xticks(sorted({n for s in series.values() for n in s}))
        ax.get_xaxis().set_major_formatter(plt.matplotlib.ticker.ScalarFormatter())
        ax.set_xlabel("robots")
        title_m = DONE if m == DONE else labels[m] + (" (finished runs)" if m in SUMMED else "")
        ax.set_title(_wrap(title_m))
        ax.locator_params(axis="y", nbins=YTICKS)
    handles, names_ = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, names_, loc="upper right", ncols=min(len(names_), 3))
    fig.suptitle(f"{title}: {len(rows)} runs (median, band: interquartile range; hollow: "
                 "some run unfinished)", x=0.02, ha="left")  # fmt: skip
    inches(fig, fig_w, fig_h, left=0.8, right=0.15, top=0.95, bottom=0.6, gap_h=0.9)
    return save(fig, png)


def inches(
    fig: Any,
    w: float,
    h: float,
    *,
    left: float,
    right: float,
    top: float,
    bottom: float,
    gap_h: float = 0.0,
    gap_v: float = 0.0,
) -> None:
    """Margins and gaps between panels in inches, for a figure ``w`` × ``h`` inches."""
    rows, cols = fig.axes[0].get_subplotspec().get_gridspec().get_geometry()
    panel_w = (w - left - right - gap_h * (cols - 1)) / cols
    panel_h = (h - top - bottom - gap_v * (rows - 1)) / rows
    fig.subplots_adjust(
        left=left / w,
        right=1 - right / w,
        top=1 - top / h,
        bottom=bottom / h,
        wspace=gap_h / panel_w,
        hspace=gap_v / panel_h,
    )


def _wrap(text: str, width: int = 34) -> str:
    """Break a long label onto two lines at a space (panel titles are narrow)."""
    if len(text) <= width or " " not in text:
        return text
    cut = text.rfind(" ", 0, width)
    cut = cut if cut > 0 else text.find(" ")
    return text[:cut] + "\n" + text[cut + 1 :]


def draw_timeline(
    ax: Any, record: Mapping[str, Any], trace: Sequence[Mapping[str, Any]], title: str
) -> None:
    """Which task each robot drives to over time into ``ax``; waiting periods in yellow."""
    plt = _plt()
    robots = [r["id"] for r in record.get("robots", [])]
    tasks = [t["id"] for t in record.get("tasks", [])]
    colours = plt.get_cmap("tab10")
    segs, waits = task_segments(trace, robots, float(record.get("sim_time_s", 0.0)))
    for i, rid in enumerate(robots):
        for t0, t1, task in segs[rid]:
            c = colours(tasks.index(task) % 10) if task in tasks else "grey"
            ax.barh(i, t1 - t0, left=t0, height=0.5, color=c, edgecolor="black", lw=0.3)
            if t1 - t0 > 0.08 * max(float(record.get("sim_time_s", 1.0)), 1.0):
                ax.text((t0 + t1) / 2, i, task, ha="center", va="center", fontsize=8)
        for t0, t1 in waits[rid]:
            ax.barh(i, max(t1 - t0, 0.05), left=t0, height=0.7, color="gold", alpha=0.8)
    m2 = record.get("metrics", {}).get("M2")
    if m2 is not None:
        ax.axvline(m2, ls="--", color="black", lw=0.8)
    ax.set_yticks(range(len(robots)), robots)
    ax.set_xlabel("time [s]  (yellow: waiting; dashed: M2)")
    ax.set_title(title)


def task_segments(
    trace: Sequence[Mapping[str, Any]], robots: Sequence[str], end: float
) -> tuple[dict[str, list[tuple[float, float, str]]], dict[str, list[tuple[float, float]]]]:
    """Per robot: (start, end, task) while driving to a task, and (start, end) waits."""
    segs: dict[str, list[tuple[float, float, str]]] = {r: [] for r in robots}
    waits: dict[str, list[tuple[float, float]]] = {r: [] for r in robots}
    current: dict[str, tuple[float, str] | None] = dict.fromkeys(robots)
    stopped: dict[str, float | None] = dict.fromkeys(robots)

    def close(rid: str, t: float) -> None:
        cur = current.get(rid)
        if cur is not None:
            segs[rid].append((cur[0], t, cur[1]))
            current[rid] = None
        s = stopped.get(rid)
        if s is not None:
            waits[rid].append((s, t))
            stopped[rid] = None

    for e in trace:
        rid = e.get("robot")
        if rid not in segs:
            continue
        t = float(e["t"])
        kind = e["kind"]
        if kind == "go":
            close(rid, t)
            current[rid] = (t, e["task"])
        elif kind in ("drop",) or (kind == "task_done"):
            close(rid, t)
        elif kind == "stop":
            stopped[rid] = t
        elif kind == "resume":
            s = stopped.get(rid)
            if s is not None:
                waits[rid].append((s, t))
                stopped[rid] = None
    for rid in robots:
        close(rid, end)
    return segs, waits


def paths(trace: Sequence[Mapping[str, Any]], group: str) -> dict[str, list[np.ndarray]]:
    """Per robot (``group="robots"``) or person (``"humans"``), the stretches of positions
    the trace's ``poses`` samples hold, split where the id is absent (a person who left)."""
    out: dict[str, list[list[tuple[float, float]]]] = defaultdict(list)
    present: set[str] = set()
    for e in trace:
        if e.get("kind") != "poses":
            continue
        now = e.get(group) or {}
        for pid, xy in now.items():
            if pid not in present:
                out[pid].append([])
            out[pid][-1].append((float(xy[0]), float(xy[1])))
        present = set(now)
    return {pid: [np.asarray(s) for s in stretches] for pid, stretches in out.items()}


def map_figure(
    title: str,
    world: Any,
    runs: Sequence[tuple[str, Mapping[str, Any], Sequence[Mapping[str, Any]]]],
    png: Path,
) -> list[Path]:
    """For one configuration, per code: the world with the robots' driven paths (colour
    per robot, ○ start, □ end) and the people's walked paths (grey), and that run's task
    timeline under it. ``runs`` is (caption, record, trace) per code; ``world`` may be
    ``None`` (its file is gone), then the paths are drawn on white."""
    from desmrta.maps.draw import draw_map

    plt = _plt()
    cols = min(len(runs), 2)
    blocks = -(-len(runs) // cols)
    if world is not None:
        b = world.bounds
        aspect = (b[3] - b[1] + 1.0) / max(b[2] - b[0] + 1.0, 1e-9)
    else:
        aspect = 0.75
    width = 6.0
    map_h = min(max(width * aspect, 1.8), 6.0)
    robots_n = max(len(r[1].get("robots", [])) for r in runs)
    line_h = 0.9 + 0.35 * robots_n
    ratios = [map_h, line_h] * blocks
    gap = 0.85  # inches between rows: an axis label and the next title
    fig_w, fig_h = width * cols, sum(ratios) + gap * (len(ratios) - 1) + 1.0
    fig, axes = plt.subplots(
        2 * blocks,
        cols,
        figsize=(fig_w, fig_h),
        gridspec_kw={"height_ratios": ratios},
        squeeze=False,
        dpi=DPI,
    )
    colours = plt.get_cmap("tab10")
    # one legend for the figure, above the panels: inside a map it hid robots at its edge
    legend: dict[str, Any] = {}
    for k in range(blocks * cols):
        top, bottom = axes[2 * (k // cols), k % cols], axes[2 * (k // cols) + 1, k % cols]
        if k >= len(runs):
            top.set_visible(False)
            bottom.set_visible(False)
            continue
        caption, record, trace = runs[k]
        if world is not None:
            draw_map(top, world, names=False)
            b = world.bounds
            top.set_xlim(b[0] - 0.3, b[2] + 0.3)
            top.set_ylim(b[1] - 0.3, b[3] + 0.3)
        # one artist for all the people and one per robot, its stretches joined by NaN
        # breaks: an artist per stretch was most of a crowded map's drawing time
        walked = [s for stretches in paths(trace, "humans").values() for s in stretches]
        if walked:
            top.plot(*_joined(walked).T, color="0.45", lw=0.8, zorder=8)
        robot_ids = [r["id"] for r in record.get("robots", [])]
        for pid, stretches in paths(trace, "robots").items():
            c = colours(robot_ids.index(pid) % 10 if pid in robot_ids else 9)
            top.plot(*_joined(stretches).T, color=c, lw=1.8, zorder=9, label=pid)
            starts = np.array([s[0] for s in stretches])
            ends = np.array([s[-1] for s in stretches])
            top.plot(starts[:, 0], starts[:, 1], "o", ls="", color=c, ms=5, zorder=10)
            top.plot(ends[:, 0], ends[:, 1], "s", ls="", color=c, ms=5, zorder=10)
        handles, names = top.get_legend_handles_labels()
        legend.update(zip(names, handles, strict=True))
        top.set_aspect("equal")
        top.set_title(caption)
        top.set_xlabel("x [m]")
        top.set_ylabel("y [m]")
        draw_timeline(bottom, record, trace, "")
    (people,) = axes[0, 0].plot([], [], color="0.45", lw=0.8)
    legend["people"] = people
    fig.legend(legend.values(), legend.keys(), loc="upper right", ncols=len(legend))
    fig.suptitle(title, x=0.02, ha="left")
    # fixed margins in inches instead of tight_layout: its extra layout pass was a fifth
    # of the figure's time, and this layout's labels are known
    inches(fig, fig_w, fig_h, left=0.75, right=0.15, top=0.7, bottom=0.55, gap_h=0.9,
           gap_v=gap)  # fmt: skip
    return save(fig, png)


def _joined(stretches: Sequence[np.ndarray]) -> np.ndarray:
    """Polylines (K, 2) as one (ΣK + n − 1, 2) array with a NaN row between them, which
    matplotlib draws as separate lines in one artist."""
    gap = np.full((1, 2), np.nan)
    parts: list[np.ndarray] = []
    for s in stretches:
        if parts:
            parts.append(gap)
        parts.append(np.asarray(s, dtype=float).reshape(-1, 2))
    return np.concatenate(parts) if parts else np.zeros((0, 2))


def risk_plot(title: str, trace: Sequence[Mapping[str, Any]], png: Path) -> list[Path]:
    """Risk γ over time per robot and task (raw thin, filtered thick); [] if none."""
    series: dict[str, dict[str, list[tuple[float, float, float | None]]]] = defaultdict(
        lambda: defaultdict(list)
    )
    for e in trace:
        if e.get("kind") == "risk":
            series[e["robot"]][e["task"]].append((e["t"], e["gamma"], e.get("filtered")))
    if not series:
        return []
    plt = _plt()
    robots = sorted(series)
    tasks = sorted({task for per in series.values() for task in per})
    fig, axes = plt.subplots(
        len(robots), 1, figsize=(8.0, 2.0 * len(robots) + 1.0), squeeze=False, dpi=DPI
    )
    colours = plt.get_cmap("tab10")
    for ax, rid in zip(axes[:, 0], robots, strict=True):
        for task, pts in sorted(series[rid].items()):
            # one colour per task across the robots, so one legend serves the figure
            c = colours(tasks.index(task) % 10)
            ts = [p[0] for p in pts]
            ax.plot(ts, [p[1] for p in pts], color=c, lw=0.6, alpha=0.6)
            if any(p[2] is not None for p in pts):
                ax.plot(ts, [p[2] for p in pts], color=c, lw=1.6)
        rebids = [e["t"] for e in trace if e.get("kind") == "rbrt" and e.get("robot") == rid]
        for t in rebids:
            ax.axvline(t, color="red", lw=0.6, ls=":")
        ax.set_ylabel(f"{rid} risk γ")
        ax.locator_params(axis="y", nbins=YTICKS)
    handles = [plt.Line2D([], [], color=colours(k % 10), lw=1.6) for k in range(len(tasks))]
    fig.legend(handles, tasks, loc="upper right", ncols=min(len(tasks), 6))
    axes[-1, 0].set_xlabel("time [s]  (thin: raw, thick: filtered, red: rebid)")
    fig.suptitle(title, x=0.02, ha="left")
    inches(fig, 8.0, 2.0 * len(robots) + 1.0, left=0.85, right=0.15, top=0.7, bottom=0.55,
           gap_v=0.35)  # fmt: skip
    return save(fig, png)
