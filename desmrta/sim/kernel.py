"""One run: a SimPy environment whose processes move robots, sense, plan and talk."""

from __future__ import annotations

import math
from collections.abc import Callable, Generator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import simpy

from desmrta.errors import InternalError, PluginError
from desmrta.interfaces import LocalPlanner, LocalView, Navigator, SocialCostShape, Strategy
from desmrta.people.reactive import ReactiveCrowd
from desmrta.people.tracking import make_tracker
from desmrta.sim.agent import RobotAgent, timer_process
from desmrta.sim.comms import MessageBus
from desmrta.sim.context import RunContext
from desmrta.sim.faults import failure_process, heartbeat_process, slowdown_process
from desmrta.sim.invariants import Monitor, monitor_process, watch
from desmrta.sim.invariants import report as invariants_report
from desmrta.sim.mission import Mission, TaskState, Trace
from desmrta.sim.results import RunOutcome, assemble
from desmrta.sim.robot import Robot, motion_process
from desmrta.spec.model import ScenarioSpec

#: how far from a task's location the end of a path may be (the navigator snaps goals to the
#: nearest navigable cell centre, at most five cells away)
ARRIVAL_TOLERANCE_M = 0.4


@dataclass
class Run:
    """Mutable state of one simulation, owned by the kernel's processes.

    The other parts of a run get it only as one of the narrow views of
    :mod:`desmrta.sim.views` (the agent an ``AgentRun``, faults a ``FaultRun``, …), which
    this class satisfies structurally.
    """

    ctx: RunContext
    env: simpy.Environment
    bus: MessageBus
    mission: Mission
    trace: Trace
    robots: list[Robot] = field(default_factory=list)
    agents: list[RobotAgent] = field(default_factory=list)
    strategies: list[Strategy] = field(default_factory=list)
    released: dict[str, tuple[float, float]] = field(default_factory=dict)
    counters: dict[str, int] = field(default_factory=dict)
    #: (from task, to task) → FMM distance, filled on first use: tasks do not move, so it
    #: is the same for every robot (each robot's own cache computed a fleet's T² again)
    between: dict[tuple[str, str], float] = field(default_factory=dict)
    #: per pose sample (rounded time): each robot's heading and tracked people, when the
    #: run records tracks (``simulate(..., tracks=True)``)
    samples: dict[float, dict[str, Any]] = field(default_factory=dict)

    @property
    def spec(self) -> ScenarioSpec:
        return self.ctx.scenario.spec

    @property
    def navigator(self) -> Navigator:
        return self.ctx.navigator

    @property
    def social_cost(self) -> SocialCostShape:
        return self.ctx.social_cost

    @property
    def failure_detection(self) -> bool:
        """Heartbeats and presumed deaths only where failures or partitions are injected:
        elsewhere a strategy that rarely talks must not be taken for dead."""
        f = self.spec.faults
        return bool(f.robot_failures or f.partitions)

    @property
    def robot_ids(self) -> tuple[str, ...]:
        return tuple(r.id for r in self.robots)

    def schedule(self, delay_s: float, callback: Callable[[], None]) -> None:
        self.env.process(timer_process(self.env, delay_s, callback))

    def call(self, i: int, method: str, *args: Any) -> None:
        """Call strategy ``i``'s ``method``; a plugin's exception fails the run, named."""
        try:
            getattr(self.strategies[i], method)(self.agents[i], *args)
        except PluginError:
            raise
        except Exception as exc:
            name = self.ctx.strategy_name
            raise PluginError(
                f"strategy {name!r} ({self.ctx.strategy_provider}) raised in {method} "
                f"for {self.robots[i].id} at t={self.env.now:.3f}: "
                f"{type(exc).__name__}: {exc}"
            ) from exc

    def on_arrival(self, robot: Robot, goal: str | None) -> None:
        if goal is None:
            return
        # ground truth completes a task only where it is: a path that ends elsewhere is a
        # navigation bug, not a delivery
        tx, ty = self.mission.tasks[goal].xy
        x, y = robot.xy_ref
        if math.hypot(x - tx, y - ty) > ARRIVAL_TOLERANCE_M:
            raise InternalError(
                f"{robot.id} reached the end of its path to {goal} at ({x:.3f}, {y:.3f}), "
                f"{math.hypot(x - tx, y - ty):.3f} m from the task at ({tx:.3f}, {ty:.3f})"
            )
        self.mission.complete(goal, robot.id)
        self.agents[robot.index].known_done.add(goal)
        self.call(robot.index, "on_arrival", goal)

    def arrived_now(self, robot: Robot) -> None:
        """A robot told to go where it already is: complete at once, as an event."""
        if robot.goal is not None and robot.path is not None and robot.length <= 1e-9:
            goal = robot.arrive(self.env.now)
            self.on_arrival(robot, goal)


