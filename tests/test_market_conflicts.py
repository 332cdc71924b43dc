"""The market without SimPy, continued: lost messages, busy robots, conflicting plans, done tasks,
risk and rebids (the fake team is test_market's)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

# the fixtures and helpers shared with test_market.py, defined there
from test_market import (
    Team,
    _exchange_started,
    _r1_falls_behind,
    _r1_holds_t1,
    _team,
)

from desmrta.coordination.market import Market
from desmrta.interfaces import Message
from desmrta.spec.model import MarketSpec


def test_a_lost_confirm_never_blocks_and_the_task_is_not_lost() -> None:
    team = _team()
    _exchange_started(team)
    m1, a1 = team["r1"]
    m2, a2 = team["r2"]
    team.pump("request")
    team.pump("quote")
    team.pump("accept")
    assert team.drop("confirm") == 1
    assert team.counters == {"active_coordinations": 1}
    assert m1.plan == []
    assert m2.plan == []
    team.pump()  # r1's (empty) plan reaches r2
    team.advance(team.spec.message_timeout_s)
    assert m2.buying is None
    # r2 never got the task: its own plan tells r1 so, and passive coordination reassigns t1
    m2.replan(a2, "idle")
    team.pump()
    m1.replan(a1, "idle")
    team.pump()
    holders = [rid for rid, m in team.markets.items() if "t1" in m.plan]
    assert holders == ["r2"]


# -- one exchange at a time -------------------------------------------------------------------


def test_a_robot_that_is_buying_refuses_requests_as_busy() -> None:
    team = _team(third=True)
    team.tasks["t3"] = (4.0, 12.0)
    _r1_holds_t1(team)
    _r1_falls_behind(team)
    m1, a1 = team["r1"]
    m2, a2 = team["r2"]
    m1.request(a1, "t3", "r3", lift=False)  # r1's own exchange, still under way
    team.take("request", "r3")
    assert m2.consider_buying(a2)
    team.pump()
    assert team.kinds("refuse", "r1")[0]["reason"] == "busy"
    assert team.kinds("refused", "r2")[0]["reason"] == "busy"
    assert m2.buying is None  # the refusal frees the buyer at once
    assert m1.plan == ["t1"]


def test_a_robot_that_is_selling_refuses_other_requests_as_busy() -> None:
    team = _team(third=True)
    team.tasks["t2"] = (-5.0, 1.0)  # beside where r1 will fall back to
    _r1_holds_t1(team)
    m1, _ = team["r1"]
    assert m1.plan == ["t1", "t2"]
    _r1_falls_behind(team)
    m2, a2 = team["r2"]
    assert m2.consider_buying(a2)
    team.pump("request")
    assert m1.selling  # quoted to r2, awaiting its answer
    m3, a3 = team["r3"]
    m3.request(a3, "t2", "r1", lift=False)
    team.pump("request")
    refusals = team.kinds("refuse", "r1")
    assert [(e["to"], e["reason"]) for e in refusals] == [("r3", "busy")]
    # the exchange under way goes on
    team.pump()
    assert team.counters == {"active_coordinations": 1}


# crossing requests: two robots that ask each other in the same instant used to refuse each
# other ("busy") at every planning step in lockstep (R-II: 6–24 refusals in its first
# seconds); now the higher id abandons its unanswered request and serves the lower one
def test_crossing_requests_let_one_trade_through() -> None:
    team = Team({"tA": (9.0, 0.0), "tB": (1.0, 0.0)})
    team.add("r1", (10.0, 0.0))
    team.add("r2", (0.0, 0.0))
    for rid in ("r1", "r2"):
        m, a = team[rid]
        m.replan(a, "start")
        team.pump()
    assert team.markets["r1"].plan == ["tA"]
    assert team.markets["r2"].plan == ["tB"]
    # each is sent to the other's side: a swap would save both 8 m
    team.now = 1.0
    team.move("r1", (0.0, 0.0))
    team.move("r2", (10.0, 0.0))
    for rid in ("r1", "r2"):
        m, a = team[rid]
        m.refresh_costs(a)
        m.broadcast_plan(a)
    team.pump()
    for rid in ("r1", "r2"):
        m, a = team[rid]
        assert m.consider_buying(a)
    team.pump()
    assert team.counters.get("active_coordinations", 0) >= 1, team.kinds("refuse")


def test_a_request_for_a_task_the_robot_does_not_hold_is_refused() -> None:
    team = _team()
    _r1_holds_t1(team)
    m1, a1 = team["r1"]
    m1.request(a1, "t1", "r2", lift=False)
    team.pump()
    assert team.kinds("refuse", "r2")[0]["reason"] == "not held"


# -- passive coordination ------------------------------------------------------------------


def _plan_msg(
    src: str,
    dst: str,
    costs: dict[str, float],
    *,
    active: str | None = None,
    contracted: tuple[str, ...] = (),
    stamp: float = 0.0,
) -> Message:
    tasks = list(costs)
    payload = {
        "tasks": tasks,
        "costs": costs,
        "stamp": stamp,
        "active": tasks[0] if active is None and tasks else active,
        "contracted": list(contracted),
    }
    return Message("plan", src, dst, stamp, payload)


@pytest.mark.parametrize(
    ("their_claim", "their_cost", "drop"),
    [
        ((0.0, 7.0), 3.0, True),  # claimed first: it stands though dearer when it was made
        ((2.0, 3.0), 3.0, False),  # claimed after mine: mine stands though theirs is cheaper
        ((1.0, 4.0), 9.0, True),  # same instant, cheaper then: their cost now does not count
        ((1.0, 6.0), 1.0, False),  # same instant, dearer then
    ],
)
def test_two_robots_driving_to_one_task_agree_by_their_claims(
    their_claim: tuple[float, float], their_cost: float, drop: bool
) -> None:
    """Both drive to t1, each claimed without knowing of the other. Today's costs change as
    they drive (the receiver's is 5 when it reads a plan stamped 3 s ago); the claims do not,
    so both sides compare the same numbers and exactly one keeps the task."""
    team = Team({"t1": (4.0, 0.0)})
    team.add("r1", (0.0, 0.0))
    team.add("r2", (10.0, 0.0))
    m2, _ = team["r2"]
    m2.plan, m2.advertised, m2.claims = ["t1"], {"t1": 5.0}, {"t1": (1.0, 5.0)}
    msg = _plan_msg("r1", "r2", {"t1": their_cost}, stamp=3.0)
    msg = Message("plan", "r1", "r2", 3.0, {**msg.payload, "claims": {"t1": list(their_claim)}})
    team.deliver([msg])
    assert ("t1" not in m2.plan) is drop
    # the other side, reading r2's claim, decides the other way
    m1, _ = team["r1"]
    m1.plan, m1.advertised, m1.claims = ["t1"], {"t1": their_cost}, {"t1": their_claim}
    back = _plan_msg("r2", "r1", {"t1": 5.0}, stamp=3.0)
    team.deliver([Message("plan", "r2", "r1", 3.0, {**back.payload, "claims": {"t1": [1.0, 5.0]}})])
    assert ("t1" in m1.plan) is drop


def test_both_plan_the_task_and_the_lower_cost_keeps_it() -> None:
    team = _team()
    for rid in ("r1", "r2"):
        m, a = team[rid]
        m.replan(a, "start")  # neither has heard the other yet
    assert team.markets["r1"].plan == team.markets["r2"].plan == ["t1"]
    team.pump()
    assert team.markets["r1"].plan == ["t1"]  # 4 m
    assert team.markets["r2"].plan == []  # 6 m
    assert team.agents["r2"].goal is None
    assert team.kinds("yield", "r2")[0]["reason"] == "conflict with r1"


@pytest.mark.parametrize("first", ["r1", "r2"])
def test_a_tie_goes_to_the_lower_robot_id(first: str) -> None:
    team = _team()
    team.move("r2", (8.0, 0.0))  # 4 m from t1, as r1
    for rid in (first, "r2" if first == "r1" else "r1"):
        m, a = team[rid]
        m.replan(a, "start")
    team.pump()
    assert team.markets["r1"].plan == ["t1"]
    assert team.markets["r2"].plan == []


# mine: my plan [t0, t1] or [t1, t0] (t1 active), t1 advertised at 5; theirs: their plan for t1
LOCKS = [
    # (id, t1 is my active task, my contract, their cost, their active, their contract, drop)
    ("free/theirs-cheaper", False, False, 3.0, False, False, True),
    ("free/theirs-dearer", False, False, 7.0, False, False, False),
    ("free/equal-cost-lower-id-theirs", False, False, 5.0, False, False, True),
    ("mine-active/theirs-cheaper", True, False, 3.0, False, False, False),
    ("theirs-active/mine-cheaper", False, False, 7.0, True, False, True),
    ("both-active/theirs-cheaper", True, False, 3.0, True, False, True),
    ("both-active/theirs-dearer", True, False, 7.0, True, False, False),
    ("mine-contracted/theirs-active-cheaper", False, True, 3.0, True, False, False),
    ("theirs-contracted/mine-active-cheaper", True, False, 7.0, False, True, True),
    ("both-contracted/theirs-cheaper", False, True, 3.0, False, True, True),
    ("both-contracted/theirs-dearer", False, True, 7.0, False, True, False),
]


@pytest.mark.parametrize(
    ("mine_active", "mine_contract", "their_cost", "their_active", "their_contract", "drop"),
    [case[1:] for case in LOCKS],
    ids=[case[0] for case in LOCKS],
)
def test_conflict_resolution_respects_locked_tasks(
    mine_active: bool,
    mine_contract: bool,
    their_cost: float,
    their_active: bool,
    their_contract: bool,
    drop: bool,
) -> None:
    team = Team({"t0": (1.0, 0.0), "t1": (4.0, 0.0), "t9": (9.0, 9.0)})
    team.add("r1", (0.0, 0.0))
    team.add("r2", (10.0, 0.0))  # the receiver; r1's id is lower, so r1 wins ties
    m2, _ = team["r2"]
    m2.plan = ["t1", "t0"] if mine_active else ["t0", "t1"]
    m2.advertised = {"t0": 1.0, "t1": 5.0}
    m2.contracted = {"t1"} if mine_contract else set()
    m2.claims = {"t0": (0.0, 1.0), "t1": (0.0, 5.0)}  # claimed in the instant r1 did
    costs = {"t1": their_cost, "t9": 1.0} if their_active else {"t9": 1.0, "t1": their_cost}
    msg = _plan_msg("r1", "r2", costs, contracted=("t1",) if their_contract else ())
    team.deliver([msg])
    assert ("t1" not in m2.plan) is drop
    assert "t0" in m2.plan


@pytest.mark.parametrize("mine_active", [True, False])
def test_a_full_reauction_contests_active_and_contracted_tasks_by_cost(mine_active: bool) -> None:
    team = Team({"t0": (1.0, 0.0), "t1": (4.0, 0.0)})
    team.add("r1", (0.0, 0.0), full_reauction=True)
    team.add("r2", (10.0, 0.0), full_reauction=True)
    m2, _ = team["r2"]
    m2.plan = ["t1", "t0"] if mine_active else ["t0", "t1"]
    m2.advertised = {"t0": 1.0, "t1": 5.0}
    m2.contracted = {"t1"}
    team.deliver([_plan_msg("r1", "r2", {"t1": 3.0})])
    assert "t1" not in m2.plan
    m2.plan = ["t1", "t0"] if mine_active else ["t0", "t1"]
    m2.advertised = {"t0": 1.0, "t1": 5.0}
    m2.contracted = {"t1"}
    team.deliver([_plan_msg("r1", "r2", {"t1": 7.0}, contracted=("t1",), stamp=1.0)])
    assert "t1" in m2.plan


def test_an_older_plan_arriving_late_is_ignored() -> None:
    team = _team()
    m2, _ = team["r2"]
    team.deliver([_plan_msg("r1", "r2", {"t1": 4.0}, stamp=2.0)])
    team.deliver([_plan_msg("r1", "r2", {}, stamp=1.0)])
    assert m2.others["r1"].tasks == ("t1",)
    assert m2.holder("t1") == "r1"


def test_replanning_leaves_tasks_locked_by_teammates_alone() -> None:
    team = Team({"t1": (4.0, 0.0), "t2": (5.0, 0.0)})
    team.add("r1", (0.0, 0.0))
    team.add("r2", (4.5, 0.0))
    m2, a2 = team["r2"]
    # r1 drives to t1 (far for it) and holds t2 under contract; r2 sits between both
    team.deliver([_plan_msg("r1", "r2", {"t1": 4.0, "t2": 1.0}, contracted=("t2",))])
    m2.replan(a2, "idle")
    assert m2.plan == []
    # only active coordination may move them: r2 asks for the one it gains most on
    assert m2.consider_buying(a2)
    (request,) = team.take("request")
    assert request.payload["task"] == "t1"


# -- tasks done --------------------------------------------------------------------------------


def test_learn_done_removes_the_task_everywhere() -> None:
    team = Team({"t1": (4.0, 0.0), "t2": (6.0, 0.0), "t3": (8.0, 0.0)})
    team.add("r1", (0.0, 0.0))
    team.add("r2", (10.0, 0.0))
    m1, a1 = team["r1"]
    team.deliver([_plan_msg("r2", "r1", {"t1": 2.0, "t3": 2.0}, active="t1", contracted=("t1",))])
    m1.plan = ["t1", "t2"]
    m1.advertised = {"t1": 4.0, "t2": 2.0}
    m1.contracted = {"t1"}
    a1.go_to("t1")
    m1.learn_done(a1, "t1")
    assert "t1" in a1.known_done
    assert m1.plan == ["t2"]
    assert m1.advertised == {"t2": 2.0}
    assert m1.contracted == set()
    assert team.agents["r1"].goal == "t2"  # on to the plan's next task, not left standing
    info = m1.others["r2"]
    assert info.tasks == ("t3",)
    assert info.active is None
    assert info.contracted == frozenset()
    assert m1.holder("t1") is None
    assert "t1" not in m1.evaluate(a1).tasks
    # a plan sent before the news, heard after it, does not bring the task back
    team.deliver([_plan_msg("r2", "r1", {"t1": 2.0, "t3": 2.0}, stamp=5.0)])
    assert m1.others["r2"].tasks == ("t3",)
    m1.replan(a1, "idle")
    assert "t1" not in m1.plan


def test_arrival_announces_the_task_and_teammates_forget_it() -> None:
    team = _team()
    _r1_holds_t1(team)
    m1, a1 = team["r1"]
    m2, a2 = team["r2"]
    m1.on_arrival(a1, "t1")
    (done,) = team.take("done")
    assert done.dst == "r2"
    team.deliver([done])
    assert "t1" in a2.known_done
    assert m2.others["r1"].tasks == ()
    assert m1.plan == [] and m2.plan == []


def test_a_robot_whose_active_task_is_done_elsewhere_drives_on_to_its_next_task() -> None:
    # before: the goal was dropped and the rest of the plan kept, so the robot stood still
    # holding tasks its teammates leave to it (verify only re-advertises a plan)
    team = Team({"t1": (4.0, 0.0), "t2": (6.0, 0.0)})
    team.add("r1", (0.0, 0.0))
    team.add("r2", (10.0, 0.0))
    m1, a1 = team["r1"]
    m1.plan = ["t1", "t2"]
    m1.advertised = {"t1": 4.0, "t2": 2.0}
    a1.go_to("t1")
    team.deliver([Message("done", "r2", "r1", 0.0, {"task": "t1"})])
    assert m1.plan == ["t2"]
    assert team.agents["r1"].goal == "t2"
    assert [e["task"] for e in team.kinds("go", "r1")] == ["t1", "t2"]


def test_a_lost_done_is_made_good_by_the_next_plan() -> None:
    # r1 does t1 while r2, which missed r1's plan, drives there too; r1's "done" is lost.
    # Before: plans did not carry what their sender knew done, so r2 did t1 a second time
    # (and had r1 died meanwhile, nobody could have told it).
    team = _team()
    _r1_holds_t1(team)
    m1, a1 = team["r1"]
    m2, a2 = team["r2"]
    m2.plan = ["t1"]
    m2.advertised = {"t1": 6.0}
    a2.go_to("t1")
    m1.on_arrival(a1, "t1")
    assert team.drop("done") == 1
    team.now = 0.5
    m1.broadcast_plan(a1)
    (plan,) = team.take("plan")
    assert plan.payload["tasks"] == [] and plan.payload["done"] == ["t1"]
    team.deliver([plan])
    assert "t1" in a2.known_done
    assert m2.plan == [] and team.agents["r2"].goal is None
    assert team.kinds("drop", "r2")[-1]["reason"] == "done elsewhere"


def test_unknown_message_kinds_are_left_to_the_strategy() -> None:
    team = _team()
    m1, a1 = team["r1"]
    assert not m1.on_message(a1, Message("claim", "r2", "r1", 0.0, {"task": "t1"}))


# -- risk in the costs -------------------------------------------------------------------------


def test_a_tracked_person_on_the_path_raises_the_cost_by_its_risk() -> None:
    team = _team()
    m1, a1 = team["r1"]
    clear = m1.evaluate(a1)
    assert clear.gamma["t1"] == 0.0
    assert clear.direct_cost["t1"] == pytest.approx(4.0)
    for k in range(31):  # 3 s of detections: the filter learns the person stands still
        team.now = 0.1 * k
        a1.tracker.update(team.now, ["h1"], np.array([[2.0, 0.0]]))  # on r1's way to t1
    ev = m1.evaluate(a1)
    assert ev.gamma["t1"] > 1.0
    assert ev.human_ids == ["h1"]
    assert ev.per_human[0, 0] == pytest.approx(ev.gamma["t1"])
    # f(γ) = λ·Δs·γ
    w = team.spec.risk_weight * a1.waypoint_spacing_m
    assert ev.direct_cost["t1"] == pytest.approx(4.0 + w * ev.gamma["t1"])
    # the bid does not depend on the spacing: γ·Δs is the length through personal space
    a1.waypoint_spacing_m = 0.25
    m1.last_eval = None
    coarse = m1.evaluate(a1)
    assert coarse.direct_cost["t1"] == pytest.approx(ev.direct_cost["t1"], rel=0.05)
    assert ev.table.cost(["t1"]) == pytest.approx(ev.direct_cost["t1"])


def test_a_claim_is_stamped_when_the_task_becomes_locked() -> None:
    """A task queued behind the active one is not claimed: it is contested by cost. Its
    claim starts when the robot starts driving to it (or buys it under contract)."""

    m = Market("r1")
    m.plan, m.advertised = ["t0", "t1"], {"t0": 2.0, "t1": 6.0}
    m._lock_claims(0.0)
    assert m.claims == {"t0": (0.0, 2.0)}
    m.plan, m.advertised = ["t1"], {"t1": 4.0}  # t0 done at 7 s: on to t1
    m._lock_claims(7.0)
    m._lock_claims(9.0)  # a later step keeps the stamp
    assert m.claims == {"t1": (7.0, 4.0)}
    m.plan, m.advertised, m.contracted = ["t1", "t2"], {"t1": 4.0, "t2": 3.0}, {"t2"}
    m._lock_claims(10.0)
    assert m.claims == {"t1": (7.0, 4.0), "t2": (10.0, 3.0)}


def test_a_task_bought_into_a_full_plan_stays_in_it() -> None:
    """The plan filled up between accept and confirm, and the bought task's best place is
    last: the trim to ``max_plan_length`` must give back another task, not the one the
    seller has just dropped (nobody would hold it)."""
    from dataclasses import replace

    from desmrta.coordination.market import _Buying

    team = Team({"t0": (1.0, 0.0), "t1": (9.0, 0.0)}, spec=replace(MarketSpec(), max_plan_length=1))
    team.add("r1", (10.0, 0.0))
    team.add("r2", (0.0, 0.0))
    m2, a2 = team["r2"]
    m2.replan(a2, "start")
    assert m2.plan == ["t0"]
    m2.buying = _Buying("r2#0", "t1", "r1", False, "accepted")
    confirm = Message("confirm", "r1", "r2", 0.0, {"nid": "r2#0", "task": "t1", "price": 5.0})
    team.deliver([confirm])
    assert m2.plan == ["t1"]
    assert m2.contracted == {"t1"}


# -- ARBR on the market --------------------------------------------------------------------


@pytest.mark.parametrize(("r2_to_t1", "asks"), [(3.95, True), (4.0, False), (4.05, False)])
def test_a_rebid_goes_to_the_cheapest_robot_without_the_trade_margin(
    r2_to_t1: float, asks: bool
) -> None:
    """Eq. 8's r_j = argmin_r(c): a robot cheaper than the holder by less than the 0.1 m
    margin of unsolicited trades still answers a rebid; an equal or dearer one does not."""
    team = _team()
    _r1_holds_t1(team)  # r1's cost 4 m
    team.move("r2", (4.0 + r2_to_t1, 0.0))
    m1, a1 = team["r1"]
    team.now = 1.0
    m1.rebid(a1, "t1")
    team.pump("rebid")
    assert bool(team.take("request")) is asks


def _arbr_on(team: Team, robot_id: str) -> Any:
    from desmrta_builtins.strategies.arbr import ARBRParams, ARBRRobot

    robot = ARBRRobot(robot_id, ARBRParams())
    team.markets[robot_id] = robot.market
    return robot


def test_a_waiting_arbr_robot_re_advertises_its_cost() -> None:
    """Eq. 8 needs the team to see the waiting robot's cost: its plan goes out every step."""
    from desmrta_builtins.strategies.arbr import RiskHistory, Windows

    team = _team()
    robot = _arbr_on(team, "r1")
    m1, a1 = team["r1"]
    m1.replan(a1, "start")
    team.pump()
    history = robot.history["t1"] = RiskHistory(Windows(1, 1, 3))
    for g in (0.0, 2.0, 4.0):  # rising, below Γ_min: no new firing
        history.add(g)
    robot.waiting_for = "t1"
    team.take()
    team.now = 1.0
    robot.step(a1, 2, m1.evaluate(a1))
    assert robot.waiting_for == "t1"  # still rising: it keeps waiting
    plans = team.take("plan")
    assert plans and all(p.payload["costs"]["t1"] == pytest.approx(4.0) for p in plans)


@pytest.mark.parametrize(("reading", "queued_is_assigned"), [("active", False), ("plan", True)])
def test_arbr_assignment_reading(reading: str, queued_is_assigned: bool) -> None:
    """s_tᵢ: the active task only (§III-D.3's prose) or every task of the plan (eq. 5)."""
    from dataclasses import replace

    from desmrta_builtins.strategies.arbr import ARBRParams, RiskHistory, Windows

    team = Team({"t1": (4.0, 0.0), "t2": (8.0, 0.0)})
    team.add("r1", (0.0, 0.0))
    robot = _arbr_on(team, "r1")
    robot.p = replace(ARBRParams(), assignment=reading)
    m1, a1 = team["r1"]
    m1.replan(a1, "start")
    assert m1.plan == ["t1", "t2"]
    ev = m1.evaluate(a1)
    for t in ("t1", "t2"):
        robot.history[t] = RiskHistory(Windows(1, 1, 2))
        robot.history[t].add(0.0)
        robot.bids[t] = (0.0, 0.0)
    active = robot._trigger_inputs("t1", 1.0, ev, {})
    queued = robot._trigger_inputs("t2", 1.0, ev, {})
    assert active is not None and active[0].is_active
    assert queued is not None and queued[0].is_active is queued_is_assigned
