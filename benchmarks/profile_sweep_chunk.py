"""Where one catalog-sweep chunk spends its time: `cProfile` of `sweep.run_chunk` on one chunk of
targets (the default spec: the paper's start state as element offsets and six flight times, no refinement), one torch
thread, as a sweep worker runs it. The source of the whole-catalog budget in docs/mission.md.

Run:  python benchmarks/profile_sweep_chunk.py --catalog ../shared/data/catalog/odap_3le_2022.txt [--targets 25]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time

import torch

from tradespace import scenarios
from tradespace.mission import pareto
from tradespace.mission.catalog import filter_entries, read_catalog
from tradespace.mission.sweep import CHUNK_TARGETS, SweepSpec, SweepTask, run_chunk
from tradespace.model.checkpoint import load, shipped


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--catalog", required=True)
    ap.add_argument("--targets", type=int, default=CHUNK_TARGETS)
    ap.add_argument("--rows", type=int, default=30, help="profile lines to print")
    args = ap.parse_args()
    torch.set_num_threads(1)
    model = str(shipped("elliptic"))
    ckpt = load(model)
    a, e = ckpt.trained_range.a_km, ckpt.trained_range.e
    entries = filter_entries(
        read_catalog(args.catalog).entries, a_range_m=(a[0] * 1e3, a[1] * 1e3), e_range=e
    )
    rep = pareto.representative()
    spec = SweepSpec(
        scenarios.REPRESENTATIVE.start(), rep.xf_rtn, rep.tof_min_s, rep.tof_max_s, rep.count
    )
    # warm-up: imports, compiled loops, and torch's network (built on first use in a process, ≈ 4 s;
    # a batch of 36 ≥ ONNX_MAX_BATCH takes the eager network, as the profiled chunk does)
    run_chunk(SweepTask(entries[:6], spec, model))
    chunk = entries[100 : 100 + args.targets]
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    run_chunk(SweepTask(chunk, spec, model))
    prof.disable()
    wall = time.perf_counter() - t0
    print(
        f"{len(entries)} targets in the trained range; one chunk of {len(chunk)} targets × {rep.count} flight times: "
        f"{wall:.2f} s, {wall / len(chunk) * 1e3:.0f} ms per target (one core); the whole range on two cores at "
        f"this rate: {len(entries) * wall / len(chunk) / 2 / 60:.1f} min"
    )
    pstats.Stats(prof).sort_stats("cumulative").print_stats(args.rows)


if __name__ == "__main__":
    main()
