"""The compiled loops' shared machinery (tradespace.jit): the loader on a cold and a warm cache, its
helper process, the registry of loops, the cache key that holds every loop source, and the one
array type the loops take."""

import importlib
import json
import os
import subprocess
import sys

import numpy as np
from numba.core.registry import CPUDispatcher

from tradespace import jit

_LOAD_AND_STUDY = """
import json, sys
from dataclasses import replace
from tradespace import jit

jit.load()
after_load = {n: (len(f.signatures), sum(f.stats.cache_hits.values()), sum(f.stats.cache_misses.values()))
              for n, f in jit.loops().items()}
if sys.argv[1] == "study":
    from tradespace.mission import pareto
    from tradespace.model.checkpoint import load, shipped
    spec = pareto.representative(count=3)
    pareto.run(replace(spec, tof_min_s=spec.tof_max_s, count=1), load(shipped("elliptic")), refine=True, workers=1)
print(json.dumps({"load": after_load, "final": {n: len(f.signatures) for n, f in jit.loops().items()}}))
"""


def _load_in_a_fresh_process(cache_dir, what: str) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir))
    out = subprocess.run(
        [sys.executable, "-c", _LOAD_AND_STUDY, what],
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_a_cold_load_splits_the_compile_and_covers_a_study(tmp_path):
    """On an empty cache jit.load() compiles one group of loops here while its helper process
    compiles the other into the cache, which this process then reads: every registered loop has one
    signature afterwards, each either compiled here (a miss) or read from the cache (a hit), both
    groups non-empty. A one-flight-time study afterwards compiles no new signature: load() warms
    the argument types the pipeline really passes (else each forked worker compiles its own).
    A second process finds everything in the cache and compiles nothing."""
    cold = _load_in_a_fresh_process(tmp_path, "study")
    assert all(sigs == 1 for sigs, _, _ in cold["load"].values()), cold["load"]
    compiled = {n for n, (_, hits, misses) in cold["load"].items() if misses and not hits}
    read = {n for n, (_, hits, misses) in cold["load"].items() if hits and not misses}
    assert compiled | read == set(cold["load"]) and compiled and read, cold["load"]
    assert "top_epochs" in compiled and "fly_bodies" in read  # group 0 here, and the helper's group
    grown = {n: s for n, s in cold["final"].items() if s != cold["load"][n][0]}
    assert not grown, f"compiled after load(), by the study: {grown}"
    warm = _load_in_a_fresh_process(tmp_path, "load")
    assert all(misses == 0 and hits == 1 for _, hits, misses in warm["load"].values()), warm["load"]


def test_a_helper_that_cannot_start_leaves_the_load_to_this_process(monkeypatch):
    """jit._start_helper gives None (no exception) where the interpreter cannot be started, and
    load() then compiles or reads every loop itself."""
    from tradespace import flight_loops, meanj2_loops

    monkeypatch.setattr(sys, "executable", "/nonexistent/python")
    assert jit._start_helper() is None
    jit.load()
    assert flight_loops.fly_bodies.signatures and meanj2_loops.burn_rows.signatures


def test_every_entry_point_is_registered_once_and_the_cache_probe_reads_it():
    """Every public loop of the loop modules is warmed by exactly one registered warm-up, except the
    element maps of orbit_loops (building blocks, compiled into the others' loops); after load() the
    cache probe finds each (numba's cache internals as jit reads them)."""
    defined = {}
    for name in jit.LOOP_MODULES:
        module = importlib.import_module(name)
        for attr, obj in vars(module).items():
            if (
                isinstance(obj, CPUDispatcher)
                and not attr.startswith("_")
                and obj.py_func.__module__ == name
            ):
                defined[attr] = name
    registered = [loop.__name__ for _, _, loops in jit._WARM_UPS.values() for loop in loops]
    assert len(registered) == len(set(registered)), registered
    entry_points = {n for n, m in defined.items() if m != "tradespace.orbit_loops"}
    assert set(registered) == entry_points, set(registered) ^ entry_points
    assert {g for g, _, _ in jit._WARM_UPS.values()} == {0, 1}
    jit.load()
    assert all(jit._cached(loop) for loop in jit.loops().values())


def test_every_loop_is_keyed_by_all_loop_sources():
    """numba checks each loop's cache index against (its file's stamp, the digest of every loop
    source): an edit to orbit_loops.py leaves the entries of the loops compiled from it stale
    (numba alone would load them), and an index written under another digest reads as empty."""
    from tradespace import meanj2_loops, orbit_loops

    digest = jit.sources_digest()
    assert len(digest) == 64
    for loop in (meanj2_loops.burn_rows, orbit_loops.from_rv):
        stamp = loop._cache._cache_file._source_stamp
        assert isinstance(stamp, tuple) and stamp[1] == digest, stamp
    jit.load()
    cache_file = meanj2_loops.burn_rows._cache._cache_file
    assert cache_file._load_index()  # what load() wrote or read
    own = cache_file._source_stamp
    try:
        cache_file._source_stamp = (own[0], "another digest")
        assert cache_file._load_index() == {}
    finally:
        cache_file._source_stamp = own


def test_contiguous_is_the_one_array_type():
    """contiguous(): the array itself where it is already a writable C-contiguous array of the
    dtype and shape, else a C-contiguous copy (broadcast where a shape is given)."""
    a = np.arange(6.0).reshape(2, 3)
    assert jit.contiguous(a) is a
    t = jit.contiguous(a.T)
    assert t.flags.c_contiguous and np.array_equal(t, a.T)
    b = jit.contiguous(np.broadcast_to(np.eye(3), (2, 3, 3)))
    assert b.flags.c_contiguous and b.flags.writeable and b.shape == (2, 3, 3)
    assert jit.contiguous([1, 2], (3, 2), dtype=np.int64).dtype == np.int64
    assert jit.contiguous(5.0, (4,)).tolist() == [5.0] * 4


_ONE_LOOP = """
import json
from tradespace.optimize import conic_loops
conic_loops._warm_csc()
stats = conic_loops.csc_from_coo.stats
print(json.dumps([sum(stats.cache_hits.values()), sum(stats.cache_misses.values())]))
"""


def _one_loop_in_a_fresh_process(cache_dir) -> tuple[list, str]:
    """(cache hits, misses) of one small loop's first call in a new process; its stderr."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir))
    out = subprocess.run(
        [sys.executable, "-c", _ONE_LOOP], env=env, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0 and "Traceback" not in out.stderr, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1]), out.stderr


def test_a_damaged_compile_cache_is_discarded_and_compiled_again(tmp_path):
    """A truncated or overwritten data (.nbc) or index (.nbi) file of a loop in numba's cache
    (numba itself raises UnpicklingError or EOFError on every later call) is discarded: the loop is
    compiled again with one logged line and no traceback, and the next process reads the new
    entry. Only that loop's files are touched."""
    import shutil

    seed = tmp_path / "seed"
    assert _one_loop_in_a_fresh_process(seed)[0] == [0, 1]
    (index,) = seed.rglob("*csc_from_coo*.nbi")
    planted = index.parent / "not-numbas.nbc"
    planted.write_bytes(b"a file of someone else")
    damage = {
        "truncated nbc": ("*.nbc", lambda b: b[:100]),
        "empty nbc": ("*.nbc", lambda b: b""),
        "truncated nbi": ("*.nbi", lambda b: b[: len(b) // 2]),
    }
    for case, (pattern, cut) in damage.items():
        cache = tmp_path / case.replace(" ", "-")
        shutil.copytree(seed, cache)
        (path,) = [p for p in cache.rglob(pattern) if "csc_from_coo" in p.name]
        path.write_bytes(cut(path.read_bytes()))
        counts, err = _one_loop_in_a_fresh_process(cache)
        lines = [line for line in err.splitlines() if "tradespace:" in line]
        assert counts == [0, 1] and len(lines) == 1, (case, counts, err[-2000:])
        assert "csc_from_coo" in lines[0] and "compiling it again" in lines[0], lines
        assert next(cache.rglob("not-numbas.nbc")).read_bytes() == planted.read_bytes()
        counts, err = _one_loop_in_a_fresh_process(cache)
        assert counts == [1, 0] and "tradespace:" not in err, (case, counts, err[-2000:])
