"""Where a replay's labels go so that they do not overlap: a greedy choice among offsets.

Labels are placed in pixels, in order (the tasks' fixed labels first, then the robots',
then the people's): each takes the first of :data:`OFFSETS` whose box stays on the map and
meets no box placed before it and no disc of what is labelled, else the first offset. Text
width is estimated from its length (:data:`CHAR_PX` per character), the same for the page
and the GIF/MP4.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from desmrta.replay.record import RunFiles
from desmrta.replay.scene import Scene
from desmrta.replay.timeline import FAILED, HALTED, WAITING, Timeline
from desmrta.replay.view import HEADER_PX, Layout

CHAR_PX = 6.0
LINE_PX = 11.0
#: candidate offsets of a label's top-left corner from its anchor, in units of the anchor's
#: radius (x) plus a pixel gap; tried in order: right-up, right-down, left-up, left-down,
#: then the same further out
OFFSETS = (
    (1, -1),
    (1, 1),
    (-1, -1),
    (-1, 1),
    (2, -2),
    (2, 2),
    (-2, -2),
    (-2, 2),
)

Box = tuple[float, float, float, float]  # x0, y0, x1, y1 in pixels, y downwards


def text_box(x: float, y: float, text: str) -> Box:
    """The box of ``text`` with its top-left corner at (x, y)."""
    return (x, y, x + CHAR_PX * len(text), y + LINE_PX)


def _overlaps(a: Box, b: Box) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def place(
    anchors: Sequence[tuple[float, float, float]],
    texts: Sequence[str],
    fixed: Sequence[Box] = (),
    bounds: Box | None = None,
) -> list[tuple[float, float]]:
    """Top-left corners (pixels) for ``texts`` at ``anchors`` ``(px, py, radius_px)``.

    Args:
        anchors: each label's anchor point and the radius of what it labels (a label
            starts beyond it); a ``NaN`` anchor (an absent person) is skipped.
        texts: the labels.
        fixed: boxes already taken (the tasks' labels).
        bounds: the box labels must stay inside (the map), if any.

    Returns:
        Offsets ``(dx, dy)`` from each anchor to its label's top-left corner.
    """
    taken = list(fixed)
    # x == x: not NaN (an absent person)
    discs = [(x - r, y - r, x + r, y + r) for x, y, r in anchors if x == x and r > 0]
    out: list[tuple[float, float]] = []
    for (x, y, r), text in zip(anchors, texts, strict=True):
        w = CHAR_PX * len(text)
        gap = r + 3.0
        choices = []
        for sx, sy in OFFSETS:
            dx = sx * gap if sx > 0 else sx * gap - w
            dy = sy * gap if sy > 0 else sy * gap - LINE_PX
            choices.append((dx, dy))
        if x != x:  # NaN: nothing to label
            out.append(choices[0])
            continue
        best = choices[0]
        for dx, dy in choices:
            box = text_box(x + dx, y + dy, text)
            inside = bounds is None or (
                box[0] >= bounds[0]
                and box[1] >= bounds[1]
                and box[2] <= bounds[2]
                and box[3] <= bounds[3]
            )
            if (
                inside
                and not any(_overlaps(box, b) for b in taken)
                and not any(_overlaps(box, d) for d in discs)
            ):
                best = (dx, dy)
                break
        taken.append(text_box(x + best[0], y + best[1], text))
        out.append(best)
    return out


def robot_text(rid: str, state: int, risk: float) -> str:
    """A robot's label: its id, what it is doing, and the risk of its task."""
    tag = {WAITING: " wait", HALTED: " halt", FAILED: " failed"}.get(state, "")
    return rid + tag + ("" if risk != risk else f" · risk {risk:.2f}")


@dataclass(frozen=True)
class Labels:
    """Every label of a replay, placed: offsets in pixels from the anchor to the top-left.

    Attributes:
        task: per task, ``(dx, dy)`` (fixed: tasks do not move).
        robot_text: per frame and robot, the label.
        robot: per frame and robot, ``(dx, dy)``.
        person: per frame and person, ``(dx, dy)``.
    """

    task: list[tuple[float, float]]
    robot_text: list[list[str]]
    robot: list[list[tuple[float, float]]]
    person: list[list[tuple[float, float]]]


def replay_labels(tl: Timeline, scene: Scene, run: RunFiles, layout: Layout) -> Labels:
    """Place the labels of every frame of ``tl`` (tasks first, then robots, then people)."""
    s = layout.scale

    def px(x: float, y: float) -> tuple[float, float]:
        return (x - layout.x0) * s, HEADER_PX + (layout.y1 - y) * s

    task_anchors = []
    for tid in scene.task_ids:
        xy = scene.task_xy[tid]
        task_anchors.append((*px(*xy), 6.0) if xy is not None else (math.nan, math.nan, 0.0))
    bounds = (0.0, float(HEADER_PX), float(layout.width), float(HEADER_PX + layout.map_height))
    task = place(task_anchors, scene.task_ids, bounds=bounds)
    fixed = [
        text_box(a[0] + d[0], a[1] + d[1], tid)
        for a, d, tid in zip(task_anchors, task, scene.task_ids, strict=True)
        if a[0] == a[0]
    ]
    radius = max(3.0, scene.robot_radius_m * s)
    texts, robots, people = [], [], []
    for k in range(tl.frames):
        rt = [
            robot_text(rid, int(tl.state[k, j]), float(tl.risk[k, j]))
            for j, rid in enumerate(run.robot_ids)
        ]
        anchors = [(*px(*tl.robot_xy[k, j]), radius) for j in range(len(rt))]
        anchors += [(*px(*tl.human_xy[k, i]), 4.0) for i in range(len(run.human_ids))]
        placed = place(anchors, rt + run.human_ids, fixed, bounds)
        texts.append(rt)
        robots.append(placed[: len(rt)])
        people.append(placed[len(rt) :])
    return Labels(task, texts, robots, people)
