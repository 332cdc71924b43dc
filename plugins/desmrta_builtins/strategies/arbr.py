"""Strategy ``arbr``: Adaptive Risk-Based Replanning (the paper's §III-D, Algorithms 1–2).

Everything ``non-adaptive`` does, plus, on every planning step k and for every unfinished
task tᵢ with a prior bid while the robot has an active task: keep the risk history Γ,
filter it (median, then moving average), take its trend, and run the rebid trigger RBRT
(:func:`rbrt`, eqs. 3–6). When it fires the robot stops and runs active coordination for
tᵢ with the contract rule lifted.

Waiting (eq. 8) is not scripted: a robot that stopped for its active task and was not
relieved of it stays stopped while that task's filtered risk keeps rising (trend > 0), and
resumes when it no longer does. How long that lasts depends only on how the people move.
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from desmrta import Agent, Evaluation, MarketStrategy, spec_field


@dataclass(frozen=True)
class ARBRParams:
    """Table I of the paper, and the choices it leaves open (docs/model.md).

    K and the filter windows are stated in seconds: the paper counts them in planning steps
    without giving the planning rate, so at the default 2 Hz K = 2 steps = 1 s, and varying
    ``rates.planning_hz`` keeps what they mean.
    """

    alpha: float = spec_field(0.1, ge=0.0, doc="α: variation threshold relative to γ_b")
    gamma_min: float = spec_field(5.0, ge=0.0, doc="Γ_min: minimum risk variation")
    k_min_s: float = spec_field(1.0, ge=0.0, doc="K: time between rebids of a task (2 steps)")
    sigma_min: float = spec_field(0.05, ge=0.0, doc="Σ: social uncertainty threshold [m/s]")
    median_window_s: float = spec_field(1.5, gt=0.0, doc="median filter span (3 steps)")
    average_window_s: float = spec_field(1.5, gt=0.0, doc="moving average span (3 steps)")
    trend_window_s: float = spec_field(1.5, gt=0.0, doc="span of the trend's line fit (3 steps)")
    static_after_s: float = spec_field(0.5, ge=0.0, doc="track age before classifying static")
    assignment: Literal["active", "plan"] = spec_field(
        "active",
        doc="s_tᵢ = 1 for the active task only (§III-D.3's prose) or for every task of the "
        "robot's plan (eq. 5's 'assignment')",
    )
    variation: Literal["signed", "absolute"] = spec_field(
        "signed",
        doc="signed: the active task's risk must have risen by the threshold, another "
        "task's fallen (§III-D.3's prose); absolute: |γ_f − γ_b| (eq. 3's letter)",
    )
    trade_margin_m: float = spec_field(0.1, ge=0.0, doc="as for non-adaptive")


def samples(window_s: float, planning_hz: float, least: int = 1) -> int:
    """Planning steps in a span of ``window_s`` at ``planning_hz`` (at least ``least``)."""
    return max(least, round(window_s * planning_hz))


@dataclass(frozen=True)
class Windows:
    """The filter windows in planning steps, at the run's planning rate."""

    median: int
    average: int
    trend: int

    @classmethod
    def of(cls, p: ARBRParams, planning_hz: float) -> Windows:
        return cls(
            samples(p.median_window_s, planning_hz),
            samples(p.average_window_s, planning_hz),
            samples(p.trend_window_s, planning_hz, least=2),
        )


@dataclass(frozen=True)
class Trigger:
    """The inputs of RBRT for one task at one step (named as in Algorithm 2; times in s)."""

    gamma_f: float
    gamma_b: float
    t: float
    t_b: float
    trend: float
    sigma: float
    new_static_risk: bool
    is_active: bool
    cost: float
    active_cost: float


def rbrt(x: Trigger, p: ARBRParams) -> bool:
    """Risk-Based Rebid Triggering (Algorithm 2): whether to stop and rebid for the task."""
    f_h = x.new_static_risk
    # the prose: "the risk of ... the currently active task is increasing", "the risk of
    # ... another task has largely decreased"; eq. 3's |·| would also fire the active task on
    # a fall (after a firing, once the person has gone)
    rise = x.gamma_f - x.gamma_b
    signed = rise if x.is_active else -rise
    change = signed if p.variation == "signed" else abs(rise)
    # a hair of tolerance: planning steps fall on multiples of a period in floating point
    f_v = change >= max(p.alpha * x.gamma_b, p.gamma_min) and x.t - x.t_b >= p.k_min_s - 1e-9
    if not f_v:
        return False
    uncertain = x.sigma > p.sigma_min or f_h
    f_i = (not x.is_active) and x.trend < 0 and uncertain
    f_a = x.is_active and x.trend > 0 and uncertain
    f_c = (x.cost < x.active_cost) if not x.is_active else True
    return (f_i or f_a) and f_c


