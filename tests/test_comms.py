"""The message bus: a broadcast's copies that arrive together are one event."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import simpy

from desmrta.sim.comms import MessageBus
from desmrta.spec.model import CommsSpec, FaultsSpec, LatencySpec


def _bus(faults: FaultsSpec | None = None, loss: float = 0.0) -> tuple[Any, MessageBus, list]:
    env = simpy.Environment()
    bus = MessageBus(env, CommsSpec(loss_probability=loss), np.random.default_rng(5), faults)
    got: list[tuple[float, str, str, int]] = []
    for r in ("r1", "r2", "r3", "r4"):
        bus.attach(r, lambda m, r=r: got.append((env.now, m.src, r, m.payload["k"])))
    return env, bus, got


def _per_copy(bus: MessageBus, src: str, kind: str, payload: dict[str, Any]) -> None:
    for dst in bus.members():
        if dst != src:
            bus.send(src, dst, kind, payload)


@pytest.mark.parametrize(
    "faults, loss",
    [
        (None, 0.0),
        (None, 0.4),
        (FaultsSpec(latency=LatencySpec(kind="uniform", low=0.01, high=0.2)), 0.0),
    ],
    ids=["fixed", "lossy", "uniform-latency"],
)
def test_a_broadcast_delivers_what_one_send_per_teammate_delivers(
    faults: FaultsSpec | None, loss: float
) -> None:
    """Same deliveries at the same times in the same order, and the same counts."""
    runs = []
    for how in ("grouped", "per-copy"):
        env, bus, got = _bus(faults, loss)

        def talk(env: Any = env, bus: MessageBus = bus, how: str = how) -> Any:
            for k in range(20):
                for src in ("r1", "r3"):
                    if how == "grouped":
                        bus.broadcast(src, "detections", {"k": k})
                    else:
                        _per_copy(bus, src, "detections", {"k": k})
                yield env.timeout(0.1)

        env.process(talk())
        env.run(until=5.0)
        runs.append((got, bus.sent, bus.lost, dict(bus.by_kind)))
    assert runs[0] == runs[1]
    assert runs[0][0], "something was delivered"


def _events(how: str) -> tuple[int, list]:
    env, bus, got = _bus()
    steps = 0
    if how == "grouped":
        bus.broadcast("r1", "plan", {"k": 0})
    else:
        _per_copy(bus, "r1", "plan", {"k": 0})
    while env.peek() != float("inf"):
        env.step()
        steps += 1
    return steps, got


def test_under_a_fixed_latency_a_broadcast_is_one_process() -> None:
    """Three teammates: one process (start, timeout, end), not three."""
    grouped, got = _events("grouped")
    per_copy, got_copy = _events("per-copy")
    assert (grouped, per_copy) == (3, 9)
    assert got == got_copy and [g[2] for g in got] == ["r2", "r3", "r4"]
