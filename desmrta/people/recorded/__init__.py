"""Recorded people: read trajectory files into :class:`~desmrta.interfaces.Trajectory` objects.

Readers return one trajectory per recorded person, in *recording time* and the recording's
own frame, present (``t_enter``/``t_exit``) from the first sample to the last and linear in
between: :func:`read_csv`, :func:`read_eth_ucy`, :func:`read_rosbag`. :func:`place` puts
them into a world (a time window, a choice of people, a rigid transform, a time offset);
:func:`export_csv` writes trajectories back as a CSV that :func:`read_csv` reads exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from desmrta.errors import SpecError, UserError
from desmrta.interfaces import Trajectory
from desmrta.people.recorded.rosbag import read_rosbag
from desmrta.people.recorded.text import export_csv, normalise_id, read_csv, read_eth_ucy

__all__ = [
    "Placement",
    "export_csv",
    "normalise_id",
    "place",
    "read_csv",
    "read_eth_ucy",
    "read_rosbag",
]


@dataclass(frozen=True)
class Placement:
    """Where and when a recording plays in a world.

    Attributes:
        rotate_deg: rotation about the recording's origin, counter-clockwise [deg].
        translate: added after the rotation [m]: ``p_world = R(rotate_deg) p + translate``.
        time_offset_s: added to recording time: ``t_world = t + time_offset_s``.
        window_s: keep only samples with ``low ≤ t ≤ high`` (recording time), if set.
        ids: keep only these people (recording ids), in the recording's order, if set.
    """

    rotate_deg: float = 0.0
    translate: tuple[float, float] = (0.0, 0.0)
    time_offset_s: float = 0.0
    window_s: tuple[float, float] | None = None
    ids: tuple[str, ...] | None = None


def place(
    tracks: Sequence[Trajectory],
    placement: Placement,
    *,
    file: str | Path | None = None,
    field: str = "",
) -> list[Trajectory]:
    """Select and move recorded trajectories into a world's frame and clock.

    Args:
        tracks: trajectories as a reader returns them.
        placement: the window, people, transform and offset.
        file, field: where the placement was written (a scenario's ``humans[i].params``),
            named in errors.

    Raises:
        UserError: an id that is not in the recording, an empty window, or nobody left.
    """
    sub = f"{field}." if field else ""
    selected = list(tracks)
    if placement.ids is not None:
        known = {t.id for t in tracks}
        for i, pid in enumerate(placement.ids):
            if pid not in known:
                sample = ", ".join(repr(t.id) for t in tracks[:5])
                raise SpecError(
                    file=file,
                    field=f"{sub}ids[{i}]",
                    expected=f"the id of a person in the recording ({len(tracks)} people: "
                    f"{sample}{', …' if len(tracks) > 5 else ''})",
                    found=pid,
                )
        wanted = set(placement.ids)
        selected = [t for t in selected if t.id in wanted]
    if placement.window_s is not None:
        low, high = placement.window_s
        if low > high:
            raise SpecError(
                file=file,
                field=f"{sub}window_s",
                expected="[low, high] with low ≤ high",
                found=[low, high],
            )
        selected = [w for w in (_window(t, low, high) for t in selected) if w is not None]
    if not selected:
        raise UserError(
            "expected at least one recorded person in the chosen window and ids, found none",
            file=file,
            field=field or None,
        )
    a = np.deg2rad(placement.rotate_deg)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    shift = np.asarray(placement.translate, dtype=float)
    dt = placement.time_offset_s
    return [
        replace(
            t,
            t=t.t + dt,
            xy=t.xy @ rot.T + shift,
            t_enter=t.t_enter + dt,
            t_exit=t.t_exit + dt,
        )
        for t in selected
    ]


def _window(traj: Trajectory, low: float, high: float) -> Trajectory | None:
    keep = (traj.t >= low) & (traj.t <= high)
    if not keep.any():
        return None
    t = traj.t[keep]
    return replace(traj, t=t, xy=traj.xy[keep], t_enter=float(t[0]), t_exit=float(t[-1]))
