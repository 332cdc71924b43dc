"""desmrta.spec.overrides: ``--set`` key paths, TOML values, bare words and malformed ones."""

from __future__ import annotations

from typing import Any

import pytest

from desmrta.errors import UserError
from desmrta.spec.overrides import apply_overrides, override_key, parse_override

FILE = "scenario.toml"


@pytest.mark.parametrize(
    ("text", "path", "value"),
    [
        ("comms.loss_probability=0.2", ["comms", "loss_probability"], 0.2),
        ("seed=3", ["seed"], 3),
        ("time_limit_s = 1e3", ["time_limit_s"], 1000.0),
        ("comms.share_detections=false", ["comms", "share_detections"], False),
        ('name="R-I bis"', ["name"], "R-I bis"),
        ("name='single'", ["name"], "single"),
        ("robots[1].speed_mps=0.7", ["robots", 1, "speed_mps"], 0.7),
        ("robots[0].start=[1.5, 2]", ["robots", 0, "start"], [1.5, 2]),
        ("humans[0].route[2]=[1, 1]", ["humans", 0, "route", 2], [1, 1]),
        ("grid[1][0]=5", ["grid", 1, 0], 5),
        (
            "humans[0].start_delay_s={kind='uniform', low=0, high=3}",
            ["humans", 0, "start_delay_s"],
            {"kind": "uniform", "low": 0, "high": 3},
        ),
        ("params.my-plugin.k=1", ["params", "my-plugin", "k"], 1),
        ("x='a=b'", ["x"], "a=b"),
    ],
)
def test_toml_values_and_key_paths(text: str, path: list[str | int], value: Any) -> None:
    assert parse_override(text) == (path, value)


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("strategy=arbr", "arbr"),
        ("perception=conic", "conic"),
        ("world=../arena-r2", "../arena-r2"),
        ("world=./arena", "./arena"),
        ("world=/data/worlds/ipol", "/data/worlds/ipol"),
        ("tasks[0].location=task_far", "task_far"),
        ("name=R-II", "R-II"),
    ],
)
def test_bare_words_are_strings(text: str, value: str) -> None:
    assert parse_override(text)[1] == value


@pytest.mark.parametrize(
    ("text", "field", "message"),
    [
        ("comms.loss_probability", "--set", "expected KEY=VALUE"),
        ("=3", "--set", "expected KEY=VALUE with a dotted key"),
        ("comms..loss=1", "--set", "expected a dotted key of names and [index]es"),
        ("robots[x].speed_mps=1", "--set", "expected a dotted key"),
        ("robots[-1].speed_mps=1", "--set", "expected a dotted key"),
        ("robots[1]x=1", "--set", "expected a dotted key"),
        ("1abc=1", "--set", "expected a dotted key"),
        ("comms.loss_probability=", "--set comms.loss_probability", "expected a TOML value"),
        ("comms.loss_probability=[1,", "--set comms.loss_probability", "found '[1,'"),
        ("name=two words", "--set name", "expected a TOML value"),
        ("x={a=1", "--set x", "expected a TOML value"),
        ("x=1abc", "--set x", "expected a TOML value"),
        ("x=.5", "--set x", "expected a TOML value"),
    ],
)
def test_malformed_overrides(text: str, field: str, message: str) -> None:
    with pytest.raises(UserError) as info:
        parse_override(text, file=FILE)
    err = info.value
    assert err.exit_code == 2
    assert err.file == FILE
    assert err.field == field
    assert message in err.detail
    assert str(err).startswith(f"{FILE}: {field}: ")


def test_apply_sets_nested_values_and_copies() -> None:
    data: dict[str, Any] = {
        "comms": {"latency_s": 0.05},
        "robots": [{"id": "r1", "speed_mps": 0.5}, {"id": "r2"}],
    }
    out = apply_overrides(
        data,
        [
            "comms.loss_probability=0.2",
            "robots[1].speed_mps=0.7",
            "robots[1].id='last'",
            "rates.planning_hz=4",
            "params.greedy.rebroadcast=false",
        ],
    )
    assert out["comms"] == {"latency_s": 0.05, "loss_probability": 0.2}
    assert out["robots"][1] == {"id": "last", "speed_mps": 0.7}
    assert out["rates"] == {"planning_hz": 4}
    assert out["params"] == {"greedy": {"rebroadcast": False}}
    # the input is untouched
    assert data == {
        "comms": {"latency_s": 0.05},
        "robots": [{"id": "r1", "speed_mps": 0.5}, {"id": "r2"}],
    }


def test_later_overrides_win() -> None:
    out = apply_overrides({}, ["seed=1", "seed=2"])
    assert out == {"seed": 2}


def test_a_whole_table_can_be_replaced() -> None:
    out = apply_overrides({"comms": {"latency_s": 1.0}}, ["comms={loss_probability=0.5}"])
    assert out == {"comms": {"loss_probability": 0.5}}


@pytest.mark.parametrize(
    ("text", "field", "message"),
    [
        ("robots[5].speed_mps=1", "--set robots[5].speed_mps", "index of robots from 0 to 1"),
        ("robots[2]=1", "--set robots[2]", "found 2"),
        ("robots.speed_mps=1", "--set robots.speed_mps", "expected robots to be a table"),
        ("comms[0]=1", "--set comms[0]", "expected comms to be an array to index, found a table"),
        ("name.x=1", "--set name.x", "expected name to be a table, found 'n'"),
        ("rates[0]=1", "--set rates[0]", "index of rates (it has no items)"),
    ],
)
def test_paths_that_do_not_fit_the_data(text: str, field: str, message: str) -> None:
    data = {"name": "n", "comms": {}, "robots": [{"id": "a"}, {"id": "b"}]}
    with pytest.raises(UserError) as info:
        apply_overrides(data, [text], file=FILE)
    assert info.value.file == FILE
    assert info.value.field == field
    assert message in info.value.detail


def test_override_key_is_canonical() -> None:
    assert override_key("robots[01].speed_mps = 1") == "robots[1].speed_mps"
    assert override_key("comms.loss_probability=0.2") == "comms.loss_probability"
