"""The one error hierarchy: user mistakes (exit 2, no traceback) and internal bugs."""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from pathlib import Path


class DesmrtaError(Exception):
    """Base of every error desmrta raises on purpose."""


class UserError(DesmrtaError):
    """A mistake in the user's files or arguments; the CLI prints it and exits with status 2.

    Args:
        message: what is wrong, phrased so the user can act on it.
        file: the file the mistake is in, if any.
        field: the field path inside that file (``robots[1].speed_mps``), or a line number.
    """

    exit_code = 2

    def __init__(self, message: str, *, file: str | Path | None = None, field: str | None = None):
        self.file = str(file) if file is not None else None
        self.field = field
        self.detail = message
        super().__init__(self._render())

    def _render(self) -> str:
        where = ": ".join(part for part in (self.file, self.field) if part)
        return f"{where}: {self.detail}" if where else self.detail

    def annotate(self, note: str) -> None:
        """Append ``note`` to the message, e.g. which ``--set`` put the bad value there."""
        self.detail = f"{self.detail} ({note})"
        self.args = (self._render(),)


class SpecError(UserError):
    """A field of a scenario, study or map file has the wrong type, range or name."""

    def __init__(
        self,
        *,
        file: str | Path | None,
        field: str,
        expected: str,
        found: object,
        hint: str = "",
    ):
        self.expected = expected
        self.found = found
        message = f"expected {expected}, found {describe(found)}"
        if hint:
            message = f"{message}; {hint}"
        super().__init__(message, file=file, field=field)


class UnknownNameError(UserError):
    """A plugin, key or id that does not exist; the message suggests the closest names."""

    def __init__(
        self,
        kind: str,
        name: str,
        known: Iterable[str],
        *,
        file: str | Path | None = None,
        field: str | None = None,
    ):
        known = sorted(known)
        self.name = name
        message = f"unknown {kind} {name!r}"
        close = difflib.get_close_matches(name, known, n=3, cutoff=0.5)
        # difflib misses abbreviations ('loss' for 'loss_probability'): add names containing it
        if len(name) >= 3:
            close += [k for k in known if name.lower() in k.lower() and k not in close]
        close = close[:3]
        if close:
            message += "; did you mean " + " or ".join(repr(c) for c in close) + "?"
        elif known:
            message += "; known: " + ", ".join(repr(k) for k in known)
        super().__init__(message, file=file, field=field)


class NameClashError(UserError):
    """Two plugins registered the same name, and a scenario or option asked for it."""

    def __init__(
        self,
        kind: str,
        name: str,
        providers: Iterable[str],
        *,
        file: str | Path | None = None,
        field: str | None = None,
    ):
        self.name = name
        message = (
            f"{kind} {name!r} is registered by more than one plugin: "
            + " and ".join(providers)
            + "; uninstall one of them (a plugin meant as a fallback marks its hook "
            "@hookimpl(trylast=True), and then loses the name without a clash)"
        )
        super().__init__(message, file=file, field=field)


class PluginError(DesmrtaError):
    """A plugin broke its contract (duplicate name, bad registration, raised during a run)."""


class InternalError(DesmrtaError):
    """A bug in desmrta itself; it keeps its traceback."""


def describe(value: object) -> str:
    """A found value as an error message shows it (``'fast'``, ``[2.0, 2.0]``, ``a table``)."""
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list | tuple):
        if not value:
            return "an empty array"
        # short arrays of scalars (coordinates, ranges) are shown as written
        if len(value) <= 4 and all(isinstance(v, str | int | float) for v in value):
            return "[" + ", ".join(describe(v) for v in value) + "]"
        return f"an array of {len(value)}"
    if value is None:
        return "nothing"
    return repr(value)
