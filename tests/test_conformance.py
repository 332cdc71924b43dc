"""desmrta.testing: every registered plugin passes its conformance check, and broken plugins
of every kind fail theirs with a message naming the plugin, its kind and what failed."""

from __future__ import annotations

import random
import types
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from desmrta import hookimpl
from desmrta.errors import UserError
from desmrta.interfaces import MetricInfo, Trajectory
from desmrta.people.recorded import export_csv, read_eth_ucy
from desmrta.plugins import HOOKS, build_registries, default_registries
from desmrta.registry import Entry, Registry
from desmrta.spec.schema import spec_field
from desmrta.testing import (
    CHECKS,
    ConformanceError,
    check_all,
    check_executor,
    check_human_motion,
    check_metric,
    check_navigation,
    check_perception,
    check_plugin,
    check_social_cost,
    check_strategy,
    check_world_loader,
    tiny_scenario,
)
from desmrta.testing.strategies import STRATEGY_METHODS

ROOT = Path(__file__).resolve().parents[1]
EXCERPT = Path(__file__).resolve().parent / "data" / "eth-ucy" / "eth-excerpt.txt"


def entries() -> list[tuple[str, Entry[Any]]]:
    regs = default_registries()
    return [(attr, e) for attr, registry in regs.all().items() for e in registry.entries()]


ENTRIES = entries()


def _ros2_bag(path: Path) -> Path:
    """A ROS 2 bag of one person (``/alice/pose``) walking 1 m/s along y = 2.5 for 5 s."""
    pytest.importorskip("rosbags")
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    t = store.types
    kind = "geometry_msgs/msg/PoseStamped"
    with Writer(path, version=9) as writer:
        conn = writer.add_connection("/alice/pose", kind, typestore=store)
        for k in range(6):
            header = t["std_msgs/msg/Header"](
                stamp=t["builtin_interfaces/msg/Time"](sec=100 + k, nanosec=0), frame_id="map"
            )
            pose = t["geometry_msgs/msg/Pose"](
                position=t["geometry_msgs/msg/Point"](x=1.0 + k, y=2.5, z=0.0),
                orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            )
            msg = t["geometry_msgs/msg/PoseStamped"](header=header, pose=pose)
            writer.write(conn, (100 + k) * 10**9, store.serialize_cdr(msg, kind))
    return path


def _ros_map(folder: Path) -> Path:
    """A 4 m × 3 m map_server map: a walled room with a pillar (0.1 m cells)."""
    cells = np.full((30, 40), 254, dtype=np.uint8)
    cells[[0, -1], :] = cells[:, [0, -1]] = 0
    cells[12:18, 18:22] = 0
    (folder / "room.pgm").write_bytes(b"P5\n40 30\n255\n" + cells.tobytes())
    (folder / "room.yaml").write_text(
        "image: room.pgm\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n",
        encoding="utf-8",
    )
    return folder / "room.yaml"


def _csv_recording(folder: Path) -> Path:
    """The ETH excerpt as a CSV of t, id, x, y."""
    export_csv(read_eth_ucy(EXCERPT), folder / "eth.csv")
    return folder / "eth.csv"


def _recorded(motion: str, params: Mapping[str, Any]) -> dict[str, Any]:
    return {"humans": [{"id": "rec", "motion": motion, "params": dict(params)}]}


#: what a check needs that it cannot make up: a recording, an example map
OPTIONS: dict[str, Callable[[Path], dict[str, Any]]] = {
    "human_motion:eth-ucy": lambda tmp: _recorded(
        "eth-ucy", {"file": str(EXCERPT), "window_s": [0.0, 20.0]}
    ),
    "human_motion:csv": lambda tmp: _recorded(
        "csv", {"file": str(_csv_recording(tmp)), "window_s": [0.0, 20.0]}
    ),
    "human_motion:rosbag": lambda tmp: _recorded(
        "rosbag", {"file": str(_ros2_bag(tmp / "walk")), "topics": ["/alice/pose"]}
    ),
    "world_loaders:geojson": lambda tmp: {"example": ROOT / "worlds" / "arena-r1"},
    "world_loaders:rosmap": lambda tmp: {"example": _ros_map(tmp)},
}


