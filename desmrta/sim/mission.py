"""Ground truth of the mission: which task is done, by whom, when; and the event trace."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import simpy


@dataclass
class TaskState:
    id: str
    xy: tuple[float, float]
    release_s: float
    done_at: float | None = None
    done_by: str | None = None
    executions: int = 0


class Trace:
    """Events of a run as plain records (written as JSON lines with ``--out``)."""

    def __init__(self) -> None:
        self.events: list[dict[str, Any]] = []

    def event(self, t: float, kind: str, **fields: Any) -> None:
        self.events.append({"t": round(float(t), 6), "kind": kind, **fields})


@dataclass
class Mission:
    """Task completion as the world sees it (robots learn of it only through messages)."""

    env: simpy.Environment
    tasks: dict[str, TaskState]
    trace: Trace
    all_done: simpy.Event = field(init=False)
    duplicate_executions: int = 0

    def __post_init__(self) -> None:
        self.all_done = self.env.event()

    def complete(self, task_id: str, robot_id: str) -> bool:
        """Record that ``robot_id`` reached ``task_id``; False if it was already done."""
        task = self.tasks[task_id]
        task.executions += 1
        now = self.env.now
        if task.done_at is not None:
            self.duplicate_executions += 1
            self.trace.event(now, "task_redone", task=task_id, robot=robot_id)
            return False
        task.done_at = now
        task.done_by = robot_id
        self.trace.event(now, "task_done", task=task_id, robot=robot_id)
        if all(t.done_at is not None for t in self.tasks.values()) and not self.all_done.triggered:
            self.all_done.succeed()
        return True

    @property
    def finished(self) -> bool:
        return all(t.done_at is not None for t in self.tasks.values())

    def summary(self) -> Mapping[str, TaskState]:
        return self.tasks
