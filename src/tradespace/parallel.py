"""Run independent tasks on local processes (the default) or a Dask distributed cluster.

One executor for every batch job (dataset shards, catalog sweeps, evaluations): ``run_tasks``
yields each task's result as it finishes, so callers can write results and update progress bars
as they arrive. Tasks must be picklable top-level functions whose results carry their own identity
(completion order is not submission order). Local workers are spawned (no fork of a process that
holds torch threads) with one BLAS thread each: the matrices are tiny and the parallelism is
across tasks. A worker exits by itself when its coordinator dies (killed, even with SIGKILL).

Interruption: the coordinator alone decides. Workers ignore SIGINT (a Ctrl-C reaches the whole
process group, and a worker that died of it mid-task used to leave the pool waiting forever);
when the coordinator stops iterating, for whatever reason, it cancels what is pending and ends its
workers (SIGTERM, then SIGKILL after a grace period), so no worker outlives the call.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import signal
import threading
import time
from typing import Callable, Iterable, Iterator, TypeVar

from tradespace.errors import TradespaceError

T = TypeVar("T")
R = TypeVar("R")


class ParallelError(TradespaceError):
    """The executor itself is unusable (no Dask installed, unreachable scheduler)."""


def default_workers() -> int:
    return os.cpu_count() or 1


def _worker_init(parent: int) -> None:
    """Worker initializer: ignore SIGINT (the coordinator handles it and ends the pool), and end
    this worker when its parent dies. A coordinator killed with SIGKILL cannot shut its pool down,
    and the workers would otherwise wait forever."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch():
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def run_tasks(fn: Callable[[T], R], items: Iterable[T], workers: int | None = None,
              scheduler: str | None = None) -> Iterator[R]:
    """``fn(item)`` for every item, yielded in completion order.

    ``scheduler``: a Dask scheduler address ("tcp://HOST:PORT") instead of local processes;
    ``workers``: local processes (default: all cores; 1 runs in this process, in order).
    Interrupt-safe: pending tasks are cancelled when the caller stops iterating.
    """
    items = list(items)
    if scheduler:
        yield from _dask(fn, items, scheduler)
        return
    workers = default_workers() if workers is None else workers
    if workers < 1:
        raise ParallelError(f"workers must be >= 1, got {workers}")
    if workers == 1 or len(items) <= 1:
        for item in items:
            yield fn(item)
        return
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _quiet_resource_tracker()
    pool = cf.ProcessPoolExecutor(max_workers=min(workers, len(items)), mp_context=multiprocessing.get_context("spawn"),
                                  initializer=_worker_init, initargs=(os.getpid(),))
    finished = False
    try:
        futures = [pool.submit(fn, item) for item in items]
        for fut in cf.as_completed(futures):
            try:
                result = fut.result()
            except cf.process.BrokenProcessPool:
                raise ParallelError("a worker process died unexpectedly (killed, or out of memory); "
                                    "finished work is kept, rerun to resume") from None
            yield result
        finished = True
    finally:
        if finished:
            pool.shutdown(wait=True)
        else:  # interrupted, failed, or the caller stopped early: nothing may keep running
            workers_now = list((pool._processes or {}).values())  # shutdown forgets them
            pool.shutdown(wait=False, cancel_futures=True)
            end_processes(workers_now)


_TRACKER_FILTER = "ignore::UserWarning:multiprocessing.resource_tracker"


def _quiet_resource_tracker() -> None:
    """multiprocessing's resource tracker (a child process that inherits our stderr and environment)
    unlinks the semaphores of a pool whose workers were ended by a stop signal, and says so in two
    warnings after our own one-line message. That cleanup is what it is for, so its warnings are
    filtered; set before the tracker starts (with the first pool)."""
    current = os.environ.get("PYTHONWARNINGS", "")
    if _TRACKER_FILTER not in current.split(","):
        os.environ["PYTHONWARNINGS"] = ",".join(filter(None, [current, _TRACKER_FILTER]))


def end_processes(processes: list, grace_s: float = 2.0) -> None:
    """Terminate ``processes`` (multiprocessing.Process), then kill any still alive after ``grace_s``."""
    for proc in processes:
        if proc.is_alive():
            proc.terminate()
    deadline = time.monotonic() + grace_s
    for proc in processes:
        proc.join(max(0.0, deadline - time.monotonic()))
        if proc.is_alive():
            proc.kill()
            proc.join(1.0)


def _dask(fn, items, scheduler: str):
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise ParallelError("--scheduler needs dask distributed: pip install 'tradespace[cluster]'") from None
    try:
        client = Client(scheduler, timeout="10s")
    except Exception as exc:  # noqa: BLE001 - an unreachable scheduler is a user error
        raise ParallelError(f"cannot connect to the Dask scheduler at {scheduler}: {exc}") from None
    futures = []
    try:
        futures = [client.submit(fn, item, pure=False) for item in items]
        for fut in as_completed(futures):
            yield fut.result()
    finally:
        client.cancel(futures)
        client.close()
