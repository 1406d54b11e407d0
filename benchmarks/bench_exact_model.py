"""Per-call cost of the pieces one SCvx* iteration is made of, for both fidelities.

Run:  python benchmarks/bench_exact_model.py [--scenario elliptic] [--count 4] [--seed 1000] [--repeat 20]

On ``count`` instances (each at its CVX solution, 46–49 constrained maneuvers × 465 dense drift
epochs) it times, as the median over ``repeat`` calls after one untimed call (so a first-use
compilation of the loops (:mod:`tradespace.jit`) is not counted; every call at controls of its own, so no
cache of earlier calls is timed), then the median over instances:
the safety model's set-up, a safety evaluation (c₁ and the smooth maximum), the drift positions
alone, the smooth maximum's linearization, and for ``mean-j2`` the exact propagation of 50 steps, a
batched burn of the constrained steps and the step Jacobians. Every call is public API that older
checkouts have too, so ``PYTHONPATH=<other checkout>/src python benchmarks/bench_exact_model.py``
gives the same table for another version of the code (run the two in turn, close together).
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

from tradespace import scenarios
from tradespace.optimize import solve_cvx
from tradespace.optimize.model import Model


def per_call_ms(fn, controls: np.ndarray, repeat: int) -> float:
    """Median wall time of ``fn(u)`` after one untimed call, every call at controls of its own (the
    given ones, 1e-9 m/s apart from every earlier call's): a cache of earlier calls (the burn memo
    of older checkouts) is not what is timed."""
    times = []
    for _ in range(repeat + 1):
        u = controls + 1e-9 * next(_FRESH)
        t0 = time.perf_counter()
        fn(u)
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times[1:]))


_FRESH = itertools.count(1)


def one_instance(p, repeat: int) -> dict[str, float]:
    lin = p.dynamics()
    c = solve_cvx(p, lin)
    x, u0 = c.states, c.controls
    row = {}
    for fid in ("linear", "mean-j2"):
        row[f"{fid}: safety build"] = per_call_ms(
            lambda u: Model.build(p, fid, lin).safety, u0, max(3, repeat // 4)
        )
        m = Model.build(p, fid, lin).safety
        ev = m.evaluate(x, u0)
        row[f"{fid}: safety evaluation"] = per_call_ms(lambda u: m.evaluate(x, u), u0, repeat)
        row[f"{fid}: drift positions"] = per_call_ms(lambda u: m.positions(x, u), u0, repeat)
        row[f"{fid}: smooth-max linearization"] = per_call_ms(
            lambda u: m.linearize_smooth(x, u, ev), u0, repeat
        )
        if m.exact is not None:
            ex, k = m.exact, m.steps
            row["mean-j2: propagation"] = per_call_ms(lambda u: ex.propagate(p.x0, u), u0, repeat)
            row["mean-j2: batched burn"] = per_call_ms(
                lambda u: ex.impulse(k, x[k], u[k]), u0, repeat
            )
            row["mean-j2: step Jacobians"] = per_call_ms(lambda u: ex.linearize(x, u), u0, repeat)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="elliptic", choices=["leo", "elliptic"])
    ap.add_argument("--count", type=int, default=4)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=20)
    args = ap.parse_args()
    rows = [
        one_instance(scenarios.sample(args.scenario, seed=args.seed, index=i), args.repeat)
        for i in range(args.count)
    ]
    import tradespace

    print(
        f"{tradespace.__file__}; {args.scenario} seed {args.seed}, {args.count} instances at their CVX solution; "
        f"median ms per call"
    )
    for key in rows[0]:
        print(f"  {key:36s} {np.median([r[key] for r in rows]):8.2f}")


if __name__ == "__main__":
    main()