@pytest.mark.parametrize(
    ("attr", "entry"), ENTRIES, ids=[f"{attr}:{e.name}" for attr, e in ENTRIES]
)
def test_every_registered_plugin_conforms(attr: str, entry: Entry[Any], tmp_path: Path) -> None:
    make = OPTIONS.get(f"{attr}:{entry.name}")
    check_plugin(entry, **(make(tmp_path) if make else {}))


def test_every_kind_has_a_check() -> None:
    assert {attr for attr, _ in CHECKS.values()} == set(HOOKS)
    regs = default_registries()
    assert {r.kind for r in regs.all().values()} == set(CHECKS)


def test_a_check_can_run_another_scenario() -> None:
    greedy = builtin("strategies", "greedy")
    check_strategy(greedy, "greedy-again", scenario=ROOT / "worlds" / "arena-r2" / "r-ii.toml")
    check_perception(
        builtin("perception", "conic"), "conic", scenario=ROOT / "worlds" / "arena-r1" / "r-i.toml"
    )


def test_the_tiny_scenario_is_valid_and_finished_by_greedy(tmp_path: Path) -> None:
    from desmrta.api import run_scenario

    record = run_scenario(tiny_scenario(tmp_path)).record
    assert record["finished"] and all(t["done"] for t in record["tasks"])
    assert len(record["tasks"]) == 4 and len(record["robots"]) == 2


# --- broken plugins: each check says who failed and what ---------------------------------


def fails(check: Callable[..., None], obj: object, *needles: str, **kw: Any) -> str:
    """Run ``check`` on ``obj``; it must raise ConformanceError containing every needle."""
    with pytest.raises(ConformanceError) as info:
        check(obj, "broken", **kw)
    message = str(info.value)
    for needle in needles:
        assert needle in message, message
    assert info.value.name == "broken"
    return message


def builtin(attr: str, name: str) -> Any:
    return getattr(default_registries(), attr).get(name)


# strategies


@dataclass
class Unfrozen:
    x: float = 1.0


@dataclass(frozen=True)
class Required:
    gain: float = spec_field(doc="no default")


class Idle:
    """A strategy that never moves."""

    def start(self, agent: Any) -> None: ...
    def on_planning_step(self, agent: Any, k: int) -> None: ...
    def on_message(self, agent: Any, message: Any) -> None: ...
    def on_arrival(self, agent: Any, task_id: str) -> None: ...
    def on_task_added(self, agent: Any, task_id: str) -> None: ...


class Factory:
    Params: Any = None

    def __init__(self, make: Callable[[], Any] = Idle) -> None:
        self.make = make

    def create(self, params: Any, robot_id: str) -> Any:
        return self.make()


class Everyone(Idle):
    """Every robot drives to the first open task: two pursue one task for good."""

    def start(self, agent: Any) -> None:
        agent.go_to(agent.open_tasks()[0])

    def on_arrival(self, agent: Any, task_id: str) -> None:
        agent.broadcast("done", task=task_id)
        if agent.open_tasks():
            agent.go_to(agent.open_tasks()[0])

    def on_message(self, agent: Any, message: Any) -> None:
        if message.kind == "done":
            agent.known_done.add(message.payload["task"])
            if agent.goal == message.payload["task"] and agent.open_tasks():
                agent.go_to(agent.open_tasks()[0])


class Dice:
    """``greedy``, started after a delay drawn from the process-wide random module."""

    Params = None

    def create(self, params: Any, robot_id: str) -> Any:
        inner = builtin("strategies", "greedy").create(None, robot_id)
        late = types.SimpleNamespace(**{m: getattr(inner, m) for m in STRATEGY_METHODS})
        late.start = lambda agent: agent.after(random.random(), lambda: inner.start(agent))
        return late


class Raises(Idle):
    def on_planning_step(self, agent: Any, k: int) -> None:
        if k == 3:
            raise ZeroDivisionError("boom")


class NoArgs(Idle):
    def on_message(self) -> None:  # type: ignore[override]
        ...


