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
from typing import Any

import numpy as np

from desmrta.agent import RobotAgent
from desmrta.market import Evaluation
from desmrta.schema import spec_field
from desmrta_builtins.strategies.market_base import MarketRobot


@dataclass(frozen=True)
class ARBRParams:
    """Table I of the paper, and the filter choices it leaves open."""

    alpha: float = spec_field(0.1, ge=0.0, doc="α: variation threshold relative to γ_b")
    gamma_min: float = spec_field(5.0, ge=0.0, doc="Γ_min: minimum risk variation")
    k_min: int = spec_field(2, ge=0, doc="K: planning steps between rebids of a task")
    sigma_min: float = spec_field(0.05, ge=0.0, doc="Σ: social uncertainty threshold [m/s]")
    median_window: int = spec_field(3, ge=1, doc="samples in the median filter")
    average_window: int = spec_field(3, ge=1, doc="samples in the moving average")
    trend_window: int = spec_field(3, ge=2, doc="filtered samples in the trend's line fit")
    static_speed_mps: float = spec_field(0.1, ge=0.0, doc="a tracked person this slow is static")
    static_after_s: float = spec_field(0.5, ge=0.0, doc="track age before classifying static")
    human_risk_eps: float = spec_field(0.05, ge=0.0, doc="γ_h above this counts as 'adds risk'")
    trade_margin_m: float = spec_field(0.1, ge=0.0, doc="as for non-adaptive")


@dataclass(frozen=True)
class Trigger:
    """The inputs of RBRT for one task at one step (named as in Algorithm 2)."""

    gamma_f: float
    gamma_b: float
    k: int
    k_b: int
    trend: float
    sigma: float
    new_static_risk: bool
    is_active: bool
    cost: float
    active_cost: float


def rbrt(x: Trigger, p: ARBRParams) -> bool:
    """Risk-Based Rebid Triggering (Algorithm 2): whether to stop and rebid for the task."""
    f_h = x.new_static_risk
    f_v = abs(x.gamma_f - x.gamma_b) >= max(p.alpha * x.gamma_b, p.gamma_min) and (
        x.k - x.k_b >= p.k_min
    )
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

    raw: list[float] = field(default_factory=list)
    median: list[float] = field(default_factory=list)
    filtered: list[float] = field(default_factory=list)
    #: the trend of the last sample, fitted over ``_window`` samples
    _slope: float = 0.0
    _window: int = 0

    def add(self, gamma: float, p: ARBRParams) -> None:
        self.raw.append(gamma)
        # windows of a few samples: plain Python beats numpy's per-call overhead here
        self.median.append(statistics.median(self.raw[-p.median_window :]))
        window = self.median[-p.average_window :]
        self.filtered.append(sum(window) / len(window))
        # fitted once per sample, not per read: the trigger and the trace both read it at
        # every planning step (12 % of a 20-task hospital run when refitted each time)
        self._slope, self._window = self._fit(p.trend_window), p.trend_window

    def trend(self, p: ARBRParams) -> float:
        """Slope of the filtered signal per planning step (least squares over the window)."""
        return self._slope if p.trend_window == self._window else self._fit(p.trend_window)

    def _fit(self, n: int) -> float:
        y = self.filtered[-n:]
        if len(y) < 2:
            return 0.0
        x = np.arange(len(y), dtype=float)
        x -= x.mean()
        return float(np.dot(x, np.asarray(y) - np.mean(y)) / np.dot(x, x))


