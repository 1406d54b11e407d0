"""Training-step and rollout speed of the ART presets on this machine (synthetic inputs).

Run:  python benchmarks/bench_model.py [--presets cpu paper] [--steps 10] [--device cpu]

For each preset: parameters, seconds per optimizer step at the preset's batch size (N = 50 steps,
attention over 250–300 tokens; the mean of ``steps`` steps after one warm-up), sequences per
second, and the time of one batched KV-cached rollout of 50 steps at B = 1, 64 and 256.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from tradespace.model.network import ART, preset
from tradespace.model.train import TRAIN_PRESETS


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", nargs="+", default=["cpu", "paper"])
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--obs", action="store_true", help="elliptic token layout (with o_k)")
    args = ap.parse_args()
    dev = args.device
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, device {dev}")
    for name in args.presets:
        cfg = preset(name, 10 if args.obs else 0)
        tc = TRAIN_PRESETS[name]
        model = ART(cfg).to(dev)
        opt = torch.optim.AdamW(model.parameters(), lr=tc.lr)
        B, N = tc.batch_size, cfg.context
        x = lambda d: torch.randn(B, N, d, device=dev)  # noqa: E731
        inp = (x(6), x(6), x(2), x(1), x(10) if cfg.obs_dim else None, x(3))
        times = []
        for i in range(args.steps + 1):
            t0 = time.perf_counter()
            u, s = model(*inp)
            ((u**2).mean() + (s**2).mean()).backward()
            opt.step()
            opt.zero_grad()
            if dev == "cuda":
                torch.cuda.synchronize()
            if i:
                times.append(time.perf_counter() - t0)
        step = float(np.mean(times))
        model.eval()
        roll = {}
        for b in (1, 64, 256):
            cache = model.new_cache(b)
            z = lambda d: torch.zeros(b, d, device=dev)  # noqa: E731
            t0 = time.perf_counter()
            u = None
            for k in range(N):
                u = model.decode(
                    cache, k, z(6), z(6), z(2), z(1), z(10) if cfg.obs_dim else None, u
                )
            if dev == "cuda":
                torch.cuda.synchronize()
            roll[b] = time.perf_counter() - t0
        print(
            f"{name:5s} {model.n_params() / 1e6:6.2f} M params | train: {step:.3f} s/step at batch {B} "
            f"(×{tc.grad_accum} accumulation) = {B / step:.0f} sequences/s | rollout of {N} steps: "
            + ", ".join(
                f"B={b}: {t * 1e3:.0f} ms ({t / b * 1e3:.2f} ms/traj)" for b, t in roll.items()
            )
        )


if __name__ == "__main__":
    main()
