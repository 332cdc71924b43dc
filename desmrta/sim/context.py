"""Wire one run: resolve plugins, build the world's navigator, people and random streams."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from desmrta.errors import PluginError, SpecError, UserError
from desmrta.interfaces import (
    HumanContext,
    ImposedAgent,
    Metric,
    Navigator,
    Perceiver,
    ReactiveHumanModel,
    ResolvedHuman,
    SocialCostShape,
    StrategyFactory,
    Trajectory,
)
from desmrta.maps.fields import FieldCache
from desmrta.people.crowd import Crowd
from desmrta.people.reactive import ReactiveCrowd
from desmrta.plugins import Registries
from desmrta.rng import Streams
from desmrta.scenario.load import Scenario


@dataclass(frozen=True)
class RunContext:
    """Everything a run's processes read; built once, before ``env.run()``.

    ``scenario`` carries the run's seed; ``humans`` are its people as this run walks them
    (a ``random_stops`` route drawn from the run's stream ``route/<id>``).
    """

    scenario: Scenario
    streams: Streams
    humans: tuple[ResolvedHuman, ...]
    navigator: Navigator
    crowd: Crowd | ReactiveCrowd
    perceiver: Perceiver
    social_cost: SocialCostShape
    strategy: StrategyFactory
    strategy_name: str
    strategy_provider: str
    strategy_params: Any
    metrics: tuple[tuple[str, Metric], ...]
    versions: dict[str, str]


def build_context(
    scenario: Scenario,
    registries: Registries,
    *,
    seed: int | None = None,
    fields: FieldCache | None = None,
) -> RunContext:
    """Resolve every plugin a scenario names and build the run's static parts.

    Args:
        scenario: the parsed scenario (any number of runs may share it).
        registries: the plugins.
        seed: the run's seed (default: the scenario's).
        fields: the session's distance fields, for a navigation model that takes them.

    Raises:
        UserError: a task no robot can reach.
    """
    scenario = scenario.with_seed(seed)
    spec = scenario.spec
    file = scenario.file
    streams = Streams(spec.seed)
    params = scenario.plugin_params
    nav_model = registries.navigation.get(spec.navigation.model)
    extra = {"fields": fields} if fields is not None and _takes(nav_model.build, "fields") else {}
    navigator = nav_model.build(
        params[spec.navigation.model], scenario.world, scenario.task_xy, spec.navigation, **extra
    )
    width_m = 2 * (spec.navigation.robot_radius_m + spec.navigation.clearance_margin_m)
    for i, task in enumerate(spec.tasks):
        if all(navigator.distance(task.id, xy) == float("inf") for xy in scenario.robot_starts):
            raise SpecError(
                file=file,
                field=f"tasks[{i}].location",
                expected="a location some robot can reach",
                found=list(scenario.task_xy[task.id]),
                hint=f"no free path {width_m:g} m wide (robot diameter plus margins) connects "
                f"task {task.id!r} to any robot's start",
            )
    humans = scenario.humans_for(streams)
    crowd = _crowd(scenario, humans, registries, streams)
    perception = registries.perception.get(spec.perception)
    social = registries.social_cost.get(spec.social_cost)
    strategy = registries.strategies.entry(spec.strategy)
    # get(), not the entries: a metric name two plugins registered is an error, not a pick
    metrics = tuple((n, registries.metrics.get(n)) for n in registries.metrics.names())
    versions = {p.plugin: f"{p.distribution} {p.version}".strip() for p in registries.plugins}
    return RunContext(
        scenario=scenario,
        streams=streams,
        humans=humans,
        navigator=navigator,
        crowd=crowd,
        perceiver=perception.build(params[spec.perception], scenario.world),
        social_cost=social.build(params[spec.social_cost]),
        strategy=strategy.obj,
        strategy_name=strategy.name,
        strategy_provider=f"{strategy.provider.distribution} {strategy.provider.version}".strip(),
        strategy_params=params[spec.strategy],
        metrics=metrics,
        versions=versions,
    )


def _takes(fn: Callable[..., Any], name: str) -> bool:
    """Whether ``fn`` accepts the keyword ``name``: an optional argument newer than the
    protocol's first version, given only to a plugin that declares it (as pluggy gives a
    hook implementation only the arguments it names)."""
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False
    p = params.get(name)
    if p is not None:
        return p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)
    return any(q.kind is q.VAR_KEYWORD for q in params.values())


def human_context(scenario: Scenario, streams: Streams, model_name: str) -> HumanContext:
    """What human motion model ``model_name`` gets for a run of ``scenario`` (also the
    conformance checks', :mod:`desmrta.testing.humans`)."""
    return HumanContext(
        world=scenario.world,
        rng=streams.get(f"humans/{model_name}"),
        time_limit_s=scenario.spec.time_limit_s,
        scenario_dir=scenario.file.parent,
        scenario_file=scenario.file,
        streams=streams,
        params=scenario.plugin_params.get(model_name),
    )


def _crowd(
    scenario: Scenario, people: tuple[ResolvedHuman, ...], regs: Registries, streams: Streams
) -> Crowd | ReactiveCrowd:
    """The run's people: a closed-form :class:`Crowd` unless some walk under a reactive
    model, which the kernel then steps (:class:`ReactiveCrowd`).

    Raises:
        UserError: two reactive models in one scenario, or recorded people (who enter and
            leave) beside reactive ones.
    """
    spec = scenario.spec
    reactive = sorted(
        {
            h.motion
            for h in spec.humans
            if isinstance(regs.human_motion.get(h.motion), ReactiveHumanModel)
        }
    )
    if not reactive:
        return Crowd(_trajectories(scenario, people, regs, streams))
    index = {h.id: i for i, h in enumerate(spec.humans)}
    if len(reactive) > 1:
        second = next(h for h in spec.humans if h.motion == reactive[1])
        raise UserError(
            f"expected one reactive human motion model per scenario, found {reactive}: "
            "people of one model cannot see those of another",
            file=scenario.file,
            field=f"humans[{index[second.id]}].motion",
        )
    name = reactive[0]
    others = _trajectories(scenario, people, regs, streams, skip=name)
    for traj in others:
        if np.isfinite(traj.t_enter) or np.isfinite(traj.t_exit):
            raise UserError(
                f"expected every person beside {name!r} people present all run, found "
                f"{traj.id!r}, who enters or leaves (a recording)",
                file=scenario.file,
                field=f"humans[{index[_entry_of(traj.id, set(index)) or traj.id]}].motion",
            )
    scripted = Crowd(others)
    mine = [h for h in people if h.spec.motion == name]
    nav = spec.navigation
    imposed = [
        ImposedAgent(r.id, scenario.robot_starts[i], nav.robot_radius_m, r.speed_mps)
        for i, r in enumerate(spec.robots)
    ]
    start = scripted.positions_at(np.zeros(1))[0]
    imposed += [
        ImposedAgent(pid, (float(start[j, 0]), float(start[j, 1])), None)
        for j, pid in enumerate(scripted.ids)
    ]
    model = regs.human_motion.get(name)
    assert isinstance(model, ReactiveHumanModel)
    stepper = model.start(mine, human_context(scenario, streams, name), imposed)
    # scenario order: each entry's people where the entry is
    entries = set(index)
    order: dict[str, int] = {h.spec.id: index[h.spec.id] for h in mine}
    for t in others:
        order[t.id] = index[_entry_of(t.id, entries) or t.id]
    ids = sorted(order, key=order.__getitem__)
    col = {pid: j for j, pid in enumerate(ids)}
    return ReactiveCrowd(
        ids,
        (scripted, [col[pid] for pid in scripted.ids]),
        (stepper, [col[h.spec.id] for h in mine]),
        n_robots=len(spec.robots),
    )


def _trajectories(
    scenario: Scenario,
    people: tuple[ResolvedHuman, ...],
    regs: Registries,
    streams: Streams,
    skip: str | None = None,
) -> list[Trajectory]:
    """Every person's trajectory, in scenario order.

    A model returns one trajectory per entry with the entry's id, or — a recording — any
    number with ids ``ENTRY/…``, which keep the model's order at the entry's place.

    Raises:
        UserError: two people end up with the same id (``eth/1`` written as a scripted
            person's id and also recorded by entry ``eth``).
        PluginError: a model returns a trajectory that belongs to no entry it was given.
    """
    spec = scenario.spec
    groups: dict[str, list[ResolvedHuman]] = {}
    for h in people:
        groups.setdefault(h.spec.motion, []).append(h)
    groups.pop(skip or "", None)
    by_entry: dict[str, list[Trajectory]] = {h.id: [] for h in spec.humans}
    for model_name, humans in sorted(groups.items()):
        model = regs.human_motion.get(model_name)
        ctx = human_context(scenario, streams, model_name)
        mine = {h.spec.id for h in humans}
        for traj in model.trajectories(humans, ctx):
            entry = traj.id if traj.id in mine else _entry_of(traj.id, mine)
            if entry is None:
                raise PluginError(
                    f"human motion model {model_name!r} returned a trajectory {traj.id!r}, "
                    f"which is neither the id of a person it was given nor ENTRY/…"
                )
            by_entry[entry].append(traj)
        for h in humans:
            if not by_entry[h.spec.id]:
                raise PluginError(
                    f"human motion model {model_name!r} returned no trajectory for {h.spec.id!r}"
                )
    index = {h.id: i for i, h in enumerate(spec.humans)}
    out: list[Trajectory] = []
    source: dict[str, str] = {}
    for person in spec.humans:
        if person.motion == skip:
            continue
        for traj in by_entry[person.id]:
            if traj.id in source:
                first = source[traj.id]
                raise UserError(
                    f"expected person ids unique across the scenario, found {traj.id!r} from "
                    f"humans[{index[first]}] ({first!r}) and from humans[{index[person.id]}] "
                    f"({person.id!r}); rename one",
                    file=scenario.file,
                    field=f"humans[{max(index[first], index[person.id])}].id",
                )
            source[traj.id] = person.id
            out.append(traj)
    return out


def _entry_of(traj_id: str, entries: set[str]) -> str | None:
    """The entry a recorded person ``ENTRY/…`` expands from (the longest matching id)."""
    matches = [e for e in entries if traj_id.startswith(f"{e}/")]
    return max(matches, key=len) if matches else None
