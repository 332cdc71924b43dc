"""Output files: written whole or not at all, with the mode a plain ``open()`` would give.

Every file desmrta writes for the user (run records, traces, journals, images, reports,
replays) goes through a temporary file in the target's folder, renamed into place once
complete, so an interrupted write never leaves half a file. ``mkstemp`` makes that
temporary file private (0600); the rename would carry the private mode over, so the file
is given ``0666 & ~umask`` first, the mode every other output gets.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def file_mode() -> int:
    """The mode ``open()`` gives a new file under the current umask."""
    # os.umask can only be read by setting it; set it straight back
    umask = os.umask(0o077)
    os.umask(umask)
    return 0o666 & ~umask


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix, for writers that choose the format
    from the name) that becomes ``path`` when the block ends without an exception.

    Raises:
        OSError: the folder cannot be written (callers turn it into a user error).
    """
    target = Path(path)
    fd, name = tempfile.mkstemp(
        dir=target.parent, prefix=f".{target.stem}.", suffix=target.suffix or ".tmp"
    )
    tmp = Path(name)
    try:
        os.fchmod(fd, file_mode())
        os.close(fd)
        yield tmp
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)


def write_atomic(path: str | Path, data: str | bytes) -> None:
    """Write ``data`` (text as UTF-8) to ``path`` through :func:`atomic_path`."""
    with atomic_path(path) as tmp:
        if isinstance(data, str):
            tmp.write_text(data, encoding="utf-8")
        else:
            tmp.write_bytes(data)
