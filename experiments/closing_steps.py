"""The least-dv terminal closing's number of reweighted steps, measured on an evaluation run's own
scenarios: ART's delivered Δv against that run's J* (the cheaper converged refinement, held fixed),
the closed rollout's c₁ (linear safety model) and the closing's time, for each step count. How
``tradespace.optimize.closing.LEAST_DV_STEPS`` was chosen (docs/model.md, "The least-dv closing, iterated").

J* stays the run's, so the refinements are not redone: this isolates what the closing does to the
fast answer. Whether ART-SCP converges as often from the new closing is a separate check: rerun
``tradespace evaluate`` and compare with ``benchmarks/paired_evaluations.py``.

Run:  python experiments/closing_steps.py RUN_DIR [--steps 1,2,4,8] [--catalog FILE (debris runs)]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from tradespace.evaluation.sources import ScenarioSource, debris_source
from tradespace.model import checkpoint
from tradespace.model.rollout import rollout
from tradespace.optimize.model import Model


def load(run: Path, catalog: Path | None):
    """(problems, CVX costs (n,), J* (n,) m/s, NaN where nothing converged) of a run's ok scenarios."""
    if not (run / "manifest.json").is_file():
        raise SystemExit(f"{run}: not a `tradespace evaluate` output directory (no manifest.json)")
    manifest = json.loads((run / "manifest.json").read_text())
    if manifest["experiment"] == "debris":
        if catalog is None:
            raise SystemExit(f"{run} is a debris run: give --catalog (the catalog it was run with)")
        source = debris_source(catalog, manifest["seed"])[0]
    else:
        source = ScenarioSource(manifest["experiment"], manifest["seed"])
    recs = [
        r
        for f in sorted((run / "chunks").glob("*.json"))
        for r in json.loads(f.read_text())["records"]
        if r.get("status") == "ok" and r.get("cvx")
    ]
    if not recs:
        raise SystemExit(f"{run}: no chunk records (not a `tradespace evaluate` output directory)")
    best = [
        [r[m]["cost"] for m in ("cvx_scp", "art_scp") if r.get(m) and r[m]["converged"]]
        for r in recs
    ]
    return (
        [source.problem(r["index"]) for r in recs],
        np.array([r["cvx"]["cost"] for r in recs]),
        np.array([min(b) if b else np.nan for b in best]),
        manifest,
    )


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("run", type=Path)
    ap.add_argument("--steps", default="1,2,3,4,5,6,8")
    ap.add_argument("--model", type=Path, default=None, help="checkpoint (default: the run's)")
    ap.add_argument("--catalog", type=Path, default=None)
    args = ap.parse_args()
    problems, cvx, jstar, manifest = load(args.run, args.catalog)
    ck = checkpoint.load(args.model or manifest["model_path"])
    lins = [p.dynamics() for p in problems]
    safeties = [
        Model.build(p, "linear", lin).safety for p, lin in zip(problems, lins)
    ]  # c₁ of the closed rollouts
    ok = np.isfinite(jstar)
    print(
        f"{args.run}: {ok.sum()} scenarios with J*; CVX's mean abs offset {np.mean(np.abs(cvx - jstar)[ok]):.3f} m/s"
    )
    print(
        "| least-dv steps | ART's mean abs offset from J*, m/s | median relative | p90 abs, m/s | mean Δv, m/s | mean c₁ "  # noqa: E501
        "| closing, ms per trajectory |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for steps in map(int, args.steps.split(",")):
        r = rollout(ck, problems, cvx, lins, closing_steps=steps)
        c1 = [
            s.evaluate(r.states[b, :n], r.controls[b, :n]).c1
            for b, (s, n) in enumerate(zip(safeties, r.n_steps))
        ]
        off = (r.dv - jstar)[ok]
        print(
            f"| {steps} | {np.mean(np.abs(off)):.3f} | {np.median(off / jstar[ok]):+.2%} | "
            f"{np.quantile(np.abs(off), 0.9):.3f} | {np.mean(r.dv):.3f} | {np.mean(c1):.2f} | "
            f"{1e3 * r.timing['closing'] / len(problems):.3f} |"
        )


if __name__ == "__main__":
    main()
