"""What every check shares: the error, the plugin under check, ``Params``, runs, registries.

Internal to :mod:`desmrta.testing`; its public names are re-exported there.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from desmrta.api import run_scenario
from desmrta.errors import PluginError, UserError
from desmrta.plugins import Registries, default_registries
from desmrta.registry import Provider
from desmrta.sim.invariants import SOUND
from desmrta.spec.schema import parse

_ABSENT = object()


class ConformanceError(PluginError):
    """A plugin that breaks its contract.

    Attributes:
        kind: the kind of plugin (``strategy``, ``perception model``, …).
        name: its registered name.
        problem: what failed.
        errors: for :func:`check_all`, every plugin's failure.
    """

    def __init__(
        self,
        message: str,
        *,
        kind: str = "",
        name: str = "",
        problem: str = "",
        errors: Sequence[ConformanceError] = (),
    ):
        super().__init__(message)
        self.kind = kind
        self.name = name
        self.problem = problem
        self.errors = list(errors)


class ConformanceWarning(UserWarning):
    """A check that could not exercise part of a plugin (an executor that cannot start here)."""


@dataclass(frozen=True)
class Subject:
    """The plugin under check; every failure message starts with who it is."""

    kind: str
    name: str
    provider: str = ""

    def fail(self, problem: str) -> NoReturn:
        who = f"{self.kind} {self.name!r}" + (f" ({self.provider})" if self.provider else "")
        raise ConformanceError(f"{who}: {problem}", kind=self.kind, name=self.name, problem=problem)

    def call(self, what: str, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        """``fn(*args)``; an exception it raises becomes a failure saying which call raised."""
        try:
            return fn(*args, **kwargs)
        except ConformanceError:
            raise
        except Exception as exc:
            self.fail(f"{what} raised {type(exc).__name__}: {exc}")

    def method(self, obj: object, name: str, what: str) -> Callable[..., Any]:
        """``obj.name``, which must be callable (``what`` says what ``obj`` is)."""
        fn: Callable[..., Any] | None = getattr(obj, name, None)
        if fn is None or not callable(fn):
            self.fail(f"{what} has no method {name}()")
        return fn


def check_params(s: Subject, obj: object, table: Mapping[str, Any] | None = None) -> Any:
    """``Params`` is None or a frozen dataclass that parses from ``table`` (default: {})."""
    cls = getattr(obj, "Params", _ABSENT)
    if cls is _ABSENT:
        s.fail("has no Params attribute (None, or a frozen dataclass of its parameters)")
    if cls is None:
        if table:
            s.fail(f"Params is None but parameters {dict(table)!r} were given to the check")
        return None
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        s.fail(f"Params is {cls!r}: expected None or a dataclass")
    if not cls.__dataclass_params__.frozen:  # type: ignore[attr-defined]
        s.fail(f"Params {cls.__name__} is not frozen: use @dataclass(frozen=True)")
    data = dict(table or {})
    try:
        value = parse(cls, data, file=None, path=f"params.{s.name}")
    except UserError as exc:
        s.fail(
            f"Params {cls.__name__} does not parse from the table {data!r}: {exc} "
            "(give every field a default, or pass the required ones to the check)"
        )
    except Exception as exc:
        s.fail(f"Params {cls.__name__} cannot be parsed: {type(exc).__name__}: {exc}")
    if not data:
        try:
            default = cls()
        except Exception as exc:
            s.fail(f"Params {cls.__name__}() raised {type(exc).__name__}: {exc}")
        if value != default:
            s.fail(
                f"Params parsed from an empty table ({value!r}) differs from "
                f"{cls.__name__}() ({default!r})"
            )
    return value


def first_difference(a: Any, b: Any, path: str = "") -> str:
    """Where two JSON-like values first differ, and how (``tasks[2].done: True then False``)."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b), key=str):
            if a.get(key, ...) != b.get(key, ...):
                return first_difference(a.get(key), b.get(key), f"{path}.{key}")
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            if x != y:
                return first_difference(x, y, f"{path}[{i}]")
    return f"{path.lstrip('.') or '(top)'}: {a!r} then {b!r}"


def run_once(
    s: Subject, path: Path, regs: Registries, *, overrides: Sequence[str] = (), **choices: Any
) -> tuple[Mapping[str, Any], list[dict[str, Any]]]:
    """One run of ``path``: its record (as JSON would give it back) and its trace."""
    try:
        outcome = run_scenario(path, registries=regs, overrides=overrides, **choices)
    except PluginError as exc:
        s.fail(f"failed in a run of {path.name}: {exc}")
    except UserError as exc:
        s.fail(f"a run of {path.name} was refused: {exc}")
    except Exception as exc:
        s.fail(f"a run of {path.name} raised {type(exc).__name__}: {exc}")
    return json.loads(json.dumps(outcome.record)), outcome.trace


def check_runs(
    s: Subject,
    path: Path,
    regs: Registries,
    *,
    sound: bool = True,
    overrides: Sequence[str] = (),
    **choices: Any,
) -> None:
    """Run ``path`` twice: identical outcomes and, if ``sound``, every task done in time and
    every invariant kept."""
    record, trace = run_once(s, path, regs, overrides=overrides, **choices)
    if sound:
        problems = []
        open_tasks = [t["id"] for t in record["tasks"] if not t["done"]]
        if open_tasks or not record["finished"]:
            problems.append(
                f"did not finish: tasks {open_tasks} still open at t = {record['sim_time_s']} s"
            )
        bad = {k: record["invariants"].get(k) for k in SOUND}
        bad = {k: v for k, v in bad.items() if v is not SOUND[k]}
        if bad:
            details = json.dumps(record.get("invariant_details", {}))
            problems.append(f"broke invariants {bad} (details: {details})")
        if problems:
            s.fail(f"a run of {path.name} (seed {record['seed']}) " + "; it ".join(problems))
    again, trace_again = run_once(s, path, regs, overrides=overrides, **choices)
    if again != record:
        s.fail(
            f"is not deterministic: two runs of {path.name} with one seed differ at "
            f"{first_difference(record, again)}"
        )
    if trace_again != trace:
        pairs = zip(trace, trace_again, strict=False)
        k = next((i for i, (x, y) in enumerate(pairs) if x != y), min(len(trace), len(trace_again)))
        first = trace[k] if k < len(trace) else None
        second = trace_again[k] if k < len(trace_again) else None
        s.fail(
            f"is not deterministic: two runs of {path.name} with one seed differ at trace "
            f"event {k}: {first_difference(first, second)}"
        )


def with_plugin(regs: Registries | None, attr: str, name: str, obj: object) -> Registries:
    """``regs`` (default: the installed plugins) with ``obj`` registered as ``name``."""
    base = regs if regs is not None else default_registries()
    registry = getattr(base, attr)
    if name in registry and registry.get(name) is obj:
        return base
    out = Registries(failures=list(base.failures), plugins=list(base.plugins))
    for kind, src in base.all().items():
        dst = getattr(out, kind)
        for e in src.entries():
            if kind == attr and e.name == name:
                continue
            dst.provider = e.provider
            dst.register(e.name, e.obj, description=e.description)
        dst.provider = Provider("(desmrta.testing)", "", "check")
    getattr(out, attr).register(name, obj, description="under check")
    return out


def is_real(value: object) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )
