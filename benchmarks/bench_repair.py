"""The safety repair of one catalog-sweep chunk, timed alone: what an unrefined sweep spends most
of its time on (docs/mission.md).

Run:  python benchmarks/bench_repair.py --catalog ../shared/data/catalog/odap_3le_2022.txt
          [--targets 25] [--rounds 3] [--against OTHER/src --pairs 3]

One chunk's inputs are made as a sweep worker makes them (the default sweep spec: the paper's
start state as element offsets, six flight times; targets 100.. of the trained range; linear
safety models, CVX, one batched ART rollout, one torch thread), then `repair` runs on every closed
rollout ``rounds`` times; the best round is reported, with the safety evaluations, linearizations
and conic solves it made and a digest of its output (the sum of the repaired Δv and of c₁), so two
versions can be checked for the same answers as well as timed.

``--against DIR``: the same in a fresh process of this checkout and of another one's package (DIR:
its ``src``, put first on PYTHONPATH), in turn, ``pairs`` times; the ratio is printed pair by pair
(this machine's speed drifts by up to 1.5× within minutes, so only paired ratios compare).
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path


def measure(catalog: str, targets: int, rounds: int) -> None:
    """Build the chunk's repair inputs, time the repairs, print one line (parsed by ``--against``)."""
    import numpy as np
    import torch

    from tradespace import scenarios
    from tradespace.mission import pareto, pipeline
    from tradespace.mission.catalog import filter_entries, read_catalog
    from tradespace.mission.sweep import SweepSpec
    from tradespace.model.checkpoint import load, shipped
    from tradespace.optimize import conic, repair, safety

    torch.set_num_threads(1)
    ckpt = load(str(shipped("elliptic")))
    a, e = ckpt.trained_range.a_km, ckpt.trained_range.e
    entries = filter_entries(
        read_catalog(catalog).entries, a_range_m=(a[0] * 1e3, a[1] * 1e3), e_range=e
    )
    rep = pareto.representative()
    spec = SweepSpec(
        scenarios.REPRESENTATIVE.start(), rep.xf_rtn, rep.tof_min_s, rep.tof_max_s, rep.count
    )
    problems = [p for entry in entries[100 : 100 + targets] for p in spec.trade(entry).problems()]
    stages = pipeline.Stages(fidelity=spec.fidelity, trajectories=True, cvx_c1=False)
    outcomes = [o for o in pipeline.relax(problems, stages) if o.cvx is not None and o.cvx.ok]
    closed, _ = pipeline.art_rollouts(outcomes, ckpt)
    cases = [(o.model, s.controls) for o, s in zip(outcomes, closed)]
    counts = {"evaluations": 0, "linearizations": 0, "conic solves": 0}

    def counted(fn, key):
        def wrapper(*args, **kwargs):
            counts[key] += 1
            return fn(*args, **kwargs)

        return wrapper

    safety.SafetyModel.evaluate = counted(safety.SafetyModel.evaluate, "evaluations")
    safety.SafetyModel.linearize_clearance = counted(
        safety.SafetyModel.linearize_clearance, "linearizations"
    )
    repair.solve = counted(conic.solve, "conic solves")
    for case in cases[:3]:  # warm-up: the compiled loops' first calls
        repair.repair(*case)
    best, outs = np.inf, []
    for _ in range(rounds):
        for key in counts:
            counts[key] = 0
        t0 = time.perf_counter()
        outs = [repair.repair(*case) for case in cases]
        best = min(best, time.perf_counter() - t0)
    dv = sum(float(np.linalg.norm(o.controls, axis=1).sum()) for o in outs)
    c1 = sum(o.c1_after or 0 for o in outs)
    per = ", ".join(f"{n / len(cases):.1f} {k}" for k, n in counts.items())
    print(
        f"repair of {len(cases)} rollouts: {best:.3f} s, {best / len(cases) * 1e3:.1f} ms per trajectory "
        f"(best of {rounds}); per trajectory {per}; digest: Δv sum {dv:.6f} m/s, c1 sum {c1}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--catalog", required=True)
    ap.add_argument("--targets", type=int, default=25)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument(
        "--against", help="another checkout's src directory, run in turn with this one (paired)"
    )
    ap.add_argument("--pairs", type=int, default=3)
    args = ap.parse_args()
    if not args.against:
        measure(args.catalog, args.targets, args.rounds)
        return
    other = Path(args.against).resolve()
    if not (other / "tradespace" / "__init__.py").is_file():
        ap.error(
            f"--against: {other} holds no tradespace package (give a checkout's src directory)"
        )
    env = dict(os.environ)
    sides = {
        "this": env,
        "other": {
            **env,
            "PYTHONPATH": os.pathsep.join(filter(None, [str(other), env.get("PYTHONPATH")])),
        },
    }
    cmd = [
        sys.executable,
        __file__,
        "--catalog",
        args.catalog,
        "--targets",
        str(args.targets),
        "--rounds",
        str(args.rounds),
    ]
    for i in range(args.pairs):
        times = {}
        for name, side_env in sides.items():
            line = subprocess.run(
                cmd, env=side_env, check=True, capture_output=True, text=True
            ).stdout.strip()
            times[name] = float(re.search(r": ([0-9.]+) s,", line).group(1))
            print(f"pair {i + 1} {name:5s} {line}", flush=True)
        print(f"pair {i + 1}: this / other = {times['this'] / times['other']:.2f}", flush=True)


if __name__ == "__main__":
    main()
