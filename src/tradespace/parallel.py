"""Run independent tasks on local processes (the default) or a Dask distributed cluster.

One executor for every batch job (dataset shards, catalog sweeps, evaluations): ``run_tasks``
yields each task's result as it finishes, so callers can write results and update progress bars
as they arrive. Tasks must be picklable top-level functions whose results carry their own identity
(completion order is not submission order). Local workers are spawned (no fork of a process that
holds torch threads; a :class:`LocalPool` may fork where its caller knows that is safe) with one
BLAS thread each: the matrices are tiny and the parallelism is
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
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from typing import TypeVar

from tradespace.errors import TradespaceError

T = TypeVar("T")
R = TypeVar("R")


SCHEDULER_TIMEOUT_S = 10.0
"""How long ``--scheduler ADDR`` waits for the Dask scheduler before one-line failing, s."""


class ParallelError(TradespaceError):
    """The executor itself is unusable (no Dask installed, unreachable scheduler)."""


def default_workers() -> int:
    return os.cpu_count() or 1


def fork_safe() -> bool:
    """Whether this process may be forked: on Linux (macOS's system libraries do not survive a
    fork, Windows has none) and with no other Python thread alive (a lock one holds would stay
    held in the child). Native threads of numpy's BLAS handle a fork themselves."""
    return sys.platform.startswith("linux") and threading.active_count() == 1


