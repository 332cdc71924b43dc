"""The metric check: declared names, and exactly those keys from small synthetic runs."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from desmrta.interfaces import MetricInputs
from desmrta.people.social import proxemic_costmap
from desmrta.testing.base import Subject, check_params, is_real


@dataclass(frozen=True)
class _RoundShape:
    amplitude: float = 77.0
    cutoff: float = 10.0

    def covariances(self, humans_vel: np.ndarray) -> np.ndarray:
        return np.broadcast_to(np.eye(2) * 0.25, (len(humans_vel), 2, 2)).copy()

    def costmap(
        self, points: np.ndarray, humans_xy: np.ndarray, humans_vel: np.ndarray
    ) -> np.ndarray:
        return proxemic_costmap(
            points,
            humans_xy,
            humans_vel,
            amplitude=self.amplitude,
            variance_m2=0.25,
            cutoff=self.cutoff,
            velocity_factor=5.0,
        )


def _metric_inputs(humans: int, finished: bool) -> MetricInputs:
    t = np.arange(21, dtype=np.float64) * 0.5
    robot_xy = np.zeros((2, len(t), 2))
    robot_xy[0, :, 0] = np.minimum(t * 0.5, 4.0)
    robot_xy[1] = [1.0, 3.0]
    moving = np.zeros((2, len(t)), dtype=bool)
    moving[0, :-4] = True
    human_xy = np.zeros((len(t), humans, 2))
    human_vel = np.zeros((len(t), humans, 2))
    for j in range(humans):
        human_xy[:, j] = [2.0 + j, 0.6 + 0.3 * j]
    if humans > 1:
        human_xy[10:, 1] = np.nan  # the second person leaves half-way
    return MetricInputs(
        t=t,
        robot_ids=("robot1", "robot2"),
        robot_xy=robot_xy,
        robot_moving=moving,
        human_ids=tuple(f"human{j + 1}" for j in range(humans)),
        human_xy=human_xy,
        human_vel=human_vel,
        social_cost=_RoundShape(),
        distance_m=np.array([4.0, 0.0]),
        mission_time_s=8.0 if finished else 10.0,
        finished=finished,
    )


def _comparable(value: Any) -> Any:
    """``value`` with NaN made equal to itself."""
    return "nan" if isinstance(value, float | np.floating) and np.isnan(value) else value


def check_metric(metric: Any, name: str = "metric-under-check", *, provider: str = "") -> None:
    """Check a :class:`~desmrta.interfaces.Metric`.

    Verifies ``Params``; that ``names`` is a non-empty tuple of distinct non-empty strings;
    that ``info``, if declared, gives some of them a title and a unit; and that ``compute``
    on small synthetic runs (two robots; two people, one leaving half-way; no people; an
    unfinished run) returns a mapping with exactly those keys whose values are numbers or
    None, without modifying its inputs, deterministically.

    Raises:
        ConformanceError: the first thing that failed.
    """
    s = Subject("metric", name, provider)
    check_params(s, metric)
    names = getattr(metric, "names", None)
    if not isinstance(names, tuple) or not names:
        s.fail(f"names is {names!r}: expected a non-empty tuple of value names")
    if not all(isinstance(n, str) and n for n in names) or len(set(names)) != len(names):
        s.fail(f"names {names!r} must be distinct non-empty strings")
    info = getattr(metric, "info", None)
    if info is not None:
        if not isinstance(info, Mapping) or not set(info) <= set(names):
            s.fail(f"info must map some of the names {names} to MetricInfo, found {info!r}")
        for key, value in info.items():
            title, unit = getattr(value, "title", None), getattr(value, "unit", None)
            if not isinstance(title, str) or not title or not isinstance(unit, str):
                s.fail(f"info[{key!r}] is {value!r}: expected MetricInfo(title, unit)")
    compute = s.method(metric, "compute", "the metric")
    for humans, finished in ((2, True), (0, True), (1, False)):
        inputs = _metric_inputs(humans, finished)
        call = f"compute() on a run with {humans} people (finished={finished})"
        values = s.call(call, compute, inputs)
        if not isinstance(values, Mapping):
            s.fail(f"{call} returned {type(values).__name__}: expected a mapping")
        missing = sorted(set(names) - set(values))
        extra = sorted(set(values) - set(names), key=str)
        if missing or extra:
            s.fail(
                f"{call} returned keys {sorted(values, key=str)}: expected names {names} "
                f"(missing {missing}, undeclared {extra})"
            )
        for key, value in values.items():
            if value is not None and not (is_real(value) or isinstance(value, bool)):
                s.fail(f"{call}: {key} = {value!r} is not a number or None")
        fresh = _metric_inputs(humans, finished)
        for field in ("robot_xy", "robot_moving", "human_xy", "distance_m"):
            if not np.array_equal(getattr(inputs, field), getattr(fresh, field), equal_nan=True):
                s.fail(f"{call} modified inputs.{field}")
        again = dict(s.call(call, compute, fresh))
        if {k: _comparable(v) for k, v in again.items()} != {
            k: _comparable(v) for k, v in values.items()
        }:
            s.fail(f"{call} is not deterministic: {dict(values)} then {again}")