def simulate(ctx: RunContext, *, tracks: bool = False) -> RunOutcome:
    """Run one scenario to completion or to its time limit.

    Args:
        ctx: the run's context.
        tracks: also sample, every ``trace.pose_step_s``, each robot's heading and its
            tracker's people (mean and 2 × 2 position covariance) for the trace's ``poses``
            events. Only for runs whose trace is kept: it costs time and memory, and it
            changes nothing else (the sampler only reads).
    """
    spec = ctx.scenario.spec
    env = simpy.Environment()
    trace = Trace()
    tasks = {t.id: TaskState(t.id, ctx.scenario.task_xy[t.id], t.release_s) for t in spec.tasks}
    mission = Mission(env, tasks, trace)
    bus = MessageBus(env, spec.comms, ctx.streams.get("comms"), spec.faults)
    run = Run(ctx, env, bus, mission, trace)
    for t in spec.tasks:
        if t.release_s <= 0:
            run.released[t.id] = tasks[t.id].xy
    for i, r in enumerate(spec.robots):
        robot = Robot(
            r.id, i, ctx.scenario.robot_starts[i], math.radians(r.heading_deg), r.speed_mps
        )
        run.robots.append(robot)
    for i, robot in enumerate(run.robots):
        tracker = make_tracker(spec.tracking)
        agent = RobotAgent(run, robot, ctx.streams.get(f"strategy/{robot.id}"), tracker)
        run.agents.append(agent)
        run.strategies.append(ctx.strategy.create(ctx.strategy_params, robot.id))
        bus.attach(robot.id, _inbox(run, i))
    # a navigator that steers (fmm-dwa) drives every robot by velocity commands from one
    # control process per robot; otherwise motion stays purely event-driven
    planner = ctx.navigator if isinstance(ctx.navigator, LocalPlanner) else None
    for i, robot in enumerate(run.robots):
        robot.driven = planner is not None
        robot.proc = env.process(motion_process(env, robot, run.on_arrival))
        env.process(perception_process(env, run, i))
        env.process(planning_process(env, run, i))
        if planner is not None:
            env.process(control_process(env, run, i, planner))
    for t in spec.tasks:
        if t.release_s > 0:
            env.process(_release(env, run, t.id, t.release_s))
    faults = spec.faults
    for failure in faults.robot_failures:
        env.process(failure_process(env, run, failure))
    for slowdown in faults.slowdowns:
        env.process(slowdown_process(env, run, slowdown))
    if run.failure_detection and len(run.robots) > 1:
        for i in range(len(run.robots)):
            env.process(heartbeat_process(env, run, i))
    if isinstance(ctx.crowd, ReactiveCrowd):
        # reactive people only: scripted ones stay a closed form, with no process
        env.process(crowd_process(env, run, ctx.crowd))
    if tracks:
        env.process(sample_process(env, run, spec.trace.pose_step_s))
    monitor = Monitor(stop=env.event())
    watch(run, monitor)
    env.process(monitor_process(env, run, monitor))
    limit = env.timeout(spec.time_limit_s)
    env.run(until=simpy.AnyOf(env, [mission.all_done, limit, monitor.stop]))
    end = float(env.now)
    for robot in run.robots:
        robot.freeze(end)
    return assemble(run, end, invariants_report(run, monitor, end))


