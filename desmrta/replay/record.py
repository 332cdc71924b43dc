"""Read a run folder (``run.json`` and ``trace.jsonl``) for a replay, checking every line."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from desmrta.errors import UserError

RUN_JSON = "run.json"
TRACE = "trace.jsonl"


@dataclass(frozen=True)
class RunFiles:
    """A finished run as its folder holds it.

    Attributes:
        folder: the run folder.
        record: ``run.json``.
        events: every trace event but ``poses``, in trace order.
        t: times of the ``poses`` samples, shape (n,).
        robot_ids: robots, in the record's order.
        robot_xy: robot positions at the samples, shape (n, robots, 2).
        human_ids: every person seen in a ``poses`` event, in order of appearance.
        human_xy: their positions, shape (n, humans, 2); NaN while absent.
        robot_heading: the robots' recorded headings [rad], shape (n, robots), NaN where
            a sample has none; ``None``: no headings at all (they are then inferred).
        tracks: per sample, what each robot's tracker holds: robot id → person id →
            ``[x, y, cov_xx, cov_xy, cov_yy]``; empty where the trace has no ``tracks``.
        record_file: where the record came from (``run.json``, or a study's journal).
        overrides: ``--set`` overrides the run was made with (a study cell's grid values).
    """

    folder: Path
    record: dict[str, Any]
    events: list[dict[str, Any]]
    t: np.ndarray
    robot_ids: list[str]
    robot_xy: np.ndarray
    human_ids: list[str]
    human_xy: np.ndarray
    robot_heading: np.ndarray | None = None
    tracks: list[dict[str, dict[str, list[float]]]] = field(default_factory=list)
    record_file: Path | None = None
    overrides: tuple[str, ...] = ()

    @property
    def end_s(self) -> float:
        """The end of the run: its last event, or its last pose sample if later.

        Poses are sampled on a fixed step, so the last events (the last task done) can come
        after the last sample; a replay runs on to them, robots at their last sampled pose.
        """
        last_event = max((float(e["t"]) for e in self.events), default=-math.inf)
        return max(float(self.t[-1]), last_event)


def read_run(folder: str | Path) -> RunFiles:
    """Read and check the run folder ``folder``.

    Raises:
        UserError: a missing folder or file, a torn or invalid line (named by number), or a
            trace with no poses.
    """
    folder = Path(folder)
    if not folder.exists():
        raise UserError("run folder not found", file=folder)
    if not folder.is_dir():
        raise UserError(f"expected a run folder (holding {RUN_JSON} and {TRACE})", file=folder)
    record = _read_record(folder / RUN_JSON)
    return read_trace_of(folder, record, folder / TRACE, folder / RUN_JSON)


def read_trace_of(
    folder: Path,
    record: dict[str, Any],
    trace: Path,
    record_file: Path,
    overrides: tuple[str, ...] = (),
) -> RunFiles:
    """The run of ``record`` (checked) with its trace file ``trace``.

    Raises:
        UserError: a missing, torn or invalid trace, or one with no poses.
    """
    robot_ids = [str(r["id"]) for r in record["robots"]]
    events, poses = _read_trace(trace)
    if not poses:
        raise UserError("no 'poses' events: nothing to replay", file=trace)
    run = _assemble(folder, record, events, poses, robot_ids, trace)
    return replace(run, record_file=record_file, overrides=overrides)


def _read_record(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise UserError("file not found (is this a `desmrta run --out` folder?)", file=path)
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UserError(f"not a valid run record: {exc}", file=path) from None
    if not isinstance(record, dict):
        raise UserError("expected a JSON object (the run record)", file=path)
    check_record(record, path)
    return record


def check_record(record: dict[str, Any], path: Path) -> None:
    """That ``record`` has what a replay reads: robots with ids, scenario, strategy, perception.

    Raises:
        UserError: naming ``path`` and the field.
    """
    robots = record.get("robots")
    if not isinstance(robots, list) or not all(isinstance(r, dict) and "id" in r for r in robots):
        raise UserError("expected an array of robots with ids", file=path, field="robots")
    for key in ("scenario", "strategy", "perception"):
        if not isinstance(record.get(key), str):
            raise UserError("expected a string", file=path, field=key)


def _read_trace(path: Path) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    if not path.is_file():
        raise UserError("file not found (the run was made without --out?)", file=path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"cannot read: {exc}", file=path) from None
    events: list[dict[str, Any]] = []
    poses: list[dict[str, Any]] = []
    last_t = -math.inf
    for n, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            e = json.loads(line)
        except json.JSONDecodeError as exc:
            raise UserError(
                f"not valid JSON ({exc.msg}; a torn or truncated trace?)",
                file=path,
                field=f"line {n}",
            ) from None
        t = e.get("t") if isinstance(e, dict) else None
        if not isinstance(t, int | float) or isinstance(t, bool) or not math.isfinite(t):
            raise UserError(
                "expected an event object with a number 't'", file=path, field=f"line {n}"
            )
        if not isinstance(e.get("kind"), str):
            raise UserError("expected an event with a string 'kind'", file=path, field=f"line {n}")
        if t < last_t - 1e-9:
            raise UserError(
                f"events out of time order (t {t} after {last_t})", file=path, field=f"line {n}"
            )
        last_t = t
        if e["kind"] == "poses":
            if not _valid_poses(e):
                raise UserError(
                    "expected 'robots' and 'humans' objects of [x, y] positions",
                    file=path,
                    field=f"line {n}",
                )
            bad = _bad_samples(e)
            if bad:
                raise UserError(bad, file=path, field=f"line {n}")
            poses.append(e)
        else:
            events.append(e)
    return events, poses


def _valid_poses(e: dict[str, Any]) -> bool:
    for key in ("robots", "humans"):
        group = e.get(key)
        if not isinstance(group, dict):
            return False
        for xy in group.values():
            if not (
                isinstance(xy, list)
                and len(xy) == 2
                and all(isinstance(v, int | float) and not isinstance(v, bool) for v in xy)
            ):
                return False
    return True


def _number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _bad_samples(e: dict[str, Any]) -> str:
    """What is wrong with a ``poses`` event's optional ``headings`` and ``tracks``, or ''."""
    headings = e.get("headings", {})
    if not isinstance(headings, dict) or not all(_number(v) for v in headings.values()):
        return "expected 'headings' to be an object of angles [rad]"
    tracks = e.get("tracks", {})
    if not isinstance(tracks, dict) or not all(
        isinstance(people, dict)
        and all(
            isinstance(v, list) and len(v) == 5 and all(_number(x) for x in v)
            for v in people.values()
        )
        for people in tracks.values()
    ):
        return (
            "expected 'tracks' to be an object of robots, each an object of people "
            "[x, y, cov_xx, cov_xy, cov_yy]"
        )
    return ""


def _assemble(
    folder: Path,
    record: dict[str, Any],
    events: list[dict[str, Any]],
    poses: list[dict[str, Any]],
    robot_ids: list[str],
    trace: Path,
) -> RunFiles:
    n = len(poses)
    human_ids: list[str] = []
    seen: set[str] = set()
    for p in poses:
        for hid in p["humans"]:
            if hid not in seen:
                seen.add(hid)
                human_ids.append(hid)
    t = np.array([float(p["t"]) for p in poses])
    robot_xy = np.full((n, len(robot_ids), 2), np.nan)
    human_xy = np.full((n, len(human_ids), 2), np.nan)
    hcol = {h: j for j, h in enumerate(human_ids)}
    heading = np.full((n, len(robot_ids)), np.nan)
    tracks: list[dict[str, dict[str, list[float]]]] = []
    for k, p in enumerate(poses):
        for j, rid in enumerate(robot_ids):
            xy = p["robots"].get(rid)
            if xy is None:
                raise UserError(
                    f"robot {rid!r} of the record has no pose at t={p['t']}", file=trace
                )
            robot_xy[k, j] = xy
            h = p.get("headings", {}).get(rid)
            if h is not None:
                heading[k, j] = h
        tracks.append(p.get("tracks", {}))
        for hid, xy in p["humans"].items():
            human_xy[k, hcol[hid]] = xy
    return RunFiles(
        folder, record, events, t, robot_ids, robot_xy, human_ids, human_xy, heading, tracks
    )
