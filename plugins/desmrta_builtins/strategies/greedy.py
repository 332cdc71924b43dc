"""Strategy ``greedy``: the baseline every comparison needs.

A free robot claims the nearest unclaimed task by FMM distance and broadcasts the claim.
Two claims on one task go to the lower cost (ties: the lower robot id); the loser drops it
and claims another. Claims are re-broadcast every planning step, so a lost message only
delays agreement; a finished task is announced, re-announced to latecomers, and repeated in
every re-broadcast claim (an idle robot re-broadcasts an empty one), so a lost announcement
is made good within a step even if the robot that did the task dies later.
"""

from __future__ import annotations

from dataclasses import dataclass

from desmrta import Agent, Message, spec_field


@dataclass(frozen=True)
class GreedyParams:
    rebroadcast: bool = spec_field(True, doc="re-send the current claim every planning step")


Claim = tuple[float, str]  # (cost, robot id): the smaller wins


class GreedyRobot:
    def __init__(self, params: GreedyParams, robot_id: str):
        self.params = params
        self.robot_id = robot_id
        self.claims: dict[str, Claim] = {}
        self.mine: str | None = None

    def start(self, agent: Agent) -> None:
        self._choose(agent)

    def on_planning_step(self, agent: Agent, k: int) -> None:
        dead = agent.presumed_dead()
        for task, (_, holder) in list(self.claims.items()):
            if holder in dead:
                del self.claims[task]  # an orphaned task is free to claim again
        if self.mine is None:
            self._choose(agent)
        elif self.params.rebroadcast:
            cost, _ = self.claims[self.mine]
            agent.broadcast("claim", task=self.mine, cost=cost, done=sorted(agent.known_done))
        if self.mine is None and self.params.rebroadcast and agent.known_done:
            agent.broadcast("claim", task=None, cost=None, done=sorted(agent.known_done))

    def on_message(self, agent: Agent, message: Message) -> None:
        p = message.payload
        if message.kind == "done":
            self._learn_done(agent, p["task"])
        elif message.kind == "claim":
            for done in p.get("done", ()):
                if done not in agent.known_done:
                    self._learn_done(agent, done)
            task = p["task"]
            if task is None:
                return  # an idle teammate repeating what it knows done
            if task in agent.known_done:
                agent.send(message.src, "done", task=task)
                return
            theirs: Claim = (float(p["cost"]), message.src)
            held = self.claims.get(task)
            if held is not None and held < theirs and held[1] != message.src:
                return  # a better claim is known; the sender will hear it and yield
            self.claims[task] = theirs
            if self.mine == task:
                agent.trace("claim_lost", task=task, to=message.src)
                self.mine = None
                agent.drop_goal("conflict")
                self._choose(agent)

    def on_arrival(self, agent: Agent, task_id: str) -> None:
        agent.broadcast("done", task=task_id)
        self._learn_done(agent, task_id)

    def on_task_added(self, agent: Agent, task_id: str) -> None:
        if self.mine is None:
            self._choose(agent)

    def _learn_done(self, agent: Agent, task: str) -> None:
        agent.known_done.add(task)
        self.claims.pop(task, None)
        if self.mine == task:
            self.mine = None
            if agent.goal == task:
                agent.drop_goal("done elsewhere")
            self._choose(agent)

    def _choose(self, agent: Agent) -> None:
        best: tuple[float, str] | None = None
        for task in agent.open_tasks():
            holder = self.claims.get(task)
            if holder is not None and holder[1] != self.robot_id:
                continue
            d = agent.distance(task)
            if d == float("inf"):
                continue
            if best is None or (d, task) < best:
                best = (d, task)
        if best is None:
            return
        cost, task = best
        self.mine = task
        self.claims[task] = (cost, self.robot_id)
        agent.trace("claim", task=task, cost=round(cost, 4))
        agent.broadcast("claim", task=task, cost=cost)
        agent.go_to(task)


class Greedy:
    Params = GreedyParams

    def create(self, params: GreedyParams | None, robot_id: str) -> GreedyRobot:
        return GreedyRobot(params or GreedyParams(), robot_id)
