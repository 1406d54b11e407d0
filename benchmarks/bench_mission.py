"""Issue-6 performance targets: batched ART against CVX, sequential ART against SCP (in-process timings).

Run:  python benchmarks/bench_mission.py [--count 256] [--seed 1000] [--sequential 20]

* Batched: B elliptic instances (seed 1000, disjoint from training), their discretizations built
  beforehand (shared by both methods). In each of ``--rounds`` rounds CVX solves the B instances one
  after another, then ART rolls them out in one batch (B = 64 and 256), fp32 and bf16; the ratio is
  the median of the per-round ratios, so a drift of the machine's speed cancels;
  the rollout's own time, terminal closing included, CVX that gives its initial RTG excluded
  (that cost is the CVX line). torch uses 2 threads, Clarabel 1: the line "ART, 1 thread" is the
  equal-core comparison.
* Sequential: for ``--sequential`` instances, ART at B = 1 against CVX-initialized SCvx* on the
  same instance (median of the per-instance ratios).
* bf16 fidelity: relative Δv difference of the bf16 rollout against fp32 over the B instances.
* Catalog: time to read ``--catalog`` (default: the shared test catalog, skipped when absent).

End-to-end timings of the commands (start-up and model load included) are taken from outside with
farm-bench; the exact commands are in docs/mission.md.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from tradespace import scenarios
from tradespace.model.checkpoint import shipped
from tradespace.mission.catalog import read_catalog
from tradespace.model.checkpoint import load
from tradespace.model.rollout import rollout
from tradespace.optimize import solve_cvx, solve_scp


def best_of(fn, repeats: int = 3) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=256)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--sequential", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--catalog", default=str(Path(__file__).resolve().parents[2] / "shared" / "data" / "catalog"
                                             / "odap_3le_2022.txt"))
    args = ap.parse_args()
    ckpt = load(shipped("elliptic"))
    problems = [scenarios.sample("elliptic", args.seed, i) for i in range(args.count)]
    lins = [p.dynamics() for p in problems]
    cvx = [solve_cvx(p, lin) for p, lin in zip(problems, lins)]
    rtg = np.array([s.cost for s in cvx])
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads; elliptic seed {args.seed}, "
          f"N = {sorted({p.n_steps for p in problems})}; {args.rounds} paired rounds (CVX, then ART, on the "
          f"same B instances), median of the per-round ratios")
    print(f"{'B':>5} {'precision':>9} {'threads':>7} {'CVX ms/traj':>11} {'ART ms/traj':>11} {'ART/CVX':>8}")
    for b in (64, 256):
        if b > len(problems):
            continue
        for precision, threads in (("fp32", 2), ("bf16", 2), ("fp32", 1), ("bf16", 1)):
            torch.set_num_threads(threads)
            rollout(ckpt, problems[:b], rtg[:b], lins[:b], precision=precision)  # warm-up
            t_cvx, t_art = [], []
            for _ in range(args.rounds):
                t0 = time.perf_counter()
                for p, lin in zip(problems[:b], lins[:b]):
                    solve_cvx(p, lin)
                t_cvx.append((time.perf_counter() - t0) / b)
                t0 = time.perf_counter()
                rollout(ckpt, problems[:b], rtg[:b], lins[:b], precision=precision)
                t_art.append((time.perf_counter() - t0) / b)
            ratio = np.median(np.array(t_art) / np.array(t_cvx))
            print(f"{b:5d} {precision:>9} {threads:7d} {np.median(t_cvx) * 1e3:11.2f} {np.median(t_art) * 1e3:11.2f} "
                  f"{ratio:8.2f}")
    torch.set_num_threads(2)
    ratios, art_t, scp_t = [], [], []
    for j in range(min(args.sequential, len(problems))):
        p, lin = problems[j], lins[j]
        t_art = best_of(lambda: rollout(ckpt, [p], rtg[j:j + 1], [lin]), repeats=2)
        t0 = time.perf_counter()
        solve_scp(p, initial=cvx[j], lin=lin)
        t_scp = time.perf_counter() - t0
        art_t.append(t_art)
        scp_t.append(t_scp)
        ratios.append(t_scp / t_art)
    print(f"sequential (B = 1) over {len(ratios)} instances: ART median {np.median(art_t) * 1e3:.1f} ms, "
          f"SCP median {np.median(scp_t) * 1e3:.1f} ms; SCP/ART per instance: median {np.median(ratios):.2f}×, "
          f"p10 {np.percentile(ratios, 10):.2f}×, p90 {np.percentile(ratios, 90):.2f}×")
    fp32 = rollout(ckpt, problems, rtg, lins).dv
    bf16 = rollout(ckpt, problems, rtg, lins, precision="bf16").dv
    rel = np.abs(bf16 / fp32 - 1)
    print(f"bf16 against fp32 over {len(problems)} rollouts: |Δv difference| median {np.median(rel) * 100:.2f} %, "
          f"max {rel.max() * 100:.2f} %")
    if Path(args.catalog).is_file():
        t = best_of(lambda: read_catalog(args.catalog), repeats=2)
        cat = read_catalog(args.catalog)
        print(f"catalog {Path(args.catalog).name}: {len(cat.entries)} entries, {len(cat.errors)} skipped, read in {t:.2f} s")


if __name__ == "__main__":
    main()
