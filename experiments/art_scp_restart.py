"""ART-SCP's second start (``tradespace.mission.pipeline.refine``) measured on an evaluation run
made before it existed: every scenario where that run's ART-SCP did not converge goes through the
pipeline again (the same model and fidelity; its first start repeats the run's failure, SCvx*
being deterministic, then SCvx* runs from the closed rollout), and the run's ART-SCP / CVX-SCP
failures, median iterations and the c₁ bins where ART-SCP converges less often are restated
with those records in place. What the restart buys,
without rerunning the thousands of scenarios it does not touch.

Run:  python experiments/art_scp_restart.py RUN_DIR [--catalog FILE (debris runs)]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from closing_steps import load

from tradespace.evaluation.summary import bin_records
from tradespace.mission import pipeline
from tradespace.model import checkpoint


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("run", type=Path)
    ap.add_argument("--catalog", type=Path, default=None)
    args = ap.parse_args()
    problems, _, _, manifest = load(args.run, args.catalog)
    recs = [
        r
        for f in sorted((args.run / "chunks").glob("*.json"))
        for r in json.loads(f.read_text())["records"]
        if r.get("status") == "ok" and r.get("cvx")
    ]
    failed = [j for j, r in enumerate(recs) if r.get("art_scp") and not r["art_scp"]["converged"]]
    ck = checkpoint.load(manifest["model_path"])
    stages = pipeline.Stages(art_scp=True, trajectories=False, fidelity=manifest["fidelity"])
    outcomes = pipeline.run([problems[j] for j in failed], ck, stages).outcomes
    art = [dict(r["art_scp"]) if r.get("art_scp") else None for r in recs]
    for j, o in zip(failed, outcomes):
        art[j] = o.result("art_scp").to_dict()
    cvx = [r.get("cvx_scp") for r in recs]
    n = sum(a is not None for a in art)
    fails_after = sum(1 for a in art if a is not None and not a["converged"])
    cvx_fails = sum(1 for c in cvx if c is not None and not c["converged"])

    def it(rows):
        return float(np.median([x["iterations"] for x in rows if x is not None and x["converged"]]))  # noqa: E731

    before_it = it([r.get("art_scp") for r in recs])
    print(
        f"{args.run}: {n} scenarios with ART-SCP; {manifest['experiment']}, seed {manifest['seed']}, {manifest['fidelity']}"  # noqa: E501
    )
    print(
        f"  ART-SCP failures: {len(failed)} from the repaired rollout alone -> {fails_after} with the second start "
        f"({len(failed) - fails_after} converged from the closed rollout); CVX-SCP failures {cvx_fails}"
    )
    print(
        f"  failure ratio ART-SCP / CVX-SCP: {len(failed) / max(cvx_fails, 1):.2f} -> {fails_after / max(cvx_fails, 1):.2f}"  # noqa: E501
    )
    print(
        f"  ART-SCP median iterations (converged): {before_it:g} -> {it(art):g}; CVX-SCP {it(cvx):g}"
    )
    restated = [
        {**r, "art_scp": a} for r, a in zip(recs, art) if a is not None and r.get("cvx_scp")
    ]
    worse = [
        f"{b['label']} ({b['art_scp']['success_rate']:.1%} / {b['cvx_scp']['success_rate']:.1%} of {b['n']})"
        for b in bin_records(restated)
        if b["n"] >= 30 and b["art_scp"]["success_rate"] < b["cvx_scp"]["success_rate"]
    ]
    print(
        f"  CVX-c₁ bins (≥ 30 scenarios) where ART-SCP converges less often than CVX-SCP, with the second start: "
        f"{', '.join(worse) or 'none'}"
    )


if __name__ == "__main__":
    main()