def _worker_init(parent: int, warm: Callable[[], object] | None = None) -> None:
    """Worker initializer: ignore SIGINT (the coordinator handles it and ends the pool), take
    SIGTERM's default (a fork inherits the coordinator's handler, which would print a traceback
    from every worker the pool ends), end this worker when its parent dies (a coordinator killed
    with SIGKILL cannot shut its pool down, and the workers would otherwise wait forever), then
    run ``warm`` (a :class:`LocalPool`'s)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)

    def watch():
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()
    if warm is not None:
        warm()


class LocalPool:
    """Local worker processes started before their tasks exist, for several ``run_tasks`` calls
    (a trade study: its refinements, then its closure's re-solves), so that their start-up (a
    spawned interpreter and its imports, ~1 s here) overlaps the caller's own work instead of
    following it. ``warm``: a picklable top-level function every worker runs as it starts, before any
    task (unpickling it imports its module, the one the tasks live in; it may prepare more, such as
    compiled loops).

    ``fork``: start the workers as forks of this process instead (``warm`` then runs once, here,
    before the fork, and the workers inherit what it prepared: the imports and the loaded compiled
    loops, ~2 s of each spawned worker's CPU on this machine). For a caller whose process has
    started no threads of its own that the tasks could need (the tasks must not use torch, whose
    thread pool does not survive a fork; numpy's BLAS threads do). It falls back to spawning where
    a fork is not safe (:func:`fork_safe`: not Linux, or another Python thread alive);
    :attr:`start_method` says which was used.

    A context manager: on a normal exit it waits for the workers; on an exception (or Ctrl-C) it
    cancels what is pending and ends them, as ``run_tasks`` does for its own pool."""

    def __init__(self, workers: int, warm: Callable[[], object] | None = None, fork: bool = False):
        if workers < 2:
            raise ParallelError(f"a local pool needs >= 2 workers, got {workers}")
        self.workers, self.warm, self.fork = int(workers), warm, bool(fork)
        self.start_method = ""  # "fork" or "spawn", once started
        self.executor: cf.ProcessPoolExecutor | None = None

    def __enter__(self) -> LocalPool:
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        _quiet_resource_tracker()
        self.start_method = "fork" if self.fork and fork_safe() else "spawn"
        warm = self.warm
        if self.start_method == "fork" and warm is not None:
            warm()  # once, here: the forks inherit it
            warm = None
        self.executor = cf.ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=multiprocessing.get_context(self.start_method),
            initializer=_worker_init,
            initargs=(os.getpid(), warm),
        )
        for _ in range(self.workers):  # one submission per worker: each starts (and warms up) now
            self.executor.submit(_nothing)
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        pool, self.executor = self.executor, None
        if exc_type is None:
            pool.shutdown(wait=True)
        else:
            processes = list((pool._processes or {}).values())  # shutdown forgets them
            pool.shutdown(wait=False, cancel_futures=True)
            end_processes(processes)

    def submit(self, fn: Callable[[T], R], item: T) -> cf.Future:
        """Start ``fn(item)`` on a worker now, while the caller goes on (collect it with
        :func:`completed`): a study hands out its first refinements before its last are known."""
        if self.executor is None:
            raise ParallelError("the local pool is not open (use it inside its with-block)")
        return self.executor.submit(fn, item)


def _nothing() -> None:
    """A task that makes the executor start a worker (it starts them on demand)."""


def run_tasks(
    fn: Callable[[T], R],
    items: Iterable[T],
    workers: int | None = None,
    scheduler: str | None = None,
    pool: LocalPool | None = None,
) -> Iterator[R]:
    """``fn(item)`` for every item, yielded in completion order.

    ``scheduler``: a Dask scheduler address ("tcp://HOST:PORT") instead of local processes;
    ``workers``: local processes (default: all cores; 1 runs in this process, in order);
    ``pool``: an open :class:`LocalPool` to run on instead of a pool of this call's own (then
    ``workers`` is the pool's). Interrupt-safe: pending tasks are cancelled when the caller stops
    iterating (and this call's own workers ended; a given pool's are its owner's to end).
    """
    items = list(items)
    if scheduler:
        yield from _dask(fn, items, scheduler)
        return
    workers = (
        (pool.workers if pool is not None else default_workers()) if workers is None else workers
    )
    if workers < 1:
        raise ParallelError(f"workers must be >= 1, got {workers}")
    if workers == 1 or len(items) <= 1:
        for item in items:
            yield fn(item)
        return
    if pool is not None:
        yield from completed([pool.submit(fn, item) for item in items])
        return
    with LocalPool(min(workers, len(items))) as own:
        yield from completed([own.submit(fn, item) for item in items])


def completed(futures: list[cf.Future]) -> Iterator:
    """The results of a :class:`LocalPool`'s submitted ``futures`` as they finish; what is still
    pending is cancelled if the caller stops early (or a worker dies)."""
    try:
        for fut in cf.as_completed(futures):
            try:
                result = fut.result()
            except cf.process.BrokenProcessPool:
                raise ParallelError(
                    "a worker process died unexpectedly (killed, or out of memory); "
                    "finished work is kept, rerun to resume"
                ) from None
            yield result
    finally:
        for fut in futures:
            fut.cancel()


class Work:
    """Tasks handed out as soon as they exist: on a :class:`LocalPool`'s workers or a Dask
    ``distributed.Client``'s cluster (``pool``), or, without one, run here, in order, when their
    results are asked for. The pipeline's one way of running its per-trajectory stages
    (:func:`tradespace.mission.pipeline.run`); the results do not depend on where they run."""

    def __init__(self, pool=None):
        self.pool = pool
        self.dask = pool is not None and type(pool).__module__.startswith("distributed")

    def start(self, fn: Callable[[T], R], items: list[T]) -> list:
        """``fn(item)`` for every item: futures on the pool, or the deferred calls."""
        if self.pool is None:
            return [(fn, item) for item in items]
        if self.dask:  # pure=False: two equal items are two tasks (their arguments are not hashed)
            return [self.pool.submit(fn, item, pure=False) for item in items]
        return [self.pool.submit(fn, item) for item in items]

    def results(self, started: list) -> Iterator:
        """The results of :meth:`start`'s ``started``: in completion order on a pool, else in order."""
        if self.pool is None:
            return (fn(item) for fn, item in started)
        if self.dask:
            from distributed import as_completed

            return (future.result() for future in as_completed(started))
        return completed(started)

    def map(self, fn: Callable[[T], R], items: list[T]) -> list[R]:
        """``[fn(item) for item in items]``, in order, on the pool where there is one."""
        if self.pool is None:
            return [fn(item) for item in items]
        done = dict(
            self.results(self.start(_indexed, [(i, fn, item) for i, item in enumerate(items)]))
        )
        return [done[i] for i in range(len(items))]


def _indexed(task: tuple) -> tuple:
    """(i, fn, item) → (i, fn(item)): :meth:`Work.map` on a pool, whose results come unordered."""
    i, fn, item = task
    return i, fn(item)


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
        raise ParallelError(
            "--scheduler needs dask distributed: pip install 'tradespace[cluster]'"
        ) from None
    try:
        client = Client(scheduler, timeout=f"{SCHEDULER_TIMEOUT_S:g}s")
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
