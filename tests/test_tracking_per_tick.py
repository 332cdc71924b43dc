"""``tracking.fuse_shared = "per_tick"``: a tick's shared detections in one batched update."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from desmrta.api import run_scenario
from desmrta.people.tracking import Tracker
from desmrta.spec.model import TrackingSpec

OK = Path(__file__).resolve().parent / "data" / "tiny" / "ok.toml"


def _messages(seed: int) -> list[tuple[float, dict[str, object]]]:
    """20 ticks of 5 teammates' messages, people seen by several of them."""
    rng = np.random.default_rng(seed)
    out: list[tuple[float, dict[str, object]]] = []
    people = [f"h{i}" for i in range(8)]
    for k in range(20):
        t = 0.1 * k
        for _sender in range(5):
            seen = sorted(rng.choice(people, size=int(rng.integers(1, 6)), replace=False))
            xy = (rng.normal(0.0, 3.0, (len(seen), 2))).tolist()
            out.append((t, {"t_obs": t, "ids": seen, "xy": xy}))
    return out


def test_a_tick_of_messages_gives_the_message_by_message_tracks() -> None:
    """The same measurements per person, in the same order: the tracks equal the ones of
    fusing each message as it arrives (to rounding: a batch predicts tracks of unequal
    time steps together)."""
    spec = TrackingSpec()
    one, batched = Tracker(spec), Tracker(spec)
    calls = {"n": 0}
    update = batched.update

    def counting(*args: object, **kwargs: object) -> None:
        calls["n"] += 1
        update(*args, **kwargs)  # type: ignore[arg-type]

    batched.update = counting  # type: ignore[method-assign]
    msgs = _messages(3)
    for k in range(20):
        tick = [m for t, m in msgs if abs(t - 0.1 * k) < 1e-9]
        own = {"t_obs": 0.1 * k + 0.1, "ids": ["h0", "h1"], "xy": [[0.0, 0.1 * k], [1.0, 0.0]]}
        for m in tick:
            one.update_shared(m, 0.1 * k)
            batched.receive_shared(m)
        batched.fuse_received()
        for tr in (one, batched):
            tr.update(own["t_obs"], own["ids"], np.array(own["xy"]))  # type: ignore[arg-type]
    assert one.ids == batched.ids
    np.testing.assert_allclose(batched.x, one.x, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(batched.p, one.p, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(batched.t, one.t)
    # five messages a tick, a person in up to five of them: at most five rounds a tick
    assert calls["n"] <= 20 * (5 + 1) and calls["n"] < len(msgs) + 20


def test_late_received_detections_are_still_refiltered() -> None:
    tr = Tracker(TrackingSpec())
    tr.update(1.0, ["a"], np.array([[0.0, 0.0]]))
    tr.update(1.2, ["a"], np.array([[0.2, 0.0]]))
    tr.receive_shared({"t_obs": 1.1, "ids": ["a"], "xy": [[0.1, 0.0]]})
    tr.fuse_received()
    assert tr.late_measurements == 1
    assert tr.t[0] == 1.2


def test_a_run_fusing_per_tick_finishes_like_one_fusing_on_arrival() -> None:
    """The tiny two-robot scenario under both rules: every task done either way."""
    for rule in ("on_arrival", "per_tick"):
        o = run_scenario(OK, seed=1, overrides=[f'tracking.fuse_shared="{rule}"'])
        assert all(t["done"] for t in o.record["tasks"]), rule
