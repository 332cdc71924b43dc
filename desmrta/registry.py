"""Typed registries that plugins fill through the ``desmrta_register_*`` hooks."""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Generic, TypeVar

from desmrta.errors import NameClashError, PluginError, UnknownNameError

T = TypeVar("T")


@dataclass(frozen=True)
class Provider:
    """Who supplied a registry entry: the distribution, its version and the plugin module."""

    distribution: str
    version: str
    plugin: str

    def label(self) -> str:
        """``acme 1.0 (acme-strategies)``: how messages name a provider."""
        return f"{self.distribution} {self.version}".strip() + f" ({self.plugin})"


@dataclass(frozen=True)
class Entry(Generic[T]):
    """One named thing a plugin registered."""

    kind: str
    name: str
    obj: T
    description: str
    provider: Provider


UNKNOWN_PROVIDER = Provider("(unregistered)", "", "(direct)")


@dataclass(frozen=True)
class _Mark:
    names: tuple[str, ...]
    clashes: dict[str, int]
    overridden: int


class Registry(Generic[T]):
    """A name → object table for one kind of plugin (strategies, perception models, …).

    The plugin manager sets :attr:`provider` (and :attr:`fallback`, for a
    ``@hookimpl(trylast=True)`` call) before it calls each plugin's hook, so every entry
    records which distribution supplied it. The first registration of a name keeps it; a
    later one is either a fallback that was overridden (skipped, listed by
    :meth:`overridden`) or a clash, which makes the name unusable (:meth:`get` raises
    :class:`~desmrta.errors.NameClashError` naming every provider) rather than letting the
    order plugins happen to load in pick one.
    """

    def __init__(self, kind: str, protocol: type | None = None):
        self.kind = kind
        #: what every registered object must look like (checked by :meth:`register`)
        self.protocol = protocol
        self.provider: Provider = UNKNOWN_PROVIDER
        self.fallback = False
        #: text appended to an unknown-name error (which failed plugin may provide it)
        self.explain_missing: Callable[[str], str] | None = None
        self._entries: dict[str, Entry[T]] = {}
        self._clashes: dict[str, list[Entry[T]]] = {}
        self._overridden: list[Entry[T]] = []

    def register(self, name: str, obj: T, *, description: str = "") -> None:
        """Add ``obj`` under ``name``.

        Raises:
            PluginError: ``name`` is empty, the same plugin registers it twice, or ``obj``
                does not have the members of this registry's protocol.
        """
        if not name or not isinstance(name, str):
            raise PluginError(f"{self.provider.plugin}: a {self.kind} needs a non-empty name")
        if self.protocol is not None:
            problem = nonconformance(obj, self.protocol)
            if problem:
                raise PluginError(
                    f"plugin {self.provider.label()}: {self.kind} {name!r} is not a "
                    f"{self.protocol.__name__}: {problem}"
                )
        entry = Entry(self.kind, name, obj, description, self.provider)
        first = self._entries.get(name)
        if first is None:
            self._entries[name] = entry
        elif first.provider == self.provider:
            raise PluginError(
                f"{self.kind} {name!r} is registered twice by {self.provider.label()}"
            )
        elif self.fallback:
            # a trylast hook is called after every other: what it loses it was meant to lose
            self._overridden.append(entry)
        else:
            self._clashes.setdefault(name, []).append(entry)

    def checkpoint(self) -> _Mark:
        """The state so far (to undo a plugin's partial registration)."""
        return _Mark(
            tuple(self._entries),
            {k: len(v) for k, v in self._clashes.items()},
            len(self._overridden),
        )

    def rollback(self, mark: _Mark) -> None:
        """Forget every entry, clash and override recorded after ``mark`` was taken."""
        keep = set(mark.names)
        for name in [n for n in self._entries if n not in keep]:
            del self._entries[name]
        for name in list(self._clashes):
            del self._clashes[name][mark.clashes.get(name, 0) :]
            if not self._clashes[name]:
                del self._clashes[name]
        del self._overridden[mark.overridden :]

    def get(self, name: str, *, file: str | Path | None = None, field: str | None = None) -> T:
        """The object registered as ``name``.

        Raises:
            UnknownNameError: no such name; the message suggests the closest ones (and names
                a plugin that failed to load and may provide it).
            NameClashError: two plugins registered ``name``.
        """
        return self.entry(name, file=file, field=field).obj

    def entry(
        self, name: str, *, file: str | Path | None = None, field: str | None = None
    ) -> Entry[T]:
        """The full entry (object, description, provider) for ``name``."""
        try:
            found = self._entries[name]
        except KeyError:
            err = UnknownNameError(self.kind, name, self._entries, file=file, field=field)
            hint = self.explain_missing(name) if self.explain_missing else ""
            if hint:
                err.annotate(hint)
            raise err from None
        if name in self._clashes:
            providers = [e.provider.label() for e in (found, *self._clashes[name])]
            raise NameClashError(self.kind, name, providers, file=file, field=field)
        return found

    def clashes(self) -> dict[str, list[Entry[T]]]:
        """Names registered by more than one plugin: every entry, the first one first."""
        return {n: [self._entries[n], *later] for n, later in sorted(self._clashes.items())}

    def overridden(self) -> list[tuple[Entry[T], Entry[T]]]:
        """``(fallback, winner)`` for every trylast registration that found its name taken."""
        return [(e, self._entries[e.name]) for e in self._overridden]

    def names(self) -> list[str]:
        """Registered names, sorted (clashing ones included)."""
        return sorted(self._entries)

    def entries(self) -> list[Entry[T]]:
        """Registered entries, sorted by name (a clashing name's first entry)."""
        return [self._entries[n] for n in self.names()]

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self._entries)


