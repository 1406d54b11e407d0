"""`tradespace evaluate` runs compared on the scenarios they all share (same experiment and seed):
ART-SCP and CVX-SCP success, ART's delivered Δv against J* (the cheaper converged refinement of
that run), ART-SCP iterations, the rollout's c₁, and the closed-loop selection score of training,
(1 − ART-SCP success) + mean |Δv_ART − J*| / J* (lower is better). The check behind a change of the rollout (e.g.
its terminal closing) or of the model (an ablation: one run per model) measured on the same
scenarios as an earlier run.

Run:  python benchmarks/paired_evaluations.py RUN_DIR RUN_DIR [RUN_DIR ...] [--markdown]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np


def records(run: Path) -> dict[int, dict]:
    """Scenario index → its chunk record (OUT/chunks/*.json of an evaluation)."""
    out = {}
    if not any(Path(run, "chunks").glob("*.json")):
        sys.exit(f"{run}: no chunk records (not a `tradespace evaluate` output directory)")
    for f in sorted(Path(run, "chunks").glob("*.json")):
        for r in json.loads(f.read_text())["records"]:
            out[r["index"]] = r
    return out


def converged(r: dict, method: str) -> bool:
    return bool(r.get(method)) and bool(r[method]["converged"])


def metrics(recs: dict[int, dict], idx: list[int]) -> dict[str, float]:
    """The comparison's numbers for the scenarios ``idx`` of one run."""
    art_off, cvx_off, closer, art_rel, cvx_rel = [], [], [], [], []
    for i in idx:
        r = recs[i]
        costs = [r[m]["cost"] for m in ("art_scp", "cvx_scp") if converged(r, m)]
        if costs and r.get("art"):
            j = min(costs)
            art_off.append(abs(r["art"]["cost"] - j))
            cvx_off.append(abs(r["cvx"]["cost"] - j))
            art_rel.append(art_off[-1] / j)
            cvx_rel.append(cvx_off[-1] / j)
            closer.append(art_off[-1] < cvx_off[-1])
    iters = [recs[i]["art_scp"]["iterations"] for i in idx if converged(recs[i], "art_scp")]
    c1 = [
        recs[i]["art"]["c1"] for i in idx if recs[i].get("art") and recs[i]["art"]["c1"] is not None
    ]
    return {
        "art_scp": float(np.mean([converged(recs[i], "art_scp") for i in idx])),
        "cvx_scp": float(np.mean([converged(recs[i], "cvx_scp") for i in idx])),
        "art_off": float(np.mean(art_off)),
        "cvx_off": float(np.mean(cvx_off)),
        "art_rel": float(np.median(art_rel)),
        "cvx_rel": float(np.median(cvx_rel)),
        "closer": float(np.mean(closer)),
        "iterations": float(np.median(iters)),
        "c1": float(np.mean(c1)),
        # training's closed-loop selection criterion (tradespace.evaluation.selection), lower is better
        "score": float(
            1.0 - np.mean([converged(recs[i], "art_scp") for i in idx]) + np.mean(art_rel)
        ),
    }


def summary(m: dict[str, float]) -> str:
    return (
        f"ART-SCP {m['art_scp']:.1%}, CVX-SCP {m['cvx_scp']:.1%}; ART's delivered Δv: mean "
        f"|Δv − J*| {m['art_off']:.3f} m/s (CVX {m['cvx_off']:.3f}), median relative {m['art_rel']:.1%} "
        f"(CVX {m['cvx_rel']:.1%}), closer than CVX in {m['closer']:.1%}; ART-SCP median iterations "
        f"{m['iterations']:.0f}; rollout c₁ mean {m['c1']:.2f}; selection score {m['score']:.3f}"
    )


def main() -> None:
    args = [a for a in sys.argv[1:] if a != "--markdown"]
    if len(args) < 2:
        sys.exit(__doc__)
    runs = {a: records(Path(a)) for a in args}
    idx = sorted(set.intersection(*(set(r) for r in runs.values())))
    if not idx:
        sys.exit("the runs share no scenario")
    print(f"{len(idx)} scenarios in every run")
    if "--markdown" not in sys.argv:
        for name, recs in runs.items():
            print(f"{name}: {summary(metrics(recs, idx))}")
        return
    print(
        "| run | ART-SCP success | CVX-SCP success | ART Δv: mean abs offset from J*, m/s | CVX's | "
        "median relative (ART / CVX) | ART closer | ART-SCP median iterations | rollout mean c₁ | selection score |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for name, recs in runs.items():
        m = metrics(recs, idx)
        print(
            f"| {name} | {m['art_scp']:.1%} | {m['cvx_scp']:.1%} | {m['art_off']:.3f} | {m['cvx_off']:.3f} | "
            f"{m['art_rel']:.1%} / {m['cvx_rel']:.1%} | {m['closer']:.1%} | {m['iterations']:.0f} | {m['c1']:.2f} | {m['score']:.3f} |"  # noqa: E501
        )


if __name__ == "__main__":
    main()
