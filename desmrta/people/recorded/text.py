"""Text recordings: CSV (``t, id, x, y``) and the ETH/UCY ``frame ped_id x y`` files.

Both skip blank lines and lines starting with ``#``; every error names the file and the
line. Times come out in seconds: a CSV's ``t`` column as written, an ETH/UCY frame as
``(frame - first frame of the file) / fps``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from pathlib import Path

from desmrta.errors import UserError
from desmrta.interfaces import Trajectory
from desmrta.outputs import write_atomic
from desmrta.people.recorded.table import SampleTable

CSV_COLUMNS = ("t", "id", "x", "y")


def _lines(path: Path) -> Iterator[tuple[int, str]]:
    """(line number, stripped text) of every line that is not blank or a comment."""
    if not path.exists():
        raise UserError("file not found", file=path)
    if path.is_dir():
        raise UserError("expected a text file, found a folder", file=path)
    try:
        with path.open(encoding="utf-8") as fh:
            for number, raw in enumerate(fh, start=1):
                text = raw.strip()
                if text and not text.startswith("#"):
                    yield number, text
    except UnicodeDecodeError as exc:
        raise UserError(
            f"expected a UTF-8 text file, found binary data ({exc})", file=path
        ) from None
    except OSError as exc:
        raise UserError(f"cannot read: {exc}", file=path) from None


def _number(text: str, column: str, path: Path, line: int) -> float:
    try:
        value = float(text)
    except ValueError:
        raise UserError(
            f"expected a number in column {column}, found {text!r}", file=path, field=f"line {line}"
        ) from None
    if not math.isfinite(value):
        raise UserError(
            f"expected a finite number in column {column}, found {text!r}",
            file=path,
            field=f"line {line}",
        )
    return value


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def normalise_id(value: str | float) -> str:
    """A person id as text: the number ``1.0`` (or ``1``) is ``'1'``; text is kept as it is."""
    if isinstance(value, str):
        return value
    number = float(value)
    return str(int(number)) if number.is_integer() else repr(number)


def read_csv(path: str | Path) -> list[Trajectory]:
    """Read a CSV of samples ``t, id, x, y`` (seconds, any text, metres, metres).

    The first line may be a header naming the four columns in any order; without one they
    are in that order. Each person's samples must be in time order; people may interleave.

    Raises:
        UserError: a wrong column count, a non-numeric or non-finite value, a duplicate
            sample, time going backwards, or no samples; with file and line.
    """
    path = Path(path)
    table = SampleTable(path)
    order: Sequence[int] = (0, 1, 2, 3)
    first = True
    for line, text in _lines(path):
        cells = [c.strip() for c in text.split(",")]
        if first:
            first = False
            if not _is_number(cells[0]):
                names = [c.lower() for c in cells]
                if sorted(names) != sorted(CSV_COLUMNS):
                    raise UserError(
                        "expected a header naming the columns t, id, x, y (in any order) or a "
                        f"data row, found {text!r}",
                        file=path,
                        field=f"line {line}",
                    )
                order = [names.index(c) for c in CSV_COLUMNS]
                continue
        if len(cells) != 4:
            raise UserError(
                f"expected 4 comma-separated columns (t, id, x, y), found {len(cells)}",
                file=path,
                field=f"line {line}",
            )
        t_text, pid, x_text, y_text = (cells[i] for i in order)
        if not pid:
            raise UserError(
                "expected a person id in column id, found nothing", file=path, field=f"line {line}"
            )
        table.add(
            _number(t_text, "t", path, line),
            pid,
            _number(x_text, "x", path, line),
            _number(y_text, "y", path, line),
            where=f"line {line}",
            when=f"t = {t_text} s",
        )
    return table.tracks()


def read_eth_ucy(path: str | Path, *, fps: float = 25.0) -> list[Trajectory]:
    """Read an ETH/UCY file: ``frame ped_id x y`` per line, separated by tabs or spaces.

    Frame and pedestrian ids may be written as floats (``780.0  1.0``); the person id
    becomes ``'1'``. Args ``fps`` is the rate of the *frame ids*: the shared sgan-style
    files number frames at 25 fps and annotate every 10th, i.e. a sample every 0.4 s.

    Raises:
        UserError: a wrong column count, a non-numeric value, a pedestrian twice in a
            frame, a pedestrian's frames going backwards, or no samples; with file and line.
    """
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps}")
    path = Path(path)
    table = SampleTable(path)
    for line, text in _lines(path):
        cells = text.split()
        if len(cells) != 4:
            raise UserError(
                f"expected 4 columns (frame, ped_id, x, y) separated by tabs or spaces, "
                f"found {len(cells)}",
                file=path,
                field=f"line {line}",
            )
        frame = _number(cells[0], "frame", path, line)
        pid = normalise_id(_number(cells[1], "ped_id", path, line))
        table.add(
            frame,
            pid,
            _number(cells[2], "x", path, line),
            _number(cells[3], "y", path, line),
            where=f"line {line}",
            when=f"frame {cells[0]}",
        )
    if not len(table):
        return table.tracks()
    return table.tracks(origin=table.first_time(), scale=1.0 / fps)


def export_csv(trajectories: Sequence[Trajectory], path: str | Path) -> None:
    """Write trajectories as a CSV that :func:`read_csv` reads back exactly.

    One row ``t,id,x,y`` per knot inside ``[t_enter, t_exit]``, in time order (ties in the
    order of ``trajectories``), numbers written with Python's shortest exact ``repr``. Of
    knots sharing a time (a zero-length leg), the last is written. Read back, a person is
    present from the first row to the last, and moves linearly in between.

    Raises:
        ValueError: an id that is empty, has a comma, a line break, or surrounding spaces.
    """
    rows: list[tuple[float, int, str, float, float]] = []
    for k, traj in enumerate(trajectories):
        pid = traj.id
        if not pid or pid != pid.strip() or any(c in pid for c in ",\r\n"):
            raise ValueError(f"cannot write id {pid!r} to a CSV cell (comma, break or spaces)")
        t = [float(v) for v in traj.t]
        for j, tj in enumerate(t):
            if not traj.t_enter <= tj <= traj.t_exit:
                continue
            if j + 1 < len(t) and t[j + 1] == tj:
                continue
            x, y = (float(v) for v in traj.xy[j])
            rows.append((tj, k, pid, x, y))
    rows.sort(key=lambda r: (r[0], r[1]))
    text = "".join(f"{t!r},{pid},{x!r},{y!r}\n" for t, _, pid, x, y in rows)
    write_atomic(path, ",".join(CSV_COLUMNS) + "\n" + text)