class ARBRRobot(MarketRobot):
    def __init__(self, robot_id: str, params: ARBRParams):
        super().__init__(
            robot_id, allow_lift=True, full_reauction=False, margin_m=params.trade_margin_m
        )
        self.p = params
        self.history: dict[str, RiskHistory] = {}
        self.bids: dict[str, tuple[int, float]] = {}  # task → (k_b, γ_b)
        self._bid_seen: dict[str, float] = {}
        self._classified: set[str] = set()
        self.waiting_for: str | None = None

    def extra_risk_fields(self, task: str) -> dict[str, float]:
        h = self.history.get(task)
        if not h or not h.filtered:
            return {}
        return {"filtered": round(h.filtered[-1], 5), "trend": round(h.trend(self.p), 5)}

    def on_planning_step(self, agent: RobotAgent, k: int) -> None:
        self.forget_dead(agent)
        ev = self.market.evaluate(agent)
        for t in ev.tasks:
            self.history.setdefault(t, RiskHistory()).add(ev.gamma[t], self.p)
        self.record_risk(agent, ev, k)
        self.step(agent, k, ev)

    def step(self, agent: RobotAgent, k: int, ev: Evaluation) -> None:
        m = self.market
        self._note_bids(k)
        new_static = self._new_static(agent)
        if self.waiting_for is not None:
            self._wait_or_resume(agent)
        fired = False
        active = m.active
        if active is not None and active in ev.tasks and m.buying is None:
            for t in ev.tasks:
                if t not in self.bids:
                    continue
                trig = self._trigger_inputs(t, k, ev, new_static)
                if trig is not None and rbrt(trig, self.p):
                    self._fire(agent, t, k, trig)
                    fired = True
                    break
        if not fired and self.waiting_for is None:
            self.verify(agent, ev)
        elif fired:
            m.broadcast_plan(agent)

    def _trigger_inputs(
        self, t: str, k: int, ev: Evaluation, new_static: set[str]
    ) -> Trigger | None:
        h = self.history[t]
        if not h.filtered:
            return None
        k_b, gamma_b = self.bids[t]
        active = self.market.active
        assert active is not None
        idx = ev.tasks.index(t)
        static_risk = any(
            ev.per_human[idx, j] > self.p.human_risk_eps
            for j, pid in enumerate(ev.human_ids)
            if pid in new_static
        )
        return Trigger(
            gamma_f=h.filtered[-1],
            gamma_b=gamma_b,
            k=k,
            k_b=k_b,
            trend=h.trend(self.p),
            sigma=ev.sigma[t],
            new_static_risk=static_risk,
            is_active=t == active,
            cost=ev.direct_cost[t],
            active_cost=ev.direct_cost[active],
        )

    def _fire(self, agent: RobotAgent, t: str, k: int, trig: Trigger) -> None:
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
        self.bids[t] = (k, trig.gamma_f)
        if t == m.active:
            self.waiting_for = t
            m.rebid(agent, t)
            return
        holder = m.holder(t)
        if holder is not None and holder != self.robot_id:
            self.waiting_for = m.active
            m.request(agent, t, holder, lift=True)
        else:
            m.replan(agent, f"rbrt on free {t}")
            agent.resume()

    def _wait_or_resume(self, agent: RobotAgent) -> None:
        """Eq. 8: stay stopped while the held task's risk keeps rising; else go on."""
        m = self.market
        t = self.waiting_for
        if t is None:
            return
        if m.buying is not None:
            return  # an exchange is under way; its outcome decides
        if m.active != t:
            self.waiting_for = None
            agent.resume()
            m.execute(agent)
            return
        h = self.history.get(t)
        if h is None or h.trend(self.p) <= 0:
            self.waiting_for = None
            agent.trace("wait_end", task=t)
            agent.resume()

    def _note_bids(self, k: int) -> None:
        for t, when in self.market.bid_log.items():
            if self._bid_seen.get(t) != when:
                self._bid_seen[t] = when
                h = self.history.get(t)
                gamma = h.filtered[-1] if h and h.filtered else 0.0
                self.bids[t] = (k, gamma)

    def _new_static(self, agent: RobotAgent) -> set[str]:
        """D_k: people first classified as static at this step (each counted once)."""
        tr = agent.tracker
        out: set[str] = set()
        if not len(tr):
            return out
        speeds = tr.speeds()
        for j, pid in enumerate(tr.ids):
            if pid in self._classified or agent.now - tr.first_seen[j] < self.p.static_after_s:
                continue
            self._classified.add(pid)
            if speeds[j] < self.p.static_speed_mps:
                out.add(pid)
        return out


class ARBR:
    Params = ARBRParams

    def create(self, params: Any, robot_id: str) -> ARBRRobot:
        return ARBRRobot(robot_id, params or ARBRParams())
