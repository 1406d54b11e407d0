"""Inference-time levers on ART's delivered Δv: the terminal closing and best-of-K RTG₀ in one batch.

Run:  python experiments/art_levers.py [--scenario elliptic] [--count 40] [--seed 4242] [--fidelity mean-j2]

For ``--count`` problems of ``--seed`` (default: the closed-loop selection seed, a validation seed;
report on the test seed 1000 once a lever is chosen), the reference is the paper's SCP-min: the
cheaper converged of CVX-SCP and ART-SCP from the default rollout, on ``--fidelity``. Each variant
is a rollout of the shipped model, and the table gives its delivered Δv against the reference
(mean absolute offset m/s, median and mean relative error), its mean c₁ on the same safety model, and the
relaxation's offset for comparison (the target of issue 13: ART's mean absolute offset below CVX's).

Variants: the closing ("least-norm", or "least-dv": ART's burns re-balanced, idle epochs kept idle,
see ``tradespace.optimize.closing.close_terminal``) and best-of-K: K initial RTGs per problem
(RTG₀ = s·CVX for the listed scalings s) rolled out in the same batch, keeping per problem the
rollout of lowest c₁, then lowest Δv. With ``--refine`` each variant's chosen rollouts are also
refined (ART-SCP on ``--fidelity``): success rate and median iterations.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from tradespace import scenarios
from tradespace.evaluation.selection import SELECTION_SEED
from tradespace.mission import pipeline
from tradespace.model.checkpoint import load, shipped
from tradespace.model.rollout import rollout

VARIANTS = [
    ("least-norm", (1.0,)),
    ("least-dv", (1.0,)),
    ("least-norm", (0.95, 1.0, 1.05, 1.1)),
    ("least-dv", (0.95, 1.0, 1.05, 1.1)),
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="elliptic", choices=["leo", "elliptic"])
    ap.add_argument("--count", type=int, default=40)
    ap.add_argument("--seed", type=int, default=SELECTION_SEED)
    ap.add_argument("--fidelity", default="mean-j2", choices=["mean-j2", "linear"])
    ap.add_argument(
        "--refine", action="store_true", help="also ART-SCP from each variant's rollouts"
    )
    args = ap.parse_args()
    ckpt = load(shipped(args.scenario))
    problems = [scenarios.sample(args.scenario, args.seed, i) for i in range(args.count)]
    t0 = time.perf_counter()
    stages = pipeline.Stages(art_scp=True, cvx_scp=True, trajectories=False, fidelity=args.fidelity)
    outcomes = pipeline.run(problems, ckpt, stages).outcomes
    ok = [o for o in outcomes if o.cvx is not None and o.cvx.ok and o.art is not None]
    ref = np.array(
        [
            min(
                [s.cost for s in (o.art_scp, o.cvx_scp) if s is not None and s.converged],
                default=np.nan,
            )
            for o in ok
        ]
    )
    keep = np.isfinite(ref)
    print(
        f"{args.scenario}, seed {args.seed}: {len(ok)} problems, {keep.sum()} with a converged refinement "
        f"(reference: SCP-min on {args.fidelity}; {time.perf_counter() - t0:.0f} s); CVX-SCP success "
        f"{np.mean([o.cvx_scp is not None and o.cvx_scp.converged for o in ok]):.1%}"
    )
    cvx = np.array([o.cvx.cost for o in ok])
    print(
        f"{'closing':>14} {'RTG₀ scalings':>22} {'mean |off| m/s':>14} {'median rel':>10} {'mean rel':>9} "
        f"{'mean c₁':>7}" + ("  ART-SCP success, median iterations" if args.refine else "")
    )
    print(
        f"{'CVX':>14} {'':>22} {np.mean(np.abs(cvx - ref)[keep]):14.3f} "
        f"{np.median((np.abs(cvx - ref) / ref)[keep]):10.1%} {np.mean((np.abs(cvx - ref) / ref)[keep]):9.1%}"
    )
    probs, lins, safeties = (
        [o.problem for o in ok],
        [o.model.lin for o in ok],
        [o.model.safety for o in ok],
    )
    for closing, scales in VARIANTS:
        K = len(scales)
        roll = rollout(
            ckpt, probs * K, np.concatenate([cvx * s for s in scales]), lins * K, closing=closing
        )
        dv = roll.dv.reshape(K, len(ok))
        c1 = np.array(
            [[_c1(safeties[b], roll, k * len(ok) + b) for b in range(len(ok))] for k in range(K)]
        )
        pick = np.lexsort((dv, c1), axis=0)[0] if K > 1 else np.zeros(len(ok), dtype=int)
        cols = np.arange(len(ok))
        dv_b, c1_b = dv[pick, cols], c1[pick, cols]
        off = np.abs(dv_b - ref)
        line = (
            f"{closing:>14} {','.join(f'{s:g}' for s in scales):>22} {np.mean(off[keep]):14.3f} "
            f"{np.median((off / ref)[keep]):10.1%} {np.mean((off / ref)[keep]):9.1%} {np.mean(c1_b):7.2f}"
        )
        if args.refine:
            sols = [
                pipeline.refine(o.model, roll.solution(k * len(ok) + b), "art_scp")
                for b, (o, k) in enumerate(zip(ok, pick))
            ]
            line += (
                f"  {np.mean([s.converged for s in sols]):.1%}, "
                f"{np.median([s.iterations for s in sols]):.0f}"
            )
        print(line, flush=True)


def _c1(safety, roll, b: int) -> int:
    """c₁ of rollout b; a trajectory leaving the exact model's domain (servicer e ∉ [0, 1)) counts
    every constrained step as violated."""
    n = int(roll.n_steps[b])
    try:
        return int(safety.evaluate(roll.states[b, :n], roll.controls[b, :n]).c1)
    except ValueError:
        return safety.n_constrained


if __name__ == "__main__":
    main()
