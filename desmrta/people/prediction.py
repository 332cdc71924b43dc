"""Prediction check: ADE/FDE of the tracker's constant-velocity prediction on recorded walks.

The standard ETH/UCY protocol: a window is ``observe + predict`` consecutive samples of one
person (8 + 12 at 0.4 s: 3.2 s observed, 4.8 s predicted); windows slide by one sample, so
every stretch of 20 samples in which the person is present at every step counts once, the
windows of the Social-GAN evaluation. A window that spans a gap in the person's samples
(a step that is not the sampling step) is skipped.

For each window, :class:`~desmrta.people.tracking.Tracker` — the robots' own filter, with the
scenario's tracking settings — fuses the observed positions as measurements and predicts
the next ``predict`` positions; ADE is the mean distance to the truth over all predicted
steps of all windows, FDE the mean over windows at the last step. The plain constant
velocity model of the literature (the last observed displacement, repeated) is scored on
the same windows as a reference.

Positions must be metres and times seconds. A file in other units (pixels, a wrong frame
rate) gives errors in those units without complaint, so the people's median speed between
samples is checked against walking speeds and a warning says when it is implausible.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from desmrta.errors import UserError
from desmrta.interfaces import FloatArray, Trajectory
from desmrta.people.tracking import make_tracker
from desmrta.spec.model import MAX_WALKING_SPEED_MPS, TrackingSpec

# windows per Tracker: adding a track copies the state arrays, so one tracker for
# thousands of windows would be quadratic
_BATCH = 512
#: below this median speed between samples nobody walks (people walk at 0.5–2 m/s)
MIN_MEDIAN_SPEED_MPS = 0.1


@dataclass(frozen=True)
class Scores:
    """Displacement errors [m] of one predictor."""

    ade_m: float
    fde_m: float


@dataclass(frozen=True)
class Evaluation:
    """The result of :func:`evaluate`."""

    observe: int
    predict: int
    step_s: float
    people: int
    people_evaluated: int
    windows: int
    tracker: Scores
    last_velocity: Scores
    tracking: TrackingSpec
    step_inferred: bool
    median_speed_mps: float
    warnings: tuple[str, ...]

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


def sampling_step(tracks: Sequence[Trajectory]) -> float:
    """The recording's sampling step [s]: the most common time between a person's samples.

    Raises:
        UserError: nobody has two samples.
    """
    dt = np.concatenate([np.diff(np.asarray(t.t, dtype=float)) for t in tracks] or [np.zeros(0)])
    dt = dt[dt > 0]
    if dt.size == 0:
        raise UserError("expected someone with at least two samples, found none")
    values, counts = np.unique(np.round(dt, 6), return_counts=True)
    return float(values[np.argmax(counts)])


def step_speeds(tracks: Sequence[Trajectory], step_s: float) -> FloatArray:
    """Every person's speed [m/s] over each of their sampling steps (gaps left out)."""
    tol = 1e-6 + 1e-3 * step_s
    out = [np.zeros(0)]
    for traj in tracks:
        dt = np.diff(np.asarray(traj.t, dtype=float))
        d = np.linalg.norm(np.diff(np.asarray(traj.xy, dtype=float), axis=0), axis=-1)
        regular = np.abs(dt - step_s) <= tol
        out.append(d[regular] / step_s)
    return np.concatenate(out)


def speed_warnings(median_mps: float) -> list[str]:
    """What a median speed between samples says about the file's units, if anything."""
    if median_mps > MAX_WALKING_SPEED_MPS:
        return [
            f"the people's median speed between samples is {median_mps:.3g} m/s, implausible "
            f"for walking people (0.5–2 m/s, running from {MAX_WALKING_SPEED_MPS:g}): are the "
            "positions in metres (not pixels) and the sampling step right (--fps)? The "
            "errors below are in the file's units"
        ]
    if median_mps < MIN_MEDIAN_SPEED_MPS:
        return [
            f"the people's median speed between samples is {median_mps:.3g} m/s: nobody "
            "walks (0.5–2 m/s); are the positions in metres (not kilometres) and the "
            "sampling step right (--fps)?"
        ]
    return []


