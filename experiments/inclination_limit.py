"""How close to equatorial a target may be: the measurement behind orbits.MIN_SIN_INCLINATION.

Run:  python experiments/inclination_limit.py [--inclinations 30 0.0573 0.047 0.01 0.002] [--steps 40]

The paper's representative study (a = 9500 km, e = 0.195, its x0 and waypoint) with the chief's
inclination replaced: CVX, then mean-j2 SCvx* from it, flown through two-body + J2 from osculating
states. Prints per inclination the SCvx* status, its Δv, the flown terminal miss and the smallest
drift margin (m). Measured 2026-12-16: 30°, 0.0573°, 0.047° and 0.01° converge with misses of
0.9-2.3 m; at 0.002° SCvx* stops at its iteration limit.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from tradespace.flight import fly
from tradespace.mission import pareto
from tradespace.optimize import solve_cvx, solve_scp
from tradespace.optimize.model import Model


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--inclinations",
        type=float,
        nargs="+",
        default=[30, 0.0573, 0.047, 0.01, 0.002],
        metavar="DEG",
    )
    ap.add_argument("--steps", type=int, default=40, help="horizon N (default 40)")
    args = ap.parse_args()
    rep = pareto.representative()
    print(f"{'i [deg]':>8} {'SCvx* status':>16} {'Δv [m/s]':>9} {'miss [m]':>9} {'margin [m]':>11}")
    for i_deg in args.inclinations:
        spec = replace(rep, chief=rep.chief.replace(i=np.radians(i_deg)))
        p = spec.problem(args.steps)
        model = Model.build(p, "mean-j2")
        lin, safety = model.lin, model.safety
        scp = solve_scp(model, initial=solve_cvx(p, lin))
        c = fly(p, lin, scp.controls, safety).assess(p, safety)
        print(
            f"{i_deg:8.4f} {scp.status:>16} {scp.cost:9.3f} {c.terminal_miss_m:9.2f} {c.min_drift_margin_m:11.1f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
