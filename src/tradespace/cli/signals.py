"""How a command ends: SIGINT/SIGTERM turned into :class:`Stopped`, the one-line stop message,
and the immediate exit of a process of its own."""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time
from typing import NoReturn


class Stopped(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived: the command stops, keeps what it finished, exits 128 + signal."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


STOP_GRACE_S = 5.0  # after the first signal, the process is gone within this, cleanup or not


def on_signal(signum: int, frame) -> None:
    """The first SIGINT/SIGTERM raises :class:`Stopped` in the main thread; later ones are ignored,
    and a watchdog ends the process after STOP_GRACE_S whatever the cleanup is doing."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    # background threads (the executor's manager) fail as their workers are ended: expected, not news
    threading.excepthook = lambda args: None

    def watchdog():
        time.sleep(STOP_GRACE_S)
        os._exit(128 + signum)

    threading.Thread(target=watchdog, daemon=True).start()
    raise Stopped(signum)


def end(code: int) -> NoReturn:
    """Leave now: flush what was printed, end any worker processes, release multiprocessing's
    semaphores (its own exit hook), and skip the rest of the interpreter's shutdown: joining the
    executor threads there is where interrupted runs used to hang, and tearing down torch's threads
    mid-signal once ended in a fatal error."""
    import multiprocessing
    import multiprocessing.util

    from tradespace.parallel import end_processes

    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    end_processes(multiprocessing.active_children())
    multiprocessing.util._exit_function()  # noqa: SLF001 - the atexit hook os._exit would skip
    os._exit(code)


def stop_message(args: argparse.Namespace, signum: int) -> str:
    hint = getattr(
        args, "resume_hint", None
    )  # what an interrupted command has kept, and how to go on
    out = getattr(args, "out", None) or f"tradespace-eval-{getattr(args, 'experiment', '')}"
    what = "interrupted" if signum == signal.SIGINT else "terminated"
    return f"tradespace: {what}" + ("" if hint is None else "; " + hint.format(out=out))