def windows(
    tracks: Sequence[Trajectory], length: int, step_s: float
) -> tuple[FloatArray, list[int]]:
    """Every run of ``length`` consecutive samples ``step_s`` apart, per person.

    Returns:
        Positions (W, length, 2), and for each window the index of its person in ``tracks``.
    """
    tol = 1e-6 + 1e-3 * step_s
    out: list[FloatArray] = []
    owner: list[int] = []
    for k, traj in enumerate(tracks):
        t = np.asarray(traj.t, dtype=float)
        n = len(t) - length + 1
        if n <= 0:
            continue
        regular = np.abs(np.diff(t) - step_s) <= tol  # (K-1,)
        # a window starting at i needs length-1 regular steps from i on
        runs = np.convolve(regular.astype(int), np.ones(length - 1, dtype=int), "valid")
        starts = np.flatnonzero(runs == length - 1) if length > 1 else np.arange(len(t))
        if starts.size == 0:
            continue
        idx = starts[:, None] + np.arange(length)[None, :]
        out.append(np.asarray(traj.xy, dtype=float)[idx])
        owner.extend([k] * len(starts))
    if not out:
        return np.zeros((0, length, 2)), []
    return np.concatenate(out), owner


def evaluate(
    tracks: Sequence[Trajectory],
    *,
    observe: int = 8,
    predict: int = 12,
    step_s: float | None = None,
    tracking: TrackingSpec | None = None,
) -> Evaluation:
    """Score the tracker's prediction over every window of every person.

    Args:
        tracks: recorded people (any reader of :mod:`desmrta.people.recorded`).
        observe: observed steps per window (≥ 2).
        predict: predicted steps per window (≥ 1).
        step_s: the sampling step; inferred from the data when ``None``.
        tracking: the tracker's settings (the scenario defaults when ``None``).

    Raises:
        UserError: a bad count, or no person with ``observe + predict`` regular samples.
    """
    if observe < 2 or predict < 1:
        raise UserError(f"expected --observe ≥ 2 and --predict ≥ 1, found {observe} and {predict}")
    spec = tracking or TrackingSpec()
    step = step_s if step_s is not None else sampling_step(tracks)
    speeds = step_speeds(tracks, step)
    median = float(np.median(speeds)) if speeds.size else 0.0
    xy, owner = windows(tracks, observe + predict, step)
    if len(xy) == 0:
        raise UserError(
            f"expected someone with {observe + predict} consecutive samples {step:g} s apart, "
            "found nobody"
        )
    obs, truth = xy[:, :observe], xy[:, observe:]
    predicted = np.concatenate(
        [
            _track_and_predict(obs[i : i + _BATCH], predict, step, spec)
            for i in range(0, len(obs), _BATCH)
        ]
    )
    last = obs[:, -1:] + (obs[:, -1:] - obs[:, -2:-1]) * np.arange(1, predict + 1)[None, :, None]
    return Evaluation(
        observe=observe,
        predict=predict,
        step_s=step,
        people=len(tracks),
        people_evaluated=len(set(owner)),
        windows=len(xy),
        tracker=_scores(predicted, truth),
        last_velocity=_scores(last, truth),
        tracking=spec,
        step_inferred=step_s is None,
        median_speed_mps=median,
        warnings=tuple(speed_warnings(median)),
    )


def _track_and_predict(
    obs: FloatArray, predict: int, step: float, spec: TrackingSpec
) -> FloatArray:
    """Feed each window's observations to one tracker (a track per window); predict on."""
    tracker = make_tracker(spec)
    ids = [f"w{k}" for k in range(len(obs))]
    for j in range(obs.shape[1]):
        tracker.update(j * step, ids, obs[:, j])
    horizon = (obs.shape[1] - 1 + np.arange(1, predict + 1)) * step
    mean, _ = tracker.predict(horizon)
    return mean


def _scores(predicted: FloatArray, truth: FloatArray) -> Scores:
    err = np.linalg.norm(predicted - truth, axis=-1)  # (W, P)
    return Scores(ade_m=float(err.mean()), fde_m=float(err[:, -1].mean()))
