"""People tracking: the batched constant-velocity Kalman filter against filterpy's."""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from desmrta.people.tracking import (
    FilterpyTracker,
    Tracker,
    make_tracker,
    process_noise,
    transition,
)
from desmrta.spec.model import TrackingSpec

SPEC = TrackingSpec(lost_timeout_s=3.0, noise_m=0.05, process_noise=0.5, initial_speed_std_mps=1.0)


def _close(actual: np.ndarray, desired: np.ndarray | list[np.ndarray]) -> None:
    np.testing.assert_allclose(actual, np.asarray(desired), rtol=1e-9, atol=1e-9)


def _f(dt: float) -> np.ndarray:
    return np.array(
        [[1.0, 0.0, dt, 0.0], [0.0, 1.0, 0.0, dt], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
    )


def _q(dt: float, q: float) -> np.ndarray:
    """White-acceleration noise per axis, placed for the state order [x, y, vx, vy]."""
    block = q * np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])
    out = np.zeros((4, 4))
    for axis in (0, 1):
        idx = np.ix_([axis, axis + 2], [axis, axis + 2])
        out[idx] = block
    return out


class _Reference:
    """One filterpy ``KalmanFilter`` per person, fed in time order."""

    def __init__(self, spec: TrackingSpec):
        self.spec = spec
        self.kf: dict[str, KalmanFilter] = {}
        self.t: dict[str, float] = {}

    def update(self, t: float, pid: str, z: np.ndarray) -> None:
        r = self.spec.noise_m**2
        kf = self.kf.get(pid)
        if kf is None:
            kf = KalmanFilter(dim_x=4, dim_z=2)
            kf.x = np.array([[z[0]], [z[1]], [0.0], [0.0]])
            v0 = self.spec.initial_speed_std_mps
            kf.P = np.diag([r, r, v0**2, v0**2])
            kf.H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
            kf.R = r * np.eye(2)
            self.kf[pid] = kf
        else:
            dt = t - self.t[pid]
            kf.predict(F=_f(dt), Q=_q(dt, self.spec.process_noise))
            kf.update(np.asarray(z, dtype=float))
        self.t[pid] = t

    def predicted(self, pid: str, t: float) -> tuple[np.ndarray, np.ndarray]:
        kf = copy.deepcopy(self.kf[pid])
        dt = t - self.t[pid]
        kf.predict(F=_f(dt), Q=_q(dt, self.spec.process_noise))
        return kf.x[:2, 0].copy(), kf.P[:2, :2].copy()


def _assert_matches(tracker: Tracker, ref: _Reference) -> None:
    assert sorted(tracker.ids) == sorted(ref.kf)
    for pid, kf in ref.kf.items():
        i = tracker.ids.index(pid)
        _close(tracker.x[i], kf.x[:, 0])
        _close(tracker.p[i], kf.P)
        assert tracker.t[i] == ref.t[pid]


