"""What a worker does with one run task: run it, catch its failure, time it."""

from __future__ import annotations

import time
import traceback
from dataclasses import asdict
from typing import Any

from desmrta._version import __version__
from desmrta.study.spec import RunTask


def execute(task: RunTask) -> dict[str, Any]:
    """Run one task and return its journal row (and its trace if the task keeps it).

    Never raises for a failing run: the traceback goes into the row as ``status: error``.
    The scenario is parsed once per worker process for all the seeds it runs (the
    process's session keeps it, keyed by the file's content and the run's choices and
    overrides; a changed file is read again).
    """
    from desmrta.api import default_session  # imported here so workers start lean

    start = time.perf_counter()
    row: dict[str, Any] = {
        "run_id": task.run_id,
        "index": task.index,
        "cell": task.cell,
        "run": task.run,
        "params": dict(task.params),
        "scenario_file": task.scenario,
    }
    trace = None
    try:
        session = default_session()
        scenario = session.scenario(
            task.scenario,
            strategy=task.strategy,
            perception=task.perception,
            seed=task.seed,
            overrides=task.overrides,
        )
        outcome = session.run(scenario, tracks=task.keep_trace)
        row.update(outcome.record)
        row.update(status="ok", error=None)
        if task.keep_trace:
            trace = outcome.trace
    except (Exception, SystemExit):  # a plugin calling sys.exit() fails its run only
        # the keys every row has; the runner fills in the scenario's name
        row.update(
            desmrta_version=__version__,
            scenario=None,
            strategy=task.strategy,
            perception=task.perception,
            seed=task.seed,
            status="error",
            error=traceback.format_exc(),
        )
    row["wall_s"] = round(time.perf_counter() - start, 6)
    return {"row": row, "trace": trace, "task": asdict(task)}