def _inbox(run: Run, i: int) -> Callable[[Any], None]:
    per_tick = run.spec.tracking.fuse_shared == "per_tick"

    def deliver(message: Any) -> None:
        if run.robots[i].dead:
            return
        agent = run.agents[i]
        agent.last_heard[message.src] = float(run.env.now)
        if message.kind == "heartbeat":
            return
        if message.kind == "failed":
            agent.announced_dead.add(message.src)
        if message.kind == "detections":
            # shared detections feed the tracker (now, or at the next perception tick),
            # then the strategy sees the message too
            if per_tick:
                agent.tracker.receive_shared(message.payload)
            else:
                agent.tracker.update_shared(message.payload, run.env.now)
        run.call(i, "on_message", message)

    return deliver


def _release(
    env: simpy.Environment, run: Run, task_id: str, at_s: float
) -> Generator[Any, None, None]:
    yield env.timeout(at_s)
    run.released[task_id] = run.mission.tasks[task_id].xy
    run.trace.event(env.now, "task_released", task=task_id)
    for i in range(len(run.robots)):
        run.call(i, "on_task_added", task_id)


def planning_process(env: simpy.Environment, run: Run, i: int) -> Generator[Any, None, None]:
    """The strategy loop of robot ``i``: start, then one call per planning step k."""
    period = 1.0 / run.spec.rates.planning_hz
    run.call(i, "start")
    k = 0
    robot = run.robots[i]
    while True:
        yield env.timeout(period)
        if robot.dead:
            return
        k += 1
        run.call(i, "on_planning_step", k)


def perception_process(env: simpy.Environment, run: Run, i: int) -> Generator[Any, None, None]:
    """Robot ``i`` senses people, feeds its tracker, shares, and applies the safety rule."""
    ctx = run.ctx
    robot = run.robots[i]
    agent = run.agents[i]
    period = 1.0 / run.spec.rates.perception_hz
    rng = ctx.streams.get(f"perception/{robot.id}")
    noise = run.spec.tracking.noise_m
    share = run.spec.comms.share_detections and len(run.robots) > 1
    crowd = ctx.crowd
    ids = np.array(crowd.ids, dtype=object)
    while not robot.dead:
        now = float(env.now)
        # what teammates shared since the last tick, before this tick's own detections
        agent.tracker.fuse_received()
        if crowd.n:
            humans = crowd.positions(now)
            xy = np.array(robot.position(now))
            heading = robot.heading(now)
            seen = ctx.perceiver.visible(xy, heading, humans)
            if seen.any():
                z = humans[seen] + rng.normal(0.0, noise, size=(int(seen.sum()), 2))
                seen_ids = list(ids[seen])
                agent.tracker.update(now, seen_ids, z)
                if share:
                    run.bus.broadcast(
                        robot.id,
                        "detections",
                        {"t_obs": now, "ids": seen_ids, "xy": z.tolist()},
                    )
            agent.tracker.prune(now)
            # a steering navigator keeps its own distance (its control process halts it)
            if robot.goal is not None and not robot.driven:
                was = robot.halted
                robot.set_halted(now, ctx.navigator.must_halt(xy, heading, humans))
                if robot.halted != was:
                    kind = "halt" if robot.halted else "halt_end"
                    run.trace.event(now, kind, robot=robot.id, task=robot.goal)
        yield env.timeout(period)


