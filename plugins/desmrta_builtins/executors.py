"""Study executors: ``local`` (an embedded process pool, the default) and ``dask``.

Both hand each run task to :func:`desmrta.study.worker.execute` and yield rows as they
finish; a run's result depends only on its task (seed included), never on the executor.
A task whose worker process dies is retried at most :data:`WORKER_RETRIES` times; after
that the executor yields ``{"worker_died": reason, "task_index": i}`` in its place, which
the runner journals as a failed run.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import socket
import traceback
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures.process import BrokenProcessPool
from typing import Any
from urllib.parse import urlsplit

from desmrta import Executor, Registry, UserError, hookimpl

#: how often a task is re-sent after the worker running it died
WORKER_RETRIES = 2
#: how long to wait for a Dask scheduler to answer
SCHEDULER_TIMEOUT_S = 10.0


#: execute() never raises, so any other failure is of the result's way back (pickling)
LOST = "the run's result did not come back from its worker:\n"


def _died(i: int, reason: str) -> dict[str, Any]:
    return {"worker_died": reason, "task_index": i}


class LocalSession:
    """A process pool of ``jobs`` workers, with one task more than that in flight (so no
    worker idles while the parent journals a result, and few are lost with a broken pool).

    Every task runs in a worker process, ``--jobs 1`` included, so a run that kills its
    process (a crash in native code, ``os._exit``) is retried and then journaled instead of
    taking the study down with it.
    """

    def __init__(self, jobs: int):
        self.jobs = jobs
        # fork: workers inherit the parent's warm caches (plugins, distance fields)
        methods = mp.get_all_start_methods()
        self._ctx = mp.get_context("fork" if "fork" in methods else "spawn")
        self._pool: cf.ProcessPoolExecutor | None = None

    def _new_pool(self, workers: int) -> cf.ProcessPoolExecutor:
        self._pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=self._ctx)
        return self._pool

    def _drop_pool(self, *, wait: bool) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=wait, cancel_futures=True)
            self._pool = None

    def run(self, fn: Callable[[Any], Any], tasks: Sequence[Any]) -> Iterator[Any]:
        queue = deque(range(len(tasks)))
        deaths: dict[int, int] = {}
        # When a worker dies the pool breaks and every task in flight fails with it, so
        # the one that killed it is unknown. Each of them is rerun alone in a fresh
        # one-worker pool: an innocent task then just finishes, and only a task that
        # kills its worker while alone is charged, so one bad run cannot use up the
        # retries of the runs that happened to share the pool with it.
        suspects: deque[int] = deque()
        while queue or suspects:
            if suspects:
                i = suspects.popleft()
                pool = self._new_pool(1)
                try:
                    result = pool.submit(fn, tasks[i]).result()
                except BrokenProcessPool:
                    self._drop_pool(wait=False)
                    deaths[i] = deaths.get(i, 0) + 1
                    if deaths[i] > WORKER_RETRIES:
                        yield _died(i, f"the worker process died {deaths[i]} times running it")
                    else:
                        suspects.appendleft(i)
                    continue
                except Exception:
                    result = _died(i, LOST + traceback.format_exc())
                self._drop_pool(wait=True)
                yield result
                continue
            pool = self._new_pool(self.jobs)
            inflight: dict[cf.Future[Any], int] = {}
            broken = False
            while (queue and not broken) or inflight:
                while queue and not broken and len(inflight) <= self.jobs:
                    i = queue.popleft()
                    try:
                        inflight[pool.submit(fn, tasks[i])] = i
                    except BrokenProcessPool:
                        # a worker died before its future said so; this task never ran
                        queue.appendleft(i)
                        broken = True
                done, _ = cf.wait(inflight, return_when=cf.FIRST_COMPLETED)
                for fut in sorted(done, key=lambda f: inflight[f]):
                    i = inflight.pop(fut)
                    try:
                        result = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        deaths[i] = deaths.get(i, 0) + 1
                        suspects.append(i)
                        continue
                    except Exception:
                        result = _died(i, LOST + traceback.format_exc())
                    yield result
            self._drop_pool(wait=not broken)

    def close(self) -> None:
        self._drop_pool(wait=False)


class LocalExecutor:
    Params = None

    def open(self, *, jobs: int, scheduler: str | None) -> LocalSession:
        if scheduler:
            raise UserError(
                "--scheduler is for --executor dask; the local executor runs on this machine",
                field="--scheduler",
            )
        return LocalSession(jobs)


class DaskSession:
    def __init__(self, client: Any, cluster: Any):
        self.client = client
        self.cluster = cluster

    def run(self, fn: Callable[[Any], Any], tasks: Sequence[Any]) -> Iterator[Any]:
        from distributed import KilledWorker, as_completed

        # execute() never raises for a failing run, so Dask's `retries` (re-running a task
        # that raised) would only repeat a broken environment; a worker that dies is
        # handled by the scheduler, which reschedules its tasks up to its
        # `allowed-failures` and then raises KilledWorker
        futures = self.client.map(fn, list(tasks), pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        for fut in as_completed(futures):
            i = index[fut.key]
            try:
                result = fut.result()
            except KilledWorker as exc:
                result = _died(i, f"Dask workers running it died repeatedly: {exc}")
            except Exception:
                # the task never reached execute(): a worker without desmrta, a task that
                # cannot be unpickled
                result = _died(i, "the Dask task failed on its worker:\n" + traceback.format_exc())
            yield result
            fut.release()

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def _probe(address: str) -> None:
    """Fail fast on a plain TCP scheduler address nobody listens on.

    distributed keeps retrying a refused connection until its timeout; a refused TCP
    connect is certain at once.
    """
    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    if parts.scheme != "tcp":
        return
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        host, port = None, None
    if not host or port is None:
        raise UserError(
            f"expected a scheduler address like tcp://host:8786, found {address!r}",
            field="--scheduler",
        )
    try:
        with socket.create_connection((host, port), timeout=SCHEDULER_TIMEOUT_S):
            pass
    except OSError as exc:
        reason = exc.strerror or str(exc) or type(exc).__name__
        raise UserError(
            f"cannot reach the Dask scheduler at {address}: {reason}", field="--scheduler"
        ) from None


class DaskExecutor:
    Params = None

    def open(self, *, jobs: int, scheduler: str | None) -> DaskSession:
        try:
            import dask
            from distributed import Client, LocalCluster
        except ImportError:
            raise UserError(
                "the dask executor needs dask.distributed: pip install 'desmrta[dask]'",
                field="--executor",
            ) from None
        if scheduler:
            _probe(scheduler)
            try:
                client = Client(scheduler, timeout=f"{SCHEDULER_TIMEOUT_S}s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise UserError(
                    f"cannot reach the Dask scheduler at {scheduler}: {exc}", field="--scheduler"
                ) from None
            return DaskSession(client, None)
        # our own scheduler: a task is given up after as many worker deaths as locally
        with dask.config.set({"distributed.scheduler.allowed-failures": WORKER_RETRIES}):
            cluster = LocalCluster(
                n_workers=jobs, threads_per_worker=1, processes=True, dashboard_address=None
            )
        return DaskSession(Client(cluster), cluster)


@hookimpl
def desmrta_register_executors(registry: Registry[Executor]) -> None:
    registry.register("local", LocalExecutor(), description="embedded process pool (default)")
    registry.register(
        "dask", DaskExecutor(), description="dask.distributed cluster or LocalCluster"
    )
