"""Time ``discretize`` for 50 steps over 1,000 chiefs at once (both ROE kinds).

Run:  python benchmarks/bench_discretize.py [--chiefs 1000] [--steps 50] [--repeats 7]
Prints the median, minimum and maximum wall time per call and per chief.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from tradespace.dynamics import discretize
from tradespace.orbits import OrbitalElements


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--chiefs", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    n = args.chiefs
    chiefs = OrbitalElements(
        rng.uniform(6.5e6, 1.1e7, n),
        rng.uniform(1e-3, 0.35, n),
        rng.uniform(1e-3, np.pi - 1e-3, n),
        rng.uniform(0, 2 * np.pi, n),
        rng.uniform(0, 2 * np.pi, n),
        rng.uniform(0, 2 * np.pi, n),
    )
    for kind, dt in [("qns", 171.4), ("eroe", 440.8)]:
        discretize(chiefs, dt=dt, n_steps=args.steps, kind=kind)  # warm-up
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            discretize(chiefs, dt=dt, n_steps=args.steps, kind=kind)
            times.append(time.perf_counter() - t0)
        t = np.array(times)
        print(
            f"discretize kind={kind:4s} chiefs={n} steps={args.steps}: median {np.median(t) * 1e3:7.1f} ms "
            f"(min {t.min() * 1e3:.1f}, max {t.max() * 1e3:.1f}) = {np.median(t) / n * 1e6:.1f} µs per chief"
        )


if __name__ == "__main__":
    main()
