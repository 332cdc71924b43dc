"""Parse plain TOML/JSON mappings into frozen dataclasses, with field paths in every error.

Every spec in desmrta (scenarios, strategy parameters, studies) is a frozen dataclass whose
fields carry their constraints in ``metadata``; :func:`parse` is the one place that checks
them, so a plugin's parameters get the same messages as the kernel's own fields.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal, TypeVar, Union, get_args, get_origin, get_type_hints

from desmrta.errors import SpecError, UnknownNameError

T = TypeVar("T")

_MISSING = dataclasses.MISSING


def spec_field(
    default: Any = _MISSING,
    *,
    default_factory: Any = _MISSING,
    doc: str = "",
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    min_len: int | None = None,
    why: str = "",
) -> Any:
    """A dataclass field with validation metadata read by :func:`parse`.

    Args:
        default: the value when the key is absent (no default: the key is required).
        default_factory: as for :func:`dataclasses.field`.
        doc: one line for the docs and ``desmrta validate --explain``.
        gt, ge, lt, le: numeric bounds (exclusive / inclusive).
        min_len: the fewest items an array may have.
        why: the reason for the bounds, told with a value outside them
            ("people walk at 0.5–2 m/s").
    """
    meta = {"doc": doc, "gt": gt, "ge": ge, "lt": lt, "le": le, "min_len": min_len, "why": why}
    if default_factory is not _MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def parse(cls: type[T], data: object, *, file: str | Path | None, path: str = "") -> T:
    """Build ``cls`` from ``data``, checking types, bounds and unknown keys.

    Args:
        cls: a dataclass whose fields use :func:`spec_field` metadata (plain fields work too).
        data: the mapping read from the file.
        file: the file's path, named in errors.
        path: the field path of ``data`` inside the file ("" at the top level).

    Returns:
        The frozen instance.

    Raises:
        SpecError: a value has the wrong type or range, or a required key is missing.
        UnknownNameError: a key is not a field of ``cls`` (with "did you mean").
    """
    if not isinstance(data, Mapping):
        raise SpecError(file=file, field=path or "(top level)", expected="a table", found=data)
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    for key in data:
        if key not in fields:
            raise UnknownNameError("key", str(key), fields, file=file, field=_join(path, str(key)))
    values: dict[str, Any] = {}
    for name, f in fields.items():
        fpath = _join(path, name)
        if name not in data:
            if f.default is _MISSING and f.default_factory is _MISSING:
                raise SpecError(
                    file=file, field=fpath, expected=_expect(hints[name], f.metadata), found=None
                )
            continue
        values[name] = convert(hints[name], data[name], file=file, path=fpath, meta=f.metadata)
    return cls(**values)


def convert(
    hint: Any, value: object, *, file: str | Path | None, path: str, meta: Mapping[str, Any] = {}
) -> Any:
    """Convert one value to the type ``hint`` names (see :func:`parse`)."""
    origin = get_origin(hint)
    args = get_args(hint)
    if hint is Any:
        return value
    if origin in (Union, types.UnionType):
        options = [a for a in args if a is not type(None)]
        errors: list[SpecError] = []
        for option in options:
            if _plausible(option, value):
                try:
                    return convert(option, value, file=file, path=path, meta=meta)
                except SpecError as exc:
                    errors.append(exc)
        if errors:
            raise errors[0]
        raise SpecError(file=file, field=path, expected=_expect(hint, meta), found=value)
    if origin is Literal:
        if value in args:
            return value
        if isinstance(value, str):
            raise UnknownNameError(
                "value", value, [str(a) for a in args], file=file, field=path
            ) from None
        raise SpecError(file=file, field=path, expected=_expect(hint, meta), found=value)
    if dataclasses.is_dataclass(hint):
        return parse(hint, value, file=file, path=path)  # type: ignore[arg-type]
    if origin is tuple:
        return _convert_tuple(hint, args, value, file=file, path=path, meta=meta)
    if origin in (dict, Mapping, typing.Mapping) or hint is dict:
        if not isinstance(value, Mapping):
            raise SpecError(file=file, field=path, expected="a table", found=value)
        vt = args[1] if len(args) == 2 else Any
        return types.MappingProxyType(
            {str(k): convert(vt, v, file=file, path=_join(path, str(k))) for k, v in value.items()}
        )
    if hint is bool:
        if not isinstance(value, bool):
            raise SpecError(file=file, field=path, expected="true or false", found=value)
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise SpecError(file=file, field=path, expected=_expect(hint, meta), found=value)
        _check_bounds(value, meta, hint, file=file, path=path)
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise SpecError(file=file, field=path, expected=_expect(hint, meta), found=value)
        number = float(value)
        if number != number or number in (float("inf"), float("-inf")):
            raise SpecError(file=file, field=path, expected=_expect(hint, meta), found=value)
        _check_bounds(number, meta, hint, file=file, path=path)
        return number
    if hint is str:
        if not isinstance(value, str):
            raise SpecError(file=file, field=path, expected="a string", found=value)
        if meta.get("min_len") and len(value) < meta["min_len"]:
            raise SpecError(file=file, field=path, expected="a non-empty string", found=value)
        return value
    raise TypeError(f"schema: unsupported type {hint!r} at {path}")


def _convert_tuple(
    hint: Any,
    args: tuple[Any, ...],
    value: object,
    *,
    file: str | Path | None,
    path: str,
    meta: Mapping[str, Any],
) -> tuple[Any, ...]:
    if not isinstance(value, list | tuple):
        raise SpecError(file=file, field=path, expected=_expect(hint, meta), found=value)
    if len(args) == 2 and args[1] is Ellipsis:
        if meta.get("min_len") is not None and len(value) < meta["min_len"]:
            raise SpecError(file=file, field=path, expected=_expect(hint, meta), found=value)
        return tuple(
            convert(args[0], v, file=file, path=f"{path}[{i}]") for i, v in enumerate(value)
        )
    if len(value) != len(args):
        raise SpecError(file=file, field=path, expected=_expect(hint, meta), found=value)
    return tuple(
        convert(a, v, file=file, path=f"{path}[{i}]", meta=meta)
        for i, (a, v) in enumerate(zip(args, value, strict=True))
    )


def _plausible(hint: Any, value: object) -> bool:
    """Whether ``value`` has the JSON shape of ``hint`` (to pick a Union member)."""
    origin = get_origin(hint)
    if dataclasses.is_dataclass(hint) or origin in (dict, Mapping):
        return isinstance(value, Mapping)
    if origin is tuple:
        return isinstance(value, list | tuple)
    if origin is Literal:
        return True
    if hint is str:
        return isinstance(value, str)
    if hint in (int, float):
        return isinstance(value, int | float) and not isinstance(value, bool)
    if hint is bool:
        return isinstance(value, bool)
    return True


def _check_bounds(
    number: float, meta: Mapping[str, Any], hint: Any, *, file: str | Path | None, path: str
) -> None:
    gt, ge, lt, le = (meta.get(k) for k in ("gt", "ge", "lt", "le"))
    broken = [
        bound
        for bound, ok in (
            (gt, gt is None or number > gt),
            (ge, ge is None or number >= ge),
            (lt, lt is None or number < lt),
            (le, le is None or number <= le),
        )
        if not ok
    ]
    if broken:
        # the reason speaks of physical limits: a negative or zero value needs none
        why = (meta.get("why") or "") if any(b != 0 for b in broken) else ""
        raise SpecError(file=file, field=path, expected=_expect(hint, meta), found=number, hint=why)


def _expect(hint: Any, meta: Mapping[str, Any]) -> str:
    """Describe what ``hint`` accepts, in the words a user reads in an error."""
    origin = get_origin(hint)
    args = get_args(hint)
    if origin in (Union, types.UnionType):
        return " or ".join(_expect(a, meta) for a in args if a is not type(None))
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if dataclasses.is_dataclass(hint):
        return "a table"
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            base = f"an array of {_plural(args[0])}"
            if meta.get("min_len"):
                n = meta["min_len"]
                base += f" with at least {n} item" + ("s" if n > 1 else "")
            return base
        if all(a is float for a in args):
            return f"an array of {len(args)} numbers"
        return f"an array of {len(args)} items"
    if hint is bool:
        return "true or false"
    if hint in (int, float):
        word = "an integer" if hint is int else "a number"
        bounds = [
            f"{op} {meta[k]:g}"
            for k, op in (("gt", ">"), ("ge", "≥"), ("lt", "<"), ("le", "≤"))
            if meta.get(k) is not None
        ]
        return word + (" " + " and ".join(bounds) if bounds else "")
    if hint is str:
        return "a string"
    if origin in (dict, Mapping):
        return "a table"
    return str(hint)


def _plural(hint: Any) -> str:
    """What an array of ``hint`` holds, in the plural: ``strings``, ``tables``, …"""
    if dataclasses.is_dataclass(hint):
        return "tables"
    if get_origin(hint) is tuple:
        return "arrays"
    words = {str: "strings", int: "integers", float: "numbers", bool: "booleans", Any: "values"}
    return words.get(hint, _expect(hint, {}))


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def field_docs(cls: type) -> list[tuple[str, str, Any]]:
    """(name, doc, default) of each field of a spec dataclass, for docs and conformance checks."""
    out = []
    for f in dataclasses.fields(cls):
        default = f.default if f.default is not _MISSING else None
        out.append((f.name, f.metadata.get("doc", ""), default))
    return out
