"""Two `tradespace evaluate` runs compared on the scenarios they share (same experiment and seed):
ART-SCP and CVX-SCP success, ART's delivered Δv against J* (the cheaper converged refinement),
ART-SCP iterations and the rollout's c₁. The check behind a change of the rollout (e.g. its terminal
closing) measured on the same scenarios as an earlier run.

Run:  python benchmarks/paired_evaluations.py OLD_RUN_DIR NEW_RUN_DIR
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np


def records(run: Path) -> dict[int, dict]:
    """Scenario index → its chunk record (OUT/chunks/*.json of an evaluation)."""
    out = {}
    for f in sorted(Path(run, "chunks").glob("*.json")):
        for r in json.loads(f.read_text())["records"]:
            out[r["index"]] = r
    return out


def converged(r: dict, method: str) -> bool:
    return bool(r.get(method)) and bool(r[method]["converged"])


def summary(recs: dict[int, dict], idx: list[int]) -> str:
    art_off, cvx_off, closer = [], [], []
    for i in idx:
        r = recs[i]
        costs = [r[m]["cost"] for m in ("art_scp", "cvx_scp") if converged(r, m)]
        if costs and r.get("art"):
            j = min(costs)
            art_off.append(abs(r["art"]["cost"] - j))
            cvx_off.append(abs(r["cvx"]["cost"] - j))
            closer.append(art_off[-1] < cvx_off[-1])
    iters = [recs[i]["art_scp"]["iterations"] for i in idx if converged(recs[i], "art_scp")]
    c1 = [recs[i]["art"]["c1"] for i in idx if recs[i].get("art") and recs[i]["art"]["c1"] is not None]
    return (f"ART-SCP {np.mean([converged(recs[i], 'art_scp') for i in idx]):.1%}, "
            f"CVX-SCP {np.mean([converged(recs[i], 'cvx_scp') for i in idx]):.1%}; ART's delivered Δv: mean "
            f"|Δv − J*| {np.mean(art_off):.3f} m/s (CVX {np.mean(cvx_off):.3f}), closer than CVX in "
            f"{np.mean(closer):.1%}; ART-SCP median iterations {np.median(iters):.0f}; rollout c₁ mean {np.mean(c1):.2f}")


def main() -> None:
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    old, new = records(Path(sys.argv[1])), records(Path(sys.argv[2]))
    idx = sorted(set(old) & set(new))
    if not idx:
        sys.exit("the two runs share no scenario")
    print(f"{len(idx)} scenarios in both runs")
    print(f"old {sys.argv[1]}: {summary(old, idx)}")
    print(f"new {sys.argv[2]}: {summary(new, idx)}")


if __name__ == "__main__":
    main()
