"""The state of a run at each frame of a replay, rebuilt from its trace.

Positions are the trace's pose samples, linear in between. Goals come from ``go`` (until
``drop``, arrival or failure); waiting is ``stop`` until ``resume``, ``drop`` or ``go``;
halted is ``halt`` until ``halt_end``, arrival, ``go``, ``drop`` or failure. A trace from
before ``halt`` events (one without ``headings``) has halts inferred: a robot that holds a
goal, is not waiting and does not move between two samples. Who holds a task follows
``plan``, ``claim``, ``go``, ``contract`` (taken) and ``yield``, ``claim_lost``, ``sold``,
``drop`` (let go); a task two robots hold at once is *contested* and drawn with the robot
driving to it, else with its latest taker. Headings are the direction of travel between
samples, the last one while still (the cone's rule), unless the trace records them
(``headings`` in ``poses``). Each robot's predicted tracks are the sample's ``tracks``,
drawn as 1σ ellipses of the position covariance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from desmrta.replay import sight
from desmrta.replay.captions import Caption, active_risk, captions, shown
from desmrta.replay.record import RunFiles
from desmrta.replay.scene import Scene

IDLE, MOVING, WAITING, HALTED, FAILED = range(5)
OPEN, DONE, UNRELEASED, CONTESTED = range(4)
_STILL_M = 1e-4


@dataclass(frozen=True)
class Timeline:
    """Everything a renderer draws, per frame (F frames, R robots, H people, T tasks).

    Attributes:
        t: frame times, shape (F,).
        sample_t, sample_xy: the robots' pose samples (whole run), shapes (n,), (n, R, 2).
        trail_start: first sample of the window (trails start there).
        sample_now: per frame, the last sample at or before it, shape (F,).
        robot_xy, heading: per frame and robot, shapes (F, R, 2), (F, R).
        state: IDLE, MOVING, WAITING, HALTED or FAILED, shape (F, R).
        goal: task index a robot drives to, or -1, shape (F, R).
        ahead_end: last sample of the drive to the current goal (-1 without one): the path
            ahead is the samples after ``sample_now`` up to it, shape (F, R).
        human_xy: per frame, NaN while absent, shape (F, H, 2).
        task_owner: robot index holding (or having done) the task, or -1, shape (F, T).
        task_state: OPEN, DONE, UNRELEASED or CONTESTED, shape (F, T).
        cone_ray_angles: offsets of the cone's rays from the heading, shape (K,).
        cone_reach: per frame and robot, how far each ray sees, shape (F, R, K); ``None``
            without cones.
        tracks: per frame and robot, the predicted people as ``(person, x, y, a, b,
            angle)``: the mean and the 1σ ellipse's semi-axes [m] and orientation [rad]
            (``person`` indexes ``track_ids``).
        track_ids: every person some robot tracked, in order of appearance.
        risk: per frame and robot, the latest logged risk of its goal task (NaN: none),
            shape (F, R).
        captions: sentences for the trace's events (:mod:`desmrta.replay.captions`).
        caption_shown: per frame, the indices of the captions up, newest first.
    """

    t: np.ndarray
    sample_t: np.ndarray
    sample_xy: np.ndarray
    trail_start: int
    sample_now: np.ndarray
    robot_xy: np.ndarray
    heading: np.ndarray
    state: np.ndarray
    goal: np.ndarray
    ahead_end: np.ndarray
    human_xy: np.ndarray
    task_owner: np.ndarray
    task_state: np.ndarray
    cone_ray_angles: np.ndarray
    cone_reach: np.ndarray | None
    tracks: list[list[list[tuple[int, float, float, float, float, float]]]]
    track_ids: list[str]
    risk: np.ndarray
    captions: list[Caption]
    caption_shown: list[list[int]]

    @property
    def frames(self) -> int:
        return len(self.t)


def frame_times(start_s: float, end_s: float, step_s: float) -> np.ndarray:
    """``start, start + step, …`` up to ``end`` (and ``end`` itself, so the last frame is it)."""
    n = math.floor((end_s - start_s) / step_s + 1e-9)
    t = start_s + np.arange(n + 1) * step_s
    if end_s - t[-1] > 1e-6:
        t = np.append(t, end_s)
    return t


def build_timeline(run: RunFiles, scene: Scene, t: np.ndarray) -> Timeline:
    """The state of ``run`` at the times ``t`` (ascending, within the trace)."""
    st = run.t
    idx = np.clip(np.searchsorted(st, t + 1e-9, side="right") - 1, 0, len(st) - 1)
    nxt = np.minimum(idx + 1, len(st) - 1)
    span = st[nxt] - st[idx]
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(span > 0, (t - st[idx]) / span, 0.0).clip(0.0, 1.0)[:, None, None]
    robot_xy = run.robot_xy[idx] * (1 - frac) + run.robot_xy[nxt] * frac
    h_now, h_next = run.human_xy[idx], run.human_xy[nxt]
    human_xy = np.where(np.isnan(h_next), h_now, h_now * (1 - frac) + h_next * frac)
    heading = _headings(run, scene)[np.minimum(idx, max(len(st) - 2, 0))]
    if run.robot_heading is not None:
        recorded = run.robot_heading[idx]
        heading = np.where(np.isnan(recorded), heading, recorded)
    # a robot is still over a frame when it does not move over the sample step holding it
    seg_lo = np.where(nxt > idx, idx, np.maximum(idx - 1, 0))
    seg_hi = np.where(nxt > idx, nxt, idx)
    still = np.hypot(*(run.robot_xy[seg_hi] - run.robot_xy[seg_lo]).transpose(2, 0, 1)) < _STILL_M
    walk = _walk_events(run, scene, t)
    state = walk["state"]
    if run.robot_heading is None:
        # a trace from before halt events: a robot holding a goal but still is halted
        state[(state == MOVING) & still] = HALTED
    ahead_end = np.where(
        walk["goal"] >= 0,
        np.searchsorted(st, walk["goal_end"] + 1e-9, side="right") - 1,
        -1,
    )
    angles, reach = _cones(scene, robot_xy, heading, state)
    track_ids, per_sample = _track_ellipses(run)
    caps = captions(run.events, run.robot_ids)
    return Timeline(
        t=t,
        sample_t=st,
        sample_xy=run.robot_xy,
        trail_start=int(np.searchsorted(st, t[0] - 1e-9)),
        sample_now=idx,
        robot_xy=robot_xy,
        heading=heading,
        state=state,
        goal=walk["goal"],
        ahead_end=ahead_end,
        human_xy=human_xy,
        task_owner=walk["owner"],
        task_state=walk["task_state"],
        cone_ray_angles=angles,
        cone_reach=reach,
        tracks=[per_sample[i] for i in idx] if per_sample else [[] for _ in t],
        track_ids=track_ids,
        risk=active_risk(run.events, run.robot_ids, scene.task_ids, walk["goal"], t),
        captions=caps,
        caption_shown=shown(caps, t),
    )


def _track_ellipses(
    run: RunFiles,
) -> tuple[list[str], list[list[list[tuple[int, float, float, float, float, float]]]]]:
    """Per pose sample and robot, each tracked person's mean and 1σ ellipse."""
    ids: list[str] = []
    col: dict[str, int] = {}
    out = []
    for sample in run.tracks:
        per_robot = []
        for rid in run.robot_ids:
            people = sample.get(rid, {})
            row = []
            for pid, (x, y, cxx, cxy, cyy) in people.items():
                if pid not in col:
                    col[pid] = len(ids)
                    ids.append(pid)
                # the eigenvalues of [[cxx, cxy], [cxy, cyy]]: the squared semi-axes
                mid, half = (cxx + cyy) / 2.0, math.hypot((cxx - cyy) / 2.0, cxy)
                a, b = math.sqrt(max(mid + half, 0.0)), math.sqrt(max(mid - half, 0.0))
                angle = 0.5 * math.atan2(2.0 * cxy, cxx - cyy)
                row.append((col[pid], x, y, round(a, 4), round(b, 4), round(angle, 4)))
            per_robot.append(row)
        out.append(per_robot)
    if not any(row for sample in out for row in sample):
        return ids, []
    return ids, out


