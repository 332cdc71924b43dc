"""People recorded in a ROS bag (ROS 1 ``.bag`` or a ROS 2 folder), read with ``rosbags``.

No ROS installation is needed: ``rosbags`` reads both bag formats in pure Python and takes
the message definitions from the bag itself. Each requested topic is read by its type:

- ``geometry_msgs/msg/PoseStamped``, ``PoseWithCovarianceStamped`` or ``PointStamped``:
  one person per topic, id = the topic name without its leading ``/``;
- ``geometry_msgs/msg/PoseArray``: one person per array index, id = ``TOPIC/INDEX``;
- ``people_msgs/msg/People``: one person per ``name``, id = ``TOPIC/NAME`` (the index when
  the name is empty).

A sample's time is its header stamp (``stamp = "header"``) or the time the bag recorded
the message (``"bag"``); t = 0 is the earliest such time among the requested topics.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

from desmrta.errors import UnknownNameError, UserError
from desmrta.interfaces import Trajectory
from desmrta.people.recorded.table import SampleTable

SINGLE = {
    "geometry_msgs/msg/PoseStamped": lambda m: m.pose.position,
    "geometry_msgs/msg/PoseWithCovarianceStamped": lambda m: m.pose.pose.position,
    "geometry_msgs/msg/PointStamped": lambda m: m.point,
}
ARRAYS = ("geometry_msgs/msg/PoseArray", "people_msgs/msg/People")


def read_rosbag(
    path: str | Path, topics: Sequence[str], *, stamp: Literal["header", "bag"] = "header"
) -> list[Trajectory]:
    """Read the people on ``topics`` of the bag at ``path``.

    Raises:
        UserError: ``rosbags`` is not installed, the bag cannot be read, a topic is not in
            it or has a type that holds no positions, a stamp is zero with
            ``stamp = "header"``, or a person's times go backwards or repeat.
    """
    path = Path(path)
    try:
        from rosbags.highlevel import AnyReader, AnyReaderError
    except ImportError:
        raise UserError(
            "reading ROS bags needs the rosbags package: pip install 'desmrta[recorded]'",
            file=path,
        ) from None
    if not path.exists():
        raise UserError("bag not found", file=path)
    table = SampleTable(path)
    try:
        with AnyReader([path]) as reader:
            available = {c.topic: c.msgtype for c in reader.connections}
            for topic in topics:
                if topic not in available:
                    raise UnknownNameError("topic", topic, available, file=path)
                kind = available[topic]
                if kind not in SINGLE and kind not in ARRAYS:
                    raise UserError(
                        f"expected a topic of type {', '.join([*SINGLE, *ARRAYS])}, found {kind}",
                        file=path,
                        field=f"topic {topic}",
                    )
            wanted = [c for c in reader.connections if c.topic in set(topics)]
            counts: dict[str, int] = {}
            for conn, bag_ns, raw in reader.messages(connections=wanted):
                counts[conn.topic] = n = counts.get(conn.topic, 0) + 1
                msg = reader.deserialize(raw, conn.msgtype)
                where = f"topic {conn.topic}, message {n}"
                _add(table, conn.topic, conn.msgtype, msg, bag_ns, stamp, where, path)
    except AnyReaderError as exc:
        raise UserError(f"cannot read the bag: {exc}", file=path) from None
    except UserError:
        raise
    except Exception as exc:  # rosbags' storage back-ends raise their own errors
        if type(exc).__module__.startswith("rosbags"):
            raise UserError(f"cannot read the bag: {exc}", file=path) from None
        raise
    if not len(table):
        raise UserError(f"no messages on {', '.join(topics)}", file=path)
    return table.tracks(origin=table.first_time(), scale=1e-9)


def _add(
    table: SampleTable,
    topic: str,
    kind: str,
    msg: Any,
    bag_ns: int,
    stamp: str,
    where: str,
    path: Path,
) -> None:
    if stamp == "header":
        t_ns = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        if t_ns == 0:
            raise UserError(
                'expected a header stamp, found 0 (use stamp = "bag" for unstamped messages)',
                file=path,
                field=where,
            )
    else:
        t_ns = int(bag_ns)
    when = f"t = {t_ns * 1e-9:.9f} s"
    name = topic.lstrip("/")
    if kind in SINGLE:
        p = SINGLE[kind](msg)
        table.add(t_ns, name, float(p.x), float(p.y), where=where, when=when)
    elif kind == "geometry_msgs/msg/PoseArray":
        for k, pose in enumerate(msg.poses):
            p = pose.position
            table.add(t_ns, f"{name}/{k}", float(p.x), float(p.y), where=where, when=when)
    else:
        for k, person in enumerate(msg.people):
            pid = f"{name}/{person.name or k}"
            p = person.position
            table.add(t_ns, pid, float(p.x), float(p.y), where=where, when=when)
