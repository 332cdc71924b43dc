"""What a replay says in words: captions for the trace's events, and each robot's risk.

A caption is shown from its event's time for :data:`HOLD_S` of the run (the newest on top,
at most :data:`MAX_SHOWN` at once). The risk shown beside a robot is the latest ``risk``
event of the robot for the task it drives to: ARBR's ``filtered`` γ where the strategy logs
it, else ``gamma``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

#: how long a caption stays up, in seconds of the run
HOLD_S = 3.0
MAX_SHOWN = 4


@dataclass(frozen=True)
class Caption:
    """One sentence about one event: its time, its text, the robot it is about (or -1)."""

    t: float
    text: str
    robot: int


def captions(events: list[dict[str, Any]], robot_ids: list[str]) -> list[Caption]:
    """The captions of ``events`` (trace order), for the robots ``robot_ids``."""
    robots = {rid: j for j, rid in enumerate(robot_ids)}
    out: list[Caption] = []
    # a stop or resume another event already explains, at the same instant, says nothing
    explained: set[tuple[float, str, str]] = set()
    for e in events:
        kind, t = e["kind"], float(e["t"])
        robot, task = _s(e, "robot"), _s(e, "task")
        text = ""
        if kind == "rbrt":
            text = f"{robot} stops: risk of {task} rising"
            explained.add((t, robot, "stop"))
        elif kind == "stop" and (t, robot, "stop") not in explained:
            why = _s(e, "reason")
            text = f"{robot} stops" + (f" ({why})" if why else "")
        elif kind == "wait_end":
            text = f"{robot} goes on to {task}: its risk no longer rises"
            explained.add((t, robot, "resume"))
        elif kind == "resume" and (t, robot, "resume") not in explained:
            text = f"{robot} goes on to {task}" if task else f"{robot} goes on"
        elif kind == "rebid":
            text = f"{robot} puts {task} up for rebid"
        elif kind == "rebid_kept":
            text = f"{robot} keeps {task} after the rebid"
        elif kind == "contract":
            text = f"{task} → {robot} by active coordination (from {_s(e, 'seller')})"
        elif kind == "halt":
            text = f"{robot} halts: a person too close (safety rule)"
        elif kind == "task_done":
            text = f"{robot} completes {task}"
        elif kind == "robot_failed":
            text = f"{robot} fails ({_s(e, 'mode')})"
        elif kind == "owner_conflict":
            text = f"{task} held by {' and '.join(map(str, e.get('robots', [])))}"
        if text:
            out.append(Caption(t, text, robots.get(robot, -1)))
    return out


def shown(caps: list[Caption], t: np.ndarray) -> list[list[int]]:
    """Per frame time, the captions up at it: newest first, at most :data:`MAX_SHOWN`."""
    starts = np.array([c.t for c in caps])
    out = []
    for tk in t:
        up = np.flatnonzero((starts <= tk + 1e-9) & (starts > tk - HOLD_S))
        out.append([int(i) for i in up[::-1][:MAX_SHOWN]])
    return out


def active_risk(
    events: list[dict[str, Any]],
    robot_ids: list[str],
    task_ids: list[str],
    goal: np.ndarray,
    t: np.ndarray,
) -> np.ndarray:
    """Per frame and robot, the latest logged risk of the task it drives to (NaN: none).

    Args:
        events: the trace's events, in time order.
        robot_ids, task_ids: the robots and tasks, in the record's order.
        goal: per frame and robot, the index of its goal task, -1 for none, shape (F, R).
        t: frame times (F,).
    """
    robots = {rid: j for j, rid in enumerate(robot_ids)}
    tasks = {tid: j for j, tid in enumerate(task_ids)}
    latest = np.full((len(robot_ids), len(task_ids) + 1), math.nan)  # last column: no goal
    risks = [e for e in events if e["kind"] == "risk"]
    out = np.full(goal.shape, math.nan)
    i = 0
    for k, tk in enumerate(t):
        while i < len(risks) and float(risks[i]["t"]) <= tk + 1e-9:
            e = risks[i]
            i += 1
            r, x = robots.get(_s(e, "robot"), -1), tasks.get(_s(e, "task"), -1)
            value = e.get("filtered", e.get("gamma"))
            if r >= 0 and x >= 0 and isinstance(value, int | float):
                latest[r, x] = float(value)
        out[k] = latest[np.arange(len(robot_ids)), goal[k]]
    return out


def _s(e: dict[str, Any], key: str) -> str:
    value = e.get(key)
    return value if isinstance(value, str) else ""
