"""Render a replay's frames with matplotlib, to a GIF (Pillow) or an MP4 (ffmpeg)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from desmrta.replay.labels import Labels, replay_labels
from desmrta.replay.record import RunFiles
from desmrta.replay.scene import Scene
from desmrta.replay.timeline import (
    CONTESTED,
    DONE,
    FAILED,
    HALTED,
    UNRELEASED,
    WAITING,
    Timeline,
)
from desmrta.replay.view import (
    DPI,
    FOOTER_PX,
    FOOTER_ROWS_PX,
    FREE_TASK_COLOUR,
    HALT_COLOUR,
    HEADER_PX,
    HEADER_ROWS_PX,
    LEGEND,
    LEGEND_X_PX,
    PERSON_COLOUR,
    SOCIAL_COLOUR,
    WAIT_COLOUR,
    Layout,
    map_axes,
    new_figure,
    robot_colour,
    scale_bar_m,
)

TASK_PX = 12
PERSON_PX = 7
#: most predicted tracks one robot's frame draws (the artists are made once)
MAX_TRACKS = 64


def header_text(run: RunFiles) -> str:
    """The run's identity, as the header shows it after the time."""
    rec = run.record
    return f"{rec['scenario']} · {rec['strategy']} · {rec['perception']} · seed {rec.get('seed')}"


def ffmpeg_available() -> bool:
    from matplotlib.animation import FFMpegWriter

    return bool(FFMpegWriter.isAvailable())


def write_movie(
    path: Path, kind: str, run: RunFiles, scene: Scene, tl: Timeline, layout: Layout, fps: int
) -> None:
    """Write the frames of ``tl`` to ``path``, a ``kind`` ('gif' or 'mp4') file."""
    from matplotlib.animation import FFMpegWriter, PillowWriter

    writer: Any
    if kind == "gif":
        writer = PillowWriter(fps=fps)
    else:
        writer = FFMpegWriter(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])
    fig = new_figure(layout)
    ax = map_axes(fig, scene.world, layout)
    draw = _Artists(fig, ax, run, scene, tl, layout)
    with writer.saving(fig, str(path), dpi=DPI):
        for k in range(tl.frames):
            draw.frame(k)
            writer.grab_frame()


def _pt(px: float) -> float:
    """Pixels as points, for marker sizes and line widths."""
    return px * 72.0 / DPI


