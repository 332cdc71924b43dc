"""Every user mistake: exit status 2, one message (file, field, expectation), no output files.

The corpus lives in ``tests/data/bad/``: small broken variants of ``tests/data/tiny/ok.toml``
(whose map has a crate in the middle and a partition with a gap narrower than a robot, so
the region behind it is free but unreachable), broken maps under ``bad/maps/`` and broken
study files under ``bad/studies/``. Mistakes in command-line options are in ``OPTIONS``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest
from click.testing import CliRunner

from desmrta.cli.main import cli

DATA = Path(__file__).resolve().parent / "data"
BAD = DATA / "bad"
MAPS = BAD / "maps"
OK = DATA / "tiny" / "ok.toml"


@dataclass(frozen=True)
class Case:
    """One mistake: what to run, and what the message must say.

    Attributes:
        id: the test id.
        scenario: the scenario file given to the command.
        args: extra command-line arguments.
        file: the file the message names (the scenario, or the map it refers to).
        field: the field path the message names (``None``: the whole file is wrong).
        expected: fragments of the message saying what was expected and what was found.
    """

    id: str
    scenario: Path
    args: tuple[str, ...] = ()
    file: Path | None = None
    field: str | None = None
    expected: tuple[str, ...] = ()


def bad(name: str, field: str | None, *expected: str, file: Path | None = None) -> Case:
    return Case(name, BAD / f"{name}.toml", (), file, field, expected)


def option(id: str, args: tuple[str, ...], field: str | None, *expected: str) -> Case:
    return Case(id, OK, args, OK, field, expected)


CASES = [
    # unknown keys, with "did you mean"
    bad("unknown-key", "robots[1].speed_mp", "unknown key 'speed_mp'; did you mean 'speed_mps'?"),
    bad("unknown-top-key", "strategi", "unknown key 'strategi'; did you mean 'strategy'"),
    bad("unknown-table-key", "comms.latency", "unknown key 'latency'; did you mean 'latency_s'"),
    bad("bad-delay", "humans[0].start_delay_s.hi", "unknown key 'hi'; did you mean 'high'?"),
    bad("unknown-params", "params.fmmm", "unknown plugin 'fmmm'; did you mean 'fmm'"),
    # wrong types
    bad("wrong-type-speed", "robots[0].speed_mps", "expected a number > 0 and ≤ 5, found 'fast'"),
    bad("wrong-type-tasks", "tasks", "expected an array of tables", "found 'task_a'"),
    bad(
        "wrong-type-location",
        "tasks[0].location",
        "expected a string or an array of 2 numbers, found 3",
    ),
    bad("wrong-type-bool", "comms.share_detections", "expected true or false, found 'yes'"),
    bad("missing-required", "tasks", "expected an array of tables", "found nothing"),
    bad("unknown-dynamics", "humans[0].dynamics", "unknown value 'X'; known: 'A', 'S', 'W'"),
    # zero or negative speeds and rates, values out of range
    bad("zero-speed", "robots[1].speed_mps", "expected a number > 0 and ≤ 5, found 0.0"),
    bad("negative-speed", "robots[0].speed_mps", "expected a number > 0 and ≤ 5, found -0.5"),
    bad(
        "negative-human-speed",
        "humans[0].speed_mps",
        "expected a number > 0 and ≤ 3, found -1.0",
    ),
    bad("zero-rate", "rates.planning_hz", "expected a number > 0 and ≤ 100, found 0.0"),
    bad("negative-rate", "rates.perception_hz", "expected a number > 0 and ≤ 100, found -10.0"),
    # physically implausible values: a unit mistake or a typo, with the reason for the bound
    bad(
        "implausible-human-speed",
        "humans[0].speed_mps[0]",
        "expected a number > 0 and ≤ 3, found 1000000.0; people walk at 0.5–2 m/s",
    ),
    bad("loss-above-one", "comms.loss_probability", "expected a number ≥ 0 and ≤ 1, found 1.5"),
    bad("bad-plugin-param", "params.fmm.descent_step_m", "expected a number > 0, found 0.0"),
    # missing or unreadable files
    Case("missing-file", BAD / "no-such-scenario.toml", (), None, None, ("file not found",)),
    Case("folder-not-file", MAPS, (), None, None, ("expected a TOML file, found a folder",)),
    bad("not-toml", None, "not valid TOML"),
    bad(
        "missing-world",
        "world",
        "expected a world folder or map file, found",
        "no-such-world",
        "no such file or folder",
    ),
    # broken maps: the message names the map file
    bad(
        "invalid-polygon",
        "features[1].geometry",
        "expected a valid Polygon, found an invalid one: Self-intersection",
        file=MAPS / "bowtie.geojson",
    ),
    bad(
        "map-unknown-kind",
        "features[1].properties.kind",
        "unknown feature kind 'obstacel'; did you mean 'obstacle'?",
        file=MAPS / "unknown-kind.geojson",
    ),
    bad(
        "map-duplicate-spot",
        "features[2].properties.name",
        "expected a spot name unique in the map, found 'dock'",
        "features[1]",
        file=MAPS / "duplicate-spot.geojson",
    ),
    bad(
        "map-spot-in-obstacle",
        "features[2].geometry",
        "expected a point in free space, found [2.5, 2.5]",
        file=MAPS / "spot-in-obstacle.geojson",
    ),
    bad("map-not-json", None, "not valid GeoJSON", file=MAPS / "not-json.geojson"),
    # robots, tasks and waypoints inside an obstacle or outside the map
    bad(
        "robot-in-obstacle",
        "robots[1].start",
        "expected a point in the map's free space, found [2.0, 2.0]",
        "inside an obstacle",
    ),
    bad(
        "robot-outside-map",
        "robots[0].start",
        "expected a point in the map's free space, found [-1.0, 0.8]",
        "outside the map",
    ),
    bad(
        "robot-against-wall",
        "robots[0].start",
        "expected a point at least 0.375 m from every wall",
        "found [0.1, 0.8]",
    ),
    bad("robot-inside-person", "robots[1].start", "0.575 m from every", "'human1') starts 0.3"),
    bad(
        "task-in-obstacle",
        "tasks[1].location",
        "expected a point in the map's free space, found [2.2, 1.8]",
        "inside an obstacle",
    ),
    bad(
        "task-outside-map",
        "tasks[0].location",
        "expected a point in the map's free space, found [7.0, 2.0]",
        "outside the map",
    ),
    bad(
        "waypoint-in-obstacle",
        "humans[0].route[1]",
        "expected a point in the map's free space, found [2.0, 2.0]",
        "inside an obstacle",
    ),
    bad(
        "waypoint-outside-map",
        "humans[0].route[0]",
        "expected a point in the map's free space, found [3.0, 5.0]",
        "outside the map",
    ),
    bad(
        "route-through-wall",
        "humans[0].route",
        "expected every straight leg of the route in free space",
        "route[0] [1.0, 2.0] to route[1] [3.0, 2.0]",
    ),
    bad("unknown-spot", "robots[0].start", "unknown spot 'dock_c'; did you mean"),
    # a task no robot can reach (behind a gap narrower than a robot)
    bad(
        "unreachable-task",
        "tasks[1].location",
        "expected a location some robot can reach, found [5.0, 2.0]",
        "task 'task2'",
    ),
    # duplicate ids
    bad("duplicate-robot", "robots[1].id", "expected an id unique among robots, found 'robot1'"),
    bad("duplicate-task", "tasks[1].id", "expected an id unique among tasks, found 'task1'"),
    bad("duplicate-human", "humans[1].id", "expected an id unique among humans, found 'human1'"),
    bad(
        "delay-low-above-high",
        "humans[0].start_delay_s.high",
        "expected a number ≥ low (4), found 1.0",
    ),
    # injected faults
    bad(
        "fault-unknown-robot",
        "faults.robot_failures[0].robot",
        "unknown robot 'robot3'; did you mean",
    ),
    bad(
        "fault-slowdown-unknown-robot",
        "faults.slowdowns[0].robot",
        "unknown robot 'robt1'; did you mean 'robot1'",
    ),
    bad(
        "fault-partition-unknown-robot",
        "faults.partitions[0].groups[1][0]",
        "unknown robot 'robot_2'; did you mean 'robot2'",
    ),
    bad(
        "fault-partition-robot-twice",
        "faults.partitions[0].groups",
        "expected each robot in one group only, found 'robot1' twice",
    ),
    bad(
        "fault-partition-one-group",
        "faults.partitions[0].groups",
        "expected an array of arrays with at least 2 items, found an array of 1",
    ),
    bad(
        "fault-heal-before-cut",
        "faults.partitions[0].to_s",
        "expected a time ≥ from_s (10), found 5.0",
    ),
    bad(
        "fault-latency-low-above-high",
        "faults.latency.high",
        "expected a number ≥ low (0.5), found 0.1",
    ),
    bad(
        "fault-latency-unknown-kind",
        "faults.latency.kind",
        "unknown value 'gaussian'; known: 'exponential', 'fixed', 'uniform'",
    ),
    bad("fault-latency-negative-jitter", "faults.latency.jitter_s", "expected a number ≥ 0"),
    bad(
        "fault-zero-speed-factor",
        "faults.slowdowns[0].speed_factor",
        "expected a number > 0, found 0.0",
    ),
    bad(
        "fault-negative-speed-factor",
        "faults.slowdowns[0].speed_factor",
        "expected a number > 0, found -0.5",
    ),
    bad(
        "fault-mode-typo",
        "faults.robot_failures[0].mode",
        "unknown value 'silnet'; did you mean 'silent'?",
    ),
    bad(
        "fault-negative-time",
        "faults.robot_failures[0].at_s",
        "expected a number ≥ 0, found -1.0",
    ),
    bad(
        "fault-missing-time",
        "faults.robot_failures[0].at_s",
        "expected a number ≥ 0, found nothing",
    ),
    bad(
        "fault-zero-heartbeat",
        "faults.heartbeat_timeout_s",
        "expected a number > 0, found 0.0",
    ),
    bad(
        "fault-failures-not-array",
        "faults.robot_failures",
        "expected an array of tables, found a table",
    ),
    # invariant checks and run guards
    bad("invariants-negative-grace", "invariants.grace_s", "expected a number ≥ 0, found -1.0"),
    bad(
        "invariants-negative-grace-per-latency",
        "invariants.grace_per_latency",
        "expected a number ≥ 0, found -0.5",
    ),
    bad(
        "invariants-zero-deadlock-window",
        "invariants.deadlock_window_s",
        "expected a number > 0, found 0.0",
    ),
    bad(
        "invariants-negative-wall-limit",
        "invariants.wall_limit_s",
        "expected a number > 0, found -5.0",
    ),
    bad(
        "invariants-unknown-key",
        "invariants.grace",
        "unknown key 'grace'; did you mean 'grace_s' or 'grace_per_latency'?",
    ),
    # unknown plugin names, in the file or on the command line
    bad("unknown-strategy", "strategy", "unknown strategy 'greedyy'; did you mean 'greedy'?"),
    bad("unknown-perception", "perception", "unknown perception model 'globl'; did you mean"),
    option(
        "option-strategy",
        ("--strategy", "greedyy"),
        "strategy",
        "did you mean 'greedy'?",
        "from --strategy greedyy",
    ),
    option(
        "option-perception",
        ("--perception", "globl"),
        "perception",
        "did you mean 'global'?",
        "from --perception globl",
    ),
    # malformed --set
    option("set-no-equals", ("--set", "comms.loss_probability"), "--set", "expected KEY=VALUE"),
    option("set-empty-key", ("--set", "=3"), "--set", "expected KEY=VALUE with a dotted key"),
    option("set-bad-key", ("--set", "comms..loss=1"), "--set", "expected a dotted key"),
    option(
        "set-bad-value",
        ("--set", "comms.loss_probability=[1,"),
        "--set comms.loss_probability",
        "expected a TOML value",
        "found '[1,'",
    ),
    option(
        "set-empty-value",
        ("--set", "comms.loss_probability="),
        "--set comms.loss_probability",
        "expected a TOML value after '=', found nothing",
    ),
    option(
        "set-bad-index",
        ("--set", "robots[5].speed_mps=1"),
        "--set robots[5].speed_mps",
        "expected an index of robots from 0 to 1, found 5",
    ),
    option(
        "set-not-a-table",
        ("--set", "robots.speed_mps=1"),
        "--set robots.speed_mps",
        "expected robots to be a table, found an array of 2",
    ),
    option(
        "set-bad-range",
        ("--set", "comms.loss_probability=2"),
        "comms.loss_probability",
        "expected a number ≥ 0 and ≤ 1, found 2.0",
        "(from --set comms.loss_probability=2)",
    ),
    option(
        "set-unknown-key",
        ("--set", "comms.loss=0.2"),
        "comms.loss",
        "did you mean 'loss_probability'?",
        "(from --set comms.loss=0.2)",
    ),
    option(
        "set-zero-speed",
        ("--set", "robots[1].speed_mps=0"),
        "robots[1].speed_mps",
        "expected a number > 0 and ≤ 5, found 0.0",
        "(from --set robots[1].speed_mps=0)",
    ),
    option(
        "set-robot-speed-implausible",
        ("--set", "robots[0].speed_mps=50"),
        "robots[0].speed_mps",
        "expected a number > 0 and ≤ 5, found 50.0; indoor service robots drive below 2 m/s",
        "(from --set robots[0].speed_mps=50)",
    ),
    option(
        "set-human-speed-implausible",
        ("--set", "humans[0].speed_mps=4"),
        "humans[0].speed_mps",
        "expected a number > 0 and ≤ 3, found 4.0; people walk at 0.5–2 m/s and run from about 3",
    ),
    option(
        "set-robot-radius-in-mm",
        ("--set", "navigation.robot_radius_m=325"),
        "navigation.robot_radius_m",
        "expected a number ≥ 0 and ≤ 2, found 325.0; a mobile robot's footprint radius is 0.1–1 m",
    ),
    option(
        "set-safety-radius-implausible",
        ("--set", "navigation.safety_radius_m=50"),
        "navigation.safety_radius_m",
        "expected a number ≥ 0 and ≤ 5, found 50.0",
    ),
    option(
        "set-rate-implausible",
        ("--set", "rates.planning_hz=1e6"),
        "rates.planning_hz",
        "expected a number > 0 and ≤ 100, found 1000000.0; sensors and planners of mobile robots",
    ),
    option(
        "set-step-too-fine",
        ("--set", "rates.metric_step_s=1e-9"),
        "rates.metric_step_s",
        "expected a number ≥ 0.001, found 1e-09; a finer step only costs memory",
    ),
    option(
        "set-sensing-range-implausible",
        ("--set", "params.conic.range_m=1000"),
        "params.conic.range_m",
        "expected a number > 0 and ≤ 100, found 1000.0; RGB-D cameras see people to about 5 m",
    ),
    option(
        "set-unreachable",
        ("--set", "tasks[0].location='task_far'"),
        "tasks[0].location",
        "expected a location some robot can reach",
    ),
    option(
        "set-bad-index-form",
        ("--set", "robots[x].speed_mps=1"),
        "--set",
        "expected a dotted key of names and [index]es",
        "found 'robots[x].speed_mps'",
    ),
    option(
        "set-two-equals",
        ("--set", "comms.loss_probability=0.1=2"),
        "--set comms.loss_probability",
        "expected a TOML value",
        "found '0.1=2'",
    ),
    option(
        "set-index-into-absent-array",
        ("--set", "faults.partitions[0].to_s=3"),
        "--set faults.partitions[0].to_s",
        "expected an index of faults.partitions (it has no items), found 0",
    ),
    option(
        "set-fault-unknown-robot",
        ("--set", 'faults.slowdowns=[{robot="robot7", at_s=1, speed_factor=0.5}]'),
        "faults.slowdowns[0].robot",
        "unknown robot 'robot7'; did you mean",
        "(from --set faults.slowdowns=",
    ),
    option(
        "set-fault-latency-kind",
        ("--set", "faults.latency.kind=gaussian"),
        "faults.latency.kind",
        "unknown value 'gaussian'",
        "(from --set faults.latency.kind=gaussian)",
    ),
    option(
        "set-fault-latency-bounds",
        ("--set", 'faults.latency={kind="uniform", low=2, high=1}'),
        "faults.latency.high",
        "expected a number ≥ low (2), found 1.0",
    ),
    option(
        "set-invariants-range",
        ("--set", "invariants.deadlock_window_s=0"),
        "invariants.deadlock_window_s",
        "expected a number > 0, found 0.0",
        "(from --set invariants.deadlock_window_s=0)",
    ),
]


@dataclass(frozen=True)
class StudyCase:
    """A broken study file (``tests/data/bad/studies/ID.toml``) and what the message says.

    ``file`` is the file the message names: the study itself, or the scenario a ``set`` or
    ``grid`` override puts a bad value into (the message then also names the study).
    """

    id: str
    field: str
    expected: tuple[str, ...]
    file: Path | None = None

    @property
    def study(self) -> Path:
        return STUDIES / f"{self.id}.toml"


STUDIES = BAD / "studies"
SMALL_STUDY = DATA / "studies" / "arena-small.toml"


def study(name: str, field: str, *expected: str, file: Path | None = None) -> StudyCase:
    return StudyCase(name, field, expected, file)


IN_STUDY = "(in study "
STUDY_CASES = [
    study(
        "scenarios-not-array",
        "scenarios",
        "expected an array of strings with at least 1 item, found '../../tiny/ok.toml'",
    ),
    study("strategies-not-array", "strategies", "expected an array of strings", "found 3"),
    study("missing-strategies", "strategies", "expected an array of strings", "found nothing"),
    study("perceptions-wrong-item", "perceptions[0]", "expected a string, found 1"),
    study("unknown-strategy", "strategies[1]", "unknown strategy 'arbrr'; did you mean 'arbr'?"),
    study("runs-zero", "runs", "expected an integer ≥ 1, found 0"),
    study("runs-not-integer", "runs", "expected an integer ≥ 1, found 2.5"),
    study("seed-negative", "seed", "expected an integer ≥ 0, found -1"),
    study("seed-string", "seed", "expected an integer ≥ 0, found '2019'"),
    study("name-not-string", "name", "expected a string, found 7"),
    study("set-not-array", "set", "expected an array of strings, found"),
    study("set-malformed", "--set", "expected KEY=VALUE", IN_STUDY, file=OK),
    study(
        "set-out-of-range",
        "comms.loss_probability",
        "expected a number ≥ 0 and ≤ 1, found 1.5",
        "(from --set comms.loss_probability=1.5)",
        IN_STUDY,
        file=OK,
    ),
    study("grid-not-table", "grid", "expected a table, found"),
    study(
        "grid-value-not-array",
        "grid.comms.loss_probability",
        "expected an array of values, found 0.1",
    ),
    study(
        "grid-value-empty",
        "grid.comms.loss_probability",
        "expected a non-empty array of values, found an empty array",
    ),
    study(
        "grid-value-out-of-range",
        "comms.loss_probability",
        "expected a number ≥ 0 and ≤ 1, found 2.0",
        IN_STUDY,
        file=OK,
    ),
    study("keep-traces-negative", "keep_traces", "expected an integer ≥ 0, found -1"),
    study("unknown-key", "run", "unknown key 'run'; did you mean 'runs'?"),
]


@pytest.mark.parametrize("case", STUDY_CASES, ids=[c.id for c in STUDY_CASES])
def test_bad_study_file(case: StudyCase, tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, ["study", "run", str(case.study), "--out", str(out)])
    assert result.exit_code == 2, result.output
    assert result.stdout == ""
    assert "Traceback" not in result.stderr
    assert result.stderr.count("\n") == 1, result.stderr
    assert result.stderr.startswith(f"error: {case.file or case.study}: {case.field}: ")
    for fragment in case.expected:
        assert fragment in result.stderr
    assert list(tmp_path.iterdir()) == []


#: mistakes in options, caught before any file is read: (id, arguments, option, fragments)
OPTIONS = [
    ("run-seed-negative", ["run", str(OK), "--seed", "-1"], "--seed", "-1 is not in the range"),
    ("run-seed-not-integer", ["run", str(OK), "--seed", "two"], "--seed", "'two'"),
    (
        "study-jobs-zero",
        ["study", "run", str(SMALL_STUDY), "--jobs", "0"],
        "--jobs",
        "expected an integer ≥ 1, found 0",
    ),
    (
        "study-runs-zero",
        ["study", "run", str(SMALL_STUDY), "--runs", "0"],
        "--runs",
        "expected an integer ≥ 1, found 0",
    ),
    (
        "study-jobs-not-integer",
        ["study", "run", str(SMALL_STUDY), "--jobs", "many"],
        "--jobs",
        "'many'",
    ),
    ("fuzz-examples-zero", ["fuzz", str(OK), "--examples", "0"], "--examples", "0 is not in"),
    ("fuzz-seed-negative", ["fuzz", str(OK), "--seed", "-3"], "--seed", "-3 is not in the range"),
    (
        "fuzz-unknown-strategy",
        ["fuzz", str(OK), "--strategy", "greedyy"],
        "--strategy",
        "unknown strategy 'greedyy'; did you mean 'greedy'?",
    ),
]


@pytest.mark.parametrize(
    ("args", "option", "fragment"), [c[1:] for c in OPTIONS], ids=[c[0] for c in OPTIONS]
)
def test_bad_option(args: list[str], option: str, fragment: str, tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, [*args, "--out", str(out)] if args[0] != "fuzz" else args)
    assert result.exit_code == 2, result.output
    assert result.stdout == ""
    assert "Traceback" not in result.stderr
    assert result.stderr.count("\n") == 1, result.stderr
    assert result.stderr.startswith(f"error: {option}: "), result.stderr
    assert fragment in result.stderr
    assert list(tmp_path.iterdir()) == []


def test_every_corpus_file_is_a_case() -> None:
    used = {c.scenario.name for c in CASES} | {(c.file.name if c.file else "") for c in CASES}
    corpus = {p.name for p in BAD.glob("*.toml")} | {p.name for p in MAPS.glob("*")}
    assert corpus - used == set()
    assert {p.stem for p in STUDIES.glob("*.toml")} == {c.id for c in STUDY_CASES}


@pytest.mark.parametrize("command", ["run", "validate"])
@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case: Case, command: str, tmp_path: Path) -> None:
    out = tmp_path / "out"
    args = [command, str(case.scenario), *case.args]
    if command == "run":
        args += ["--json", "--out", str(out)]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 2, result.output
    assert result.stdout == ""
    stderr = result.stderr
    assert "Traceback" not in stderr
    assert stderr.count("\n") == 1, stderr  # one message, on one line
    file = case.file or case.scenario
    where = ": ".join(str(part) for part in (file, case.field) if part)
    assert stderr.startswith(f"error: {where}: "), stderr
    for fragment in case.expected:
        assert fragment in stderr
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_the_tiny_world_itself_is_valid() -> None:
    result = CliRunner().invoke(cli, ["validate", str(OK)])
    assert result.exit_code == 0, result.output


@pytest.mark.parametrize(
    ("name", "field"),
    [
        ("bowtie.geojson", "features[1].geometry"),
        ("unknown-kind.geojson", "features[1].properties.kind"),
        ("duplicate-spot.geojson", "features[2].properties.name"),
        ("spot-in-obstacle.geojson", "features[2].geometry"),
    ],
)
def test_world_show_reports_broken_maps(name: str, field: str, tmp_path: Path) -> None:
    png = tmp_path / "map.png"
    result = CliRunner().invoke(cli, ["world", "show", str(MAPS / name), "--png", str(png)])
    assert result.exit_code == 2
    assert result.stderr.startswith(f"error: {MAPS / name}: {field}: ")
    assert "Traceback" not in result.stderr
    assert not png.exists()
