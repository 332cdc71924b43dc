"""What a replay draws that the trace does not hold: the world, task places, cones, σ.

The run's ``run.json`` names its scenario file and world (``scenario_file``,
``world_path``); the scenario, when it still loads, gives the task places, the robots'
initial headings, the cone's parameters and σ of the social cost. Whatever has to be
guessed instead is said in :attr:`Scene.notes`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from desmrta.errors import UserError
from desmrta.plugins import Registries
from desmrta.replay.record import RUN_JSON, RunFiles
from desmrta.scenario.load import Scenario, load_scenario, load_world
from desmrta.spec.world import World

XY = tuple[float, float]
DEFAULT_FOV_DEG = 65.0
DEFAULT_RANGE_M = 4.0
DEFAULT_SIGMA_M = 0.5
DEFAULT_ROBOT_RADIUS_M = 0.325


@dataclass(frozen=True)
class Cone:
    """The perception cone of a ``conic`` run."""

    fov_deg: float = DEFAULT_FOV_DEG
    range_m: float = DEFAULT_RANGE_M
    occlusion: bool = True


@dataclass(frozen=True)
class Scene:
    """The static part of a replay.

    Attributes:
        world: the map.
        task_ids: tasks, in the record's order.
        task_xy: each task's place, ``None`` where it cannot be found.
        initial_heading_rad: each robot's heading before it first moves (``None``: unknown).
        cone: the perception cone, or ``None`` when the run's perception is not ``conic``.
        sigma_m: σ of the social cost's circle around each person.
        robot_radius_m: the robots' footprint radius.
        notes: what was guessed or left out, for the user.
    """

    world: World
    task_ids: list[str]
    task_xy: dict[str, XY | None]
    initial_heading_rad: list[float | None]
    cone: Cone | None
    sigma_m: float
    robot_radius_m: float
    notes: list[str] = field(default_factory=list)


def resolve_scene(
    run: RunFiles,
    registries: Registries,
    *,
    world_path: Path | None = None,
    scenario_path: Path | None = None,
) -> Scene:
    """Find the world and the scenario of ``run`` (options first, then ``run.json``).

    Raises:
        UserError: no world can be found, or a world or scenario given as an option is bad.
    """
    rec = run.record
    notes: list[str] = []
    scenario = _scenario(run, registries, scenario_path, notes)
    if world_path is not None:
        world = load_world(world_path, registries, file=None, field="--world")
    elif scenario is not None:
        world = scenario.world
    elif isinstance(rec.get("world_path"), str):
        world = load_world(
            Path(rec["world_path"]), registries, file=_record_file(run), field="world_path"
        )
    else:
        raise UserError(
            "the record does not say where the world is (a run made before desmrta recorded "
            "it); pass --world PATH or --scenario FILE",
            file=_record_file(run),
        )
    task_ids = [str(t["id"]) for t in rec.get("tasks", []) if isinstance(t, dict) and "id" in t]
    task_xy = {tid: _task_xy(tid, run, scenario, world, notes) for tid in task_ids}
    headings: list[float | None] = [None] * len(run.robot_ids)
    cone = None
    sigma_m = DEFAULT_SIGMA_M
    radius_m = DEFAULT_ROBOT_RADIUS_M
    if scenario is not None:
        by_id = {r.id: math.radians(r.heading_deg) for r in scenario.spec.robots}
        headings = [by_id.get(rid) for rid in run.robot_ids]
        params = scenario.plugin_params.get(scenario.spec.social_cost)
        sigma_m = float(getattr(params, "sigma_m", DEFAULT_SIGMA_M))
        radius_m = scenario.spec.navigation.robot_radius_m
    if rec["perception"] == "conic":
        params = scenario.plugin_params.get("conic") if scenario is not None else None
        if params is None:
            cone = Cone()
            notes.append(
                f"cones drawn with the default {DEFAULT_FOV_DEG:g}°/{DEFAULT_RANGE_M:g} m "
                "(no scenario to read [params.conic] from)"
            )
        else:
            cone = Cone(float(params.fov_deg), float(params.range_m), bool(params.occlusion))
    return Scene(world, task_ids, task_xy, headings, cone, sigma_m, radius_m, notes)


def _scenario(
    run: RunFiles, registries: Registries, option: Path | None, notes: list[str]
) -> Scenario | None:
    rec = run.record
    choices = {
        "strategy": rec["strategy"],
        "perception": rec["perception"],
        "seed": rec["seed"] if isinstance(rec.get("seed"), int) else None,
    }
    if option is not None:
        scenario = load_scenario(option, registries, run.overrides, **choices)
    else:
        recorded = rec.get("scenario_file")
        if not isinstance(recorded, str):
            return None
        path = Path(recorded)
        if not path.is_file():
            notes.append(f"the run's scenario file {path} is gone: tasks and cones are guessed")
            return None
        try:
            scenario = load_scenario(path, registries, run.overrides, **choices)
        except UserError as exc:
            notes.append(f"the run's scenario no longer loads ({exc}): tasks and cones are guessed")
            return None
    if scenario.spec.name != rec["scenario"]:
        notes.append(
            f"the scenario is {scenario.spec.name!r} but the run is of {rec['scenario']!r}"
        )
    return scenario


def _record_file(run: RunFiles) -> Path:
    return run.record_file or run.folder / RUN_JSON


def _task_xy(
    tid: str, run: RunFiles, scenario: Scenario | None, world: World, notes: list[str]
) -> XY | None:
    if scenario is not None and tid in scenario.task_xy:
        return scenario.task_xy[tid]
    if tid in world.spots:
        return world.spots[tid].xy
    # a done task is where its robot was when it arrived
    done = next((e for e in run.events if e["kind"] == "task_done" and e.get("task") == tid), None)
    if done is not None and done.get("robot") in run.robot_ids:
        j = run.robot_ids.index(done["robot"])
        x = float(np.interp(done["t"], run.t, run.robot_xy[:, j, 0]))
        y = float(np.interp(done["t"], run.t, run.robot_xy[:, j, 1]))
        notes.append(f"task {tid} drawn where {done['robot']} completed it")
        return (x, y)
    notes.append(f"task {tid}: place unknown (no scenario, no spot of that name), not drawn")
    return None
