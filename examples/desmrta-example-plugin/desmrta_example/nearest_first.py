# file: desmrta_example/nearest_first.py
"""Strategy ``nearest-first``: a robot takes the task nearest to it that no teammate is nearer to.

Every planning step each robot broadcasts where it is, where it is going and which tasks it
knows to be done. From the latest positions, its own as last announced (so that every robot
reasons from the same numbers), each robot matches robots to tasks nearest pair first: the
(robot, task) pair with the shortest FMM distance is matched, both drop out, and so on. A
robot drives to its match, or stands still if every task has a nearer teammate. The task a
robot is already driving to counts ``switch_margin_m`` nearer, so two robots at similar
distances do not swap goals back and forth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from desmrta import Agent, Message, Registry, StrategyFactory, hookimpl, spec_field

XY = tuple[float, float]


@dataclass(frozen=True)
class NearestFirstParams:
    """Parameters of ``nearest-first`` (``[params.nearest-first]``)."""

    switch_margin_m: float = spec_field(
        0.5, ge=0.0, doc="the task a robot drives to counts this much nearer (no dithering)"
    )


class NearestFirstRobot:
    """One robot's side of the nearest-pair-first matching."""

    def __init__(self, params: NearestFirstParams, robot_id: str):
        self.params = params
        self.robot_id = robot_id
        # robot id -> (position, goal) as last announced
        self.seen: dict[str, tuple[XY, str | None]] = {}

    def start(self, agent: Agent) -> None:
        self._announce(agent)  # the first match waits for everyone's position (step k = 1)

    def on_planning_step(self, agent: Agent, k: int) -> None:
        self._choose(agent)
        self._announce(agent)

    def on_message(self, agent: Agent, message: Message) -> None:
        if message.kind != "where":
            return
        p = message.payload
        self.seen[message.src] = ((float(p["x"]), float(p["y"])), p["goal"])
        agent.known_done.update(p["done"])
        if agent.goal is not None and agent.goal in agent.known_done:
            agent.drop_goal("done by a teammate")
            self._choose(agent)

    def on_arrival(self, agent: Agent, task_id: str) -> None:
        self.seen[agent.id] = (agent.position(), None)
        self._choose(agent)
        self._announce(agent)

    def on_task_added(self, agent: Agent, task_id: str) -> None:
        self._choose(agent)

    def _announce(self, agent: Agent) -> None:
        x, y = agent.position()
        self.seen[agent.id] = ((x, y), agent.goal)
        agent.broadcast("where", x=x, y=y, goal=agent.goal, done=sorted(agent.known_done))

    def _choose(self, agent: Agent) -> None:
        dead = agent.presumed_dead()
        pairs: list[tuple[float, str, str]] = []
        for robot, (xy, goal) in self.seen.items():
            if robot in dead:
                continue
            for task in agent.open_tasks():
                d = agent.distance(task, xy)
                if math.isinf(d):
                    continue
                pairs.append((d - self.params.switch_margin_m if task == goal else d, robot, task))
        matched_robots: set[str] = set()
        matched_tasks: set[str] = set()
        for _, robot, task in sorted(pairs):  # ties: the lower robot id, then the lower task id
            if robot in matched_robots or task in matched_tasks:
                continue
            if robot == agent.id:
                agent.go_to(task)
                return
            matched_robots.add(robot)
            matched_tasks.add(task)
        if agent.goal is not None:
            agent.drop_goal("a teammate is nearer")


class NearestFirst:
    """The factory desmrta registers: one :class:`NearestFirstRobot` per robot."""

    Params = NearestFirstParams

    def create(self, params: NearestFirstParams | None, robot_id: str) -> NearestFirstRobot:
        return NearestFirstRobot(params or NearestFirstParams(), robot_id)


@hookimpl
def desmrta_register_strategies(registry: Registry[StrategyFactory]) -> None:
    registry.register(
        "nearest-first",
        NearestFirst(),
        description="each robot takes the task nearest to it that no teammate is nearer to",
    )