def _headings(run: RunFiles, scene: Scene) -> np.ndarray:
    """Heading over each sample step (n - 1, R), forward-filled while still; (1, R) if n = 1."""
    d = np.diff(run.robot_xy, axis=0)
    n, r = d.shape[0], d.shape[1]
    if n == 0:
        return np.array([[h or 0.0 for h in scene.initial_heading_rad]])
    moved = np.hypot(d[..., 0], d[..., 1]) >= _STILL_M
    ang = np.arctan2(d[..., 1], d[..., 0])
    out = np.empty((n, r))
    for j in range(r):
        first = np.flatnonzero(moved[:, j])
        initial = scene.initial_heading_rad[j]
        if initial is None:
            initial = float(ang[first[0], j]) if len(first) else 0.0
        last = np.where(moved[:, j], np.arange(n), -1)
        last = np.maximum.accumulate(last)
        out[:, j] = np.where(last >= 0, ang[np.maximum(last, 0), j], initial)
    return out


def _walk_events(run: RunFiles, scene: Scene, t: np.ndarray) -> dict[str, np.ndarray]:
    """Goals, waiting, failures and task holders at each frame time, from the events."""
    robots = {rid: j for j, rid in enumerate(run.robot_ids)}
    tasks = {tid: j for j, tid in enumerate(scene.task_ids)}
    nr, nt, nf = len(robots), len(tasks), len(t)
    goal = [-1] * nr
    waiting = [False] * nr
    halted = [False] * nr
    failed = [False] * nr
    holds: list[dict[int, float]] = [{} for _ in range(nr)]  # task → when taken
    done_by = [-1] * nt
    done: set[int] = set()
    unreleased = {
        tasks[e["task"]]
        for e in run.events
        if e["kind"] == "task_released" and e.get("task") in tasks
    }
    # the drive to a goal ends at the next goal change: known only once the walk passes it
    drive = [-1] * nr
    drive_end: list[float] = []
    out_goal = np.full((nf, nr), -1)
    out_drive = np.full((nf, nr), -1)
    out_state = np.full((nf, nr), IDLE)
    out_owner = np.full((nf, nt), -1)
    out_task = np.full((nf, nt), OPEN)

    def set_goal(r: int, task: int, now: float) -> None:
        if goal[r] == task:
            return
        if drive[r] >= 0:
            drive_end[drive[r]] = now
            drive[r] = -1
        goal[r] = task
        if task >= 0:
            drive[r] = len(drive_end)
            drive_end.append(math.inf)

    def apply(e: dict[str, Any]) -> None:
        kind, now = e["kind"], float(e["t"])
        r = robots.get(_name(e, "robot"), -1)
        task = tasks.get(_name(e, "task"), -1)
        if kind == "task_done" and task >= 0:
            done_by[task] = r
            done.add(task)
            for h in holds:
                h.pop(task, None)
            if r >= 0 and goal[r] == task:
                set_goal(r, -1, now)
                waiting[r] = halted[r] = False
            return
        if kind == "task_released":
            unreleased.discard(task)
            return
        if r < 0:
            return
        if kind == "go" and task >= 0:
            set_goal(r, task, now)
            waiting[r] = halted[r] = False
            holds[r][task] = now
        elif kind == "halt":
            halted[r] = True
        elif kind == "halt_end":
            halted[r] = False
        elif kind == "stop":
            waiting[r] = True
        elif kind == "resume":
            waiting[r] = False
        elif kind == "drop":
            set_goal(r, -1, now)
            waiting[r] = halted[r] = False
            holds[r].pop(task, None)
        elif kind == "robot_failed":
            failed[r] = True
            set_goal(r, -1, now)
        elif kind == "plan":
            plan = [tasks[x] for x in e.get("tasks", []) if x in tasks]
            kept = {x: holds[r].get(x, now) for x in plan}
            if goal[r] >= 0 and goal[r] not in kept:
                kept[goal[r]] = holds[r].get(goal[r], now)
            holds[r] = kept
        elif kind in ("claim", "contract") and task >= 0:
            holds[r].setdefault(task, now)
        elif kind in ("yield", "claim_lost", "sold"):
            holds[r].pop(task, None)

    events = run.events
    j = 0
    for k, tk in enumerate(t):
        while j < len(events) and events[j]["t"] <= tk + 1e-9:
            apply(events[j])
            j += 1
        for r in range(nr):
            out_goal[k, r] = goal[r]
            out_drive[k, r] = drive[r]
            if failed[r]:
                out_state[k, r] = FAILED
            elif waiting[r] and goal[r] >= 0:
                out_state[k, r] = WAITING
            elif halted[r] and goal[r] >= 0:
                out_state[k, r] = HALTED
            elif goal[r] >= 0:
                out_state[k, r] = MOVING
        for x in range(nt):
            if x in done:
                out_owner[k, x], out_task[k, x] = done_by[x], DONE
            elif x in unreleased:
                out_task[k, x] = UNRELEASED
            else:
                holders = [r for r in range(nr) if x in holds[r]]
                if holders:
                    driving = [r for r in holders if goal[r] == x] or holders
                    out_owner[k, x] = max(driving, key=lambda r: (holds[r][x], -r))
                    out_task[k, x] = CONTESTED if len(holders) > 1 else OPEN
    for e in events[j:]:
        apply(e)
    ends = np.array([*drive_end, math.inf])  # index -1 (no drive) reads the sentinel
    goal_end = np.where(out_drive >= 0, ends[out_drive], -math.inf)
    return {
        "goal": out_goal,
        "goal_end": goal_end,
        "state": out_state,
        "owner": out_owner,
        "task_state": out_task,
    }


