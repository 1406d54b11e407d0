"""The task executor: results of every task, and no worker left behind when the coordinator is killed."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from tradespace.parallel import run_tasks


def _square(x):
    return x, x * x


def test_local_processes_return_every_result():
    assert sorted(run_tasks(_square, range(5), workers=2)) == [(x, x * x) for x in range(5)]
    assert list(run_tasks(_square, [3], workers=1)) == [(3, 9)]


SCRIPT = """
import os, sys, time
from pathlib import Path
from tradespace.parallel import run_tasks

def task(path):
    Path(path).write_text(str(os.getpid()))
    time.sleep(60)
    return path

if __name__ == "__main__":
    out = Path(sys.argv[1])
    for _ in run_tasks(task, [str(out / f"{i}.pid") for i in range(2)], workers=2):
        pass
"""


def test_workers_exit_when_the_coordinator_is_killed(tmp_path):
    script = tmp_path / "coordinator.py"
    script.write_text(SCRIPT)
    proc = subprocess.Popen([sys.executable, str(script), str(tmp_path)])
    deadline = time.time() + 60
    while len(list(tmp_path.glob("*.pid"))) < 2 and time.time() < deadline:
        time.sleep(0.2)
    pids = [int(p.read_text()) for p in tmp_path.glob("*.pid")]
    assert len(pids) == 2
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    deadline = time.time() + 10
    while any(Path(f"/proc/{pid}").exists() for pid in pids) and time.time() < deadline:
        time.sleep(0.2)
    assert not any(Path(f"/proc/{pid}").exists() for pid in pids), (
        "workers outlived their coordinator"
    )


def _pid(x):
    return x, os.getpid()


_WARMED = []  # in a LocalPool worker: set by its warm-up function before any task


def _warm_marker():
    _WARMED.append(os.getpid())


def _pid_after_warm(x):
    return x, os.getpid() if _WARMED == [os.getpid()] else None


def _all_ended(procs, within_s: float = 10.0) -> bool:
    """Whether every process has ended within ``within_s`` (a killed process on a loaded machine
    can take a moment to be reaped)."""
    deadline = time.time() + within_s
    while any(p.is_alive() for p in procs) and time.time() < deadline:
        time.sleep(0.1)
    return not any(p.is_alive() for p in procs)


def test_a_local_pool_serves_several_calls_with_the_same_workers_and_ends_them():
    """LocalPool (a trade study's refinements, then its re-solves): every result of every call,
    from the pool's own two workers (started before the first task, each having run its warm-up
    function first), none left after the block,
    nor after an error inside it."""
    import pytest

    from tradespace.parallel import LocalPool, ParallelError, completed

    with LocalPool(2, warm=_warm_marker) as pool:
        first = sorted(run_tasks(_pid_after_warm, range(6), pool=pool))
        second = sorted(run_tasks(_pid_after_warm, range(4), pool=pool))
        procs = list(pool.executor._processes.values())
        early = [
            pool.submit(_pid_after_warm, x) for x in range(3)
        ]  # handed out before the rest exist
        later = [pool.submit(_pid_after_warm, x) for x in range(3, 5)]
        third = sorted(completed(early + later))
    assert [x for x, _ in first] == list(range(6)) and [x for x, _ in second] == list(range(4))
    assert [x for x, _ in third] == list(range(5))
    pids = {pid for _, pid in first + second + third}
    assert pids <= {p.pid for p in procs} and os.getpid() not in pids
    assert _all_ended(procs)
    with pytest.raises(RuntimeError, match="stop"):
        with LocalPool(2) as pool:
            procs = list(pool.executor._processes.values())
            raise RuntimeError("stop")
    assert _all_ended(procs)
    with pytest.raises(ParallelError, match="not open"):
        list(run_tasks(_pid, range(3), pool=pool))
    with pytest.raises(ParallelError, match="not open"):
        pool.submit(_pid, 1)


FORK_SCRIPT = """
import os
import signal
from tradespace.parallel import LocalPool, run_tasks

WARMED = []

def warm():
    WARMED.append(os.getpid())

def warmed_by(x):
    return x, tuple(WARMED), signal.getsignal(signal.SIGTERM) == signal.SIG_DFL

def on_term(signum, frame):  # the CLI's kind of handler: a fork must not inherit it
    raise RuntimeError("stopped")

if __name__ == "__main__":
    signal.signal(signal.SIGTERM, on_term)
    with LocalPool(2, warm=warm, fork=True) as pool:
        got = sorted(run_tasks(warmed_by, range(4), pool=pool))
    print(pool.start_method, WARMED == [os.getpid()], sorted({w for _, w, _ in got}) == [(os.getpid(),)],
          all(d for _, _, d in got))
    try:  # an error inside the block ends the workers (SIGTERM): silently
        with LocalPool(2, warm=warm, fork=True) as pool:
            list(run_tasks(warmed_by, range(2), pool=pool))
            raise ValueError("a user's mistake")
    except ValueError:
        pass
"""


def test_a_forked_pool_inherits_its_warm_up_and_falls_back_to_spawn_beside_a_thread(tmp_path):
    """LocalPool(fork=True): in a process with no other thread (a fresh one: this test process may
    hold threads of earlier tests), the warm-up runs once, there, and the forked workers inherit it
    (no worker runs it again), and takes SIGTERM's default instead of the coordinator's handler,
    so the workers it ends after an error print nothing. With another Python thread alive (a lock it
    holds would stay held in
    a fork) the pool spawns, and each spawned worker warms up itself."""
    import threading

    from tradespace.parallel import LocalPool

    script = tmp_path / "fork.py"
    script.write_text(FORK_SCRIPT)
    out = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=120, check=True
    )
    assert out.stdout.split() == ["fork", "True", "True", "True"], out.stdout + out.stderr
    assert "Traceback" not in out.stderr, out.stderr  # the ended workers print nothing
    _WARMED.clear()
    stop = threading.Event()
    side = threading.Thread(target=stop.wait)
    side.start()
    try:
        with LocalPool(2, warm=_warm_marker, fork=True) as pool:
            got = sorted(run_tasks(_warmed_by, range(4), pool=pool))
    finally:
        stop.set()
        side.join()
    assert pool.start_method == "spawn" and _WARMED == []
    assert all(len(w) == 1 and w[0] != os.getpid() for _, w in got)  # each worker warmed itself


def _warmed_by(x):
    return x, tuple(_WARMED)
