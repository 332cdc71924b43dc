"""Human motion models ``csv``, ``eth-ucy`` and ``rosbag``: people played back from recordings.

One ``[[humans]]`` entry stands for *everyone* in its recording (after its window and id
selection): each recorded person becomes a trajectory with id ``ENTRY/RECORDED_ID``
(``eth/17``), present from their first sample to their last and linear in between. The
entry's ``params`` table says which file and how to place it in the world::

    [[humans]]
    id = "eth"
    motion = "eth-ucy"
    params = { file = "eth.txt", fps = 25.0, rotate_deg = 0, translate = [2.0, 1.0],
               time_offset_s = 0.0, window_s = [0.0, 60.0], ids = [1, 2, 5] }

Relative paths are relative to the scenario file. A file is parsed once per process (per
path, modification time and size), so a study's runs share it.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal

from desmrta import (
    HumanContext,
    HumanMotionModel,
    Registry,
    ResolvedHuman,
    SpecError,
    Trajectory,
    hookimpl,
    parse,
    spec_field,
)
from desmrta.people import (
    Placement,
    normalise_id,
    place,
    read_csv,
    read_eth_ucy,
    read_rosbag,
)


@dataclass(frozen=True)
class RecordingOptions:
    """The ``params`` table of a recorded entry (every format)."""

    file: str = spec_field(min_len=1, doc="the recording, relative to the scenario file")
    rotate_deg: float = spec_field(0.0, doc="rotation about the recording's origin (deg, CCW)")
    translate: tuple[float, float] = spec_field(
        (0.0, 0.0), doc="[x, y] added after the rotation (m)"
    )
    time_offset_s: float = spec_field(0.0, doc="added to recording time: t_world = t + offset")
    window_s: tuple[float, float] | None = spec_field(
        None, doc="[low, high]: keep samples with low ≤ t ≤ high (recording time, s)"
    )
    ids: tuple[str | int | float, ...] | None = spec_field(
        None, doc="keep only these recorded people (ids as in the file)"
    )


@dataclass(frozen=True)
class EthUcyOptions(RecordingOptions):
    fps: float = spec_field(
        25.0, gt=0.0, doc="frame ids per second (sgan files: 25, a sample every 10 frames)"
    )


@dataclass(frozen=True)
class RosbagOptions(RecordingOptions):
    topics: tuple[str, ...] = spec_field(
        (), doc="topics to read: PoseStamped per person, PoseArray, People"
    )
    stamp: Literal["header", "bag"] = spec_field(
        "header", doc="sample time: the header stamp, or when the bag recorded the message"
    )


class _Recorded:
    """Shared expansion of entries into recorded people; subclasses read one format."""

    Params = None
    Options: type[RecordingOptions] = RecordingOptions
    name = ""

    def read(self, path: Path, opts: Any) -> list[Trajectory]:
        raise NotImplementedError

    def check(self, opts: Any, file: Path, field: str) -> None:
        """Refuse options the table's types cannot express (called before reading)."""

    def trajectories(self, humans: Sequence[ResolvedHuman], ctx: HumanContext) -> list[Trajectory]:
        out: list[Trajectory] = []
        for h in humans:
            field = f"{h.field_path}.params"
            if h.spec.route:
                raise SpecError(
                    file=ctx.scenario_file,
                    field=f"{h.field_path}.route",
                    expected=f"no route with motion {self.name!r} (the recording says where "
                    "people walk)",
                    found=list(h.spec.route),
                )
            opts = parse(self.Options, dict(h.spec.params), file=ctx.scenario_file, path=field)
            self.check(opts, ctx.scenario_file, field)
            path = Path(opts.file)
            if not path.is_absolute():
                path = ctx.scenario_dir / path
            if not path.exists():
                raise SpecError(
                    file=ctx.scenario_file,
                    field=f"{field}.file",
                    expected="a recording file",
                    found=opts.file,
                    hint=f"no such file: {path}",
                )
            placement = Placement(
                rotate_deg=opts.rotate_deg,
                translate=opts.translate,
                time_offset_s=opts.time_offset_s,
                window_s=opts.window_s,
                ids=None if opts.ids is None else tuple(normalise_id(i) for i in opts.ids),
            )
            people = place(self.read(path, opts), placement, file=ctx.scenario_file, field=field)
            out.extend(replace(p, id=f"{h.spec.id}/{p.id}") for p in people)
        return out


def _stat_key(path: Path) -> tuple[str, int, int]:
    st = path.stat()
    return str(path.resolve()), st.st_mtime_ns, st.st_size


@functools.lru_cache(maxsize=32)
def _cached_csv(key: tuple[str, int, int]) -> list[Trajectory]:
    return read_csv(key[0])


@functools.lru_cache(maxsize=32)
def _cached_eth_ucy(key: tuple[str, int, int], fps: float) -> list[Trajectory]:
    return read_eth_ucy(key[0], fps=fps)


@functools.lru_cache(maxsize=8)
def _cached_rosbag(
    key: tuple[str, int, int], topics: tuple[str, ...], stamp: Literal["header", "bag"]
) -> list[Trajectory]:
    return read_rosbag(key[0], topics, stamp=stamp)


class CsvHumans(_Recorded):
    """Samples ``t, id, x, y`` from a CSV file (header optional)."""

    name = "csv"

    def read(self, path: Path, opts: Any) -> list[Trajectory]:
        return _cached_csv(_stat_key(path))


class EthUcyHumans(_Recorded):
    """The ETH/UCY text format ``frame ped_id x y``."""

    Options = EthUcyOptions
    name = "eth-ucy"

    def read(self, path: Path, opts: Any) -> list[Trajectory]:
        return _cached_eth_ucy(_stat_key(path), opts.fps)


class RosbagHumans(_Recorded):
    """People or pose topics of a ROS 1 or ROS 2 bag (``rosbags``; no ROS needed)."""

    Options = RosbagOptions
    name = "rosbag"

    def check(self, opts: Any, file: Path, field: str) -> None:
        if not opts.topics:
            raise SpecError(
                file=file, field=f"{field}.topics", expected="at least one topic", found=[]
            )

    def read(self, path: Path, opts: Any) -> list[Trajectory]:
        # a ROS 2 bag is a folder: its metadata file changes when the bag does
        probe = path / "metadata.yaml" if path.is_dir() else path
        key = _stat_key(probe if probe.exists() else path)
        return _cached_rosbag((str(path.resolve()), key[1], key[2]), opts.topics, opts.stamp)


@hookimpl
def desmrta_register_human_motion(registry: Registry[HumanMotionModel]) -> None:
    registry.register("csv", CsvHumans(), description="recorded people from a CSV of t, id, x, y")
    registry.register(
        "eth-ucy",
        EthUcyHumans(),
        description="recorded pedestrians from an ETH/UCY frame/ped_id/x/y file",
    )
    registry.register(
        "rosbag",
        RosbagHumans(),
        description="recorded people from ROS bag pose, PoseArray or People topics",
    )
