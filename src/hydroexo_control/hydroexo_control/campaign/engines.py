"""Where a campaign's runs execute: a local process pool, or an existing Dask distributed cluster.

Both take the same :class:`~.tasks.RunTask` list, call :func:`~.tasks.run_task` on it, and hand
each finished row to ``on_row`` as it arrives (in completion order; the rows themselves do not
depend on the engine). A worker that dies mid-run costs nothing: its runs are run again elsewhere
(locally: on a new pool; Dask: by the scheduler), and a run that kills its worker three times is
recorded as a row with that cause. ``KeyboardInterrupt`` stops the engine at once: its workers are
ended, the rows finished so far were handed over already.
"""
from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import uuid
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from .tasks import CampaignError, RunTask, code_fingerprint, run_task

__all__ = ["LocalEngine", "DaskEngine", "lost_row"]

#: how often a run may take its worker down before it is recorded as a fault
MAX_ATTEMPTS = 3


def lost_row(task: RunTask, why: str) -> dict:
    """The row of a run that could not be completed by any worker."""
    return {"run_id": task.run_id, "sample_id": task.sample_id, "pair": task.pair, "noise_seed": task.noise_seed,
            **{f"factor.{k}": float(v) for k, v in task.draws.items()}, "stable": False, "fault": why, "error": why}


def _ignore_sigint() -> None:
    # Ctrl-C reaches the whole process group: the parent decides, the workers carry on until ended
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class LocalEngine:
    """A pool of ``workers`` processes on this machine (fresh interpreters: ``spawn``)."""

    name = "local"

    def __init__(self, workers: int | None = None):
        self.workers = int(workers or os.cpu_count() or 1)
        if self.workers < 1:
            raise CampaignError(f"--workers must be >= 1, got {workers}")
        self.restarts = 0

    def describe(self) -> str:
        return f"local, {self.workers} worker process{'es' if self.workers > 1 else ''}"

    def run(self, tasks: list[RunTask], on_row: Callable[[dict], object]) -> None:
        todo = list(reversed(tasks))  # popped from the end: in order
        attempts: dict[str, int] = {}
        ctx = multiprocessing.get_context("spawn")
        while todo:
            pool = ProcessPoolExecutor(self.workers, mp_context=ctx, initializer=_ignore_sigint)
            inflight: dict[Future, RunTask] = {}
            try:
                while todo or inflight:
                    while todo and len(inflight) < 2 * self.workers:  # a short queue: little lost to a dead worker
                        fut = pool.submit(run_task, todo[-1])  # BrokenProcessPool here: the task stays in todo
                        inflight[fut] = todo.pop()
                    done, _ = wait(inflight, return_when=FIRST_COMPLETED)
                    for fut in done:
                        row = fut.result()  # BrokenProcessPool if a worker died: the run stays in flight
                        del inflight[fut]
                        on_row(row)
                pool.shutdown()
            except BrokenProcessPool:
                self.restarts += 1
                print(f"[campaign] a worker process died; {len(inflight)} run(s) in flight go to a new pool",
                      file=sys.stderr, flush=True)
                for task in inflight.values():
                    attempts[task.run_id] = attempts.get(task.run_id, 0) + 1
                    if attempts[task.run_id] >= MAX_ATTEMPTS:
                        on_row(lost_row(task, f"error: the worker process died {MAX_ATTEMPTS} times running this run"))
                    else:
                        todo.append(task)
                _end(pool)
            except BaseException:
                _end(pool)
                raise


def _end(pool: ProcessPoolExecutor) -> None:
    """Stop a pool now: pending runs cancelled, running ones ended with their processes."""
    pool.shutdown(wait=False, cancel_futures=True)
    for child in multiprocessing.active_children():
        child.terminate()
    for child in multiprocessing.active_children():
        child.join(timeout=5)


class DaskEngine:
    """An existing Dask distributed cluster (``--scheduler tcp://HOST:PORT``). Every worker must
    run this same hydroexo code (checked: a hash of the source files) in an environment that has
    it installed; the cluster's own settings decide how often a task may lose its worker
    (``distributed.scheduler.allowed-failures``, 3 by default) before it is a lost run."""

    name = "dask"

    def __init__(self, address: str, timeout_s: float = 10.0):
        try:
            from distributed import Client
        except ImportError as exc:  # pragma: no cover - a dependency of the project
            raise CampaignError(f"--scheduler needs dask distributed: {exc}") from None
        try:
            self.client: Any = Client(address, timeout=timeout_s)
        except OSError as exc:
            raise CampaignError(f"--scheduler {address}: cannot connect ({exc})") from None
        self.address = address
        mine = code_fingerprint()
        theirs = self.client.run(code_fingerprint)
        if not theirs:
            self.client.close()
            raise CampaignError(f"--scheduler {address}: the cluster has no workers")
        other = sorted(w for w, fp in theirs.items() if fp != mine)
        if other:
            self.client.close()
            raise CampaignError(f"--scheduler {address}: worker(s) {', '.join(other)} run other hydroexo code "
                                f"(source hash {theirs[other[0]]}, here {mine}); install this checkout there")
        self.n_workers = len(theirs)

    def describe(self) -> str:
        return f"dask at {self.address}, {self.n_workers} worker(s)"

    def run(self, tasks: list[RunTask], on_row: Callable[[dict], object]) -> None:
        from distributed import as_completed

        tag = uuid.uuid4().hex[:8]
        futures = {self.client.submit(run_task, t, key=f"hydroexo-{t.run_id}-{tag}", pure=False): t for t in tasks}
        try:
            for fut in as_completed(futures):
                task = futures[fut]
                try:
                    row = fut.result()
                except Exception as exc:  # noqa: BLE001 - KilledWorker and the like: the run is a row
                    row = lost_row(task, f"error: {type(exc).__name__}: {exc}")
                on_row(row)
                fut.release()
        except BaseException:
            self.client.cancel(list(futures))
            raise

    def close(self) -> None:
        self.client.close()