def _name(e: dict[str, Any], key: str) -> str:
    value = e.get(key)
    return value if isinstance(value, str) else ""


def _cones(
    scene: Scene, xy: np.ndarray, heading: np.ndarray, state: np.ndarray
) -> tuple[np.ndarray, np.ndarray | None]:
    """How far each ray of each cone sees (walls block it when the run's cone is occluded)."""
    cone = scene.cone
    if cone is None:
        return np.zeros(0), None
    k = int(min(91, max(3, math.ceil(cone.fov_deg / 4.0) + 1)))
    half = math.radians(cone.fov_deg) / 2.0
    angles = np.linspace(-half, half, k)
    reach = np.full((*heading.shape, k), cone.range_m)
    reach[state == FAILED] = 0.0
    if not cone.occlusion:
        return angles, reach
    # one ray test per distinct pose: robots stand still for long stretches
    poses = np.concatenate([xy, heading[..., None]], axis=-1).reshape(-1, 3)
    keys, inverse = np.unique(np.round(poses, 4), axis=0, return_inverse=True)
    a = keys[:, 2:3] + angles[None, :]
    starts = np.repeat(keys[:, None, :2], k, axis=1)
    ends = starts + cone.range_m * np.stack([np.cos(a), np.sin(a)], axis=-1)
    dist = sight.reach(
        starts.reshape(-1, 2), ends.reshape(-1, 2), sight.edges(scene.world.obstacles)
    )
    seen = dist.reshape(len(keys), k)[np.ravel(inverse)].reshape(reach.shape)
    return angles, np.where(state[..., None] == FAILED, 0.0, seen)
