"""How well ART's and the relaxation's Δv predict the refined Δv in a catalog sweep (issue 13).

Run:  python benchmarks/sweep_ranking.py --catalog FILE [--targets 80] [--seed 0] [--e-min E]
                                         [--start elements|eroe] [--workers 2] [--model DIR] [--out DIR]

It draws ``targets`` objects of the catalog in the model's trained range (a seeded sample spread
over the whole catalog, not its first entries), runs the product's own ``sweep --refine`` on them
with the default boundary conditions (the paper's representative start as mean element offsets from
each target, ``--start eroe``: as its a·eROE numbers; the 1.5 km waypoint; six flight times from
4.16 to 6 h; every rollout refined by ART-SCP on mean-j2), and reports:

- per trajectory (a target at one flight time whose refinement converged): the relative error of
  ART's delivered Δv (after its terminal closing: what an unrefined sweep ranks by) and of CVX's
  (the convex relaxation) against the refined Δv, median and mean;
- per target: Spearman's rank correlation of the targets ranked by ART's best Δv (over all flight
  times, as an unrefined sweep ranks them) and by CVX's best Δv, each against the ranking by the
  best converged refinement (targets with at least one converged refinement).

The issue's target: ART's median relative error below CVX's and a ranking at least as good.
The sample, the sweep's CSV (``sweep.csv``) and this summary (``ranking.json``) go to ``--out``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

from tradespace import scenarios
from tradespace.errors import TradespaceError
from tradespace.mission import pareto
from tradespace.mission.catalog import filter_entries, read_catalog
from tradespace.mission.sweep import SweepSpec, sweep, write_csv
from tradespace.model import checkpoint

SHIPPED = Path(__file__).resolve().parents[1] / "models" / "elliptic"


def sample(catalog_path: str, ckpt, count: int, seed: int, e_min: float | None = None) -> list:
    """``count`` catalog entries in the model's trained range (and e > ``e_min``), drawn with
    ``seed`` (catalog order kept)."""
    a_lo, a_hi = ckpt.trained_range.a_km
    e_lo, e_hi = ckpt.trained_range.e
    entries = filter_entries(
        read_catalog(catalog_path).entries,
        a_range_m=(a_lo * 1e3, a_hi * 1e3),
        e_range=(max(e_lo, e_min or e_lo), e_hi),
    )
    if len(entries) < count:
        raise SystemExit(f"only {len(entries)} targets in the trained range, asked for {count}")
    pick = np.sort(np.random.default_rng(seed).choice(len(entries), size=count, replace=False))
    return [entries[i] for i in pick]


def summarize(targets) -> dict:
    """The per-trajectory errors and the per-target rank correlations of a refined sweep's targets."""
    err = {"art": [], "cvx": []}
    best = {"art": [], "cvx": [], "scp": []}
    for t in targets:
        conv = t.converged()
        scp = np.where(conv, t.costs("scp"), np.nan)
        for m in ("art", "cvx"):
            c = t.costs(m)
            ok = conv & np.isfinite(c)
            err[m].extend((np.abs(c[ok] - scp[ok]) / scp[ok]).tolist())
        if conv.any():
            best["scp"].append(np.nanmin(scp))
            for m in ("art", "cvx"):
                c = t.costs(m)
                best[m].append(np.nanmin(c) if np.any(np.isfinite(c)) else np.nan)
    out = {
        "trajectories": len(err["art"]),
        "targets_ranked": len(best["scp"]),
        "targets": len(targets),
        "converged_share": float(np.mean(np.concatenate([t.converged() for t in targets]))),
    }
    for m in ("art", "cvx"):
        e = np.asarray(err[m])
        b = np.asarray(best[m])
        ok = np.isfinite(b)
        out[m] = {
            "median_rel_error": float(np.median(e)),
            "mean_rel_error": float(np.mean(e)),
            "spearman": float(spearmanr(b[ok], np.asarray(best["scp"])[ok]).statistic),
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--catalog", required=True, help="TLE/3LE or OMM catalog")
    ap.add_argument("--targets", type=int, default=80)
    ap.add_argument("--seed", type=int, default=0, help="the sample of targets")
    ap.add_argument(
        "--e-min",
        type=float,
        default=None,
        help="only targets with e above this (with --start eroe, the paper's a·eROE numbers chosen for "
        "e = 0.195: on a near-circular target their δe is a large change of ω)",
    )
    ap.add_argument(
        "--start",
        choices=["elements", "eroe"],
        default="elements",
        help="the start every target gets: the representative scenario's element offsets (the "
        "product's default), or its a·eROE numbers",
    )
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument(
        "--model", default=str(SHIPPED), help="elliptic checkpoint (default: the shipped one)"
    )
    ap.add_argument("--out", default="sweep-ranking")
    args = ap.parse_args()
    if args.targets < 3:
        ap.error("--targets: need at least 3 (a rank correlation)")
    try:
        ckpt = checkpoint.load(args.model)
        entries = sample(args.catalog, ckpt, args.targets, args.seed, args.e_min)
    except (
        TradespaceError
    ) as exc:  # a missing or corrupt catalog or checkpoint: one line, no traceback
        ap.exit(2, f"sweep_ranking.py: error: {exc}\n")
    rep = pareto.representative()
    start = (
        scenarios.REPRESENTATIVE.start()
        if args.start == "elements"
        else scenarios.Start("eroe", tuple(rep.x0))
    )
    spec = SweepSpec(start, rep.xf_rtn, rep.tof_min_s, rep.tof_max_s, rep.count, refine=True)
    result = sweep(entries, spec, args.model, workers=args.workers)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(result, out / "sweep.csv")
    summary = {
        "catalog": args.catalog,
        "seed": args.seed,
        "e_min": args.e_min,
        "start": args.start,
        "model": args.model,
        "elapsed_s": result.elapsed_s,
        **summarize(result.targets),
    }
    (out / "ranking.json").write_text(json.dumps(summary, indent=1))
    print(
        f"{summary['targets']} targets × {rep.count} flight times, {summary['trajectories']} converged "
        f"refinements ({100 * summary['converged_share']:.1f} %), {summary['targets_ranked']} targets ranked; "
        f"{result.elapsed_s:.0f} s"
    )
    print(
        "| Δv predicted by | median relative error | mean relative error | Spearman vs refined ranking |"
    )
    print("| --- | --- | --- | --- |")
    for m, label in (("art", "ART (delivered, closed)"), ("cvx", "CVX (relaxation)")):
        s = summary[m]
        print(
            f"| {label} | {100 * s['median_rel_error']:.2f} % | {100 * s['mean_rel_error']:.2f} % | {s['spearman']:.3f} |"  # noqa: E501
        )


if __name__ == "__main__":
    main()
