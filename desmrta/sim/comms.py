"""The message bus: robot-to-robot messages with latency, loss, reordering and partitions."""

from __future__ import annotations

from collections.abc import Callable, Generator, Mapping
from typing import Any

import numpy as np
import simpy

from desmrta.interfaces import Message
from desmrta.spec.model import CommsSpec, FaultsSpec, LatencySpec

Deliver = Callable[[Message], None]


class MessageBus:
    """Delivers messages after a drawn latency, or drops them, each in its own process.

    A message is dropped when the draw says so (``comms.loss_probability``), when sender and
    recipient are on different sides of an active partition, or when either is dead.
    """

    def __init__(
        self,
        env: simpy.Environment,
        spec: CommsSpec,
        rng: np.random.Generator,
        faults: FaultsSpec | None = None,
    ):
        self.env = env
        self.spec = spec
        self.rng = rng
        self.faults = faults or FaultsSpec()
        self._inboxes: dict[str, Deliver] = {}
        self._last_arrival: dict[tuple[str, str], float] = {}
        self.dead: set[str] = set()
        # nothing to draw for a copy: no loss, no partition, the fixed latency
        self._certain = (
            self.spec.loss_probability <= 0
            and not self.faults.partitions
            and self.faults.latency is None
        )
        self.sent = 0
        self.lost = 0
        self.partitioned = 0
        self.by_kind: dict[str, int] = {}

    def attach(self, robot_id: str, deliver: Deliver) -> None:
        """Route messages for ``robot_id`` to ``deliver``."""
        self._inboxes[robot_id] = deliver

    def members(self) -> list[str]:
        return list(self._inboxes)

    def send(self, src: str, dst: str, kind: str, payload: Mapping[str, Any]) -> None:
        """Send one message; it arrives after the latency unless it is lost."""
        if dst not in self._inboxes:
            raise KeyError(f"no robot {dst!r} on the bus")
        if src in self.dead:
            return  # a dead robot says nothing (its processes are stopping)
        fate = self._fate(src, dst, kind, payload)
        if fate is not None:
            self.env.process(_delivery(self.env, fate[0], self, [fate[1]]))

    def _fate(
        self, src: str, dst: str, kind: str, payload: Mapping[str, Any]
    ) -> tuple[float, Message] | None:
        """Count a message and draw what happens to it: its latency, or ``None`` if lost."""
        msg = Message(kind, src, dst, self.env.now, payload)
        self._count(kind, 1)
        if self.spec.loss_probability > 0 and self.rng.random() < self.spec.loss_probability:
            self.lost += 1
            return None
        if self._split(src, dst):
            self.lost += 1
            self.partitioned += 1
            return None
        latency = self._latency()
        lat = self.faults.latency
        if lat is not None and not lat.reorder:
            link = (src, dst)
            arrival = max(self.env.now + latency, self._last_arrival.get(link, 0.0))
            self._last_arrival[link] = arrival
            latency = arrival - self.env.now
        return latency, msg

    def _count(self, kind: str, n: int) -> None:
        self.sent += n
        self.by_kind[kind] = self.by_kind.get(kind, 0) + n

    def broadcast(self, src: str, kind: str, payload: Mapping[str, Any]) -> None:
        """Send to every other robot (each copy is delayed or lost independently).

        The copies that arrive at the same time (all of them, under a fixed latency) are
        one event that delivers them in the robots' order: a fleet's R − 1 messages a tick
        cost one process, not R − 1. Each copy's fate is drawn as a send's would be, in
        the same order, so the deliveries are the ones R − 1 sends make.
        """
        if src in self.dead:
            return
        if self._certain:
            # every copy arrives after the fixed latency, and _fate would draw nothing:
            # the same messages and counts without a call per copy
            now = self.env.now
            msgs = [Message(kind, src, dst, now, payload) for dst in self._inboxes if dst != src]
            if msgs:
                self._count(kind, len(msgs))
                self.env.process(_delivery(self.env, self.spec.latency_s, self, msgs))
            return
        groups: dict[float, list[Message]] = {}
        for dst in self._inboxes:
            if dst != src:
                fate = self._fate(src, dst, kind, payload)
                if fate is not None:
                    groups.setdefault(fate[0], []).append(fate[1])
        for latency, msgs in groups.items():
            self.env.process(_delivery(self.env, latency, self, msgs))

    def _deliver(self, msg: Message) -> None:
        if msg.dst in self.dead:
            return
        self._inboxes[msg.dst](msg)

    def _latency(self) -> float:
        lat: LatencySpec | None = self.faults.latency
        if lat is None:
            return self.spec.latency_s
        if lat.kind == "fixed":
            base = lat.value
        elif lat.kind == "uniform":
            base = float(self.rng.uniform(lat.low, lat.high))
        else:
            base = float(self.rng.exponential(lat.mean)) if lat.mean > 0 else 0.0
        if lat.jitter_s > 0:
            base += float(self.rng.uniform(0.0, lat.jitter_s))
        return base

    def _split(self, a: str, b: str) -> bool:
        now = self.env.now
        for part in self.faults.partitions:
            if part.from_s <= now < part.to_s:
                side_a = next((i for i, g in enumerate(part.groups) if a in g), None)
                side_b = next((i for i, g in enumerate(part.groups) if b in g), None)
                if side_a is not None and side_b is not None and side_a != side_b:
                    return True
        return False


def _delivery(
    env: simpy.Environment, latency_s: float, bus: MessageBus, msgs: list[Message]
) -> Generator[simpy.Event, None, None]:
    yield env.timeout(latency_s)
    for msg in msgs:
        bus._deliver(msg)