def test_broken_strategies_fail_with_what_is_wrong() -> None:
    no_params = types.SimpleNamespace(create=lambda p, r: Idle())
    fails(check_strategy, no_params, "strategy 'broken'", "has no Params attribute")
    unfrozen = Factory()
    unfrozen.Params = Unfrozen
    fails(check_strategy, unfrozen, "Params Unfrozen is not frozen")
    required = Factory()
    required.Params = Required
    fails(check_strategy, required, "does not parse from the table {}", "params.broken.gain")
    shared = Idle()
    fails(check_strategy, Factory(lambda: shared), "the same object for two robots")
    fails(check_strategy, Factory(lambda: object()), "has no method start()")
    fails(check_strategy, Factory(NoArgs), "on_message() does not take (agent, message)")
    fails(check_strategy, Factory(), "did not finish: tasks ['task1', 'task2', 'task3', 'task4']")
    fails(check_strategy, Factory(Everyone), "broke invariants {'unique_owner': False", "task1")
    fails(check_strategy, Factory(Raises), "raised in on_planning_step", "ZeroDivisionError")


def test_a_nondeterministic_strategy_fails(monkeypatch: pytest.MonkeyPatch) -> None:
    draws = iter(range(100))
    monkeypatch.setattr(random, "random", lambda: 0.1 * (next(draws) % 7))
    message = fails(check_strategy, Dice(), "is not deterministic")
    assert "differ at" in message


def test_a_strategy_with_required_params_passes_when_they_are_given() -> None:
    class Gain(Factory):
        Params = Required

        def create(self, params: Any, robot_id: str) -> Any:
            return builtin("strategies", "greedy").create(None, robot_id)

    fails(check_strategy, Gain(), "does not parse")
    check_strategy(Gain(), "gain", params={"gain": 2.0})


# perception


class Perception:
    Params = None

    def __init__(self, visible: Callable[[Any, float, Any], Any]) -> None:
        self.visible = visible

    def build(self, params: Any, world: Any) -> Any:
        return types.SimpleNamespace(visible=self.visible)


def test_broken_perception_fails_with_what_is_wrong() -> None:
    kind = "perception model 'broken'"
    fails(check_perception, Perception(lambda xy, h, p: [True] * len(p)), kind, "returned list")
    fails(
        check_perception,
        Perception(lambda xy, h, p: np.ones(len(p), dtype=int)),
        "an array of int64: expected bool",
    )
    fails(
        check_perception,
        Perception(lambda xy, h, p: np.ones((len(p), 1), dtype=bool)),
        "returned shape (7, 1) for 7 people: expected (7,)",
    )
    fails(
        check_perception,
        Perception(lambda xy, h, p: np.ones(len(p), dtype=bool)),
        "reports an absent person (a NaN row) as seen",
    )
    first_half = Perception(lambda xy, h, p: np.arange(len(p)) < 3)
    fails(check_perception, first_half, "depends on the order of the people")

    def nan_to_zero(xy: Any, h: float, p: Any) -> Any:
        p[np.isnan(p)] = 0.0
        return np.zeros(len(p), dtype=bool)

    fails(check_perception, Perception(nan_to_zero), "modified humans_xy")
    flips = iter(range(1000))
    fickle = Perception(lambda xy, h, p: ~np.isnan(p[:, 0]) & (next(flips) % 2 == 0))
    fails(check_perception, fickle, "is not deterministic")


# human motion


class Motion:
    Params = None

    def __init__(self, make: Callable[[Any], list[Trajectory]]) -> None:
        self.make = make

    def trajectories(self, humans: Any, ctx: Any) -> list[Trajectory]:
        return self.make(humans)


def walk(h: Any, t: list[float], xy: list[list[float]], **kw: Any) -> Trajectory:
    return Trajectory(h.spec.id, np.array(t), np.array(xy), **kw)


