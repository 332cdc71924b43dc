"""Recorded people: the CSV, ETH/UCY and ROS bag readers, placement, export, and scenarios."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

from desmrta.api import prepare, run_scenario
from desmrta.cli.main import cli
from desmrta.errors import UserError
from desmrta.interfaces import Trajectory
from desmrta.people.crowd import Crowd
from desmrta.people.recorded import (
    Placement,
    export_csv,
    place,
    read_csv,
    read_eth_ucy,
    read_rosbag,
)
from desmrta.sim.context import build_context

DATA = Path(__file__).resolve().parent / "data" / "eth-ucy"
EXCERPT = DATA / "eth-excerpt.txt"
PLAZA = DATA / "plaza" / "plaza.toml"


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _by_id(tracks: list[Trajectory]) -> dict[str, Trajectory]:
    return {t.id: t for t in tracks}


# -- ETH/UCY ----------------------------------------------------------------------------

ETH_SMALL = "780.0\t1.0\t0.0\t0.0\n790.0\t1.0\t1.0\t0.5\n790\t2.0\t5.0\t5.0\n800  1  2.0 1.0\n"


def test_eth_ucy_times_from_frames_and_ids_from_floats(tmp_path: Path) -> None:
    tracks = _by_id(read_eth_ucy(_write(tmp_path, "s.txt", ETH_SMALL)))
    assert list(tracks) == ["1", "2"]
    one = tracks["1"]
    np.testing.assert_allclose(one.t, [0.0, 0.4, 0.8])  # 10 frame ids at 25 fps = 0.4 s
    np.testing.assert_allclose(one.xy, [[0, 0], [1, 0.5], [2, 1]])
    assert (one.t_enter, one.t_exit) == (0.0, pytest.approx(0.8))
    two = tracks["2"]
    assert two.t_enter == two.t_exit == pytest.approx(0.4)


def test_eth_ucy_fps_scales_time(tmp_path: Path) -> None:
    (one, _) = read_eth_ucy(_write(tmp_path, "s.txt", ETH_SMALL), fps=10.0)
    np.testing.assert_allclose(one.t, [0.0, 1.0, 2.0])


def test_the_real_excerpt() -> None:
    tracks = _by_id(read_eth_ucy(EXCERPT))
    assert len(tracks) == 38
    first = tracks["1"]
    assert first.t[0] == 0.0 and first.xy[0].tolist() == [8.46, 3.59]
    assert first.t[1] == pytest.approx(0.4) and first.xy[1].tolist() == [9.57, 3.79]
    assert tracks["2"].t_enter == pytest.approx(0.8)  # frame 800
    assert max(t.t_exit for t in tracks.values()) == pytest.approx((2110 - 780) / 25)


def test_people_appear_leave_and_move_linearly_between_samples(tmp_path: Path) -> None:
    tracks = read_eth_ucy(_write(tmp_path, "s.txt", ETH_SMALL))
    crowd = Crowd(tracks)
    xy = crowd.positions_at(np.array([0.0, 0.2, 0.6, 0.8, 1.0]))
    np.testing.assert_allclose(xy[:4, 0], [[0, 0], [0.5, 0.25], [1.5, 0.75], [2, 1]])
    assert np.isnan(xy[4, 0]).all()  # person 1 has left
    assert np.isnan(xy[0, 1]).all() and np.isnan(xy[2, 1]).all()  # person 2: only at 0.4 s
    np.testing.assert_allclose(crowd.positions_at(np.array([0.4]))[0, 1], [5, 5])


# -- placement -----------------------------------------------------------------------------


def test_rigid_transform_and_time_offset(tmp_path: Path) -> None:
    tracks = read_eth_ucy(_write(tmp_path, "s.txt", ETH_SMALL))
    placed = _by_id(
        place(tracks, Placement(rotate_deg=90.0, translate=(10.0, 20.0), time_offset_s=5.0))
    )
    one = placed["1"]
    np.testing.assert_allclose(one.xy, [[10, 20], [9.5, 21], [9, 22]], atol=1e-12)
    np.testing.assert_allclose(one.t, [5.0, 5.4, 5.8])
    assert (one.t_enter, one.t_exit) == (5.0, pytest.approx(5.8))


def test_window_and_ids_select(tmp_path: Path) -> None:
    tracks = read_eth_ucy(_write(tmp_path, "s.txt", ETH_SMALL))
    win = _by_id(place(tracks, Placement(window_s=(0.3, 1.0))))
    np.testing.assert_allclose(win["1"].t, [0.4, 0.8])
    assert win["1"].t_enter == pytest.approx(0.4)
    assert list(_by_id(place(tracks, Placement(ids=("2",))))) == ["2"]
    assert place(tracks, Placement(window_s=(0.5, 1.0)))[0].id == "1"  # 2 is outside


@pytest.mark.parametrize(
    ("placement", "field", "message"),
    [
        (Placement(ids=("1", "9")), "humans[0].params.ids[1]", "found '9'"),
        (Placement(window_s=(2.0, 1.0)), "humans[0].params.window_s", "low ≤ high"),
        (Placement(window_s=(5.0, 6.0)), "humans[0].params", "found none"),
    ],
)
def test_bad_placements(tmp_path: Path, placement: Placement, field: str, message: str) -> None:
    tracks = read_eth_ucy(_write(tmp_path, "s.txt", ETH_SMALL))
    with pytest.raises(UserError) as info:
        place(tracks, placement, file="s.toml", field="humans[0].params")
    assert info.value.file == "s.toml" and info.value.field == field
    assert message in str(info.value)


# -- CSV -----------------------------------------------------------------------------------


def test_csv_with_and_without_header(tmp_path: Path) -> None:
    plain = read_csv(_write(tmp_path, "a.csv", "0,alice,1,2\n1.5,alice,2,2\n0.5,bob,0,0\n"))
    headed = read_csv(
        _write(
            tmp_path, "b.csv", "# comment\nid, x, y, t\nalice,1,2,0\nalice,2,2,1.5\nbob,0,0,0.5\n"
        )
    )
    for tracks in (plain, headed):
        by = _by_id(tracks)
        np.testing.assert_allclose(by["alice"].t, [0.0, 1.5])
        np.testing.assert_allclose(by["alice"].xy, [[1, 2], [2, 2]])
        assert by["bob"].t_enter == 0.5


def test_csv_round_trip_of_the_real_excerpt(tmp_path: Path) -> None:
    tracks = read_eth_ucy(EXCERPT)
    out = tmp_path / "eth.csv"
    export_csv(tracks, out)
    assert out.read_text().splitlines()[0] == "t,id,x,y"
    back = read_csv(out)
    assert [t.id for t in back] == [t.id for t in tracks]
    for a, b in zip(tracks, back, strict=True):
        np.testing.assert_array_equal(a.t, b.t)
        np.testing.assert_array_equal(a.xy, b.xy)
        assert (a.t_enter, a.t_exit) == (b.t_enter, b.t_exit)


def test_export_of_a_scripted_walk_keeps_its_shape(tmp_path: Path) -> None:
    # a zero-length leg gives two knots at one time: the later one is written
    walk = Trajectory(
        "h", np.array([0.0, 1.0, 1.0, 3.0]), np.array([[0, 0], [1, 0], [1, 0], [1, 2.0]])
    )
    export_csv([walk], tmp_path / "w.csv")
    (back,) = read_csv(tmp_path / "w.csv")
    np.testing.assert_array_equal(back.t, [0.0, 1.0, 3.0])
    with pytest.raises(ValueError, match="comma"):
        export_csv([Trajectory("a,b", walk.t, walk.xy)], tmp_path / "x.csv")


# -- bad files: exit 2, file and line ------------------------------------------------------

BAD_FILES = [
    ("eth.txt", "780 1 0 0\n790 1 1\n", "line 2", "expected 4 columns (frame, ped_id, x, y)"),
    ("eth.txt", "780 1 0 0\n790 1 abc 0\n", "line 2", "expected a number in column x, found 'abc'"),
    ("eth.txt", "780 1 0 0\n790 one 1 0\n", "line 2", "column ped_id, found 'one'"),
    (
        "eth.txt",
        "780 1 0 0\n790 1 1 0\n790 1.0 2 0\n",
        "line 3",
        "person '1' at frame 790 twice (first at line 2)",
    ),
    (
        "eth.txt",
        "780 1 0 0\n800 1 1 0\n790 1 2 0\n",
        "line 3",
        "time goes backwards for person '1': frame 790 after frame 800 (line 2)",
    ),
    ("eth.txt", "780 1 0 0\n790 1 nan 0\n", "line 2", "expected a finite number in column x"),
    ("eth.txt", "# nothing here\n\n", None, "expected samples (t, id, x, y), found none"),
    ("p.csv", "t,id,x,y\n0,a,1,2\n1,a,2\n", "line 3", "expected 4 comma-separated columns"),
    ("p.csv", "t,id,x,y\n0,a,1,2\n1,a,2,y\n", "line 3", "expected a number in column y, found 'y'"),
    (
        "p.csv",
        "0,a,1,2\n0,a,2,2\n",
        "line 2",
        "duplicate sample: person 'a' at t = 0 s twice (first at line 1)",
    ),
    ("p.csv", "0,a,1,2\n2,a,2,2\n1,a,3,2\n", "line 3", "time goes backwards for person 'a'"),
    (
        "p.csv",
        "time,ped,x,y\n0,a,1,2\n",
        "line 1",
        "expected a header naming the columns t, id, x, y",
    ),
    ("p.csv", "0,,1,2\n", "line 1", "expected a person id"),
]


@pytest.mark.parametrize(("name", "text", "field", "message"), BAD_FILES)
def test_bad_files_through_the_cli(
    tmp_path: Path, name: str, text: str, field: str | None, message: str
) -> None:
    path = _write(tmp_path, name, text)
    result = CliRunner().invoke(cli, ["tracking", "evaluate", str(path)])
    assert result.exit_code == 2, result.output
    where = f"{path}: {field}: " if field else f"{path}: "
    assert f"error: {where}" in result.output
    assert message in result.output
    assert "Traceback" not in result.output


def test_a_bad_recording_named_by_a_scenario_exits_2(tmp_path: Path) -> None:
    _write(tmp_path, "bad.txt", "780 1 0 0\n790 1 1\n")
    scenario = _scenario(tmp_path, 'params = { file = "bad.txt" }')
    result = CliRunner().invoke(cli, ["validate", str(scenario)])
    assert result.exit_code == 2
    assert f"{tmp_path / 'bad.txt'}: line 2: expected 4 columns" in result.output


@pytest.mark.parametrize(
    ("entry", "field", "message"),
    [
        ("params = {}", "humans[0].params.file", "expected a string, found nothing"),
        ('params = { file = "missing.txt" }', "humans[0].params.file", "no such file"),
        ('params = { file = "eth.txt", fps = 0 }', "humans[0].params.fps", "a number > 0"),
        ('params = { file = "eth.txt", ids = [1, 99] }', "humans[0].params.ids[1]", "found '99'"),
        ('params = { file = "eth.txt", frame = 3 }', "humans[0].params.frame", "unknown key"),
        ('route = [[1.0, 1.0]]\nparams = { file = "eth.txt" }', "humans[0].route", "no route"),
    ],
)
def test_bad_recorded_entries(tmp_path: Path, entry: str, field: str, message: str) -> None:
    _write(tmp_path, "eth.txt", ETH_SMALL)
    scenario = _scenario(tmp_path, entry)
    result = CliRunner().invoke(cli, ["validate", str(scenario)])
    assert result.exit_code == 2, result.output
    assert f"{scenario}: {field}: " in result.output
    assert message in result.output


# -- scenarios: one entry, many people ---------------------------------------------------


def _scenario(tmp_path: Path, entry: str, *, motion: str = "eth-ucy", extra: str = "") -> Path:
    map_src = (DATA / "plaza" / "map.geojson").read_text()
    _write(tmp_path, "map.geojson", map_src)
    text = f"""
