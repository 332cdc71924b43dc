"""Samples as read from a recording, checked person by person and turned into trajectories.

Every reader (CSV, ETH/UCY, ROS bag) feeds one :class:`SampleTable` with ``(t, id, x, y)``
and where each sample came from (``line 12``, ``topic /people, message 3``); the table
refuses a second sample of a person at the same time, or one earlier than that person's
previous sample, naming both places. People may interleave in any order: only each
person's own times must increase.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from desmrta.errors import UserError
from desmrta.interfaces import Trajectory


@dataclass
class _Person:
    t: list[float] = field(default_factory=list)
    xy: list[tuple[float, float]] = field(default_factory=list)
    last_where: str = ""
    last_when: str = ""


class SampleTable:
    """The samples of one recording, per person, in the order people first appear.

    Args:
        file: the recording, named in every error.
    """

    def __init__(self, file: str | Path):
        self.file = Path(file)
        self._people: dict[str, _Person] = {}

    def add(self, t: float, pid: str, x: float, y: float, *, where: str, when: str) -> None:
        """Add one sample.

        Args:
            t: the sample's time in the recording's own unit (seconds, frames, nanoseconds).
            pid: the person's id as the recording writes it.
            x, y: position [m].
            where: where the sample is in the file (``line 12``), for errors.
            when: the time as the file writes it (``frame 790``), for errors.

        Raises:
            UserError: a non-finite value, a duplicate sample or time going backwards.
        """
        for name, value in (("x", x), ("y", y)):
            if not math.isfinite(value):
                raise UserError(
                    f"expected a finite number for {name}, found {value!r}",
                    file=self.file,
                    field=where,
                )
        person = self._people.get(pid)
        if person is None:
            person = self._people[pid] = _Person()
        elif t == person.t[-1]:
            raise UserError(
                f"duplicate sample: person {pid!r} at {when} twice (first at {person.last_where})",
                file=self.file,
                field=where,
            )
        elif t < person.t[-1]:
            raise UserError(
                f"time goes backwards for person {pid!r}: {when} after {person.last_when} "
                f"({person.last_where}); each person's samples must be in time order",
                file=self.file,
                field=where,
            )
        person.t.append(t)
        person.xy.append((x, y))
        person.last_where = where
        person.last_when = when

    def __len__(self) -> int:
        return len(self._people)

    def first_time(self) -> float:
        """The earliest sample time of anyone (in the recording's unit)."""
        return min(p.t[0] for p in self._people.values())

    def tracks(self, *, origin: float = 0.0, scale: float = 1.0) -> list[Trajectory]:
        """One trajectory per person, present from their first sample to their last.

        Args:
            origin: recording time that becomes t = 0.
            scale: seconds per unit of recording time (``1/fps`` for frame numbers).

        Raises:
            UserError: the recording holds no sample at all.
        """
        if not self._people:
            raise UserError("expected samples (t, id, x, y), found none", file=self.file)
        out = []
        for pid, p in self._people.items():
            t = (np.asarray(p.t, dtype=float) - origin) * scale
            xy = np.asarray(p.xy, dtype=float).reshape(-1, 2)
            t.flags.writeable = False
            xy.flags.writeable = False
            out.append(Trajectory(pid, t, xy, t_enter=float(t[0]), t_exit=float(t[-1])))
        return out
