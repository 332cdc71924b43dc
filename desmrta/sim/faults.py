"""Injected faults as processes: robot failures, slow-downs, and the heartbeats that let a
team notice a silent failure. Latency, loss and partitions live in the message bus."""

from __future__ import annotations

from collections.abc import Generator
from typing import TYPE_CHECKING, Any

import simpy

from desmrta.spec.model import RobotFailure, Slowdown

if TYPE_CHECKING:
    from desmrta.sim.views import FaultRun


def failure_process(
    env: simpy.Environment, run: FaultRun, failure: RobotFailure
) -> Generator[Any, None, None]:
    """At ``at_s`` the robot dies; an announced failure is broadcast first."""
    yield env.timeout(failure.at_s)
    i = run.robot_ids.index(failure.robot)
    robot = run.robots[i]
    if robot.dead:
        return
    if failure.mode == "announced":
        run.bus.broadcast(robot.id, "failed", {"robot": robot.id})
    robot.kill(env.now)
    run.bus.dead.add(robot.id)
    run.trace.event(env.now, "robot_failed", robot=robot.id, mode=failure.mode)


def slowdown_process(
    env: simpy.Environment, run: FaultRun, slowdown: Slowdown
) -> Generator[Any, None, None]:
    yield env.timeout(slowdown.at_s)
    robot = run.robots[run.robot_ids.index(slowdown.robot)]
    if robot.dead:
        return
    robot.set_speed(env.now, robot.speed_mps * slowdown.speed_factor)
    run.trace.event(env.now, "slowdown", robot=robot.id, speed_mps=round(robot.speed_mps, 4))


def heartbeat_process(env: simpy.Environment, run: FaultRun, i: int) -> Generator[Any, None, None]:
    """A small periodic message, so silence means failure (or a partition), whatever the
    strategy's own message pattern."""
    period = run.spec.faults.heartbeat_timeout_s / 3.0
    robot = run.robots[i]
    while not robot.dead:
        run.bus.broadcast(robot.id, "heartbeat", {})
        yield env.timeout(period)