def test_broken_human_motion_fails_with_what_is_wrong() -> None:
    kind = "human motion model 'broken'"
    back = Motion(lambda hs: [walk(h, [0.0, 2.0, 1.0], [[1, 1], [2, 2], [3, 3]]) for h in hs])
    fails(check_human_motion, back, kind, "times decrease at knot 2 (2.0 then 1.0)")
    fails(check_human_motion, Motion(lambda hs: []), "returned nothing for ['human1']")
    nan = Motion(lambda hs: [walk(h, [0.0, 1.0], [[1, 1], [np.nan, 2]]) for h in hs])
    fails(check_human_motion, nan, "times and positions must be finite")
    shape = Motion(lambda hs: [walk(h, [0.0, 1.0], [[1, 1]]) for h in hs])
    fails(check_human_motion, shape, "xy has shape (1, 2), expected (2, 2)")
    stranger = Motion(lambda hs: [Trajectory("someone", np.zeros(1), np.zeros((1, 2)))])
    fails(check_human_motion, stranger, "'someone' belongs to no person given")
    swapped = Motion(lambda hs: [walk(h, [0.0], [[1, 1]], t_enter=5.0, t_exit=1.0) for h in hs])
    fails(check_human_motion, swapped, "t_enter 5.0 is after t_exit 1.0")
    draws = iter(range(1000))
    fickle = Motion(lambda hs: [walk(h, [0.0], [[1.0, 1.0 + next(draws)]]) for h in hs])
    fails(check_human_motion, fickle, "is not deterministic")


# navigation


class Nav:
    """The built-in ``fmm`` navigator with one answer replaced."""

    def __init__(self, **replace: Callable[..., Any]) -> None:
        self.inner = builtin("navigation", "fmm")
        self.Params = self.inner.Params
        self.replace = replace

    def build(self, params: Any, world: Any, goals: Any, nav: Any) -> Any:
        real = self.inner.build(params, world, goals, nav)
        return types.SimpleNamespace(
            distance=self.replace.get("distance", real.distance),
            path=self.replace.get("path", real.path),
            must_halt=self.replace.get("must_halt", real.must_halt),
            real=real,
        )


def test_broken_navigation_fails_with_what_is_wrong() -> None:
    kind = "navigation model 'broken'"
    fails(check_navigation, Nav(distance=lambda g, xy: -1.0), kind, "expected a finite number ≥ 0")
    fails(check_navigation, Nav(distance=lambda g, xy: 0.0), "shorter than the straight line")
    crow = Nav(distance=lambda g, xy: 99.0 if g == "sealed" else 5.0)
    fails(check_navigation, crow, "at the goal itself")
    stubby = Nav(path=lambda g, xy: np.array([xy, (xy[0] + 0.2, xy[1])]))
    fails(check_navigation, stubby, "ends at", "not at the goal (3.0, 1.0)")
    fails(check_navigation, Nav(path=lambda g, xy: [xy]), "returned list: expected (N, 2)")
    fails(check_navigation, Nav(must_halt=lambda xy, h, p: 0), "returned int: expected a bool")
    fails(check_navigation, Nav(must_halt=lambda xy, h, p: True), "halts for nobody")
    fmm = builtin("navigation", "fmm")

    class Reachable(Nav):
        def build(self, params: Any, world: Any, goals: Any, nav: Any) -> Any:
            real = fmm.build(params, world, goals, nav)
            distance = real.distance
            return types.SimpleNamespace(
                distance=lambda g, xy: 1e6 if g == "sealed" else distance(g, xy),
                path=real.path,
                must_halt=real.must_halt,
            )

    fails(check_navigation, Reachable(), "walled-in pocket = 1000000.0: expected inf")


# social cost


class Cost:
    Params = None

    def __init__(
        self,
        amplitude: Any = 77.0,
        cov: Callable[[Any], Any] | None = None,
        cutoff: Any = 10.0,
        costmap: Callable[..., Any] | None = None,
    ) -> None:
        from desmrta_builtins.social_cost import IsotropicShape

        good = IsotropicShape(77.0, 0.5, 10.0, 5.0)
        self.shape = types.SimpleNamespace(
            amplitude=amplitude,
            cutoff=cutoff,
            costmap=costmap or good.costmap,
            covariances=cov or (lambda v: np.broadcast_to(np.eye(2) * 0.25, (len(v), 2, 2))),
        )

    def build(self, params: Any) -> Any:
        return self.shape


