"""How a dataset's SCvx* labels look on the product's own check (docs/datasets.md, "Label fidelity").

For ``--count`` random labels of the validation split: c₁ on the label's own fidelity, on the dense
linear check, and on the dense mean-j2 check with the label's controls flown on the exact model;
then SCvx* on mean-j2 continued from ``--refine`` of them: how far the label's cost is from the
refined one.

Run:  python experiments/label_fidelity.py --data data/elliptic-seed0 [--count 60] [--refine 30] [--seed 0]
"""

from __future__ import annotations

import argparse

import numpy as np

from tradespace.dataset.reader import load
from tradespace.optimize.model import Model
from tradespace.optimize.result import Solution
from tradespace.optimize.scp import solve_scp
from tradespace.scenarios import Problem


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True, help="dataset directory")
    ap.add_argument("--count", type=int, default=60, help="labels whose c₁ is checked")
    ap.add_argument(
        "--refine", type=int, default=30, help="labels refined on mean-j2 (the first of them)"
    )
    ap.add_argument("--seed", type=int, default=0, help="which labels")
    args = ap.parse_args()
    tr = load(args.data, "scp", split="val")
    pick = np.random.default_rng(args.seed).choice(len(tr), min(args.count, len(tr)), replace=False)
    own, dense, exact, rel = [], [], [], []
    for n_done, j in enumerate(pick):
        p, n = Problem.from_json(tr.problem[j]), int(tr.n_steps[j])
        x, u = tr.states[j, :n], tr.controls[j, :n]
        lin = p.dynamics()
        mean_j2 = Model.build(p, "mean-j2", lin)
        exact_model = mean_j2.safety
        own.append(int(tr.c1[j]))
        dense.append(Model.build(p, "linear", lin).safety.evaluate(x, u).c1)
        exact.append(exact_model.evaluate(mean_j2.exact.propagate(p.x0, u), u).c1)
        if n_done < args.refine:
            label = Solution(
                method="label",
                status="converged",
                states=x,
                controls=u,
                cost=float(tr.cost[j]),
                runtime_s=0.0,
                converged=True,
            )
            sol = solve_scp(mean_j2, label)
            if sol.converged:
                rel.append((tr.cost[j] - sol.cost) / sol.cost)
    dense, exact, rel = np.array(dense), np.array(exact), np.array(rel)
    print(f"{len(pick)} validation labels of {args.data}: c₁ on their own check max {max(own)}")
    print(f"  dense linear check: {np.sum(dense > 0)} violate, median c₁ {np.median(dense):g}")
    print(
        f"  flown on mean-j2, dense check: {np.sum(exact > 0)} violate, mean c₁ {exact.mean():.2f}"
    )
    if args.refine > 0 and len(rel):
        print(
            f"  refined on mean-j2 from the label: {len(rel)} of {min(args.refine, len(pick))} converged; label − "
            f"refined cost: median {100 * np.median(rel):+.1f} %, mean abs {100 * np.mean(np.abs(rel)):.1f} %"
        )


if __name__ == "__main__":
    main()