@dataclass
class RiskHistory:
    """Γ of one task for one robot: raw, median-filtered then averaged, and its trend."""

    windows: Windows
    raw: list[float] = field(default_factory=list)
    median: list[float] = field(default_factory=list)
    filtered: list[float] = field(default_factory=list)
    #: the trend of the last sample
    slope: float = 0.0
    #: how many of the last raw samples are exactly zero
    zeros: int = 0

    def add(self, gamma: float) -> None:
        w = self.windows
        self.zeros = self.zeros + 1 if gamma == 0.0 else 0
        if self.zeros > w.median + w.average + w.trend:
            # every window reads only zeros (the median's, the average's of those, the
            # trend's of those), so each stage gives 0.0: the value the fits below compute.
            # A far task's risk is not evaluated (market.max_risk_tasks) and stays 0: in a
            # 64-task run these are most of the samples
            self.raw.append(0.0)
            self.median.append(0.0)
            self.filtered.append(0.0)
            self.slope = 0.0
            return
        self.raw.append(gamma)
        # windows of a few samples: plain Python beats numpy's per-call overhead here
        self.median.append(statistics.median(self.raw[-w.median :]))
        window = self.median[-w.average :]
        self.filtered.append(sum(window) / len(window))
        # fitted once per sample, not per read: the trigger and the trace both read it at
        # every planning step (12 % of a 20-task hospital run when refitted each time)
        self.slope = self._fit(w.trend)

    def trend(self) -> float:
        """Slope of the filtered signal per planning step (least squares over the window)."""
        return self.slope

    def _fit(self, n: int) -> float:
        y = self.filtered[-n:]
        if len(y) < 2:
            return 0.0
        # the default window's two and three samples in plain floats: numpy's mean and dot
        # for them, operation for operation (the dot sums from +0.0, which fixes the sign
        # of a zero; x is -½, ½ or -1, 0, 1, so its products are exact; tested bit for
        # bit): numpy's per-call cost was a twentieth of a 32-robot run
        if len(y) == 2:
            m = (y[0] + y[1]) / 2
            return ((0.0 + -0.5 * (y[0] - m)) + 0.5 * (y[1] - m)) / 0.5
        if len(y) == 3:
            m = (y[0] + y[1] + y[2]) / 3
            return (((0.0 + -1.0 * (y[0] - m)) + 0.0 * (y[1] - m)) + 1.0 * (y[2] - m)) / 2.0
        x = np.arange(len(y), dtype=float)
        x -= x.mean()
        return float(np.dot(x, np.asarray(y) - np.mean(y)) / np.dot(x, x))