def test_broken_social_cost_fails_with_what_is_wrong() -> None:
    kind = "social cost model 'broken'"
    fails(check_social_cost, Cost(amplitude=0.0), kind, "amplitude = 0.0: expected a finite")
    fails(check_social_cost, Cost(amplitude="254"), "amplitude = '254'")
    fails(check_social_cost, Cost(cutoff=0.0), "cutoff = 0.0: expected a finite number in")
    fails(check_social_cost, Cost(cutoff=100.0), "cutoff = 100.0: expected a finite number in")
    everywhere = Cost(costmap=lambda p, h, v: np.full(np.asarray(p).shape[:-1], 77.0))
    fails(check_social_cost, everywhere, "costmap of an absent (NaN) person is not 0")
    low = Cost(costmap=lambda p, h, v: np.full(np.asarray(p).shape[:-1], 3.0))
    fails(check_social_cost, low, "has values outside")
    flat = Cost(cov=lambda v: np.zeros((len(v), 2)))
    fails(check_social_cost, flat, "returned (5, 2): expected (5, 2, 2)")
    skew = Cost(cov=lambda v: np.broadcast_to([[1.0, 0.5], [0.0, 1.0]], (len(v), 2, 2)))
    fails(check_social_cost, skew, "is not symmetric")
    indefinite = Cost(cov=lambda v: np.broadcast_to([[1.0, 0.0], [0.0, -1.0]], (len(v), 2, 2)))
    fails(check_social_cost, indefinite, "is not positive definite")


# world loaders


class Loader:
    Params: Any = None

    def __init__(self, can_load: Callable[[Path], Any], load: Callable[[Path], Any]) -> None:
        self.can_load = can_load
        self.load = load


def test_broken_world_loaders_fail_with_what_is_wrong(tmp_path: Path) -> None:
    geojson = builtin("world_loaders", "geojson")
    kind = "world loader 'broken'"
    greedy = Loader(lambda p: True, geojson.load)
    fails(check_world_loader, greedy, kind, "can_load() accepts an empty folder")

    def bad_json(path: Path) -> Any:
        raise ValueError("Expecting value: line 1 column 1")

    fails(
        check_world_loader,
        Loader(geojson.can_load, bad_json),
        "load('garbage.geojson') raised ValueError",
        "expected desmrta.errors.UserError",
    )

    def anonymous(path: Path) -> Any:
        raise UserError("not valid GeoJSON")

    fails(check_world_loader, Loader(geojson.can_load, anonymous), "does not name the file")
    fails(
        check_world_loader,
        Loader(lambda p: p.suffix == ".geojson", lambda p: None),
        "of a broken or missing map returned instead of raising",
    )
    fails(check_world_loader, Loader(lambda p: "yes", geojson.load), "returned str: expected")
    with_params = Loader(geojson.can_load, geojson.load)
    with_params.Params = Unfrozen
    fails(check_world_loader, with_params, "world loaders take no parameters")
    shy = Loader(lambda p: p.is_dir() and (p / "world.map").exists(), geojson.load)
    fails(
        check_world_loader,
        shy,
        "is False for the example it should read",
        example=ROOT / "worlds" / "arena-r1",
    )


# metrics


class Counting:
    Params = None
    names: Any = ("count",)

    def __init__(self, compute: Callable[[Any], Any]) -> None:
        self.compute = compute


def test_broken_metrics_fail_with_what_is_wrong() -> None:
    kind = "metric 'broken'"
    fails(check_metric, Counting(lambda i: {}), kind, "missing ['count']")
    fails(check_metric, Counting(lambda i: {"count": 1, "extra": 2}), "undeclared ['extra']")
    fails(check_metric, Counting(lambda i: {"count": "many"}), "count = 'many' is not a number")
    fails(check_metric, Counting(lambda i: [("count", 1)]), "returned list: expected a mapping")
    listed = Counting(lambda i: {"count": 1})
    listed.names = ["count"]
    fails(check_metric, listed, "names is ['count']: expected a non-empty tuple")

    def mutates(inputs: Any) -> Any:
        inputs.robot_xy[:] = 0.0
        return {"count": 1}

    fails(check_metric, Counting(mutates), "modified inputs.robot_xy")
    draws = iter(range(100))
    fails(check_metric, Counting(lambda i: {"count": next(draws)}), "is not deterministic")
    check_metric(Counting(lambda i: {"count": float("nan")}), "undefined-is-fine")
    # info, when declared, names declared values with a title and a unit
    labelled = Counting(lambda i: {"count": 1})
    labelled.info = {"count": MetricInfo("people passed", "")}
    check_metric(labelled, "labelled")
    labelled.info = {"counts": MetricInfo("people passed")}
    fails(check_metric, labelled, "info must map some of the names ('count',) to MetricInfo")
    labelled.info = {"count": ("people passed", "")}
    fails(check_metric, labelled, "info['count'] is ('people passed', ''): expected MetricInfo")


