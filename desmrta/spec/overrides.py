"""``--set dotted.key=VALUE`` overrides, applied to a file's raw table before validation."""

from __future__ import annotations

import re
import tomllib
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from desmrta.errors import UserError, describe

_KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*(\[\d+\])*$")
_BARE = re.compile(r"^(?:[A-Za-z_~/]|\.{1,2}/)[A-Za-z0-9_.:/~-]*$")


def parse_override(text: str, *, file: str | Path | None = None) -> tuple[list[str | int], Any]:
    """Split ``a.b[1].c=VALUE`` into a key path and a TOML value.

    VALUE is any TOML value (number, string, boolean, array, inline table). A bare word
    or path that is not TOML (``--set strategy=arbr``, ``--set world=../arena-r2``) is
    taken as a string, since shells eat the quotes a TOML string needs.

    Args:
        text: the ``--set`` argument.
        file: the file the override applies to, named in errors.

    Raises:
        UserError: no ``=``, an empty or malformed key, or a value that is not TOML.
    """
    if "=" not in text:
        raise UserError(
            f"expected KEY=VALUE (e.g. comms.loss_probability=0.2), found {text!r}",
            file=file,
            field="--set",
        )
    key, raw = text.split("=", 1)
    key = key.strip()
    raw = raw.strip()
    path: list[str | int] = []
    if not key:
        raise UserError(
            f"expected KEY=VALUE with a dotted key before '=', found {text!r}",
            file=file,
            field="--set",
        )
    for part in key.split("."):
        if not _KEY.match(part):
            raise UserError(
                "expected a dotted key of names and [index]es (e.g. robots[1].speed_mps), "
                f"found {key!r}",
                file=file,
                field="--set",
            )
        name, *indices = re.split(r"\[|\]\[|\]", part.rstrip("]")) if "[" in part else [part]
        path.append(name)
        path.extend(int(i) for i in indices if i != "")
    where = f"--set {key}"
    if not raw:
        raise UserError("expected a TOML value after '=', found nothing", file=file, field=where)
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError as exc:
        if _BARE.match(raw) and raw not in ("true", "false"):
            value = raw
        else:
            raise UserError(
                'expected a TOML value (number, "string", true/false, [array] or '
                f"{{inline = table}}), found {raw!r} ({exc})",
                file=file,
                field=where,
            ) from None
    return path, value


def apply_overrides(
    data: dict[str, Any], overrides: Iterable[str], *, file: str | Path | None = None
) -> dict[str, Any]:
    """Return a copy of ``data`` with every ``--set`` applied, in order.

    Args:
        data: the file's raw table.
        overrides: ``KEY=VALUE`` strings.
        file: the file ``data`` was read from, named in errors.

    Raises:
        UserError: a malformed override, or a key path that does not fit ``data``'s shape.
    """
    out = _deepcopy(data)
    for text in overrides:
        path, value = parse_override(text, file=file)
        where = f"--set {_show(path)}"
        node: Any = out
        for i, part in enumerate(path):
            last = i == len(path) - 1
            if isinstance(part, int):
                if not isinstance(node, list):
                    raise UserError(
                        f"expected {_show(path[:i])} to be an array to index, found "
                        f"{describe(node)}",
                        file=file,
                        field=where,
                    )
                if not -len(node) <= part < len(node):
                    items = f"from 0 to {len(node) - 1}" if node else "(it has no items)"
                    raise UserError(
                        f"expected an index of {_show(path[:i])} {items}, found {part}",
                        file=file,
                        field=where,
                    )
            elif not isinstance(node, dict):
                raise UserError(
                    f"expected {_show(path[:i])} to be a table, found {describe(node)}",
                    file=file,
                    field=where,
                )
            elif not last and part not in node:
                node[part] = [] if isinstance(path[i + 1], int) else {}
            if last:
                node[part] = value
            else:
                node = node[part]
    return out


def override_key(text: str) -> str:
    """The canonical key path of a ``--set`` string: ``robots[1].speed_mps`` for ``robots[01]…``."""
    return _show(parse_override(text)[0])


def _show(path: list[str | int]) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


def _deepcopy(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _deepcopy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_deepcopy(v) for v in value]
    return value