def _walkers(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    return rng.uniform(-10.0, 10.0, (n, 2)), rng.uniform(-1.3, 1.3, (n, 2))


def test_transition_and_process_noise_matrices() -> None:
    dt = np.array([0.1, 2.0])
    np.testing.assert_array_equal(transition(dt), [_f(0.1), _f(2.0)])
    _close(process_noise(dt, 0.7), [_q(0.1, 0.7), _q(2.0, 0.7)])


def test_batched_filter_equals_filterpy(rng: np.random.Generator) -> None:
    n, steps = 6, 150
    ids = [f"h{i}" for i in range(n)]
    p0, v = _walkers(rng, n)
    tracker, ref = Tracker(SPEC), _Reference(SPEC)
    t = 0.0
    for _ in range(steps):
        t += float(rng.uniform(0.05, 0.3))  # irregular steps
        seen = rng.random(n) < 0.7  # and people missing from some of them
        if not seen.any():
            continue
        z = p0[seen] + v[seen] * t + rng.normal(0.0, SPEC.noise_m, (int(seen.sum()), 2))
        seen_ids = [pid for pid, s in zip(ids, seen, strict=True) if s]
        tracker.update(t, seen_ids, z)
        for pid, zi in zip(seen_ids, z, strict=True):
            ref.update(t, pid, zi)
        _assert_matches(tracker, ref)
    assert len(tracker) == n
    assert tracker.late_measurements == 0


def test_predict_equals_filterpy_predict(rng: np.random.Generator) -> None:
    p0, v = _walkers(rng, 3)
    tracker, ref = Tracker(SPEC), _Reference(SPEC)
    for k in range(30):
        t = 0.1 * k
        who = [0, 1, 2] if k < 20 else [0, 2]  # h1 is lost after 1.9 s
        z = p0[who] + v[who] * t + rng.normal(0.0, SPEC.noise_m, (len(who), 2))
        tracker.update(t, [f"h{i}" for i in who], z)
        for i, zi in zip(who, z, strict=True):
            ref.update(t, f"h{i}", zi)
    times = np.array([1.0, 2.9, 3.0, 3.4, 5.25, 9.0])
    mean, cov = tracker.predict(times)
    assert mean.shape == (3, len(times), 2) and cov.shape == (3, len(times), 2, 2)
    for i, pid in enumerate(tracker.ids):
        for j, t in enumerate(times):
            if t < ref.t[pid]:
                continue
            m_ref, c_ref = ref.predicted(pid, float(t))
            _close(mean[i, j], m_ref)
            _close(cov[i, j], c_ref)
    # a time before a track's state is the state itself, not a prediction backwards
    _close(mean[:, 0], tracker.x[:, :2])
    _close(cov[:, 0], tracker.p[:, :2, :2])
    # the lost h1 is predicted from its last state, and its uncertainty grows with time
    i = tracker.ids.index("h1")
    assert tracker.t[i] == pytest.approx(1.9)
    assert np.all(np.diff(np.trace(cov[i], axis1=-2, axis2=-1)) > 0)


def test_prediction_error_shrinks_with_observations(rng: np.random.Generator) -> None:
    # a walker at constant velocity, tracked with a small process noise to match
    p0, v = np.array([1.0, 2.0]), np.array([0.9, -0.4])
    tracker = Tracker(TrackingSpec(noise_m=0.05, process_noise=0.01))
    errors, spreads = [], []
    for k in range(60):
        t = 0.1 * k
        tracker.update(t, ["walker"], p0 + v * t + rng.normal(0.0, SPEC.noise_m, 2))
        if k in (1, 5, 59):
            horizon = t + 2.0
            mean, cov = tracker.predict(np.array([horizon]))
            errors.append(float(np.hypot(*(mean[0, 0] - (p0 + v * horizon)))))
            spreads.append(float(np.trace(cov[0, 0])))
    assert errors[2] < errors[0] / 3
    assert errors[2] < 0.2
    assert spreads[0] > spreads[1] > spreads[2]
    np.testing.assert_allclose(tracker.velocities()[0], v, atol=0.1)
    assert tracker.speeds()[0] == pytest.approx(np.hypot(*v), abs=0.1)


def test_a_lost_track_is_dropped_after_the_timeout(rng: np.random.Generator) -> None:
    tracker, ref = Tracker(SPEC), _Reference(SPEC)
    for k in range(40):
        t = 0.1 * k
        who = ["stays", "goes"] if t <= 1.0 else ["stays"]
        z = rng.uniform(-1.0, 1.0, (len(who), 2)) + np.array([0.1 * k, 0.0])
        tracker.update(t, who, z)
        for pid, zi in zip(who, z, strict=True):
            ref.update(t, pid, zi)
    tracker.pop_events()
    # last seen at 1.0 s: still predicted within the 3 s time-out
    assert tracker.prune(3.95) == []
    assert tracker.prune(4.0) == []
    assert len(tracker) == 2
    assert tracker.prune(4.05) == ["goes"]
    assert tracker.ids == ["stays"]
    assert tracker.pop_events() == [(4.05, "lost", "goes")]
    del ref.kf["goes"]
    _assert_matches(tracker, ref)
    # the surviving track goes on filtering exactly as before
    tracker.update(4.1, ["stays"], np.array([[4.0, 0.3]]))
    ref.update(4.1, "stays", np.array([4.0, 0.3]))
    _assert_matches(tracker, ref)
    # and a person seen again after being dropped starts a fresh track
    tracker.update(4.2, ["goes"], np.array([[1.0, 1.0]]))
    i = tracker.ids.index("goes")
    np.testing.assert_allclose(tracker.x[i], [1.0, 1.0, 0.0, 0.0])
    assert tracker.pop_events() == [(4.2, "seen", "goes")]


def _measurements(rng: np.random.Generator) -> list[tuple[float, str, np.ndarray]]:
    p0, v = _walkers(rng, 3)
    out = []
    for k in range(60):
        t = 0.1 * k
        for i in range(3):
            if rng.random() < 0.8:
                out.append((t, f"h{i}", p0[i] + v[i] * t + rng.normal(0.0, SPEC.noise_m, 2)))
    return out


def test_late_measurements_equal_timely_ones(rng: np.random.Generator) -> None:
    measurements = _measurements(rng)
    timely = Tracker(SPEC)
    for t, pid, z in measurements:
        timely.update(t, [pid], z[None])
    # delivered after a latency of up to 1 s (within the 3 s re-filtering window), in order
    # of arrival; the very first measurement of h0 arrives after later ones
    delays = rng.uniform(0.0, 1.0, len(measurements))
    first_h0 = next(j for j, m in enumerate(measurements) if m[1] == "h0")
    delays[first_h0] = 1.5
    order = np.argsort([m[0] + d for m, d in zip(measurements, delays, strict=True)], kind="stable")
    late = Tracker(SPEC)
    for j in order:
        t, pid, z = measurements[j]
        late.update(t, [pid], z[None])
    assert late.late_measurements > 10
    assert sorted(late.ids) == sorted(timely.ids)
    for pid in timely.ids:
        i, j = timely.ids.index(pid), late.ids.index(pid)
        _close(late.x[j], timely.x[i])
        _close(late.p[j], timely.p[i])
        assert late.t[j] == timely.t[i]


def test_late_measurements_in_a_batch_with_timely_ones(rng: np.random.Generator) -> None:
    # one shared message may carry people whose tracks are both older and newer than it
    timely, late = Tracker(SPEC), Tracker(SPEC)
    for tr in (timely, late):
        tr.update(0.0, ["a", "b"], np.array([[0.0, 0.0], [5.0, 5.0]]))
    timely.update(0.5, ["a", "b"], np.array([[0.5, 0.0], [5.0, 5.5]]))
    timely.update(0.7, ["a"], np.array([[0.7, 0.0]]))
    late.update(0.7, ["a"], np.array([[0.7, 0.0]]))
    late.update(0.5, ["a", "b"], np.array([[0.5, 0.0], [5.0, 5.5]]))  # late for a, not for b
    assert late.late_measurements == 1
    _close(late.x, timely.x)
    _close(late.p, timely.p)


def test_a_late_measurement_before_the_kept_history_refilters_from_the_checkpoint() -> None:
    # at 1 Hz, the 6 s update folds everything before 3 s into a checkpoint (the 2 s
    # posterior); a measurement of 2.5 s then arrives, older than the whole kept history
    z = {t: np.array([[0.8 * t, 0.1 * t * t]]) for t in (0.0, 1.0, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0)}
    timely, late = Tracker(SPEC), Tracker(SPEC)
    for t in sorted(z):
        timely.update(t, ["h"], z[t])
    for t in sorted(z):
        if t != 2.5:
            late.update(t, ["h"], z[t])
    late.update(2.5, ["h"], z[2.5])
    assert late.late_measurements == 1
    _close(late.x, timely.x)
    _close(late.p, timely.p)
    # and the track goes on from there as the timely one does
    for tr in (timely, late):
        tr.update(7.0, ["h"], np.array([[5.5, 4.0]]))
    _close(late.x, timely.x)


def test_late_measurements_after_the_window_slid_and_grew_refilter_as_timely_ones() -> None:
    """A window that slid for a minute (60 s at 10 Hz through 3 s) and a burst (40
    measurements in 0.4 s for one person): a late measurement lands where a timely one
    would have and gives the timely track, bit for bit."""
    times = [0.1 * k for k in range(600)] + [60.0 + 0.01 * k for k in range(1, 41)]
    times += [60.5, 61.0]
    late_t = 60.205
    z = {t: np.array([[0.5 * t, np.sin(t)], [3.0, 0.2 * t]]) for t in [*times, late_t]}
    timely, late = Tracker(SPEC), Tracker(SPEC)
    for t in sorted(z):
        who = ["a", "b"] if t < 60.0 or t > 60.4 else ["a"]
        timely.update(t, who, z[t][: len(who)])
        if t != late_t:
            late.update(t, who, z[t][: len(who)])
    late.update(late_t, ["a"], z[late_t][:1])
    assert late.late_measurements == 1
    np.testing.assert_array_equal(late.x, timely.x)
    np.testing.assert_array_equal(late.p, timely.p)
    assert list(late.t) == list(timely.t)
    for tr in (timely, late):
        tr.update(61.5, ["a", "b"], np.array([[30.0, 1.0], [3.0, 12.0]]))
    np.testing.assert_array_equal(late.x, timely.x)


def test_a_measurement_older_than_the_window_is_ignored(rng: np.random.Generator) -> None:
    tracker = Tracker(SPEC)
    for k in range(80):
        tracker.update(0.1 * k, ["h"], np.array([[0.1 * k, 0.0]]))
    before_x, before_p = tracker.x.copy(), tracker.p.copy()
    tracker.update(1.0, ["h"], np.array([[50.0, 50.0]]))  # 6.9 s late: past the 3 s window
    np.testing.assert_array_equal(tracker.x, before_x)
    np.testing.assert_array_equal(tracker.p, before_p)


# --- tracking.backend = "filterpy" ----------------------------------------------------------


def _feed_late_stream(rng: np.random.Generator, *trackers: Tracker) -> None:
    """The same measurements to each tracker, each arriving after a random delay (so many
    arrive late and are re-filtered)."""
    measurements = _measurements(rng)
    delays = rng.uniform(0.0, 1.0, len(measurements))
    order = np.argsort([m[0] + d for m, d in zip(measurements, delays, strict=True)], kind="stable")
    for j in order:
        t, pid, z = measurements[j]
        for tr in trackers:
            tr.update(t, [pid], z[None])


def test_the_filterpy_backend_equals_the_batched_tracker_with_late_measurements(
    rng: np.random.Generator,
) -> None:
    """Same measurements, late ones included: filterpy's per-person filters give the batched
    tracker's states and predictions to rounding."""
    spec = dataclasses.replace(SPEC, backend="filterpy")
    batched, reference = Tracker(SPEC), make_tracker(spec)
    assert isinstance(reference, FilterpyTracker) and isinstance(make_tracker(SPEC), Tracker)
    _feed_late_stream(rng, batched, reference)
    assert reference.late_measurements == batched.late_measurements > 10
    assert reference.ids == batched.ids
    _close(reference.x, batched.x)
    _close(reference.p, batched.p)
    times = np.array([5.0, 6.5, 8.0])
    for got, want in zip(reference.predict(times), batched.predict(times), strict=True):
        _close(got, want)
    for tr in (batched, reference):
        tr.prune(9.5)
    assert reference.ids == batched.ids == [] and reference._kf == {}


def test_the_filterpy_backend_runs_one_kalman_filter_per_person(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A run with the backend selected drives filterpy (it is no mere alias), and comes out
    as the batched run does: same metrics, counters and tasks, risks equal to rounding."""
    from desmrta.api import run_scenario

    made: list[KalmanFilter] = []
    original = KalmanFilter.__init__

    def counting(self: KalmanFilter, *args: object, **kwargs: object) -> None:
        original(self, *args, **kwargs)
        made.append(self)

    monkeypatch.setattr(KalmanFilter, "__init__", counting)
    r1 = Path(__file__).resolve().parents[1] / "worlds" / "arena-r1" / "r-i.toml"
    runs = {
        backend: run_scenario(
            r1,
            strategy="arbr",
            perception="conic",
            overrides=[f"tracking.backend={backend}"],
        )
        for backend in ("batched", "filterpy")
    }
    # three robots, each a filter per person it tracks (R-I has two people)
    assert 2 <= len(made) <= 6, len(made)
    a, b = (runs[k].record for k in ("batched", "filterpy"))
    assert a["metrics"] == b["metrics"] and a["counters"] == b["counters"]
    assert a["tasks"] == b["tasks"] and a["robots"] == b["robots"]
    risks = [[e["gamma"] for e in runs[k].trace if e["kind"] == "risk"] for k in runs]
    assert len(risks[0]) == len(risks[1]) > 50
    np.testing.assert_allclose(risks[1], risks[0], rtol=1e-7, atol=1e-12)


def test_an_unknown_backend_is_a_user_error_naming_the_field() -> None:
    from click.testing import CliRunner

    from desmrta.cli.main import cli

    r1 = Path(__file__).resolve().parents[1] / "worlds" / "arena-r1" / "r-i.toml"
    result = CliRunner().invoke(cli, ["validate", str(r1), "--set", "tracking.backend=filterp"])
    assert result.exit_code == 2 and result.stdout == ""
    assert result.stderr == (
        f"error: {r1}: tracking.backend: unknown value 'filterp'; did you mean 'filterpy'? "
        "(from --set tracking.backend=filterp)\n"
    )


def test_the_compiled_filter_equals_the_batched_one_to_rounding(rng: np.random.Generator) -> None:
    """One compiled predict-and-update per batch: the batched filter's states to rounding
    (1e-13 of a batch's largest entry), for one shared step (the batched filter's matrix
    products) and mixed steps (its block formulas), batches of one to fifty tracks."""
    from desmrta.people.filter_compiled import predict_update
    from desmrta.people.tracking import _predict, _update

    worst = 0.0
    for n in (1, 3, 12, 50):
        for same_step in (True, False):
            x = rng.normal(size=(n, 4))
            a = rng.normal(size=(n, 4, 4))
            p = a @ np.swapaxes(a, 1, 2) + np.eye(4)
            dt = np.full(n, 0.1) if same_step else rng.uniform(0.0, 2.0, n)
            z = x[:, :2] + rng.normal(0.0, 0.3, (n, 2))
            want = _update(*_predict(x, p, dt, 0.1), z, 0.0025)
            got = predict_update(x, p, dt, z, 0.1, 0.0025)
            for g, w in zip(got, want, strict=True):
                assert g.shape == w.shape
                worst = max(worst, float(np.abs(g - w).max() / np.abs(w).max()))
            np.testing.assert_array_equal(got[1], np.swapaxes(got[1], 1, 2))  # symmetric
    assert worst < 1e-13  # rounding (BLAS orders numpy's sums), not always the last bit


def test_the_compiled_backend_equals_the_batched_tracker_with_late_measurements(
    rng: np.random.Generator,
) -> None:
    """The same measurement stream, late ones re-filtered, through both backends."""
    batched, compiled = Tracker(SPEC), make_tracker(dataclasses.replace(SPEC, backend="compiled"))
    assert type(compiled) is Tracker
    _feed_late_stream(rng, batched, compiled)
    assert compiled.late_measurements == batched.late_measurements > 10
    assert compiled.ids == batched.ids
    _close(compiled.x, batched.x)
    _close(compiled.p, batched.p)
    assert compiled._compiled and not batched._compiled


def test_a_run_with_the_compiled_tracker_comes_out_as_the_batched_one() -> None:
    from desmrta.api import run_scenario

    r1 = Path(__file__).resolve().parents[1] / "worlds" / "arena-r1" / "r-i.toml"
    a, b = (
        run_scenario(r1, strategy="arbr", perception="conic", overrides=[f"tracking.backend={k}"])
        for k in ("batched", "compiled")
    )
    assert a.record["metrics"] == b.record["metrics"]
    assert a.record["tasks"] == b.record["tasks"]
    risks = [[e["gamma"] for e in o.trace if e["kind"] == "risk"] for o in (a, b)]
    assert len(risks[0]) == len(risks[1]) > 50
    np.testing.assert_allclose(risks[1], risks[0], rtol=1e-9, atol=1e-12)


def test_the_compiled_backend_without_numba_is_a_user_error_naming_the_field(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from click.testing import CliRunner

    from desmrta.cli.main import cli
    from desmrta.coordination import risk_compiled

    monkeypatch.setattr(risk_compiled, "available", lambda: False)
    r1 = Path(__file__).resolve().parents[1] / "worlds" / "arena-r1" / "r-i.toml"
    result = CliRunner().invoke(cli, ["validate", str(r1), "--set", "tracking.backend=compiled"])
    assert result.exit_code == 2 and result.stdout == ""
    assert "tracking.backend" in result.stderr and "numba" in result.stderr


def test_the_lazy_history_fold_gives_the_eager_folds_states_bit_for_bit(
    rng: np.random.Generator,
) -> None:
    """The re-filtering history is folded into its checkpoint only now and then and before a
    late measurement reads it: the states, to the last bit, of a fold at every update."""

    class Eager(Tracker):
        def _batch_update(self, idx: np.ndarray, t_obs: float, z: np.ndarray) -> None:
            super()._batch_update(idx, t_obs, z)
            for i in idx.tolist():
                self._fold(i, t_obs - self.window_s)

    # a window shorter than the delays: late measurements meet folded and stale history
    spec = dataclasses.replace(SPEC, lost_timeout_s=0.3)
    lazy, eager = Tracker(spec), Eager(spec)
    _feed_late_stream(rng, lazy, eager)
    assert lazy.late_measurements == eager.late_measurements > 10
    assert lazy.ids == eager.ids
    for a in ("x", "p", "t"):
        assert getattr(lazy, a).tobytes() == getattr(eager, a).tobytes()
    # and after the fold each would have made, the same history and checkpoints
    for i in range(len(lazy.ids)):
        lazy._fold(i, float(lazy.t[i]) - lazy.window_s)
        assert lazy._hist[i].t == eager._hist[i].t
        assert (lazy._checkpoint[i] is None) == (eager._checkpoint[i] is None)
        if lazy._checkpoint[i] is not None:
            assert lazy._checkpoint[i][2] == eager._checkpoint[i][2]
