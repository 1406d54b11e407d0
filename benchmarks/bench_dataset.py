"""Dataset-generation throughput per scenario on this machine, and where the time goes.

Run:  python benchmarks/bench_dataset.py [--count 400] [--workers 2] [--profile-count 100]

1. Throughput: ``tradespace.dataset.generate`` of ``count`` instances into a temporary directory
   with ``workers`` processes (process start-up included), in instances per second, and the
   projected wall time to 80,000 instances.
2. Profile: a serial pass over ``profile-count`` instances timing each stage of one instance
   (sampling + discretization, safety-model build, CVX, SCvx* split into its own setup / conic
   solves / safety evaluations / other, final safety evaluation and record).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time

from tradespace import dataset, scenarios
from tradespace.optimize import solve_cvx, solve_scp
from tradespace.optimize.model import Model


def profile(scenario: str, count: int, seed: int) -> dict[str, float]:
    acc = {
        k: 0.0
        for k in (
            "sample+discretize",
            "safety build",
            "cvx",
            "scp setup",
            "scp conic solves",
            "scp safety evaluation",
            "scp other",
            "record",
        )
    }
    t_all = time.perf_counter()
    for index in range(count):
        t0 = time.perf_counter()
        p = scenarios.sample(scenario, seed=seed, index=index)
        lin = p.dynamics()
        t1 = time.perf_counter()
        model = Model.build(p, "linear", lin)
        safety = model.safety
        t2 = time.perf_counter()
        cvx = solve_cvx(p, lin)
        t3 = time.perf_counter()
        scp = solve_scp(model, initial=cvx)
        t4 = time.perf_counter()
        safety.evaluate(cvx.states, cvx.controls)
        safety.evaluate(scp.states, scp.controls)
        p.to_json()
        t5 = time.perf_counter()
        acc["sample+discretize"] += t1 - t0
        acc["safety build"] += t2 - t1
        acc["cvx"] += t3 - t2
        acc["scp setup"] += scp.runtime_split.get("setup", 0.0)
        acc["scp conic solves"] += scp.runtime_split.get("solver", 0.0)
        acc["scp safety evaluation"] += scp.runtime_split.get("model", 0.0)
        acc["scp other"] += (t4 - t3) - sum(
            scp.runtime_split.get(k, 0.0) for k in ("setup", "solver", "model")
        )
        acc["record"] += t5 - t4
    total = time.perf_counter() - t_all
    return {
        "per_instance_ms": {k: 1e3 * v / count for k, v in acc.items()},
        "serial_instances_per_s": count / total,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", nargs="+", default=list(scenarios.SCENARIOS))
    ap.add_argument("--count", type=int, default=400)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--profile-count", type=int, default=100)
    ap.add_argument("--seed", type=int, default=2000)
    args = ap.parse_args()
    results = []
    for scenario in args.scenario:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            rep = dataset.generate(
                scenario, args.count, tmp, seed=args.seed, workers=args.workers, progress=False
            )
            wall = time.perf_counter() - t0
        rate = args.count / wall
        res = {
            "scenario": scenario,
            "count": args.count,
            "workers": args.workers,
            "wall_s": wall,
            "instances_per_s": rate,
            "kept_fraction": rep.kept / args.count,
            "failed": rep.failed,
            "projected_hours_to_80000": 80000 / rate / 3600,
            **profile(scenario, args.profile_count, args.seed + 1),
        }
        results.append(res)
        print(json.dumps(res, indent=1), flush=True)


if __name__ == "__main__":
    main()
