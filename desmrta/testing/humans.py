"""The human motion check: well-formed trajectories, one or more per person, same seed same
walk."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from desmrta.api import prepare
from desmrta.errors import UserError
from desmrta.interfaces import Trajectory
from desmrta.plugins import Registries
from desmrta.rng import Streams
from desmrta.scenario.load import Scenario
from desmrta.sim.context import human_context
from desmrta.testing.base import Subject, check_params, check_runs, with_plugin
from desmrta.testing.tiny import scenario_file


def _trajectories(s: Subject, model: Any, scenario: Scenario, name: str) -> list[Trajectory]:
    """The model's trajectories for the scenario's people who use it, each checked."""
    streams = Streams(scenario.spec.seed)
    humans = [h for h in scenario.humans_for(streams) if h.spec.motion == name]
    if not humans:
        s.fail(f"{scenario.file.name} has no person with motion = {name!r} to check it on")
    ctx = human_context(scenario, streams, name)
    fn = s.method(model, "trajectories", "the model")
    out = s.call("trajectories(humans, ctx)", fn, humans, ctx)
    if not isinstance(out, list):
        s.fail(f"trajectories() returned {type(out).__name__}: expected a list of Trajectory")
    entries = {h.spec.id for h in humans}
    ids: set[str] = set()
    covered: set[str] = set()
    for i, traj in enumerate(out):
        what = f"trajectory {i}"
        if not isinstance(traj, Trajectory):
            s.fail(f"{what} is a {type(traj).__name__}: expected desmrta.interfaces.Trajectory")
        if not isinstance(traj.id, str):
            s.fail(f"{what} has the id {traj.id!r}: expected a string")
        what = f"trajectory {traj.id!r}"
        t = np.asarray(traj.t)
        xy = np.asarray(traj.xy)
        if t.ndim != 1 or len(t) == 0:
            s.fail(f"{what}: t has shape {t.shape}, expected (K,) with K ≥ 1")
        if xy.shape != (len(t), 2):
            s.fail(f"{what}: xy has shape {xy.shape}, expected ({len(t)}, 2)")
        if not (np.isfinite(t).all() and np.isfinite(xy).all()):
            s.fail(f"{what}: times and positions must be finite")
        if (np.diff(t) < 0).any():
            k = int(np.argmax(np.diff(t) < 0))
            s.fail(f"{what}: times decrease at knot {k + 1} ({t[k]} then {t[k + 1]})")
        if not traj.t_enter <= traj.t_exit:
            s.fail(f"{what}: t_enter {traj.t_enter} is after t_exit {traj.t_exit}")
        if traj.id in ids:
            s.fail(f"two trajectories have the id {traj.id!r}")
        ids.add(traj.id)
        owner = traj.id if traj.id in entries else None
        if owner is None:
            owner = next((e for e in sorted(entries) if traj.id.startswith(f"{e}/")), None)
        if owner is None:
            s.fail(
                f"{what} belongs to no person given (expected an id of {sorted(entries)} "
                "or ENTRY/…)"
            )
        covered.add(owner)
    missing = sorted(entries - covered)
    if missing:
        s.fail(f"trajectories() returned nothing for {missing}: one per person (or ENTRY/…)")
    return out


def _same_trajectories(a: list[Trajectory], b: list[Trajectory]) -> bool:
    return len(a) == len(b) and all(
        x.id == y.id
        and np.array_equal(x.t, y.t)
        and np.array_equal(x.xy, y.xy)
        and (x.t_enter, x.t_exit) == (y.t_enter, y.t_exit)
        for x, y in zip(a, b, strict=True)
    )


def check_human_motion(
    model: Any,
    name: str = "motion-under-check",
    *,
    params: Mapping[str, Any] | None = None,
    humans: Sequence[Mapping[str, Any]] | None = None,
    registries: Registries | None = None,
    scenario: str | Path | None = None,
    run: bool = True,
    provider: str = "",
) -> None:
    """Check a :class:`~desmrta.interfaces.HumanMotionModel`.

    The model gets the tiny scenario's walking person (a route of waypoints), or the
    ``humans`` tables given instead (a recorded model's entry, naming its file by absolute
    path), or the people of ``scenario`` who use it. Verifies ``Params``; that
    ``trajectories(humans, ctx)`` returns a list of ``Trajectory`` with string ids, shapes
    (K,) and (K, 2), finite times and positions, times that never decrease and
    ``t_enter ≤ t_exit``; that every id is unique and is a given person's id or ``ENTRY/…``,
    with at least one per person; that the same seed gives the same trajectories; and, with
    ``run``, that the scenario runs deterministically (on the walking person, also soundly:
    every task done, every invariant kept).

    Raises:
        ConformanceError: the first thing that failed.
    """
    s = Subject("human motion model", name, provider)
    check_params(s, model, params)
    regs = with_plugin(registries, "human_motion", name, model)
    tables = {name: params} if params else None
    with scenario_file(scenario, motion=name, params=tables, humans=humans) as path:
        try:
            loaded, _ = prepare(path, registries=regs)
        except UserError as exc:
            s.fail(f"{path.name} does not load with it: {exc}")
        first = _trajectories(s, model, loaded, name)
        second = _trajectories(s, model, loaded, name)
        if not _same_trajectories(first, second):
            s.fail("is not deterministic: one seed gave two different sets of trajectories")
        if run:
            check_runs(s, path, regs, sound=scenario is None and humans is None)
