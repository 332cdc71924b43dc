"""desmrta.api.Session: a scenario parsed once serves every seed, and a changed file is re-read."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from desmrta.api import Session, run_scenario
from desmrta.errors import UserError
from desmrta.testing import tiny_scenario


@pytest.fixture
def tiny(tmp_path: Path) -> Path:
    return tiny_scenario(tmp_path)


def test_one_parse_serves_every_seed_with_the_same_results(tiny: Path) -> None:
    session = Session(cache_dir=None)
    records = []
    for seed in (3, 4, 3):
        scenario = session.scenario(tiny, seed=seed, overrides=["time_limit_s=60"])
        assert scenario.spec.seed == seed
        records.append(session.run(scenario).record)
    assert session.parsed == 1
    assert records[0] == records[2]
    assert records[0]["seed"] == 3 and records[1]["seed"] == 4
    # what a fresh load of each seed gives (the worker's results before parse-once)
    fresh = run_scenario(tiny, seed=4, overrides=["time_limit_s=60"]).record
    assert records[1] == fresh


def test_a_changed_file_or_other_choices_are_parsed_again(tiny: Path) -> None:
    session = Session(cache_dir=None)
    first = session.scenario(tiny, seed=1)
    assert session.scenario(tiny, seed=2).spec.time_limit_s == first.spec.time_limit_s
    assert session.parsed == 1
    session.scenario(tiny, seed=1, overrides=["time_limit_s=50"])
    assert session.parsed == 2
    # a seed override is dropped when the run's seed is given: the same parse serves it
    session.scenario(tiny, seed=1, overrides=["seed=9"])
    assert session.parsed == 2
    text = tiny.read_text(encoding="utf-8")
    stat = tiny.stat()
    assert "time_limit_s = 120" in text
    tiny.write_text(text.replace("time_limit_s = 120", "time_limit_s = 77"), encoding="utf-8")
    os.utime(tiny, ns=(stat.st_atime_ns, stat.st_mtime_ns))  # same mtime: the content decides
    assert session.scenario(tiny, seed=1).spec.time_limit_s == 77.0
    assert session.parsed == 3


def test_a_changed_world_file_is_read_again(tiny: Path) -> None:
    session = Session(cache_dir=None)
    session.scenario(tiny, seed=1)
    world = tiny.parent / "map.geojson"
    world.write_text(world.read_text(encoding="utf-8") + "\n", encoding="utf-8")
    session.scenario(tiny, seed=1)
    assert session.parsed == 2


def test_a_bad_file_fails_every_time_and_is_not_kept(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("world = 3\n", encoding="utf-8")
    session = Session(cache_dir=None)
    for _ in range(2):
        with pytest.raises(UserError, match=r"bad\.toml"):
            session.scenario(bad, seed=1)
    assert session.parsed == 2


def test_a_bad_seed_is_refused(tiny: Path) -> None:
    session = Session(cache_dir=None)
    with pytest.raises(UserError, match="seed"):
        session.scenario(tiny, seed=-1)


def test_the_session_keeps_distance_fields_in_its_cache_folder(tiny: Path, tmp_path: Path) -> None:
    store = tmp_path / "store"
    session = Session(cache_dir=store)
    session.context(session.scenario(tiny, seed=0))
    assert list((store / "fields").glob("*.npy"))
    assert session.fields.misses > 0
