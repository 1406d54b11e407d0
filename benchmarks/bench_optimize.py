"""CVX and SCvx* performance and statistics over many instances of each scenario.

Run:  python benchmarks/bench_optimize.py [--scenario leo elliptic] [--count 200] [--seed 1000]
                                          [--fidelity linear mean-j2] [--json FILE]

Per scenario it reports, over ``count`` instances drawn with ``seed`` (medians unless stated):
- CVX wall time per instance (discretization included), and the same problem built per instance in
  CVXPY with one constraint per step (how the public ART code does it), on a subset, side by side;
- SCP initialized from CVX, per fidelity (run side by side: both fidelities on each instance in
  turn, so a drift in the machine's speed hits both): wall time, its split (setup / solver / model
  / other), convergence rate and stop reasons, iteration distribution, cost increase over CVX, and
  each fidelity's median runtime and median time per iteration as ratios to the first one's;
- the distribution of c_1 (chance-constraint violations) of the CVX solutions.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import time

import numpy as np

from tradespace import scenarios
from tradespace.fidelity import FIDELITIES
from tradespace.optimize import solve_cvx, solve_scp
from tradespace.optimize.model import Model
from tradespace.optimize.reference import solve_cvx_cvxpy


def cvxpy_time(problem) -> float:
    t0 = time.perf_counter()
    solve_cvx_cvxpy(problem)
    return time.perf_counter() - t0


def scp_stats(rows: list[dict], count: int) -> dict:
    """The SCP statistics of one fidelity's rows (one per instance)."""
    conv = [r for r in rows if r["status"] == "converged"]
    return {
        "scp_median_s": float(np.median([r["t_scp"] for r in rows])),
        "scp_per_iteration_median_ms": 1e3
        * float(np.median([r["t_scp"] / max(r["it"], 1) for r in rows])),
        "scp_split_median_s": {
            k: float(np.median([r["split"][k] for r in rows])) for k in rows[0]["split"]
        },
        "scp_convergence_rate": len(conv) / count,
        "scp_status": dict(collections.Counter(r["status"] for r in rows)),
        "scp_iterations_converged": dict(
            sorted(collections.Counter(r["it"] for r in conv).items())
        ),
        "scp_iterations_median": float(np.median([r["it"] for r in conv])) if conv else None,
        "scp_iterations_p10_p50_p90": np.percentile([r["it"] for r in conv], [10, 50, 90]).tolist()
        if conv
        else None,
        "scp_cost_increase_median_mps": float(
            np.median([r["scp_cost"] - r["cvx_cost"] for r in conv])
        )
        if conv
        else None,
        "scp_cost_increase_median_rel": float(
            np.median([r["scp_cost"] / r["cvx_cost"] - 1 for r in conv])
        )
        if conv
        else None,
        "scp_converged_c1_max": int(max(r["scp_c1"] for r in conv)) if conv else None,
    }


def run(scenario: str, count: int, seed: int, cvxpy_count: int, fidelities: list[str]) -> dict:
    rows = []
    for index in range(count):
        p = scenarios.sample(scenario, seed=seed, index=index)
        t0 = time.perf_counter()
        cvx = solve_cvx(p)
        t_cvx = time.perf_counter() - t0
        lin = p.dynamics()
        c1 = int(Model.build(p, "linear", lin).safety.evaluate(cvx.states, cvx.controls).c1)
        row = dict(n=p.n_steps, t_cvx=t_cvx, c1=c1, scp={})
        for fid in fidelities:
            t0 = time.perf_counter()
            scp = solve_scp(Model.build(p, fid, lin), initial=cvx)
            row["scp"][fid] = dict(
                t_scp=time.perf_counter() - t0,
                cvx_cost=cvx.cost,
                scp_cost=scp.cost,
                status=scp.status,
                it=scp.iterations,
                split=scp.runtime_split,
                scp_c1=scp.violations,
            )
        rows.append(row)
        print(f"\r{scenario}: {index + 1}/{count}", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    t_cvxpy = [
        cvxpy_time(scenarios.sample(scenario, seed=seed, index=i))
        for i in range(min(cvxpy_count, count))
    ]
    t_cvx_paired = [r["t_cvx"] for r in rows[: len(t_cvxpy)]]
    c1 = np.array([r["c1"] for r in rows])
    scp = {fid: scp_stats([r["scp"][fid] for r in rows], count) for fid in fidelities}
    base = scp[fidelities[0]]
    for fid in fidelities:
        scp[fid]["scp_median_ratio"] = scp[fid]["scp_median_s"] / base["scp_median_s"]
        scp[fid]["scp_per_iteration_ratio"] = (
            scp[fid]["scp_per_iteration_median_ms"] / base["scp_per_iteration_median_ms"]
        )
    return {
        "scenario": scenario,
        "count": count,
        "seed": seed,
        "cvx_median_ms": 1e3 * float(np.median([r["t_cvx"] for r in rows])),
        "cvx_n50_median_ms": 1e3
        * float(np.median([r["t_cvx"] for r in rows if r["n"] == 50] or [np.nan])),
        "cvxpy_median_ms": 1e3 * float(np.median(t_cvxpy)) if t_cvxpy else None,
        "cvxpy_speedup": float(np.median(t_cvxpy) / np.median(t_cvx_paired)) if t_cvxpy else None,
        "scp": scp,
        "cvx_c1_histogram": dict(sorted(collections.Counter(c1.tolist()).items())),
        "cvx_c1_zero_fraction": float(np.mean(c1 == 0)),
        "cvx_c1_median": float(np.median(c1)),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--scenario", nargs="+", default=["leo", "elliptic"], choices=scenarios.SCENARIOS
    )
    ap.add_argument("--count", type=int, default=200)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument(
        "--cvxpy-count", type=int, default=30, help="instances also built in CVXPY (slow)"
    )
    ap.add_argument(
        "--fidelity",
        nargs="+",
        default=["linear", "mean-j2"],
        choices=FIDELITIES,
        help="SCP models, side by side; ratios are to the first (default: linear mean-j2)",
    )
    ap.add_argument("--json", help="write the results here as JSON")
    args = ap.parse_args()
    results = [
        run(s, args.count, args.seed, args.cvxpy_count, args.fidelity) for s in args.scenario
    ]
    for r in results:
        print(json.dumps(r, indent=1))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=1)


if __name__ == "__main__":
    main()
