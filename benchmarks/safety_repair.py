"""The safety repair of ART's closed rollouts (``tradespace.optimize.repair``), measured on an
evaluation run's own scenarios: ART's delivered Δv against that run's J* (the cheaper converged
refinement, held fixed), c₁ on the run's safety model (its fidelity) and the repair's time per
trajectory, for the raw rollout (before its terminal closing: c₁ only, it misses the waypoint),
the closed rollout as it is and the repair with several polish counts and Δv caps.
How ``repair.POLISH`` and ``repair.DV_CAP`` were chosen (docs/model.md, "The safety repair").

J* stays the run's, so nothing is refined again: this isolates what the repair does to the fast
answer. Whether ART-SCP converges as often from repaired warm starts is a separate check: rerun
``tradespace evaluate`` and compare with ``benchmarks/paired_evaluations.py``.

Run:  python benchmarks/safety_repair.py RUN_DIR [--count 100] [--polish 0,4,8] [--dv-cap 1.3] [--catalog FILE (debris runs)]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from closing_steps import load

from tradespace.cli import non_negative_int, positive
from tradespace.model import checkpoint
from tradespace.model.rollout import rollout
from tradespace.optimize.repair import DV_CAP, repair
from tradespace.optimize.safety import SafetyModel


def polish_counts(text: str) -> list[int]:
    """--polish: comma-separated integers ≥ 0 (each checked as the CLI checks one)."""
    one = non_negative_int("--polish")
    return [one(k) for k in text.split(",")]


def caps(text: str) -> list[float]:
    """--dv-cap: comma-separated multiples ≥ 1 of the starting Δv."""
    one = positive(float, "--dv-cap")
    out = [one(k) for k in text.split(",")]
    if min(out) < 1.0:
        raise argparse.ArgumentTypeError(f"each cap must be >= 1, got {text!r}")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path)
    ap.add_argument("--count", type=positive(int, "--count"), default=100, help="the run's first COUNT scenarios")
    ap.add_argument("--polish", type=polish_counts, default="0,4,8", help="polish rounds to compare (comma-separated)")
    ap.add_argument("--dv-cap", type=caps, default=str(DV_CAP),
                    help="the repair's Δv caps to compare, multiples of its starting Δv (comma-separated)")
    ap.add_argument("--catalog", type=Path, default=None)
    args = ap.parse_args()
    problems, cvx, jstar, manifest = load(args.run, args.catalog)
    problems, cvx, jstar = problems[: args.count], cvx[: args.count], jstar[: args.count]
    ck = checkpoint.load(manifest["model_path"])
    lins = [p.dynamics() for p in problems]
    models = [SafetyModel.build(p, lin, fidelity=manifest["fidelity"]) for p, lin in zip(problems, lins)]
    r = rollout(ck, problems, cvx, lins)
    raw = rollout(ck, problems, cvx, lins, close_terminal=0)
    ok = np.isfinite(jstar)
    print(f"{args.run}: {len(problems)} scenarios, {ok.sum()} with J*; c₁ on {manifest['fidelity']}; "
          f"CVX's mean abs offset {np.mean(np.abs(cvx - jstar)[ok]):.3f} m/s")
    print("| ART's answer | mean abs offset from J*, m/s | median relative | mean c₁ | c₁ = 0 | repair, ms per trajectory |")
    print("| --- | --- | --- | --- | --- | --- |")

    def c1_of(model, x, u) -> float:
        try:
            return model.evaluate(x, u).c1
        except ValueError:  # outside the exact model's domain: counted as not evaluable
            return np.nan

    n = [p.n_steps for p in problems]
    c1_raw = np.array([c1_of(m, raw.states[b, :n[b]], raw.controls[b, :n[b]]) for b, m in enumerate(models)])
    print(f"| raw rollout (before the closing; misses the waypoint by {np.median(raw.terminal_error) / 1e3:.1f} km "
          f"in the median) | | | {np.nanmean(c1_raw):.2f} | {np.mean(c1_raw == 0):.0%} | |")
    rows = [("closed rollout (no repair)", None, None)] + [(f"repaired, polish {k}, cap {c:g}", k, c)
                                                          for c in args.dv_cap for k in args.polish]
    for name, polish, cap in rows:
        dv, c1, t0 = [], [], time.perf_counter()
        for b, (p, lin, model) in enumerate(zip(problems, lins, models)):
            if polish is None:
                dv.append(r.dv[b])
                c1.append(c1_of(model, r.states[b, :n[b]], r.controls[b, :n[b]]))
                continue
            fixed = repair(p, lin, model, r.controls[b, :n[b]], polish=polish, dv_cap=cap)
            dv.append(np.linalg.norm(fixed.controls, axis=1).sum())
            c1.append(np.nan if fixed.c1_after is None else fixed.c1_after)
        ms = 1e3 * (time.perf_counter() - t0) / len(problems)
        dv, c1 = np.array(dv), np.array(c1)
        off = (dv - jstar)[ok]
        print(f"| {name} | {np.mean(np.abs(off)):.3f} | {np.median(off / jstar[ok]):+.2%} | {np.nanmean(c1):.2f} | "
              f"{np.mean(c1 == 0):.0%} | {'' if polish is None else f'{ms:.0f}'} |")


if __name__ == "__main__":
    main()