world = "."
time_limit_s = 120.0

[[robots]]
id = "robot1"
start = "dock1"

[[tasks]]
id = "task1"
location = "task3"

{extra}

[[humans]]
id = "eth"
motion = "{motion}"
{entry}
"""
    return _write(tmp_path, "s.toml", text)


def test_one_entry_expands_to_every_recorded_person(tmp_path: Path) -> None:
    _write(tmp_path, "eth.txt", ETH_SMALL)
    scripted = '[[humans]]\nid = "walker"\nroute = [[0.0, 0.0], [2.0, 0.0]]\n'
    scenario = _scenario(
        tmp_path, 'params = { file = "eth.txt", translate = [1.0, 1.0] }', extra=scripted
    )
    ctx = build_context(*prepare(scenario))
    assert ctx.crowd.ids == ("walker", "eth/1", "eth/2")
    np.testing.assert_allclose(ctx.crowd.positions_at(np.array([0.4]))[0, 2], [6, 6])


def test_a_clash_between_a_scripted_and_a_recorded_id_exits_2(tmp_path: Path) -> None:
    _write(tmp_path, "eth.txt", ETH_SMALL)
    clash = '[[humans]]\nid = "eth/2"\nroute = [[0.0, 0.0], [2.0, 0.0]]\n'
    scenario = _scenario(tmp_path, 'params = { file = "eth.txt" }')
    scenario.write_text(scenario.read_text() + "\n" + clash)
    result = CliRunner().invoke(cli, ["validate", str(scenario)])
    assert result.exit_code == 2
    assert "humans[1].id" in result.output and "'eth/2'" in result.output


def test_the_eth_plaza_runs_with_every_task_done() -> None:
    outcome = run_scenario(PLAZA, seed=1)
    record = outcome.record
    assert record["finished"] is True
    assert all(t["done"] for t in record["tasks"])
    people = {h for e in outcome.trace if e["kind"] == "poses" for h in e["humans"]}
    assert len(people) > 20 and all(p.startswith("eth/") for p in people)


def test_the_csv_model_plays_an_exported_recording(tmp_path: Path) -> None:
    export_csv(read_eth_ucy(_write(tmp_path, "eth.txt", ETH_SMALL)), tmp_path / "eth.csv")
    scenario = _scenario(
        tmp_path, 'params = { file = "eth.csv", time_offset_s = 1.0 }', motion="csv"
    )
    ctx = build_context(*prepare(scenario))
    assert ctx.crowd.ids == ("eth/1", "eth/2")
    np.testing.assert_allclose(ctx.crowd.positions_at(np.array([1.2]))[0, 0], [0.5, 0.25])


# -- ROS bags ------------------------------------------------------------------------------

PERSON_MSG = (
    "string name\ngeometry_msgs/Point position\ngeometry_msgs/Point velocity\n"
    "float64 reliability\nstring[] tagnames\nstring[] tags\n"
)
PEOPLE_MSG = "std_msgs/Header header\npeople_msgs/Person[] people\n"


def _typestore(ros1: bool = False) -> Any:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    store.register(
        {
            **get_types_from_msg(PERSON_MSG, "people_msgs/msg/Person"),
            **get_types_from_msg(PEOPLE_MSG, "people_msgs/msg/People"),
        }
    )
    return store


def _messages(store: Any, k: int) -> dict[str, Any]:
    """At t = 100 + k s: alice at (k, 0); a PoseArray of two; bob (People) at (1, k)."""
    t = store.types
    header_type = t["std_msgs/msg/Header"]
    seq = {"seq": k} if "seq" in header_type.__dataclass_fields__ else {}  # ROS 1 only
    header = header_type(
        stamp=t["builtin_interfaces/msg/Time"](sec=100 + k, nanosec=500_000_000),
        frame_id="map",
        **seq,
    )
    point, quat = t["geometry_msgs/msg/Point"], t["geometry_msgs/msg/Quaternion"]

    def pose(x: float, y: float) -> Any:
        return t["geometry_msgs/msg/Pose"](
            position=point(x=x, y=y, z=0.0), orientation=quat(x=0.0, y=0.0, z=0.0, w=1.0)
        )

    bob = t["people_msgs/msg/Person"](
        name="bob",
        position=point(x=1.0, y=float(k), z=0.0),
        velocity=point(x=0.0, y=0.0, z=0.0),
        reliability=1.0,
        tagnames=[],
        tags=[],
    )
    return {
        "/alice/pose": t["geometry_msgs/msg/PoseStamped"](header=header, pose=pose(float(k), 0.0)),
        "/crowd": t["geometry_msgs/msg/PoseArray"](
            header=header, poses=[pose(0.0, -k), pose(5.0, 5.0 + k)]
        ),
        "/people": t["people_msgs/msg/People"](header=header, people=[bob]),
        "/scan_count": t["std_msgs/msg/Int32"](data=k),
    }


TYPES = {
    "/alice/pose": "geometry_msgs/msg/PoseStamped",
    "/crowd": "geometry_msgs/msg/PoseArray",
    "/people": "people_msgs/msg/People",
    "/scan_count": "std_msgs/msg/Int32",
}


def _ros2_bag(path: Path) -> Path:
    from rosbags.rosbag2 import Writer

    store = _typestore()
    with Writer(path, version=9) as writer:
        conns = {
            topic: writer.add_connection(topic, kind, typestore=store)
            for topic, kind in TYPES.items()
        }
        for k in range(3):
            for topic, msg in _messages(store, k).items():
                writer.write(
                    conns[topic], (100 + k) * 10**9, store.serialize_cdr(msg, TYPES[topic])
                )
    return path


def test_rosbag2_pose_stamped_pose_array_and_people(tmp_path: Path) -> None:
    bag = _ros2_bag(tmp_path / "walk")
    tracks = _by_id(read_rosbag(bag, ["/alice/pose", "/crowd", "/people"]))
    assert sorted(tracks) == ["alice/pose", "crowd/0", "crowd/1", "people/bob"]
    np.testing.assert_allclose(tracks["alice/pose"].t, [0.0, 1.0, 2.0])
    np.testing.assert_allclose(tracks["alice/pose"].xy, [[0, 0], [1, 0], [2, 0]])
    np.testing.assert_allclose(tracks["crowd/1"].xy, [[5, 5], [5, 6], [5, 7]])
    np.testing.assert_allclose(tracks["people/bob"].xy[:, 1], [0, 1, 2])
    assert tracks["people/bob"].t_exit == pytest.approx(2.0)


def test_rosbag1_pose_stamped(tmp_path: Path) -> None:
    from rosbags.rosbag1 import Writer

    store = _typestore(ros1=True)
    path = tmp_path / "walk.bag"
    with Writer(path) as writer:
        conn = writer.add_connection("/alice/pose", TYPES["/alice/pose"], typestore=store)
        for k in range(3):
            msg = _messages(store, k)["/alice/pose"]
            writer.write(conn, (100 + k) * 10**9, store.serialize_ros1(msg, TYPES["/alice/pose"]))
    (alice,) = read_rosbag(path, ["/alice/pose"])
    np.testing.assert_allclose(alice.xy[:, 0], [0, 1, 2])
    np.testing.assert_allclose(alice.t, [0, 1, 2])


def test_rosbag_in_a_scenario_and_its_mistakes(tmp_path: Path) -> None:
    _ros2_bag(tmp_path / "walk")
    ok = _scenario(
        tmp_path,
        'params = { file = "walk", topics = ["/people", "/crowd"], translate = [0.0, 3.0] }',
        motion="rosbag",
    )
    ctx = build_context(*prepare(ok))
    assert sorted(ctx.crowd.ids) == ["eth/crowd/0", "eth/crowd/1", "eth/people/bob"]
    bob = ctx.crowd.ids.index("eth/people/bob")
    np.testing.assert_allclose(ctx.crowd.positions_at(np.array([1.5]))[0, bob], [1.0, 4.5])
    bag = tmp_path / "walk"
    cases = [
        (
            'params = { file = "walk", topics = ["/peple"] }',
            f"{bag}: unknown topic '/peple'; did you mean '/people'?",
        ),
        (
            'params = { file = "walk", topics = ["/scan_count"] }',
            f"{bag}: topic /scan_count: expected a topic of type",
        ),
        ('params = { file = "walk" }', "humans[0].params.topics: expected at least one topic"),
    ]
    for entry, message in cases:
        scenario = _scenario(tmp_path, entry, motion="rosbag")
        result = CliRunner().invoke(cli, ["validate", str(scenario)])
        assert result.exit_code == 2, result.output
        assert message in result.output


def test_a_model_returning_strangers_is_a_plugin_error(tmp_path: Path) -> None:
    from desmrta import hookimpl
    from desmrta.errors import PluginError
    from desmrta.plugins import build_registries

    class Strangers:
        Params = None

        def trajectories(self, humans: Any, ctx: Any) -> list[Trajectory]:
            return [Trajectory("someone-else", np.zeros(1), np.zeros((1, 2)))]

    class Plugin:
        @hookimpl
        def desmrta_register_human_motion(self, registry: Any) -> None:
            registry.register("strangers", Strangers())

    regs = build_registries(extra=[("strangers", Plugin())])
    scenario = _scenario(tmp_path, "", motion="strangers")
    with pytest.raises(PluginError, match="'someone-else'"):
        build_context(*prepare(scenario, registries=regs))