def nonconformance(obj: object, protocol: type) -> str:
    """What ``obj`` lacks to be a ``protocol`` ("" if nothing): a missing member, a
    ``Params`` that is not ``None`` or a frozen dataclass, or a method that cannot be
    called with the protocol's arguments. Cheap and structural; ``desmrta.testing`` checks
    behaviour."""
    for name, member in _members(protocol).items():
        if not hasattr(obj, name):
            kind = "method" if callable(member) else "attribute"
            return f"it has no {kind} {name!r} (found {_describe(obj)})"
        value = getattr(obj, name)
        if name == "Params":
            if value is not None and not _frozen_dataclass(value):
                return f"its Params must be None or a frozen dataclass, found {value!r}"
        elif callable(member) and not isinstance(member, property):
            if not callable(value):
                return f"its {name!r} is not callable (found {_describe(value)})"
            problem = _call_mismatch(value, member)
            if problem:
                return f"its {name!r} cannot be called as the protocol calls it: {problem}"
    return ""


def _members(protocol: type) -> dict[str, Any]:
    """Public members a Protocol declares: methods, properties, and annotated attributes."""
    out: dict[str, Any] = {}
    for cls in reversed(protocol.__mro__):
        if cls is object or cls.__module__ in ("typing", "typing_extensions"):
            continue
        for name in getattr(cls, "__annotations__", {}):
            if not name.startswith("_"):
                out[name] = None
        for name, value in vars(cls).items():
            if not name.startswith("_") and (callable(value) or isinstance(value, property)):
                out[name] = value
    return out


def _call_mismatch(fn: Any, spec: Callable[..., Any]) -> str:
    """Why ``fn`` cannot take the arguments the protocol's ``spec`` declares ("" if it can)."""
    try:
        params = list(inspect.signature(spec).parameters.values())[1:]  # without self
        sig = inspect.signature(fn)
    except (TypeError, ValueError):  # a builtin without a signature: nothing to check
        return ""
    args = [p.name for p in params if p.kind is p.POSITIONAL_OR_KEYWORD and p.default is p.empty]
    kwargs = {p.name: None for p in params if p.kind is p.KEYWORD_ONLY and p.default is p.empty}
    try:
        sig.bind(*args, **kwargs)
    except TypeError as exc:
        shown = ", ".join([*args, *(f"{k}=…" for k in kwargs)])
        return f"({shown}): {exc}"
    return ""


def _frozen_dataclass(value: object) -> bool:
    return (
        isinstance(value, type)
        and dataclasses.is_dataclass(value)
        and bool(value.__dataclass_params__.frozen)  # type: ignore[attr-defined]
    )


def _describe(value: object) -> str:
    if isinstance(value, type):
        return f"the class {value.__name__}"
    return f"a {type(value).__name__}"