class _Artists:
    """The artists of one figure, moved to each frame in turn."""

    def __init__(
        self, fig: Any, ax: Any, run: RunFiles, scene: Scene, tl: Timeline, layout: Layout
    ):
        from matplotlib.patches import Circle, Ellipse, Polygon

        self.run, self.scene, self.tl, self.layout = run, scene, tl, layout
        self.ax = ax
        self.placed: Labels = replay_labels(tl, scene, run, layout)
        r_m = scene.robot_radius_m
        n_r = len(run.robot_ids)
        self.cones = [
            ax.add_patch(
                Polygon(
                    np.zeros((3, 2)), closed=True, fc=robot_colour(j), alpha=0.15, lw=0, zorder=8
                )
            )
            for j in range(n_r)
        ]
        self.social = [
            ax.add_patch(
                Circle(
                    (0, 0), scene.sigma_m, fc=SOCIAL_COLOUR, ec=SOCIAL_COLOUR, alpha=0.25, zorder=9
                )
            )
            for _ in run.human_ids
        ]
        self.people = ax.plot([], [], "o", color=PERSON_COLOUR, ms=_pt(PERSON_PX), zorder=12)[0]
        self.people_labels = [
            ax.text(0, 0, hid, fontsize=6, color=PERSON_COLOUR, zorder=12) for hid in run.human_ids
        ]
        self.tasks = []
        for x, tid in enumerate(scene.task_ids):
            xy = scene.task_xy[tid]
            marker = ax.plot(
                *(xy or (np.nan, np.nan)), "s", ms=_pt(TASK_PX), mec="black", zorder=10
            )[0]
            if xy is not None:
                ax.text(*self._label_at(xy, self.placed.task[x]), tid, fontsize=7, zorder=10)
            self.tasks.append(marker)
        n_tracks = max((len(row) for frame in tl.tracks for row in frame), default=0)
        self.track_patches = [
            [
                ax.add_patch(
                    Ellipse(
                        (0, 0),
                        0,
                        0,
                        fill=False,
                        ec=robot_colour(j),
                        lw=_pt(1.5),
                        ls=(0, (4, 3)),
                        zorder=12.5,
                        visible=False,
                    )
                )
                for _ in range(min(n_tracks, MAX_TRACKS))
            ]
            for j in range(n_r)
        ]
        self.track_means = [
            ax.plot([], [], "+", color=robot_colour(j), ms=_pt(7), mew=_pt(1.5), zorder=12.5)[0]
            for j in range(n_r)
        ]
        self.trails = [
            ax.plot([], [], "-", color=robot_colour(j), lw=_pt(2), alpha=0.7, zorder=7)[0]
            for j in range(n_r)
        ]
        self.ahead = [
            ax.plot([], [], "--", color=robot_colour(j), lw=_pt(1.5), alpha=0.9, zorder=7)[0]
            for j in range(n_r)
        ]
        self.beyond = [
            ax.plot([], [], ":", color=robot_colour(j), lw=_pt(1.5), alpha=0.6, zorder=7)[0]
            for j in range(n_r)
        ]
        self.bodies = [
            ax.add_patch(Circle((0, 0), r_m, fc=robot_colour(j), ec="black", lw=0.8, zorder=13))
            for j in range(n_r)
        ]
        self.noses = [
            ax.plot([], [], "-", color="black", lw=_pt(2), zorder=14)[0] for _ in range(n_r)
        ]
        self.rings = [
            ax.add_patch(Circle((0, 0), r_m * 1.5, fill=False, lw=_pt(3), zorder=13))
            for _ in range(n_r)
        ]
        self.labels = [
            ax.text(0, 0, rid, fontsize=7, fontweight="bold", va="top", zorder=15)
            for rid in run.robot_ids
        ]
        self.caption_lines = [
            fig.text(
                12 / layout.width,
                1.0 - (HEADER_PX + 16 + 15 * i) / layout.height,
                "",
                fontsize=8,
                fontweight="bold",
                va="center",
                family="sans-serif",
                bbox={"fc": "white", "ec": "none", "alpha": 0.85, "pad": 1.5},
                visible=False,
                zorder=20,
            )
            for i in range(4)
        ]
        self._footer(fig, layout)
        row1, row2 = (1.0 - y / layout.height for y in HEADER_ROWS_PX)
        self.clock = fig.text(
            6 / layout.width, row1, "", fontsize=9, va="center", family="monospace"
        )
        # the robots' colours on the second row, each measured to place the next
        renderer = fig.canvas.get_renderer()
        x_px = 6.0
        for j, rid in enumerate(run.robot_ids):
            key = fig.text(
                x_px / layout.width,
                row2,
                f"■ {rid}",
                color=robot_colour(j),
                fontsize=8,
                va="center",
            )
            x_px += key.get_window_extent(renderer).width + 10.0
        self.ident = header_text(run)

    def frame(self, k: int) -> None:
        tl, scene = self.tl, self.scene
        self.clock.set_text(f"t = {tl.t[k]:7.2f} s   {self.ident}")
        for j, body in enumerate(self.bodies):
            x, y = tl.robot_xy[k, j]
            h = float(tl.heading[k, j])
            state = int(tl.state[k, j])
            body.center = (x, y)
            r_m = scene.robot_radius_m
            self.noses[j].set_data(
                [x, x + 1.4 * r_m * math.cos(h)], [y, y + 1.4 * r_m * math.sin(h)]
            )
            ring = self.rings[j]
            ring.center = (x, y)
            ring.set_visible(state in (WAITING, HALTED, FAILED))
            ring.set_edgecolor(WAIT_COLOUR if state == WAITING else HALT_COLOUR)
            self.labels[j].set_text(self.placed.robot_text[k][j])
            self.labels[j].set_position(self._label_at((x, y), self.placed.robot[k][j]))
            self._tracks(k, j)
            start, now = tl.trail_start, int(tl.sample_now[k])
            trail = np.vstack([tl.sample_xy[start : now + 1, j], tl.robot_xy[k, j][None]])
            self.trails[j].set_data(trail[:, 0], trail[:, 1])
            self._ahead(k, j, now)
            if tl.cone_reach is not None:
                a = h + tl.cone_ray_angles
                reach = tl.cone_reach[k, j]
                pts = np.column_stack([x + reach * np.cos(a), y + reach * np.sin(a)])
                self.cones[j].set_xy(np.vstack([[x, y], pts]))
            else:
                self.cones[j].set_visible(False)
        present = ~np.isnan(tl.human_xy[k, :, 0])
        self.people.set_data(tl.human_xy[k, present, 0], tl.human_xy[k, present, 1])
        for i, circle in enumerate(self.social):
            visible = bool(present[i])
            circle.set_visible(visible)
            self.people_labels[i].set_visible(visible)
            if visible:
                hx, hy = tl.human_xy[k, i]
                circle.center = (hx, hy)
                self.people_labels[i].set_position(
                    self._label_at((hx, hy), self.placed.person[k][i])
                )
        for x, marker in enumerate(self.tasks):
            owner, state = int(tl.task_owner[k, x]), int(tl.task_state[k, x])
            colour = robot_colour(owner) if owner >= 0 else FREE_TASK_COLOUR
            marker.set_marker("X" if state == DONE else "s")
            marker.set_markerfacecolor("none" if state == UNRELEASED else colour)
            marker.set_markeredgecolor(WAIT_COLOUR if state == CONTESTED else "black")
            marker.set_markeredgewidth(_pt(2.5 if state == CONTESTED else 1))
        for i, line in enumerate(self.caption_lines):
            up = tl.caption_shown[k]
            line.set_visible(i < len(up))
            if i < len(up):
                c = tl.captions[up[i]]
                line.set_text(f"{c.t:6.2f} s  {c.text}")
                line.set_color(robot_colour(c.robot) if c.robot >= 0 else "black")

    def _label_at(self, xy: Any, offset: tuple[float, float]) -> tuple[float, float]:
        """World position of a label's top-left corner ``offset`` pixels from ``xy``."""
        s = self.layout.scale
        return (float(xy[0]) + offset[0] / s, float(xy[1]) - offset[1] / s)

    def _tracks(self, k: int, j: int) -> None:
        row = self.tl.tracks[k][j] if self.tl.tracks else []
        patches = self.track_patches[j]
        for n, patch in enumerate(patches):
            patch.set_visible(n < len(row))
            if n < len(row):
                _, x, y, a, b, angle = row[n]
                patch.set_center((x, y))
                patch.set_width(max(2 * a, 3 / self.layout.scale))
                patch.set_height(max(2 * b, 3 / self.layout.scale))
                patch.set_angle(math.degrees(angle))
        shown = row[: len(patches)]
        self.track_means[j].set_data([e[1] for e in shown], [e[2] for e in shown])

    def _footer(self, fig: Any, layout: Layout) -> None:
        """The scale bar and the legend, under the map (drawn once)."""
        from matplotlib.lines import Line2D
        from matplotlib.patches import Circle, Ellipse, Rectangle

        h, w = layout.height, layout.width
        # an overlay in pixels of the whole figure, y upwards from its bottom
        ov = fig.add_axes((0.0, 0.0, 1.0, FOOTER_PX / h))
        ov.set_xlim(0, w)
        ov.set_ylim(FOOTER_PX, 0)  # y downwards from the footer's top, as the page
        ov.axis("off")
        bar = scale_bar_m(layout) * layout.scale
        y = FOOTER_ROWS_PX[1] + 4
        ov.add_line(Line2D([10, 10, 10 + bar, 10 + bar], [y - 5, y, y, y - 5], color="k", lw=1.5))
        ov.text(10, y + 9, f"{scale_bar_m(layout):g} m", fontsize=7)
        rows = len(FOOTER_ROWS_PX)
        cols = math.ceil(len(LEGEND) / rows)
        colw = (w - LEGEND_X_PX) / cols
        for i, (key, text) in enumerate(LEGEND):
            x = LEGEND_X_PX + colw * (i // rows)
            y = FOOTER_ROWS_PX[i % rows]
            if key in ("trail", "ahead"):
                ls = "-" if key == "trail" else (0, (6, 4))
                ov.add_line(Line2D([x, x + 18], [y, y], color="#333", lw=_pt(1.5), ls=ls))
            elif key == "person":
                ov.add_patch(Circle((x + 9, y), 6, fc=SOCIAL_COLOUR, alpha=0.25, lw=0))
                ov.add_patch(Circle((x + 9, y), 2.5, fc=PERSON_COLOUR, lw=0))
            elif key == "track":
                ov.add_patch(
                    Ellipse((x + 9, y), 16, 8, fill=False, ec="#333", lw=_pt(1.5), ls=(0, (4, 3)))
                )
            elif key == "task":
                ov.add_patch(Rectangle((x + 4, y - 5), 10, 10, fc=FREE_TASK_COLOUR, ec="#333"))
            else:
                colour = WAIT_COLOUR if key == "wait" else HALT_COLOUR
                ov.add_patch(Circle((x + 9, y), 5, fill=False, ec=colour, lw=_pt(2.5)))
            ov.text(x + 24, y, text, fontsize=7, va="center", color="#222")

    def _ahead(self, k: int, j: int, now: int) -> None:
        tl, scene = self.tl, self.scene
        goal, end = int(tl.goal[k, j]), int(tl.ahead_end[k, j])
        if goal < 0:
            self.ahead[j].set_data([], [])
            self.beyond[j].set_data([], [])
            return
        path = np.vstack([tl.robot_xy[k, j][None], tl.sample_xy[now + 1 : end + 1, j]])
        self.ahead[j].set_data(path[:, 0], path[:, 1])
        target = scene.task_xy[scene.task_ids[goal]]
        if target is not None and math.dist(path[-1], target) > 0.05:
            # the drive was cut short (a new goal, a drop): the rest is not in the trace
            self.beyond[j].set_data([path[-1, 0], target[0]], [path[-1, 1], target[1]])
        else:
            self.beyond[j].set_data([], [])
