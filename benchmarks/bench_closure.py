"""The osculating closure (tradespace.optimize.closure) on many instances: before and after.

Run:  python benchmarks/bench_closure.py [--scenario elliptic] [--count 30] [--seed 500] [--json FILE]

For ``count`` instances of each scenario (seed 500: a validation seed, neither the training seed 0
nor the test seed 1000 that `tradespace evaluate` reports on), SCvx* (mean-j2) from CVX, then the
closure: per converged instance the two-body + J2 flight before and after it (terminal miss, the
smallest drift margin to the active sphere, and the model's own mean margin), the rounds that ran,
the cost change, the closure's wall time (flights and re-solves) and the iterations of its
last re-solve against the refinement's own.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from tradespace import scenarios
from tradespace.optimize import solve_cvx, solve_scp
from tradespace.optimize.closure import model_margin, osculating_closure
from tradespace.optimize.model import Model


def run(scenario: str, count: int, seed: int) -> dict:
    rows = []
    for index in range(count):
        p = scenarios.sample(scenario, seed=seed, index=index)
        model = Model.build(p, "mean-j2")
        safety = model.safety
        sol = solve_scp(model, initial=solve_cvx(p, model.lin))
        print(f"\r{scenario}: {index + 1}/{count}", end="", file=sys.stderr, flush=True)
        if not sol.converged:
            continue
        t0 = time.perf_counter()
        c = osculating_closure(model, sol)
        rows.append(
            dict(
                index=index,
                rounds=c.rounds,
                refine_iterations=sol.iterations,
                seconds=time.perf_counter() - t0,
                miss_before=c.open_flown.terminal_miss_m,
                miss_after=c.flown.terminal_miss_m,
                margin_before=c.open_flown.min_drift_margin_m,
                margin_after=c.flown.min_drift_margin_m,
                model_margin_before=model_margin(safety, sol.states, sol.controls),
                model_margin_after=model_margin(c.safety, c.solution.states, c.solution.controls),
                cost_before=sol.cost,
                cost_after=c.solution.cost,
                c1_after=c.solution.violations,
                resolve_iterations=c.solution.iterations if c.rounds else None,
            )
        )
    print(file=sys.stderr)
    col = lambda k: np.array([r[k] for r in rows])  # noqa: E731
    loss_before = col("model_margin_before") - col("margin_before")
    loss_after = col("model_margin_after") - col("margin_after")
    return {
        "scenario": scenario,
        "seed": seed,
        "count": count,
        "converged": len(rows),
        "closed": int(np.sum(col("rounds") > 0)),
        "rounds_histogram": np.bincount(col("rounds")).tolist(),
        "miss_median_max_before_m": [
            float(np.median(col("miss_before"))),
            float(col("miss_before").max()),
        ],
        "miss_median_max_after_m": [
            float(np.median(col("miss_after"))),
            float(col("miss_after").max()),
        ],
        "min_margin_before_m": float(col("margin_before").min()),
        "min_margin_after_m": float(col("margin_after").min()),
        "entries_before": int(np.sum(col("margin_before") < 0)),
        "entries_after": int(np.sum(col("margin_after") < 0)),
        "margin_loss_to_model_max_before_m": float(loss_before.max()),
        "margin_loss_to_model_max_after_m": float(loss_after.max()),
        "cost_change_median_max_mps": [
            float(np.median(col("cost_after") - col("cost_before"))),
            float(np.abs(col("cost_after") - col("cost_before")).max()),
        ],
        "c1_after_max": int(col("c1_after").max()),
        "seconds_median_closed": float(np.median(col("seconds")[col("rounds") > 0]))
        if np.any(col("rounds") > 0)
        else None,
        "seconds_median_open": float(np.median(col("seconds")[col("rounds") == 0]))
        if np.any(col("rounds") == 0)
        else None,
        "resolve_iterations_closed": sorted(
            r["resolve_iterations"] for r in rows if r["rounds"] > 0
        ),
        "refine_iterations": sorted(r["refine_iterations"] for r in rows),
        "rows": rows,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", nargs="+", default=["elliptic"], choices=scenarios.SCENARIOS)
    ap.add_argument("--count", type=int, default=30)
    ap.add_argument("--seed", type=int, default=500)
    ap.add_argument("--json", help="write the results here as JSON")
    args = ap.parse_args()
    results = [run(s, args.count, args.seed) for s in args.scenario]
    for r in results:
        print(json.dumps({k: v for k, v in r.items() if k != "rows"}, indent=1))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=1)


if __name__ == "__main__":
    main()
