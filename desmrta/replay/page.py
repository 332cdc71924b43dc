"""Render a replay as one self-contained HTML page: a canvas player in plain JavaScript.

The map is a PNG drawn by matplotlib and embedded as a data URI, the world-to-pixel
transform and every frame are embedded JSON (``<script type="application/json">``), so
the page makes no request of any kind. ``?autoplay=1`` starts it playing.
"""

from __future__ import annotations

import base64
import html
import json
from importlib import resources
from typing import Any

import numpy as np

from desmrta.replay.labels import replay_labels
from desmrta.replay.movie import header_text
from desmrta.replay.record import RunFiles
from desmrta.replay.scene import Scene
from desmrta.replay.timeline import Timeline
from desmrta.replay.view import (
    FREE_TASK_COLOUR,
    HALT_COLOUR,
    LEGEND,
    PERSON_COLOUR,
    SOCIAL_COLOUR,
    WAIT_COLOUR,
    Layout,
    map_png,
    robot_colour,
    scale_bar_m,
)


def page_data(
    run: RunFiles, scene: Scene, tl: Timeline, layout: Layout, fps: int, notes: list[str]
) -> dict[str, Any]:
    """What the player reads: the run, the transform, the map and every frame."""
    png = base64.b64encode(map_png(scene.world, layout)).decode("ascii")
    rec = run.record
    robots = np.concatenate(
        [
            np.round(tl.robot_xy, 3),
            np.round(tl.heading, 3)[..., None],
            tl.state[..., None],
            tl.goal[..., None],
            tl.ahead_end[..., None],
        ],
        axis=-1,
    )
    humans = [
        [None if np.isnan(p[0]) else [round(float(p[0]), 3), round(float(p[1]), 3)] for p in row]
        for row in tl.human_xy
    ]
    labels = replay_labels(tl, scene, run, layout)
    return {
        "title": f"desmrta replay: {rec['scenario']} ({rec['strategy']}, {rec['perception']})",
        "ident": header_text(run),
        "fps": fps,
        "notes": notes,
        "transform": layout.transform(),
        "background": f"data:image/png;base64,{png}",
        "robots": [{"id": rid, "colour": robot_colour(j)} for j, rid in enumerate(run.robot_ids)],
        "radius_m": scene.robot_radius_m,
        "humans": run.human_ids,
        "sigma_m": scene.sigma_m,
        "tasks": [{"id": tid, "xy": _xy(scene.task_xy[tid])} for tid in scene.task_ids],
        "track_ids": tl.track_ids,
        "captions": [{"t": c.t, "text": c.text, "robot": c.robot} for c in tl.captions],
        "task_label": _offsets(labels.task),
        "scale_bar_m": scale_bar_m(layout),
        "legend": [list(entry) for entry in LEGEND],
        "sample_xy": [
            np.round(tl.sample_xy[:, j], 3).ravel().tolist() for j in range(len(run.robot_ids))
        ],
        "trail_start": tl.trail_start,
        "cone": None
        if tl.cone_reach is None
        else {"angles": np.round(tl.cone_ray_angles, 5).tolist()},
        "frames": {
            "t": np.round(tl.t, 4).tolist(),
            "now": tl.sample_now.tolist(),
            "robots": [[_row(r) for r in frame] for frame in robots],
            "reach": None if tl.cone_reach is None else np.round(tl.cone_reach, 2).tolist(),
            "humans": humans,
            "owner": tl.task_owner.tolist(),
            "task_state": tl.task_state.tolist(),
            # per robot: [person, x, y, a, b, angle] of each predicted track
            "tracks": [[[list(e) for e in row] for row in frame] for frame in tl.tracks],
            "captions": tl.caption_shown,
            "robot_label": labels.robot_text,
            "robot_label_at": [_offsets(f) for f in labels.robot],
            "person_label_at": [_offsets(f) for f in labels.person],
        },
        "free_task_colour": FREE_TASK_COLOUR,
        "social_colour": SOCIAL_COLOUR,
        "person_colour": PERSON_COLOUR,
        "wait_colour": WAIT_COLOUR,
        "halt_colour": HALT_COLOUR,
    }


def _offsets(offsets: list[tuple[float, float]]) -> list[list[float]]:
    return [[round(dx, 1), round(dy, 1)] for dx, dy in offsets]


def _xy(xy: tuple[float, float] | None) -> list[float] | None:
    return None if xy is None else [float(xy[0]), float(xy[1])]


def _row(r: np.ndarray) -> list[float | int]:
    return [float(r[0]), float(r[1]), float(r[2]), int(r[3]), int(r[4]), int(r[5])]


def render_page(data: dict[str, Any]) -> str:
    """The player page with ``data`` embedded."""
    template = resources.files("desmrta.replay").joinpath("player.html").read_text("utf-8")
    # "</" would end the script element early; JSON allows the escaped form
    payload = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    page = template.replace("__TITLE__", html.escape(data["title"]))
    return page.replace("__DATA__", payload)
