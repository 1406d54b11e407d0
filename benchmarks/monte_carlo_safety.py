"""Monte Carlo check of the chance-constrained passive safety of SCP (and CVX) solutions.

For each of ``--count`` instances of a scenario: build the problem, solve the convex relaxation
(``solve_cvx``, no passive safety) and SCvx* from it (``solve_scp``), then sample the drift after
every constrained maneuver (navigation + Gates execution error + process noise, the model of
``tradespace.optimize.safety``) and report the largest empirical per-(step, epoch) rate of entering
the active sphere. The chance constraint bounds each of those rates by Δ, so a correct SCP solution
should show a max rate ≤ Δ up to Monte Carlo error; the CVX solution (no safety) usually does not.

Run:  python benchmarks/monte_carlo_safety.py [--scenario leo|elliptic] [--count 20] [--samples 20000]
                                              [--seed 0] [--start 0] [--fidelity mean-j2|linear]
                                              [--sources]

``--sources`` samples the uncertainty sources (navigation, Gates execution, process noise) and flies
them through the model's impulse and drift (:func:`tradespace.optimize.montecarlo.monte_carlo_sources`)
instead of the model's own Σ; the per-(step, epoch) rates are then reported with how many lie above
Δ + 3 s.e.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from tradespace import scenarios
from tradespace.optimize.model import Model
from tradespace.optimize.montecarlo import monte_carlo, monte_carlo_sources


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", choices=scenarios.SCENARIOS, default="leo")
    ap.add_argument("--count", type=int, default=20, help="number of instances")
    ap.add_argument("--samples", type=int, default=20000, help="Monte Carlo samples per maneuver")
    ap.add_argument(
        "--seed", type=int, default=0, help="scenario seed (also seeds the Monte Carlo)"
    )
    ap.add_argument("--start", type=int, default=0, help="first instance index")
    ap.add_argument("--fidelity", choices=["mean-j2", "linear"], default="mean-j2")
    ap.add_argument(
        "--sources", action="store_true", help="sample the uncertainty sources, not the model's Σ"
    )
    args = ap.parse_args()
    sampler = monte_carlo_sources if args.sources else monte_carlo
    try:
        from tradespace.optimize import solve_cvx, solve_scp
    except ImportError as exc:
        print(
            f"error: the solvers are not available yet ({exc}); this benchmark needs "
            "tradespace.optimize.solve_cvx and solve_scp",
            file=sys.stderr,
        )
        return 2

    n = args.samples
    print(
        f"scenario={args.scenario} seed={args.seed} instances {args.start}..{args.start + args.count - 1} "
        f"samples/maneuver={n}"
    )
    print(
        f"{'idx':>4} {'N':>3} {'conv':>5} {'c1 scp':>6} {'c1 cvx':>6} {'MC scp':>8} {'MC cvx':>8} "
        f"{'any scp':>8} {'dv scp':>8} {'dv cvx':>8} {'t_mc s':>7}"
    )
    worst_scp, worst_cvx, delta, skipped, over, cells = [], [], None, [], [], []
    index = args.start - 1
    while len(worst_scp) < args.count and index < args.start + 10 * args.count:
        index += 1
        problem = scenarios.sample(args.scenario, args.seed, index)
        built = Model.build(problem, args.fidelity)
        model = built.safety
        delta = model.delta
        try:
            cvx = solve_cvx(problem)
            scp = solve_scp(built, initial=cvx)
        except Exception as exc:  # report and go on: one failing instance should not end the study
            print(f"{index:4d} {problem.n_steps:3d}  solver error: {type(exc).__name__}: {exc}")
            continue
        rng = np.random.default_rng(np.random.SeedSequence([args.seed, index, 7]))
        t0 = time.perf_counter()
        mc_scp = sampler(model, scp.states, scp.controls, n, rng)
        mc_cvx = sampler(model, cvx.states, cvx.controls, n, rng)
        t_mc = time.perf_counter() - t0
        ev_scp = model.evaluate(scp.states, scp.controls)
        ev_cvx = model.evaluate(cvx.states, cvx.controls)
        dv = lambda r: float(np.linalg.norm(r.controls, axis=1).sum())  # noqa: E731
        conv = bool(getattr(scp, "converged", False))
        if not conv:  # the chance constraint is only claimed for converged solutions
            skipped.append(index)
            print(
                f"{index:4d} {problem.n_steps:3d} {str(conv):>5}   (SCP did not converge: {scp.status}; skipped)"
            )
            continue
        print(
            f"{index:4d} {problem.n_steps:3d} {str(conv):>5} {ev_scp.c1:6d} {ev_cvx.c1:6d} "
            f"{mc_scp.max_per_epoch:8.5f} {mc_cvx.max_per_epoch:8.5f} {mc_scp.max_per_step:8.5f} "
            f"{dv(scp):8.3f} {dv(cvx):8.3f} {t_mc:7.2f}"
        )
        worst_scp.append(mc_scp.max_per_epoch)
        worst_cvx.append(mc_cvx.max_per_epoch)
        over.append(int(np.sum(mc_scp.per_epoch > delta + 3.0 * mc_scp.stderr_delta)))
        cells.append(int(mc_scp.per_epoch.size))
    if not worst_scp:
        print("no instance solved")
        return 1
    err3 = 3.0 * np.sqrt(delta * (1.0 - delta) / n)
    print(f"skipped (SCP not converged): {skipped}")
    print(
        f"summary: max per-epoch violation rate over {len(worst_scp)} converged instances: SCP {max(worst_scp):.5f}, "
        f"CVX {max(worst_cvx):.5f}; Δ = {delta}; samples/maneuver = {n}; 3σ Monte Carlo error at Δ = {err3:.5f} "
        f"(SCP passes if ≤ {delta + err3:.5f}); (step, epoch) cells above Δ + 3 s.e.: {sum(over)} of "
        f"{sum(cells)} ({'sources' if args.sources else 'model Σ'}, fidelity {args.fidelity})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
