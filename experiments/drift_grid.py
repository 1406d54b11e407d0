"""How dense must the drift grid be? SCvx* (mean-j2) on grid m, judged on finer grids.

Run:  python experiments/drift_grid.py [--scenario elliptic] [--count 8] [--seed 20261215] [--grid 16]

For each instance: SCvx* converges with the passive-safety constraints on ``--grid`` dense epochs
per interval of the paper's 30; the solution is then evaluated with 1, 8, 30 and 120 epochs per
interval: c₁ (chance surrogate h > 1e-3), the largest h, and the smallest clearance |r| − r_k of
the mean drift (negative: the drift enters its sphere).
"""

from __future__ import annotations

import argparse

import numpy as np

from tradespace import scenarios
from tradespace.optimize import solve_cvx, solve_scp
from tradespace.optimize.model import Model


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="elliptic", choices=scenarios.SCENARIOS)
    ap.add_argument("--count", type=int, default=8)
    ap.add_argument("--seed", type=int, default=20261215)
    ap.add_argument("--grid", type=int, default=16, help="dense epochs per interval SCvx* uses")
    args = ap.parse_args()
    worst = {m: np.inf for m in (1, 8, 30, 120)}
    for index in range(args.count):
        p = scenarios.sample(args.scenario, args.seed, index)
        lin = p.dynamics()
        sol = solve_scp(Model.build(p, "mean-j2", lin, oversample=args.grid), solve_cvx(p, lin))
        row = [f"{index:3d} {sol.status:15s}"]
        for m in worst:
            s = Model.build(p, "mean-j2", lin, oversample=m).safety
            ev = s.evaluate(sol.states, sol.controls)
            clearance = float(
                (
                    np.linalg.norm(s.positions(sol.states, sol.controls), axis=-1)
                    - s.radius[:, None]
                ).min()
            )
            worst[m] = min(worst[m], clearance) if sol.converged else worst[m]
            row.append(
                f"m={m:3d}: c1 {ev.c1:2d} h_max {ev.worst.max():+.4f} clearance {clearance:7.1f} m"
            )
        print(" | ".join(row))
    print(
        "smallest clearance of converged solutions per evaluation grid:",
        ", ".join(f"m={m}: {v:.1f} m" for m, v in worst.items()),
    )


if __name__ == "__main__":
    main()
