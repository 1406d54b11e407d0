"""Score a trained ART checkpoint on fresh instances: ART itself and ART-initialized SCvx*.

Run:  python benchmarks/score_model.py --model models/leo --count 100 [--seed 1000] [--json FILE]

For ``count`` instances of the model's scenario drawn with ``seed`` (use a seed the training data
did not use: the shipped datasets use seed 0), it solves CVX, rolls ART out in one batch (RTG from
the CVX optimum, CTG 0, terminal miss closed by the least-norm correction of all impulses), and runs
SCvx* from both. Reports
medians and rates: ART Δv against CVX, the ART rollout's raw terminal miss, chance-constraint
violations c₁ of CVX and ART, SCP convergence, cost and iterations from each initialization, and
whether ART's Δv is closer than CVX's to the best converged SCP cost.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from tradespace import scenarios
from tradespace.model import checkpoint
from tradespace.model.rollout import rollout
from tradespace.optimize import solve_cvx, solve_scp
from tradespace.optimize.model import Model


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--count", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--json")
    args = ap.parse_args()
    ckpt = checkpoint.load(args.model)
    problems = [scenarios.sample(ckpt.scenario, seed=args.seed, index=i) for i in range(args.count)]
    lins = [p.dynamics() for p in problems]
    models = [Model.build(p, "linear", lin) for p, lin in zip(problems, lins)]
    cvx = [solve_cvx(p, lin) for p, lin in zip(problems, lins)]
    t0 = time.perf_counter()
    roll = rollout(ckpt, problems, np.array([c.cost for c in cvx]), lins)
    t_art = time.perf_counter() - t0
    rows = []
    for b, (model, c) in enumerate(zip(models, cvx)):
        art = roll.solution(b)
        m = model.safety
        cs = solve_scp(model, initial=c)
        as_ = solve_scp(model, initial=art)
        rows.append(
            dict(
                cvx=c.cost,
                art=art.cost,
                cvx_c1=m.evaluate(c.states, c.controls).c1,
                art_c1=m.evaluate(art.states, art.controls).c1,
                miss=float(roll.terminal_error[b]),
                cs_conv=cs.converged,
                cs_cost=cs.cost,
                cs_it=cs.iterations,
                as_conv=as_.converged,
                as_cost=as_.cost,
                as_it=as_.iterations,
            )
        )
    r = {k: np.array([row[k] for row in rows]) for k in rows[0]}
    both = r["cs_conv"] & r["as_conv"]
    best = np.where(
        r["cs_conv"] & r["as_conv"],
        np.minimum(r["cs_cost"], r["as_cost"]),
        np.where(r["cs_conv"], r["cs_cost"], np.where(r["as_conv"], r["as_cost"], np.nan)),
    )
    has = np.isfinite(best)
    out = {
        "model": args.model,
        "scenario": ckpt.scenario,
        "count": args.count,
        "seed": args.seed,
        "art_batch_seconds": t_art,
        "art_ms_per_trajectory": 1e3 * t_art / args.count,
        "median_cvx_dv": float(np.median(r["cvx"])),
        "median_art_dv": float(np.median(r["art"])),
        "median_art_over_cvx": float(np.median(r["art"] / r["cvx"])),
        "median_art_terminal_miss_m": float(np.median(r["miss"])),
        "median_cvx_c1": float(np.median(r["cvx_c1"])),
        "median_art_c1": float(np.median(r["art_c1"])),
        "cvx_scp_success_rate": float(r["cs_conv"].mean()),
        "art_scp_success_rate": float(r["as_conv"].mean()),
        "median_cvx_scp_cost_both_converged": float(np.median(r["cs_cost"][both]))
        if both.any()
        else None,
        "median_art_scp_cost_both_converged": float(np.median(r["as_cost"][both]))
        if both.any()
        else None,
        "median_cvx_scp_iterations": float(np.median(r["cs_it"][r["cs_conv"]]))
        if r["cs_conv"].any()
        else None,
        "median_art_scp_iterations": float(np.median(r["as_it"][r["as_conv"]]))
        if r["as_conv"].any()
        else None,
        "art_closer_to_scp_optimum_than_cvx": float(
            np.mean(np.abs(r["art"][has] - best[has]) < np.abs(r["cvx"][has] - best[has]))
        ),
    }
    print(json.dumps(out, indent=1))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
