"""The safety repair of ART's closed rollouts (``tradespace.optimize.repair``), measured on an
evaluation run's own scenarios: ART's delivered Δv against that run's J* (the cheaper converged
refinement, held fixed), c₁ and the arrival's miss of the controls flown on the run's safety
model (its fidelity: on mean-j2 the exact secular-J2 propagation, what the refinement and a user
fly) and the repair's time per trajectory, for the raw rollout (before its terminal closing: c₁
only, it misses the waypoint),
the closed rollout as it is and the repair with several polish counts and Δv caps.
How ``repair.POLISH`` and ``repair.DV_CAP`` were chosen (docs/model.md, "The safety repair").

J* stays the run's, so nothing is refined again: this isolates what the repair does to the fast
answer. Whether ART-SCP converges as often from repaired warm starts is a separate check: rerun
``tradespace evaluate`` and compare with ``benchmarks/paired_evaluations.py``.

Run:  python experiments/safety_repair.py RUN_DIR [--count 100] [--polish 0,4,8] [--dv-cap 1.3]
[--catalog FILE (debris runs)]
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
from tradespace.optimize.model import Model
from tradespace.optimize.repair import DV_CAP, repair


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
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("run", type=Path)
    ap.add_argument(
        "--count",
        type=positive(int, "--count"),
        default=100,
        help="the run's first COUNT scenarios",
    )
    ap.add_argument(
        "--polish",
        type=polish_counts,
        default="0,4,8",
        help="polish rounds to compare (comma-separated)",
    )
    ap.add_argument(
        "--dv-cap",
        type=caps,
        default=str(DV_CAP),
        help="the repair's Δv caps to compare, multiples of its starting Δv (comma-separated)",
    )
    ap.add_argument("--catalog", type=Path, default=None)
    args = ap.parse_args()
    problems, cvx, jstar, manifest = load(args.run, args.catalog)
    problems, cvx, jstar = problems[: args.count], cvx[: args.count], jstar[: args.count]
    ck = checkpoint.load(manifest["model_path"])
    lins = [p.dynamics() for p in problems]
    models = [Model.build(p, manifest["fidelity"], lin) for p, lin in zip(problems, lins)]
    for model in models:
        model.safety  # built here, not inside the repair's timing
    r = rollout(ck, problems, cvx, lins)
    raw = rollout(ck, problems, cvx, lins, close_terminal=0)
    ok = np.isfinite(jstar)
    print(
        f"{args.run}: {len(problems)} scenarios, {ok.sum()} with J*; c₁ on {manifest['fidelity']}; "
        f"CVX's mean abs offset {np.mean(np.abs(cvx - jstar)[ok]):.3f} m/s"
    )
    print(
        "| ART's answer | mean abs offset from J*, m/s | median relative | mean c₁ | c₁ = 0 | arrival miss flown, m: median / p90 | repair, ms per trajectory |"  # noqa: E501
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")

    def flown(model, u) -> tuple[float, float]:
        """(c₁, arrival miss m) of controls ``u`` flown on the model's trajectory model (the LTV
        propagation, or the exact secular-J2 one: what the refinement and a user fly)."""
        motion = model.motion
        try:
            x = motion.propagate(u)
            return model.safety.evaluate(x, u).c1, float(
                np.max(np.abs(motion.arrival(x, u) - model.problem.xf))
            )
        except ValueError:  # outside the exact model's domain: counted as not evaluable
            return np.nan, np.nan

    n = [p.n_steps for p in problems]
    c1_raw, miss_raw = np.array([flown(m, raw.controls[b, : n[b]]) for b, m in enumerate(models)]).T
    print(
        f"| raw rollout (before the closing) | | | {np.nanmean(c1_raw):.2f} | {np.mean(c1_raw == 0):.0%} | "
        f"{np.nanmedian(miss_raw):.0f} / {np.nanpercentile(miss_raw, 90):.0f} | |"
    )
    rows = [("closed rollout (no repair)", None, None)] + [
        (f"repaired, polish {k}, cap {c:g}", k, c) for c in args.dv_cap for k in args.polish
    ]
    for name, polish, cap in rows:
        controls, seconds = [], 0.0
        for b, model in enumerate(models):
            if polish is None:
                controls.append(r.controls[b, : n[b]])
                continue
            t0 = time.perf_counter()
            controls.append(
                repair(model, r.controls[b, : n[b]], polish=polish, dv_cap=cap).controls
            )
            seconds += time.perf_counter() - t0
        ms = 1e3 * seconds / len(problems)
        dv = np.array([np.linalg.norm(u, axis=1).sum() for u in controls])
        c1, miss = np.array([flown(m, u) for m, u in zip(models, controls)]).T
        off = (dv - jstar)[ok]
        print(
            f"| {name} | {np.mean(np.abs(off)):.3f} | {np.median(off / jstar[ok]):+.2%} | {np.nanmean(c1):.2f} | "
            f"{np.mean(c1 == 0):.0%} | {np.nanmedian(miss):.1f} / {np.nanpercentile(miss, 90):.1f} | "
            f"{'' if polish is None else f'{ms:.0f}'} |"
        )


if __name__ == "__main__":
    main()
