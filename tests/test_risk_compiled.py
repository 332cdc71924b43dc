"""The compiled risk loop (``market.risk_backend = "numba"``) against the numpy reference."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from desmrta.cli.main import cli
from desmrta.coordination import risk_compiled
from desmrta.coordination.risk import path_risks
from desmrta.people.tracking import Tracker
from desmrta.spec.model import TrackingSpec

OK = Path(__file__).resolve().parent / "data" / "tiny" / "ok.toml"
IMPACT = 10.0 / 77.0


def _scene(seed: int, n: int = 25):  # type: ignore[no-untyped-def]
    """A tracker of ``n`` people walking over a 30 m square, and paths of mixed lengths."""
    rng = np.random.default_rng(seed)
    ids = [f"h{i}" for i in range(n)]
    start = rng.uniform(-15.0, 15.0, (n, 2))
    vel = rng.normal(0.0, 0.7, (n, 2))
    tracker = Tracker(TrackingSpec())
    for k in range(10):
        # some people seen less recently than others: prediction times differ per track
        seen = ids if k < 8 else ids[: n // 2]
        z = (start + vel * 0.1 * k + rng.normal(0.0, 0.05, (n, 2)))[: len(seen)]
        tracker.update(0.1 * k, seen, z)
    paths = [np.linspace((0.0, 0.0), goal, int(np.hypot(*goal) / 0.05) + 1)
             for goal in rng.uniform(-15.0, 15.0, (4, 2))]  # fmt: skip
    paths.insert(1, np.zeros((0, 2)))
    times = [0.9 + np.arange(len(p)) * 0.1 for p in paths]
    social = np.stack([np.diag(rng.uniform(0.2, 0.6, 2)) for _ in range(n)])
    return tracker, paths, times, social


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_compiled_loop_gives_the_numpy_risk(seed: int) -> None:
    """Same model, other arithmetic order: γ and each person's share equal to 1e-12
    relative, impacts and σ exactly."""
    tracker, paths, times, social = _scene(seed)
    args = (paths, times, tracker.predict_blocks, social, tracker.speeds())
    ref = path_risks(*args, impact_level=IMPACT)
    fast = path_risks(*args, impact_level=IMPACT, compiled_state=tracker.cv_state())
    assert ref.gamma[1] == fast.gamma[1] == 0.0  # the empty path
    np.testing.assert_allclose(fast.per_human, ref.per_human, rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(fast.gamma, ref.gamma, rtol=1e-12)
    assert np.array_equal(fast.impacts, ref.impacts)
    assert np.array_equal(fast.sigma, ref.sigma)
    assert ref.gamma.max() > 1.0  # the scene has people on the paths


def test_the_compiled_loop_is_the_python_loop() -> None:
    tracker, paths, times, social = _scene(3, n=6)
    counts = np.array([len(p) for p in paths])
    pts, ts = np.concatenate(paths), np.concatenate(times)
    compiled = risk_compiled.overlaps(counts, pts, ts, tracker.cv_state(), social)
    python = risk_compiled.overlaps(counts, pts, ts, tracker.cv_state(), social, compiled=False)
    np.testing.assert_allclose(compiled[0], python[0], rtol=1e-13)
    np.testing.assert_array_equal(compiled[1] > 0, python[1] > 0)


def test_the_loop_s_exp_is_the_c_library_s_to_an_ulp() -> None:
    """Its own exp (the vectorisable one) against math.exp over the loop's range, x ≤ 0;
    below -708 (denormals, and 0 from -745) it gives 0."""
    import math

    rng = np.random.default_rng(3)
    xs = np.concatenate(
        (
            [0.0, -0.0, -1e-300, -0.5 * math.log(2.0), -1.0, -700.0, -708.0],
            -rng.exponential(20.0, 3000),
        )
    )
    for x in xs.tolist():
        want = math.exp(x) if x >= -708.0 else 0.0
        got = risk_compiled._exp(x)
        if want == 0.0:
            assert got == 0.0, x
        else:
            assert abs(got - want) <= 2.3e-16 * want, x  # one unit in the last place
    assert risk_compiled._exp(-709.0) == 0.0 and risk_compiled._exp(-1e6) == 0.0
    assert math.isnan(risk_compiled._exp(math.nan))  # as the C library's


def test_a_scenario_asking_for_numba_runs_it(tmp_path: Path) -> None:
    result = CliRunner().invoke(
        cli, ["run", str(OK), "--set", 'market.risk_backend="numba"', "--out", str(tmp_path)]
    )
    assert result.exit_code == 0, result.output


def test_numba_asked_for_but_not_installed_is_a_clear_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(risk_compiled, "available", lambda: False)
    out = tmp_path / "out"
    result = CliRunner().invoke(
        cli, ["run", str(OK), "--set", 'market.risk_backend="numba"', "--out", str(out)]
    )
    assert result.exit_code == 2
    assert "market.risk_backend" in result.output and "does not import" in result.output
    assert str(OK) in result.output
    assert not out.exists()