# executors


class Pool:
    Params = None

    def __init__(self, run: Callable[[Any, Any], Iterator[Any]]) -> None:
        self.run = run

    def open(self, *, jobs: int, scheduler: str | None) -> Any:
        if scheduler:
            raise UserError("no scheduler here")
        return types.SimpleNamespace(run=self.run, close=lambda: None)


def test_broken_executors_fail_with_what_is_wrong() -> None:
    kind = "executor 'broken'"
    check_executor(Pool(lambda fn, tasks: map(fn, tasks)), "serial")
    fails(check_executor, Pool(lambda fn, tasks: map(fn, tasks[1:])), kind, "expected fn(task)")

    def raises(fn: Any, tasks: Any) -> Iterator[Any]:
        raise OSError("no workers")
        yield

    fails(check_executor, Pool(raises), "session.run(fn, tasks) raised OSError: no workers")

    class Crashes(Pool):
        def open(self, *, jobs: int, scheduler: str | None) -> Any:
            raise RuntimeError("cluster exploded")

    fails(check_executor, Crashes(raises), "raised RuntimeError: cluster exploded", "UserError")

    def hangs(fn: Any, tasks: Any) -> Iterator[Any]:
        import time

        yield fn(tasks[0])
        time.sleep(5)

    fails(check_executor, Pool(hangs), "did not yield 5 results in 0.2 s (got 1)", timeout_s=0.2)


def test_an_executor_that_cannot_start_here_warns() -> None:
    class Absent(Pool):
        def open(self, *, jobs: int, scheduler: str | None) -> Any:
            raise UserError("needs a cluster library that is not installed")

    with pytest.warns(UserWarning, match="its sessions were not checked"):
        check_executor(Absent(lambda fn, t: iter(())), "absent")


# --- dispatch ---------------------------------------------------------------------------


class Clashing:
    """A metric reporting the built-in ``paper``'s M1, and a perception model seeing ghosts."""

    @hookimpl
    def desmrta_register_metrics(self, registry: Registry[Any]) -> None:
        metric = Counting(lambda inputs: {"M1": 0.0})
        metric.names = ("M1",)
        registry.register("m1-again", metric)

    @hookimpl
    def desmrta_register_perception(self, registry: Registry[Any]) -> None:
        registry.register("ghosts", Perception(lambda xy, h, p: np.ones(len(p), dtype=bool)))


def test_check_all_lists_every_failure_of_a_distribution() -> None:
    regs = build_registries(extra=[("clashing", Clashing())])
    with pytest.raises(ConformanceError) as info:
        check_all(regs, distribution="(in-process)")
    message = str(info.value)
    assert message.startswith("2 conformance failure(s) among 2 plugins:\n"), message
    assert "perception model 'ghosts' ((in-process), plugin clashing): " in message
    assert "metric 'm1-again': reports 'M1', which metric 'paper' reports too" in message
    assert [e.name for e in info.value.errors] == ["ghosts", "m1-again"]


def test_check_all_of_a_conforming_distribution_returns_what_it_checked() -> None:
    class Fine:
        @hookimpl
        def desmrta_register_perception(self, registry: Registry[Any]) -> None:
            registry.register("global-too", builtin("perception", "global"))

    regs = build_registries(extra=[("fine", Fine())])
    assert check_all(regs, distribution="(in-process)") == ["perception:global-too"]
    assert check_all(regs, distribution="nobody") == []


def test_check_plugin_refuses_an_unknown_kind() -> None:
    entry = Entry("gizmo", "g", object(), "", default_registries().plugins[0])
    with pytest.raises(ConformanceError, match="no conformance check for this kind"):
        check_plugin(entry)