class ARBRRobot(MarketStrategy):
    def __init__(self, robot_id: str, params: ARBRParams):
        super().__init__(
            robot_id, allow_lift=True, full_reauction=False, trade_margin_m=params.trade_margin_m
        )
        self.p = params
        self.windows: Windows | None = None
        self.history: dict[str, RiskHistory] = {}
        self.bids: dict[str, tuple[float, float]] = {}  # task → (t_b, γ_b)
        self._bid_seen: dict[str, float] = {}
        self._motion: dict[str, _Motion] = {}
        #: (task, (person, still episode)): static people a rebid of the task included
        self._static_used: set[tuple[str, tuple[str, int]]] = set()

    def extra_risk_fields(self, task: str) -> dict[str, float]:
        h = self.history.get(task)
        if not h or not h.filtered:
            return {}
        return {"filtered": round(h.filtered[-1], 5), "trend": round(h.trend(), 5)}

    def on_planning_step(self, agent: Agent, k: int) -> None:
        self.forget_dead(agent)
        if self.windows is None:
            self.windows = Windows.of(self.p, 1.0 / agent.planning_period_s)
        ev = self.market.evaluate(agent)
        for t in ev.tasks:
            h = self.history.get(t)
            if h is None:
                h = self.history[t] = RiskHistory(self.windows)
            h.add(ev.gamma[t])
        self.record_risk(agent, ev, k)
        self.step(agent, k, ev)

    def step(self, agent: Agent, k: int, ev: Evaluation) -> None:
        m = self.market
        self._note_bids(agent.now)
        still = self._still(agent)
        if self.waiting_for is not None:
            self.wait_or_resume(agent, self._rising)
        fired = False
        active = m.active
        if active is not None and active in ev.tasks and m.buying is None:
            for t in ev.tasks:
                if t not in self.bids:
                    continue
                found = self._trigger_inputs(t, agent.now, ev, still)
                if found is not None and rbrt(found[0], self.p):
                    trig, d_k = found
                    if trig.new_static_risk:
                        # "include the risk of a static human only once in rebidding"
                        self._static_used.update((t, key) for key in d_k)
                    self._fire(agent, t, k, trig)
                    fired = True
                    break
        if fired:
            m.broadcast_plan(agent)
        elif self.waiting_for is None:
            self.verify(agent, ev)
        else:
            # eq. 8 needs the team to see the waiting robot's cost (r_j = argmin c): its
            # plan goes out every step with the cost brought up to date
            self.readvertise(agent)

    def _trigger_inputs(
        self, t: str, now: float, ev: Evaluation, still: dict[str, tuple[str, int]]
    ) -> tuple[Trigger, list[tuple[str, int]]] | None:
        """RBRT's inputs for ``t``, and D_k: the still people impacting ``t`` whose still
        episode no rebid of ``t`` has included yet."""
        h = self.history[t]
        if not h.filtered:
            return None
        t_b, gamma_b = self.bids[t]
        active = self.market.active
        assert active is not None
        idx = ev.tasks.index(t)
        d_k = [
            still[pid]
            for j, pid in enumerate(ev.human_ids)
            if ev.impacts[idx, j] and pid in still and (t, still[pid]) not in self._static_used
        ]
        assigned = t == active if self.p.assignment == "active" else t in self.market.plan
        trig = Trigger(
            gamma_f=h.filtered[-1],
            gamma_b=gamma_b,
            t=now,
            t_b=t_b,
            trend=h.trend(),
            sigma=ev.sigma[t],
            new_static_risk=bool(d_k),
            is_active=assigned,
            cost=ev.direct_cost[t],
            active_cost=ev.direct_cost[active],
        )
        return trig, d_k

    def _fire(self, agent: Agent, t: str, k: int, trig: Trigger) -> None:
        m = self.market
        agent.count("rebids")
        agent.trace(
            "rbrt",
            task=t,
            k=k,
            gamma_f=round(trig.gamma_f, 4),
            gamma_b=round(trig.gamma_b, 4),
            trend=round(trig.trend, 4),
            sigma=round(trig.sigma, 4),
            active=trig.is_active,
        )
        agent.stop("rbrt")
        self.bids[t] = (agent.now, trig.gamma_f)
        if t in m.plan:
            # the robot's own task (the active one, or under the 'plan' reading a queued
            # one): re-open it to the team, and wait for the active task meanwhile
            self.waiting_for = m.active
            m.rebid(agent, t)
            return
        holder = m.holder(t)
        if holder is not None and holder != self.robot_id:
            self.waiting_for = m.active
            m.request(agent, t, holder, lift=True)
        else:
            m.replan(agent, f"rbrt on free {t}")
            agent.resume()

    def _rising(self, task: str) -> bool:
        """Eq. 8: the held task's filtered risk keeps rising (stay stopped)."""
        h = self.history.get(task)
        return not (h is None or h.trend() <= 0)

    def _note_bids(self, now: float) -> None:
        for t, when in self.market.bid_log.items():
            if self._bid_seen.get(t) != when:
                self._bid_seen[t] = when
                h = self.history.get(t)
                gamma = h.filtered[-1] if h and h.filtered else 0.0
                self.bids[t] = (now, gamma)

    def _still(self, agent: Agent) -> dict[str, tuple[str, int]]:
        """People standing still: person id → (id, its current still episode).

        A track is classified once it is ``static_after_s`` old, and re-classified when the
        motion test (:meth:`Tracker.moving`) has given the other answer for
        ``static_after_s``: a person who walks somewhere and stops there is newly perceived
        as static (the paper's D_k), a standing person's filter noise is not motion."""
        tr = agent.tracker
        out: dict[str, tuple[str, int]] = {}
        if not len(tr):
            return out
        moving = tr.moving()
        now = agent.now
        hold = self.p.static_after_s
        for j, pid in enumerate(tr.ids):
            if now - tr.first_seen[j] < hold:
                continue
            state = self._motion.get(pid)
            still = not bool(moving[j])
            if state is None:
                state = self._motion[pid] = _Motion(still, 0 if still else -1)
            elif still != state.still:
                if state.flip_at is None:
                    state.flip_at = now
                if now - state.flip_at >= hold - 1e-9:
                    state.still, state.flip_at = still, None
                    if still:
                        state.episode += 1
            else:
                state.flip_at = None
            if state.still:
                out[pid] = (pid, state.episode)
        return out


@dataclass
class _Motion:
    """Whether a tracked person stands still, debounced, and which still episode it is."""

    still: bool
    episode: int
    flip_at: float | None = None


class ARBR:
    Params = ARBRParams
    code = "A"  # the paper's: reports name its cells AG and AL

    def create(self, params: ARBRParams | None, robot_id: str) -> ARBRRobot:
        return ARBRRobot(robot_id, params or ARBRParams())
