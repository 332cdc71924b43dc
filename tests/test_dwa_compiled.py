"""The compiled ``fmm-dwa`` tick (``[params.fmm-dwa] backend = "numba"``) against numpy."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from desmrta_builtins import dwa, dwa_compiled

from desmrta import NavigationSpec, default_registries
from desmrta.api import prepare, run_scenario

ROOT = Path(__file__).resolve().parent.parent
IPOL = ROOT / "worlds" / "ipol"
DWA = ['navigation.model="fmm-dwa"']
NUMPY = [*DWA, 'params.fmm-dwa.backend="numpy"']


def _same(a: tuple[Any, ...], b: tuple[Any, ...]) -> bool:
    """The same choice, and every candidate's cost the same to the last bit."""
    return a[:4] == b[:4] and np.asarray(a[4]).tobytes() == np.asarray(b[4]).tobytes()


class _Both:
    """Replaces ``_choose_compiled``: runs the compiled loop and the numpy reference on
    every tick and compares their choices and costs (and the loop uncompiled, in Python,
    on every ``python_every``-th tick with people present), keeps what differs, and
    drives with the numpy choice."""

    def __init__(self, python_every: int) -> None:
        self.compiled = dwa.DWANavigator._choose_compiled
        self.python_every = python_every
        self.ticks = self.python_ticks = 0
        self.differ: list[tuple[Any, ...]] = []

    def __call__(self, nav: dwa.DWANavigator, view: Any, *args: Any) -> tuple[Any, ...]:
        # each path stores the tick's laser scan (scan_velocity): each starts from the
        # scans before the tick, and the scans they leave must agree too
        before = dict(nav._scans)
        with np.errstate(invalid="ignore"):
            ref = nav._choose(view, *args)
        after, nav._scans = nav._scans, dict(before)
        got = self.compiled(nav, view, *args)
        self.ticks += 1
        if not (_same(got, ref) and _same_scans(nav._scans, after)):
            self.differ.append((view.now, view.robot_id, got, ref))
        crowd = np.isfinite(view.humans_xy).all(axis=1).sum()
        if self.python_every and crowd and self.ticks % self.python_every == 0:
            kernel, nav._compiled, nav._scans = nav._compiled, dwa_compiled.tick, dict(before)
            try:
                python = self.compiled(nav, view, *args)
            finally:
                nav._compiled = kernel
            self.python_ticks += 1
            if not (_same(python, ref) and _same_scans(nav._scans, after)):
                self.differ.append(("python", view.now, view.robot_id, python, ref))
        nav._scans = after
        return ref


def _same_scans(a: dict[str, Any], b: dict[str, Any]) -> bool:
    return a.keys() == b.keys() and all(
        a[k][0] == b[k][0] and np.asarray(a[k][1]).tobytes() == np.asarray(b[k][1]).tobytes()
        for k in a
    )


@pytest.mark.parametrize(
    ("scenario", "strategy", "perception", "seed", "scan"),
    [
        ("w-2-12-1.toml", "non-adaptive", "conic", 0, False),
        ("w-2-12-1.toml", "arbr", "global", 3, False),
        ("a-3-1-5.toml", "non-adaptive", "global", 1, False),
        ("s-2-1-1.toml", "arbr", "conic", 2, False),
        ("w-2-12-1.toml", "non-adaptive", "conic", 2, True),
        ("a-3-1-5.toml", "arbr", "conic", 0, True),
    ],
)
def test_compiled_tick_chooses_what_numpy_chooses_on_every_tick(
    monkeypatch: pytest.MonkeyPatch,
    scenario: str,
    strategy: str,
    perception: str,
    seed: int,
    scan: bool,
) -> None:
    both = _Both(python_every=97)
    monkeypatch.setattr(
        dwa.DWANavigator, "_choose_compiled", lambda nav, view, *a: both(nav, view, *a)
    )
    over = [*DWA, f"params.fmm-dwa.scan_velocity={str(scan).lower()}"]
    run_scenario(
        IPOL / scenario, strategy=strategy, perception=perception, seed=seed, overrides=over
    )
    assert both.ticks > 200
    assert both.python_ticks >= 2
    assert both.differ == []


@pytest.mark.parametrize(
    ("scenario", "strategy", "perception", "seed", "extra"),
    [
        ("w-2-12-1.toml", "arbr", "conic", 1, []),
        ("a-3-1-5.toml", "arbr", "conic", 0, []),
        ("a-3-1-5.toml", "non-adaptive", "conic", 2, ["params.fmm-dwa.scan_velocity=true"]),
    ],
)
def test_runs_are_the_same_under_either_backend(
    scenario: str, strategy: str, perception: str, seed: int, extra: list[str]
) -> None:
    kw: dict[str, Any] = dict(strategy=strategy, perception=perception, seed=seed, tracks=True)
    a = run_scenario(IPOL / scenario, overrides=[*NUMPY, *extra], **kw)
    b = run_scenario(IPOL / scenario, overrides=[*DWA, *extra], **kw)
    assert json.dumps(a.record, sort_keys=True) == json.dumps(b.record, sort_keys=True)
    assert json.dumps(a.trace, sort_keys=True) == json.dumps(b.trace, sort_keys=True)


def test_pairwise_sum_is_numpys_row_sum() -> None:
    import numba

    compiled = numba.njit(lambda a, n: dwa_compiled._pairwise_sum(a, n))
    rng = np.random.default_rng(7)
    for n in range(dwa_compiled.MAX_POINTS + 1):
        rows = rng.normal(size=(20, n)) * 10.0 ** rng.integers(-3, 4, size=(20, 1))
        want = rows.sum(axis=1)
        for row, w in zip(rows, want, strict=True):
            assert dwa_compiled._pairwise_sum(row, n) == w
            assert compiled(row, n) == w


def _navigator(**params: Any) -> dwa.DWANavigator:
    scenario, _ = prepare(IPOL / "w-2-12-1.toml")
    nav = default_registries().navigation.get("fmm-dwa")
    nav_spec = NavigationSpec()
    return nav.build(dwa.DWAParams(**params), scenario.world, dict(scenario.task_xy), nav_spec)


def test_the_backend_is_chosen_by_the_parameter_and_the_horizon() -> None:
    assert _navigator()._compiled is not None
    assert _navigator(backend="numpy")._compiled is None
    # more rollout points than the loop sums in numpy's order: the numpy path
    assert len(_navigator(horizon_s=5.0, rollout_step_s=0.03)._tk) > dwa.MAX_COMPILED_POINTS
    assert _navigator(horizon_s=5.0, rollout_step_s=0.03)._compiled is None
    assert dwa.MAX_COMPILED_POINTS == dwa_compiled.MAX_POINTS
