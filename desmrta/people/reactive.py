"""Ground-truth people of a run with reactive people: a recorded walk, stepped as it goes.

A reactive model (:class:`~desmrta.interfaces.ReactiveHumanModel`) cannot be evaluated at
any time in advance: where its people are depends on where the robots were. The kernel
steps it at the model's own ``dt_s`` and this crowd keeps every step's positions as knots
on that regular grid. Between knots a person moves linearly, as a scripted person between
waypoints, so readers see one kind of crowd: perception, tracking and the metrics ask
:class:`ReactiveCrowd` exactly what they ask :class:`~desmrta.people.crowd.Crowd`.

Scripted people of the same run keep their closed form; the reactive model sees them, as it
sees the robots, as imposed agents.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from desmrta.interfaces import FloatArray, PedestrianStepper
from desmrta.people.crowd import Crowd


class ReactiveCrowd:
    """All people of a run, some of them stepped by a reactive model.

    Args:
        ids: every person's id, in scenario order.
        scripted: the closed-form people, and their columns in ``ids``.
        stepper: the reactive model's run, and its people's columns in ``ids``.
        n_robots: how many of the stepper's imposed agents are the robots (given first;
            the scripted people follow, in ``scripted``'s order).
    """

    def __init__(
        self,
        ids: Sequence[str],
        scripted: tuple[Crowd, Sequence[int]],
        stepper: tuple[PedestrianStepper, Sequence[int]],
        n_robots: int,
    ):
        self.ids = tuple(ids)
        self.n = len(self.ids)
        self._scripted, cols = scripted
        self._s_cols = np.asarray(cols, dtype=int)
        self.stepper, rcols = stepper
        self._r_cols = np.asarray(rcols, dtype=int)
        self.dt_s = float(self.stepper.dt_s)
        self.n_robots = n_robots
        first = np.asarray(self.stepper.positions(), dtype=float)
        # knots k·dt_s, k = 0 … _k, grown by doubling (perception reads while they grow)
        self._knots = np.zeros((1024, len(self._r_cols), 2))
        self._knots[0] = first
        self._proxies = np.zeros((1024, n_robots, 2))
        self._proxies[0] = np.asarray(self.stepper.imposed_positions())[:n_robots]
        self._k = 0
        self._last_t: float | None = None
        self._last_xy: FloatArray = np.zeros((self.n, 2))

    @property
    def knots(self) -> int:
        """How many steps the reactive people have been advanced."""
        return self._k

    @property
    def time_s(self) -> float:
        """The time up to which the reactive people are known."""
        return self._k * self.dt_s

    def advance(self, robots_xy: FloatArray) -> None:
        """One step of the reactive model, from ``time_s`` to ``time_s + dt_s``, in which
        the robots move to ``robots_xy`` (N, 2) and the scripted people as scripted."""
        t_next = (self._k + 1) * self.dt_s
        imposed = np.asarray(robots_xy, dtype=float).reshape(-1, 2)
        if len(self._s_cols):
            imposed = np.concatenate([imposed, self._scripted.positions_at(np.array([t_next]))[0]])
        xy = np.asarray(self.stepper.step(imposed), dtype=float)
        self._k += 1
        if self._k >= len(self._knots):
            self._knots = np.concatenate([self._knots, np.zeros_like(self._knots)])
            self._proxies = np.concatenate([self._proxies, np.zeros_like(self._proxies)])
        self._knots[self._k] = xy
        self._proxies[self._k] = np.asarray(self.stepper.imposed_positions())[: self.n_robots]
        self._last_t = None

    def robot_stand_ins(self) -> tuple[FloatArray, FloatArray]:
        """Knot times (K,) and where the model held each robot's stand-in (N, K, 2): set
        beside the robots' true trajectories, the coupling's error."""
        k = self._k + 1
        at: FloatArray = np.arange(k, dtype=float) * self.dt_s
        return at, self._proxies[:k].transpose(1, 0, 2).copy()

    def _reactive(self, times: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Positions and velocities (T, Hr, 2) of the reactive people, between knots."""
        knots = self._knots[: self._k + 1]
        if self._k == 0:
            still: FloatArray = np.broadcast_to(knots[0], (len(times), *knots[0].shape)).copy()
            return still, np.zeros_like(still)
        u = np.asarray(times, dtype=float) / self.dt_s
        idx = np.clip(np.floor(u + 1e-9).astype(int), 0, self._k - 1)
        w = np.clip(u - idx, 0.0, 1.0)[:, None, None]
        a, b = knots[idx], knots[idx + 1]
        v = (b - a) / self.dt_s
        # beyond the last knot a person stands there (a run's end), as after a trajectory
        v[u > self._k] = 0.0
        xy: FloatArray = a * (1.0 - w) + b * w
        return xy, v

    def states_at(
        self, times: FloatArray, *, velocities: bool = True
    ) -> tuple[FloatArray, FloatArray]:
        """Positions and velocities (T, H, 2), as :meth:`Crowd.states_at`."""
        times = np.asarray(times, dtype=float)
        xy = np.zeros((len(times), self.n, 2))
        vel = np.zeros((len(times), self.n, 2))
        if len(self._s_cols):
            sxy, svel = self._scripted.states_at(times)
            xy[:, self._s_cols], vel[:, self._s_cols] = sxy, svel
        rxy, rvel = self._reactive(times)
        xy[:, self._r_cols], vel[:, self._r_cols] = rxy, rvel
        return xy, (vel if velocities else np.zeros(0))

    def positions_at(self, times: FloatArray) -> FloatArray:
        """(T, H, 2) positions at each time."""
        return self.states_at(times, velocities=False)[0]

    def velocities_at(self, times: FloatArray) -> FloatArray:
        """(T, H, 2) velocities (between knots: the step's)."""
        return self.states_at(times)[1]

    def positions(self, t: float) -> FloatArray:
        """(H, 2) positions at ``t``; the last answer is reused, since robots sense in step."""
        if self._last_t != t:
            self._last_xy = self.positions_at(np.array([t]))[0]
            self._last_t = t
        return self._last_xy
