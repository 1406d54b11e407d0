"""A machine's first `jit.load()` (the compiled loops built on an empty cache) and a later one.

Run:  python benchmarks/bench_load.py [--rounds 2] [--against OTHER/src]

Each measurement is a fresh process timing ``from tradespace import jit; jit.load()``:
"cold" with ``NUMBA_CACHE_DIR`` set to a new empty directory, then "warm" on the same directory.
With ``--against DIR`` (another checkout's ``src``, put first on PYTHONPATH) the two versions run in
turn each round, so their times pair up (this machine's speed drifts by up to 1.5× within minutes).
The source of the cold/warm figures in `tradespace.jit.load` and docs/mission.md.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_LOAD = (
    "try:\n from tradespace import jit as loader\nexcept ImportError:\n"  # older checkouts: tradespace.kernels
    " from tradespace import kernels as loader\nloader.load(); print(loader.__file__)"
)


def timed_load(env: dict[str, str]) -> tuple[float, str]:
    """Wall time (s) of one fresh process's import and load, and the loader module it loaded."""
    t0 = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-c", _LOAD], env=env, check=True, capture_output=True, text=True
    )
    return time.perf_counter() - t0, out.stdout.strip()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument(
        "--against", help="another checkout's src directory, run in turn with this one (paired)"
    )
    args = ap.parse_args()
    sides = {"this": dict(os.environ)}
    if args.against:
        other = Path(args.against).resolve()
        if not any((other / "tradespace" / name).is_file() for name in ("jit.py", "kernels.py")):
            ap.error(
                f"--against: {other} holds no tradespace/jit.py (give a checkout's src directory)"
            )
        path = os.pathsep.join(filter(None, [str(other), os.environ.get("PYTHONPATH")]))
        sides["other"] = {**os.environ, "PYTHONPATH": path}
    for r in range(args.rounds):
        cold = {}
        for name, env in sides.items():
            with tempfile.TemporaryDirectory(prefix="numba-cache-") as cache:
                env = {**env, "NUMBA_CACHE_DIR": cache}
                cold[name], where = timed_load(env)
                warm, _ = timed_load(env)
            print(
                f"round {r + 1} {name:5s} cold {cold[name]:6.2f} s  warm {warm:5.2f} s  ({where})",
                flush=True,
            )
        if "other" in cold:
            print(
                f"round {r + 1}: cold this / other = {cold['this'] / cold['other']:.2f}", flush=True
            )


if __name__ == "__main__":
    main()
