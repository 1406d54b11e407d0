"""ART's and CVX's delivered-Δv offsets from J* (the cheaper converged refinement), by the chief's
eccentricity, from a `tradespace evaluate` run's chunk records: where the prediction error lies
(docs/model.md, "More data, and chiefs between the grid's values").

Run:  python experiments/offset_by_eccentricity.py RUN_DIR [RUN_DIR ...]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

BINS = ((0.0, 0.01), (0.01, 0.03), (0.03, 0.06), (0.06, 0.12), (0.12, 1.0))


def rows(run: Path) -> np.ndarray:
    """Per scenario with a converged refinement: [e, |ART − J*|, |CVX − J*| (m/s), ART c₁, ART-SCP converged]."""
    out = []
    for f in sorted(Path(run, "chunks").glob("*.json")):
        for r in json.loads(f.read_text())["records"]:
            if r.get("status") != "ok":
                continue
            costs = [r[m]["cost"] for m in ("cvx_scp", "art_scp") if r.get(m) and r[m]["converged"]]
            if not costs:
                continue
            j = min(costs)
            c1 = r["art"]["c1"] if r["art"]["c1"] is not None else np.nan
            out.append(
                (
                    r["chief"]["e"],
                    abs(r["art"]["cost"] - j),
                    abs(r["cvx"]["cost"] - j),
                    c1,
                    r["art_scp"]["converged"],
                )
            )
    if not out:
        sys.exit(
            f"{run}: no chunk records with a converged refinement (not a `tradespace evaluate` output)"
        )
    return np.array(out, dtype=float)


def main(runs: list[str]) -> None:
    for run in runs:
        a = rows(Path(run))
        print(
            f"{run}: {len(a)} scenarios; mean abs offset ART {a[:, 1].mean():.3f}, CVX {a[:, 2].mean():.3f} m/s"
        )
        print("| e | n | ART, m/s | CVX, m/s | ART c₁ | ART-SCP |")
        print("| --- | --- | --- | --- | --- | --- |")
        for lo, hi in BINS:
            m = (a[:, 0] >= lo) & (a[:, 0] < hi)
            if m.any():
                print(
                    f"| {lo}–{hi} | {m.sum()} | {a[m, 1].mean():.3f} | {a[m, 2].mean():.3f} | "
                    f"{np.nanmean(a[m, 3]):.1f} | {100 * a[m, 4].mean():.1f} % |"
                )
        targets = Path(run, "debris_targets.json")
        if targets.exists():
            e = np.array([t["e"] for t in json.loads(targets.read_text())])
            print(
                f"debris objects: {len(e)}; e < 0.01: {np.mean(e < 0.01):.1%}, e < 0.04: {np.mean(e < 0.04):.1%}"
            )


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