def control_process(
    env: simpy.Environment, run: Run, i: int, planner: LocalPlanner
) -> Generator[Any, None, None]:
    """Robot ``i``'s local planner: every control period, the velocity to hold until the
    next one. A robot the planner holds still (no admissible motion) is halted, with
    ``halt``/``halt_end`` events as the safety rule's; the strategy still sees it moving
    towards its goal, as a real robot's navigation stack would report."""
    robot = run.robots[i]
    agent = run.agents[i]
    period = 1.0 / run.spec.rates.control_hz
    crowd = run.ctx.crowd
    no_humans = np.zeros((0, 2))
    while not robot.dead:
        now = float(env.now)
        goal = robot.goal
        if goal is not None and robot.path is not None and not robot.stopped:
            xy = robot.position(now)
            others = [r.position(now) for r in run.robots if r is not robot and not r.dead]
            view = LocalView(
                now=now,
                robot_id=robot.id,
                xy=np.array(xy),
                velocity=np.array(robot.vel if robot.moving else (0.0, 0.0)),
                speed_mps=robot.speed_mps,
                goal=goal,
                path=robot.remaining_path(now, goal),  # type: ignore[arg-type]
                humans_xy=crowd.positions(now) if crowd.n else no_humans,
                robots_xy=np.array(others) if others else no_humans,
                tracker=agent.tracker,
                period_s=period,
            )
            cmd = planner.command(view)
            if cmd is None:
                run.on_arrival(robot, robot.arrive(now))
            else:
                blocked = abs(cmd[0]) + abs(cmd[1]) < 1e-9
                if blocked != robot.halted:
                    robot.set_halted(now, blocked)
                    kind = "halt" if blocked else "halt_end"
                    run.trace.event(now, kind, robot=robot.id, task=goal)
                robot.drive(now, (float(cmd[0]), float(cmd[1])))
        yield env.timeout(period)


def crowd_process(
    env: simpy.Environment, run: Run, crowd: ReactiveCrowd
) -> Generator[Any, None, None]:
    """Steps the reactive people (SPEC §4) at their model's own ``dt_s``.

    The step taken at ``k·dt`` computes the people at ``(k+1)·dt``, so whatever reads the
    crowd between the two (perception, a control tick) finds it already known: the crowd
    runs one step ahead and nobody waits for it. In that step each robot moves to where its
    current motion puts it at ``(k+1)·dt``; a command given within the step reaches the
    people a step late (at 0.5 m/s and dt = 0.05 s, at most 2.5 cm). A step is taken at
    ``k·dt`` exactly (not by summing steps), so knot k is always at time ``k·dt``.
    """
    dt = crowd.dt_s
    while True:
        t_next = (crowd.knots + 1) * dt
        crowd.advance(np.array([r.position(t_next) for r in run.robots]).reshape(-1, 2))
        yield env.timeout(max(0.0, crowd.knots * dt - float(env.now)))


def sample_process(env: simpy.Environment, run: Run, step_s: float) -> Generator[Any, None, None]:
    """Every ``step_s`` (the pose step), each robot's heading and what its tracker believes.

    A sample at ``k·step_s`` is taken at that absolute time (not by summing steps), so its
    rounded time is the one the ``poses`` event of the same step carries.
    """
    k = 0
    while True:
        now = float(env.now)
        sample: dict[str, Any] = {"headings": {}, "tracks": {}}
        for robot, agent in zip(run.robots, run.agents, strict=True):
            sample["headings"][robot.id] = round(robot.heading(now), 4)
            if robot.dead:
                continue
            tracker = agent.tracker
            people: dict[str, list[float]] = {}
            if len(tracker):
                mean, (xx, xy, yy) = tracker.predict_blocks(np.array([now]))
                for j, pid in enumerate(tracker.ids):
                    people[pid] = [
                        round(float(mean[j, 0, 0]), 3),
                        round(float(mean[j, 0, 1]), 3),
                        round(float(xx[j, 0]), 5),
                        round(float(xy[j, 0]), 5),
                        round(float(yy[j, 0]), 5),
                    ]
            sample["tracks"][robot.id] = people
        run.samples[round(now, 6)] = sample
        k += 1
        yield env.timeout(max(0.0, k * step_s - float(env.now)))
