"""The compiled loops' common ground: numba's options, the one array type they take, and the loader.

The loops are scalar code over rows or epochs, compiled by numba, in the modules of
``LOOP_MODULES``, each beside the idea it serves: the element maps (:mod:`tradespace.orbit_loops`),
the exact secular-J2 model's (:mod:`tradespace.meanj2_loops`), the flight's integrator
(:mod:`tradespace.flight_loops`), the passive-safety model's (:mod:`tradespace.optimize.safety_loops`)
and the conic problems' sparse assembly (:mod:`tradespace.optimize.conic_loops`). Units are those
of each module (SI: m, s, rad, m/s).

Why numba with ``cache=True``: each loop is compiled once per machine and library version into
``__pycache__`` (or numba's user cache directory where that is not writable) and loaded from there
by every later process; what that costs and saves: docs/mission.md. ``error_model="numpy"``: a
division by zero gives inf/NaN instead of raising (every divisor in the loops is checked or
bounded away from zero).

Cache validity: numba keys a loop's entries by its own file's timestamp and size, and does not
see the files of the loops it calls (the element maps of orbit_loops are compiled into the exact
model's and the safety model's loops). So :func:`compiled` keys every loop by a digest of all the
sources a loop is compiled from as well (the loop modules, this file, and tradespace.constants,
whose values are frozen into the code): an edit to any of them leaves every entry stale.
A damaged entry (a truncated or overwritten index or data file: numba raises UnpicklingError or
EOFError on every later call) is discarded, the loop's own files only, and the loop compiled again,
with one logged line per process (:func:`_discard_damaged`).

Loading: each loop module registers warm-ups (:func:`warms`), each in one of two groups of about
the same compile time; :func:`load` runs them all. It imports the loop modules by name
(``LOOP_MODULES``), so this module stays at the bottom of the package's layers.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import logging
import os
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numba
import numpy as np

__all__ = ["LOOP_MODULES", "compiled", "contiguous", "warms", "loops", "load"]

LOOP_MODULES = (
    "tradespace.orbit_loops",
    "tradespace.meanj2_loops",
    "tradespace.flight_loops",
    "tradespace.optimize.safety_loops",
    "tradespace.optimize.conic_loops",
)
"""Every module that holds compiled loops (the sources of :func:`sources_digest`)."""

_PACKAGE = Path(__file__).resolve().parent
log = logging.getLogger(__name__)
_LOGGED_DAMAGE: list[str] = []  # the loop whose damaged cache entry was logged (one line a process)
_WARM_UPS: dict[
    str, tuple[int, Callable[[], None], tuple]
] = {}  # "module.name" -> (group, warm-up, loops)


def contiguous(v, shape: tuple | None = None, dtype=float) -> np.ndarray:
    """``v`` as a writable C-contiguous array of ``dtype`` and ``shape`` (broadcast to it if needed;
    default its own): the one array type each loop is compiled for. A read-only or strided view
    (``np.broadcast_to``, a transposed slice) would compile, and cache, another specialization."""
    v = np.asarray(v, dtype=dtype)
    shape = v.shape if shape is None else tuple(shape)
    if v.shape == shape and v.flags.c_contiguous and v.flags.writeable:
        return v
    return np.array(np.broadcast_to(v, shape), dtype=dtype, order="C")


@functools.cache
def sources_digest() -> str:
    """SHA-256 of the sources every loop is compiled from: this file, tradespace.constants and the
    modules of ``LOOP_MODULES`` ("" where a file cannot be read: numba's own key alone then)."""
    digest = hashlib.sha256()
    try:
        for name in ("tradespace.jit", "tradespace.constants", *LOOP_MODULES):
            path = _PACKAGE.joinpath(*name.split(".")[1:]).with_suffix(".py")
            digest.update(name.encode() + b"\0" + path.read_bytes() + b"\0")
    except OSError:
        return ""
    return digest.hexdigest()


def _key_by_sources(loop) -> None:
    """Add :func:`sources_digest` to the source stamp numba checks ``loop``'s cache index against
    (numba's own stamp: its file's timestamp and size). Nothing where the cache is off or numba's
    cache internals differ from those of the versions this was written for (0.60–0.68)."""
    cache_file = getattr(getattr(loop, "_cache", None), "_cache_file", None)
    stamp = getattr(cache_file, "_source_stamp", None)
    digest = sources_digest()
    if stamp is not None and digest:
        cache_file._source_stamp = (stamp, digest)


def _discard_damaged(loop, cache_file, exc: Exception) -> None:
    """Remove ``loop``'s index and data files from numba's cache (the names numba's cache file
    gives them: ``<base>.nbi`` and ``<base>.<n>.nbc`` in its cache directory, nothing else), after
    reading one of them failed with ``exc``; the first in a process is logged in one line."""
    index = Path(cache_file._index_path)
    head, _, tail = cache_file._data_name_pattern.partition("{number:d}")
    data = re.compile(re.escape(head) + r"[0-9]+" + re.escape(tail))
    try:
        for path in [index, *index.parent.iterdir()]:
            if path == index or data.fullmatch(path.name):
                path.unlink(missing_ok=True)
    except OSError:
        pass  # unremovable (read-only cache): numba compiles in memory and overwrites what it can
    if not _LOGGED_DAMAGE:
        _LOGGED_DAMAGE.append(loop.__name__)
        log.warning(
            "tradespace: the compile cache of %s in %s was unreadable (%s); "
            "discarded it, compiling it again",
            loop.__name__,
            index.parent,
            " ".join(f"{type(exc).__name__}: {exc}".split())[:200],
        )


def _guard_against_damage(loop) -> None:
    """Make a damaged cache entry of ``loop`` read as a missing one (discarded, compiled again)
    instead of raising: numba's index read and its load of a compiled entry, each wrapped. Nothing
    where the cache is off or numba's internals differ (the versions of :func:`_key_by_sources`)."""
    cache = getattr(loop, "_cache", None)
    cache_file = getattr(cache, "_cache_file", None)
    needed = ("_load_index", "_index_path", "_data_name_pattern")
    if cache_file is None or not all(hasattr(cache_file, a) for a in needed):
        return
    load_index, load_overload = cache_file._load_index, cache.load_overload

    def guarded_index():
        try:
            return load_index()
        except OSError:
            raise  # an unreadable directory or file: numba's own handling
        except Exception as exc:  # noqa: BLE001 - a truncated or overwritten index
            _discard_damaged(loop, cache_file, exc)
            return {}

    def guarded_load(sig, target_context):
        try:
            return load_overload(sig, target_context)
        except OSError:
            raise
        except Exception as exc:  # noqa: BLE001 - a truncated or overwritten data file
            _discard_damaged(loop, cache_file, exc)
            return None  # numba compiles, and writes a new entry

    cache_file._load_index = guarded_index
    cache.load_overload = guarded_load


def compiled(fn: Callable | None = None, *, inline: str = "never"):
    """``numba.njit`` with the options of every loop (``cache=True``, ``error_model="numpy"``;
    ``inline="always"`` for the small helpers numba should inline), keyed by :func:`sources_digest`
    as well. Use as ``@compiled`` or ``@compiled(inline="always")``."""

    def wrap(f: Callable):
        loop = numba.njit(cache=True, error_model="numpy", inline=inline)(f)
        _key_by_sources(loop)
        _guard_against_damage(loop)
        return loop

    return wrap if fn is None else wrap(fn)


def warms(group: int, *loops) -> Callable:
    """Decorator: the decorated function runs ``loops`` (a loop module's compiled entry points)
    once each, on tiny valid inputs with the argument types of the real calls (the values do not
    matter); :func:`load` runs it in ``group`` (0 or 1: the two halves compiled at once on a cold
    cache, balanced by compile time, loops that share inlined helpers in one group)."""
    if group not in (0, 1):
        raise ValueError(f"group must be 0 or 1, got {group!r}")

    def register(fn: Callable[[], None]) -> Callable[[], None]:
        _WARM_UPS[f"{fn.__module__}.{fn.__qualname__}"] = (group, fn, loops)
        return fn

    return register


def _import_loop_modules() -> None:
    for name in LOOP_MODULES:
        importlib.import_module(name)


def loops() -> dict[str, object]:
    """Every registered loop (the loop modules imported), by name."""
    _import_loop_modules()
    return {loop.__name__: loop for _, _, group_loops in _WARM_UPS.values() for loop in group_loops}


def _warm_up(group: int) -> None:
    """Every warm-up of ``group`` run (the loop modules imported)."""
    _import_loop_modules()
    for g, fn, _ in list(_WARM_UPS.values()):
        if g == group:
            fn()


def _cached(loop) -> bool:
    """Whether ``loop`` is compiled here or numba's cache holds an entry of it for this machine,
    valid for its sources: read from the cache's index, without compiling (False where the index
    cannot be read)."""
    if loop.signatures:
        return True
    try:
        index = loop._cache._cache_file._load_index()
        magic = loop.targetctx.codegen().magic_tuple()
        return any(key[1] == magic for key in index)
    except Exception:  # noqa: BLE001 - numba's cache internals: unreadable counts as cold
        return False


def load(helper: bool = True) -> None:
    """Every registered loop compiled or loaded, so that a trade study's workers (forked after this)
    inherit them: compiled on a machine's first use and written to numba's on-disk cache, loaded
    from it by every later process (times: docs/mission.md).

    Choice: where both groups have a loop the cache lacks (each loop's index read, every loop
    module probed: numba keys each file's entries apart) and ``helper`` is true on a machine with
    more than one core, a helper process compiles group 1 into the cache while this one compiles
    group 0, then this one reads group 1 from the cache. The helper runs this package from the same
    source directory (so that it writes the entries this process reads); if it fails or cannot
    start, this process compiles the rest itself. Otherwise no process is started."""
    _import_loop_modules()
    cold = [
        any(
            not _cached(loop)
            for g, _, group_loops in _WARM_UPS.values()
            if g == group
            for loop in group_loops
        )
        for group in (0, 1)
    ]
    child = _start_helper() if all(cold) and helper and (os.cpu_count() or 1) > 1 else None
    _warm_up(0)
    if child is not None:
        try:
            child.wait(timeout=600)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()
    _warm_up(1)


def _start_helper() -> subprocess.Popen | None:
    """A process that runs ``_warm_up(1)`` from this file's package (None where it cannot start)."""
    env = dict(os.environ)
    src = str(_PACKAGE.parent)
    env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    try:
        return subprocess.Popen(
            [sys.executable, "-c", "from tradespace import jit; jit._warm_up(1)"],
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    except OSError:
        return None
