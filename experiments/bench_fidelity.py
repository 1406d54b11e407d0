"""SCvx* on the LTV model against SCvx* on the exact secular-J2 model, side by side.

Run:  python experiments/bench_fidelity.py [--scenario leo elliptic] [--count 20] [--seed 20261215]
                                          [--osculating K] [--json FILE]

For ``count`` sampled instances per scenario, both fidelities refine the same CVX solution. Each
converged solution is then flown
* through the exact secular-J2 model (:mod:`tradespace.meanj2`, impulses in the chief's RTN frame):
  terminal miss (RTN position, m) and the smallest clearance |r| − r_k of any free drift to its
  active sphere on a grid 4× finer than the dense grid SCvx* used (negative: the drift enters);
* with ``--osculating K``, for the first K of them, through two-body + J2 from osculating states
  (:func:`tradespace.flight.fly_impulses`): terminal miss and drift margin (slow: seconds each).
Printed: convergence, median runtime and the runtime ratio, median cost, the misses and margins.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from tradespace import scenarios
from tradespace.fidelity import FIDELITIES
from tradespace.flight import fly_impulses
from tradespace.optimize import solve_cvx, solve_scp
from tradespace.optimize.model import Model
from tradespace.optimize.safety import DRIFT_OVERSAMPLE


def _exact_flight(p, lin, controls) -> tuple[float, float]:
    """(terminal miss m, min drift clearance m) of ``controls`` in the exact secular-J2 model."""
    fine = Model.build(p, "mean-j2", lin, oversample=4 * DRIFT_OVERSAMPLE).safety
    x = fine.exact.propagate(p.x0, controls)
    arrival = fine.exact.impulse(p.n_steps - 1, x[-1], controls[-1])
    miss = float(np.linalg.norm((lin.psi[-1] @ (arrival - p.xf))[:3]))
    clearance = np.linalg.norm(fine.positions(x, controls), axis=-1) - fine.radius[:, None]
    return miss, float(clearance.min())


def run(scenario: str, count: int, seed: int, osculating: int) -> dict:
    rows = {f: [] for f in FIDELITIES}
    for index in range(count):
        p = scenarios.sample(scenario, seed, index)
        lin = p.dynamics()
        cvx = solve_cvx(p, lin)
        if not cvx.ok:
            continue
        for fid in FIDELITIES:
            model = Model.build(p, fid, lin)
            safety = model.safety  # built before the clock starts
            t0 = time.perf_counter()
            sol = solve_scp(model, cvx)
            row = {
                "index": index,
                "converged": sol.converged,
                "runtime_s": time.perf_counter() - t0,
                "iterations": sol.iterations,
                "cost": sol.cost,
            }
            if sol.converged:
                row["exact_miss_m"], row["exact_clearance_m"] = _exact_flight(p, lin, sol.controls)
                if sum("osc_miss_m" in r for r in rows[fid]) < osculating:
                    nl = fly_impulses(p, lin, sol.controls, safety)
                    row["osc_miss_m"], row["osc_margin_m"] = (
                        nl.terminal_miss_m,
                        nl.min_drift_margin_m,
                    )
            rows[fid].append(row)
    return rows


def _summary(rows: list[dict]) -> dict:
    conv = [r for r in rows if r["converged"]]
    get = lambda key: np.array([r[key] for r in conv if key in r])  # noqa: E731
    out = {
        "n": len(rows),
        "converged": len(conv),
        "median_runtime_s": float(np.median([r["runtime_s"] for r in rows])),
        "median_iterations": float(np.median(get("iterations"))) if conv else None,
        "median_cost_mps": float(np.median(get("cost"))) if conv else None,
    }
    for key in ("exact_miss_m", "osc_miss_m"):
        v = get(key)
        out[key] = (
            {"median": float(np.median(v)), "max": float(v.max()), "k": int(v.size)}
            if v.size
            else None
        )
    for key in ("exact_clearance_m", "osc_margin_m"):
        v = get(key)
        out[key] = (
            {"min": float(v.min()), "entries": int(np.sum(v < 0)), "k": int(v.size)}
            if v.size
            else None
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--scenario", nargs="+", default=list(scenarios.SCENARIOS), choices=scenarios.SCENARIOS
    )
    ap.add_argument("--count", type=int, default=20)
    ap.add_argument("--seed", type=int, default=20261215)
    ap.add_argument(
        "--osculating",
        type=int,
        default=0,
        metavar="K",
        help="also fly the first K converged solutions through two-body + J2",
    )
    ap.add_argument("--json", help="write the per-instance rows and summaries here")
    args = ap.parse_args()
    doc = {}
    for sc in args.scenario:
        rows = run(sc, args.count, args.seed, args.osculating)
        summ = {f: _summary(rows[f]) for f in FIDELITIES}
        doc[sc] = {"rows": rows, "summary": summ}
        lin_t, j2_t = summ["linear"]["median_runtime_s"], summ["mean-j2"]["median_runtime_s"]
        print(
            f"{sc}: {args.count} instances (seed {args.seed}); runtime ratio mean-j2/linear {j2_t / lin_t:.2f}"
        )
        for f in FIDELITIES:
            s = summ[f]
            em, ec, om, og = (
                s["exact_miss_m"],
                s["exact_clearance_m"],
                s["osc_miss_m"],
                s["osc_margin_m"],
            )
            print(
                f"  {f:8s} converged {s['converged']}/{s['n']}, median {1e3 * s['median_runtime_s']:.0f} ms, "
                f"{s['median_iterations']} it, cost {s['median_cost_mps']:.3f} m/s"
                + (
                    ""
                    if em is None
                    else f"; exact flight: miss median {em['median']:.2f} m (max {em['max']:.2f}), "
                    f"min clearance {ec['min']:.1f} m ({ec['entries']} entries)"
                )
                + (
                    ""
                    if om is None
                    else f"; osculating ({om['k']}): miss median {om['median']:.1f} m "
                    f"(max {om['max']:.1f}), min margin {og['min']:.1f} m ({og['entries']} entries)"
                )
            )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(doc, fh, indent=1, default=float)


if __name__ == "__main__":
    main()
