"""The arrays, the message and the factory every protocol shares."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import NDArray

from desmrta.spec.world import World

if TYPE_CHECKING:
    pass

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


# --- messages ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Message:
    """One message between robots.

    Attributes:
        kind: what it is ("plan", "request", "detections", …).
        src: sender id.
        dst: recipient id.
        sent_at: simulated send time (observations inside carry their own stamps).
        payload: the content; plain data only.
    """

    kind: str
    src: str
    dst: str
    sent_at: float
    payload: Mapping[str, Any] = field(default_factory=dict)


# --- what every factory has ----------------------------------------------------------------


class Factory(Protocol):
    """What every registered factory declares: its parameters.

    ``Params`` is read-only here so that a class attribute (``Params = GreedyParams`` or
    ``Params = None``) satisfies it: a protocol's plain attribute would be mutable, and a
    class's ``type[GreedyParams]`` could then not stand for ``type | None``.
    """

    @property
    def Params(self) -> type | None:
        """The frozen dataclass a ``[params.NAME]`` table is parsed into, or ``None``."""
        ...


# --- worlds -------------------------------------------------------------------------------


class WorldLoader(Protocol):
    """Reads a map file or folder into a :class:`~desmrta.spec.world.World`."""

    def can_load(self, path: Path) -> bool:
        """Whether this loader understands ``path`` (by suffix or content)."""
        ...

    def load(self, path: Path) -> World:
        """Read ``path``; raise :class:`~desmrta.errors.UserError` naming file and field."""
        ...
