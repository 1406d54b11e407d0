"""ART inference against the solvers it replaces: one rollout against SCvx*, a batch against CVX.

Run:  python benchmarks/bench_mission.py [--count 256] [--seed 1000] [--sequential 10] [--rounds 3]
      python benchmarks/bench_mission.py --device cuda          (B = 1, 64, 256, 1024 on the GPU)

Elliptic instances (seed 1000, disjoint from training), their discretizations built beforehand
and shared by every method; CVX's optimum is each rollout's RTG₀ (its cost is the CVX line, not
the rollout's). In-process timings; torch and ONNX Runtime as configured on each line, Clarabel one
thread.

* Sequential (B = 1): for ``--sequential`` instances, the rollout (eager torch and the "auto"
  backend, best of 2 after a warm-up) against CVX-initialized SCvx* on the same instance, with the
  product's default model (mean-j2) and the paper's linear one; the ratio is the median of the
  per-instance ratios (p10 beside it).
* Batched (B = 64, 256): ``--rounds`` paired rounds on the same B instances, CVX solving them one
  after another and ART rolling them out in one batch, per backend; the ratio is the median of the
  per-round ratios, so a drift of the machine's speed cancels.
* Every ART line gives the model's FLOPs per trajectory and the FLOP/s the network achieved (its
  own time, without the loop around it), so the distance to the machine's matrix speed shows,
  and the rollout's time split (network, loop, terminal closing).

The first call of the auto backend on a fresh checkout exports the decoding step (a few seconds,
cached next to the checkpoint); the warm-up pays it, and the line "export" reports it.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from tradespace import scenarios
from tradespace.model import compiled
from tradespace.model.checkpoint import load, shipped
from tradespace.model.network import ARTConfig
from tradespace.model.rollout import rollout
from tradespace.optimize import solve_cvx, solve_scp
from tradespace.optimize.model import Model


def rollout_flops(cfg: ARTConfig, n_steps: int) -> float:
    """Model FLOPs (multiply-adds × 2) of one trajectory's decoding over ``n_steps`` steps: every
    layer's linear maps for every new token (the last layer's attention output, projection and MLP
    for the one token the head reads), attention over the tokens so far, embeddings and the head."""
    C, T, L = cfg.n_embd, cfg.tokens_per_step, cfg.n_layer
    embed = 2 * C * (2 * cfg.state_dim + cfg.rtg_dim + cfg.ctg_dim + cfg.obs_dim + cfg.control_dim)
    total, past = 0.0, 0
    for k in range(n_steps):
        t = T - 1 if k == 0 else T
        per_layer = t * 24 * C * C + t * (4 * C * (past + (t + 1) / 2))  # linear maps + attention
        last = t * 6 * C * C + 18 * C * C + 4 * C * (past + t)  # qkv for all, the rest for one
        total += embed + (L - 1) * per_layer + last + 2 * C * cfg.control_dim
        past += t
    return total


def timed_rollout(ckpt, problems, rtg, lins, backend, precision="fp32", device="cpu"):
    t0 = time.perf_counter()
    r = rollout(ckpt, problems, rtg, lins, backend=backend, precision=precision, device=device)
    if device == "cuda":
        torch.cuda.synchronize()
    return time.perf_counter() - t0, r


def describe(r, flops: float) -> str:
    t = r.timing
    share = {k: t[k] / r.runtime_s for k in ("network", "loop", "closing")}
    return (
        f"{flops / t['network'] / 1e9:6.1f} GFLOP/s in the network; time: network {share['network']:.0%}, "
        f"loop {share['loop']:.0%}, closing {share['closing']:.0%}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=256)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--sequential", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    args = ap.parse_args()
    ckpt = load(shipped("elliptic"), device=args.device)
    cfg = ckpt.config
    count = max(args.count, 1024) if args.device == "cuda" else args.count
    problems = [scenarios.sample("elliptic", args.seed, i) for i in range(count)]
    lins = [p.dynamics() for p in problems]
    cvx = [solve_cvx(p, lin) for p, lin in zip(problems, lins)]
    rtg = np.array([s.cost for s in cvx])
    flops = np.array([rollout_flops(cfg, p.n_steps) for p in problems])
    print(
        f"torch {torch.__version__}, device {args.device}"
        + (f" ({torch.cuda.get_device_name()})" if args.device == "cuda" else "")
        + f"; elliptic seed {args.seed}, N = {min(p.n_steps for p in problems)}..{max(p.n_steps for p in problems)}; "
        f"model {ckpt.net.n_params() / 1e6:.2f} M parameters, {flops.mean() / 1e6:.0f} MFLOP per trajectory "
        f"({flops.mean() / np.mean([p.n_steps for p in problems]) / 1e6:.2f} MFLOP per step)"
    )
    if args.device == "cuda":
        return gpu(ckpt, problems, rtg, lins, flops)

    t0 = time.perf_counter()
    built = compiled.prepare(ckpt, ckpt.weights_sha256)
    print(
        f"export of the decoding step: {'done in %.1f s' % (time.perf_counter() - t0) if built.exported else 'cached'}"
        f" ({built.paths['next'].parent})"
    )

    torch.set_num_threads(2)
    print(
        "\nB = 1: one rollout against CVX-initialized SCvx* on the same instance (2 torch threads)"
    )
    rows = {"eager": [], "auto": [], "scp mean-j2": [], "scp linear": []}
    last = {}
    for j in range(min(args.sequential, len(problems))):
        p, lin = problems[j], lins[j]
        for backend in ("eager", "auto"):
            timed_rollout(ckpt, [p], rtg[j : j + 1], [lin], backend)  # warm-up
            t, last[backend] = min(
                (timed_rollout(ckpt, [p], rtg[j : j + 1], [lin], backend) for _ in range(2)),
                key=lambda x: x[0],
            )
            rows[backend].append(t)
        for fidelity in ("mean-j2", "linear"):
            t0 = time.perf_counter()
            solve_scp(Model.build(p, fidelity, lin), initial=cvx[j])
            rows[f"scp {fidelity}"].append(time.perf_counter() - t0)
    art = {k: np.array(v) for k, v in rows.items()}
    for backend in ("eager", "auto"):
        print(
            f"  ART {backend:5s} ({last[backend].backend}): median {np.median(art[backend]) * 1e3:7.1f} ms; "
            + describe(last[backend], flops[min(args.sequential, len(problems)) - 1])
        )
    for fidelity in ("mean-j2", "linear"):
        scp = art[f"scp {fidelity}"]
        for backend in ("eager", "auto"):
            ratio = scp / art[backend]
            print(
                f"  SCP ({fidelity:7s}) median {np.median(scp) * 1e3:7.1f} ms / ART {backend:5s}: "
                f"median {np.median(ratio):5.1f}x, p10 {np.percentile(ratio, 10):5.1f}x"
            )

    print(f"\nbatched: ART per trajectory against CVX per trajectory, {args.rounds} paired rounds")
    print(
        f"{'B':>5} {'backend':>7} {'precision':>9} {'threads':>7} {'CVX ms/traj':>11} {'ART ms/traj':>11} "
        f"{'ART/CVX':>8}  achieved"
    )
    for b in (64, 256):
        if b > len(problems):
            continue
        for backend, precision, threads in (
            ("eager", "fp32", 2),
            ("onnx", "fp32", 1),
            ("eager", "fp32", 1),
            ("eager", "bf16", 2),
        ):
            torch.set_num_threads(threads)
            timed_rollout(ckpt, problems[:b], rtg[:b], lins[:b], backend, precision)  # warm-up
            t_cvx, t_art = [], []
            for _ in range(args.rounds):
                t0 = time.perf_counter()
                for p, lin in zip(problems[:b], lins[:b]):
                    solve_cvx(p, lin)
                t_cvx.append((time.perf_counter() - t0) / b)
                t, r = timed_rollout(ckpt, problems[:b], rtg[:b], lins[:b], backend, precision)
                t_art.append(t / b)
            ratio = np.median(np.array(t_art) / np.array(t_cvx))
            print(
                f"{b:5d} {backend:>7} {precision:>9} {threads:7d} {np.median(t_cvx) * 1e3:11.2f} "
                f"{np.median(t_art) * 1e3:11.2f} {ratio:8.2f}  " + describe(r, flops[:b].sum())
            )
    torch.set_num_threads(2)
    fp32 = rollout(ckpt, problems, rtg, lins, backend="eager").dv
    fast = rollout(ckpt, problems[:16], rtg[:16], lins[:16], backend="onnx").dv
    bf16 = rollout(ckpt, problems, rtg, lins, precision="bf16").dv
    print(
        f"\nonnx against eager over 16 rollouts: |Δv difference| max {np.abs(fast / fp32[:16] - 1).max():.1e} relative"
    )
    rel = np.abs(bf16 / fp32 - 1)
    print(
        f"bf16 against fp32 over {len(problems)} rollouts: |Δv difference| median {np.median(rel) * 100:.2f} %, "
        f"max {rel.max() * 100:.2f} %"
    )


def gpu(ckpt, problems, rtg, lins, flops) -> None:
    """The GPU lines: eager torch on CUDA at B = 1, 64, 256, 1024 (ONNX Runtime here is CPU-only)."""
    print(f"{'B':>5} {'ms/rollout':>10} {'ms/traj':>8}  achieved")
    for b in (1, 64, 256, 1024):
        timed_rollout(ckpt, problems[:b], rtg[:b], lins[:b], "eager", device="cuda")  # warm-up
        t, r = min(
            (
                timed_rollout(ckpt, problems[:b], rtg[:b], lins[:b], "eager", device="cuda")
                for _ in range(3)
            ),
            key=lambda x: x[0],
        )
        print(f"{b:5d} {t * 1e3:10.1f} {t / b * 1e3:8.3f}  " + describe(r, flops[:b].sum()))


if __name__ == "__main__":
    main()
