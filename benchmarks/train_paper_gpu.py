"""The paper-size ART (the ``paper`` preset, 10.7 M parameters) trained on one GPU within the
15 minutes of device time a session may be lent (issue 13). Three steps on two machines:

  # 1. here: the dataset packed to fit what travels to the GPU machine (64 MiB with the repo)
  python benchmarks/train_paper_gpu.py pack --data data/ell-mj2-grid-s1 --out data/gpu-pack.tar.xz

  # 2. on the GPU machine, one call of the device tool (carry ["data/gpu-pack.tar.xz"], timeout_s 600):
  PYTHONUNBUFFERED=1 PYTHONPATH=src python3 benchmarks/train_paper_gpu.py train \\
      --pack data/gpu-pack.tar.xz --out $OUT

  # 3. here: the weights put back together (they come back in parts), checked, then scored
  python benchmarks/train_paper_gpu.py unpack --files FILES_AT --out runs/paper-gpu
  tradespace evaluate --experiment elliptic --count 300 --seed 4242 --model runs/paper-gpu \\
      --monte-carlo 0 --nonlinear 0

Choices, where the paper's settings cannot fit 15 minutes (docs/model.md, "The paper-size model"):
- The network is the paper's (6 layers, 6 heads, 384 wide, dropout 0.1); the optimizer is not.
  The paper's AdamW at lr 3e-5 with micro-batches of 4 and 8 accumulations is made for 100,000+
  steps; here batches of 128 at a peak lr of 3e-4 (300 warm-up steps, then linear decay to a tenth),
  weights and optimizer in fp32, the passes in bf16 autocast (``train.mixed_precision``).
- The number of steps is what the time budget allows, measured by a short calibration run on the
  same GPU, capped at ``--max-epochs`` passes over the training sequences (the data, not the GPU,
  limits a 10.7 M model on 10,000 instances). It is written to ``run.json``: ``--steps N`` reruns
  the same training without calibrating, and the same seed then gives the same weights up to
  the GPU's nondeterminism.
- The weights kept are those of the lowest validation loss (the whole validation split, every
  250 steps): the closed-loop criterion needs the solver, which the GPU machine does not have, and
  the GPU minutes are better spent training. The closed-loop score is computed here afterwards,
  by ``tradespace evaluate``, and decides whether the model is shipped.
- The weights (43 MB) come back in parts of 15 MiB (the device tool returns files of 16 MiB at
  most); ``unpack`` joins them and checks the SHA-256 that config.json records.

Everything here also runs on the CPU (``--device cpu``; the paper network takes minutes per step
there), and ``--preset cpu`` trains the small network instead: tests/test_gpu_script.py runs the
three steps that way.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

from tradespace.cli import non_negative_int, positive
from tradespace.errors import TradespaceError

CARRY_LIMIT = 64 * 2**20  # bytes: what travels to the GPU machine, the repo's tree included
MARGIN = 2 * 2**20  # bytes left free under the limit
PART_BYTES = 15 * 2**20  # returned files are at most 16 MiB each
PACK_ROOT = "pack"  # the folder inside the archive: a dataset directory once extracted
BATCH = 128  # sequences per optimizer step of the GPU run


def gpu_train_config(max_steps: int, seed: int, keep_best_val: bool = True):
    """The optimizer settings of the GPU run (the module docstring says why they are not the paper's);
    ``keep_best_val``: score the validation loss every 250 steps and keep the best weights."""
    from tradespace.model.train import TrainConfig

    return TrainConfig(
        lr=3e-4,
        batch_size=BATCH,
        grad_accum=1,
        warmup_steps=min(300, max(1, max_steps // 10)),
        max_steps=max_steps,
        eval_every=250,
        eval_sequences=1024,
        checkpoint_every=10**9,
        seed=seed,
        decay_from=0,
        final_lr_fraction=0.1,
        select_every=250 if keep_best_val else None,
    )


def tree_bytes(repo: Path) -> int:
    """Bytes of the repo that the device tool sends: tracked files and untracked ones git does not ignore."""
    out = subprocess.run(
        ["git", "-C", str(repo), "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        check=True,
        capture_output=True,
    ).stdout
    return sum(
        (repo / p).stat().st_size for p in out.decode().split("\0") if p and (repo / p).is_file()
    )


def subset(src: Path, dst: Path, n_shards: int | None = None) -> int:
    """A dataset directory ``dst`` holding the first ``n_shards`` shards of ``src`` (by instance
    index; all when None), hard-linked where possible; returns the number of shards."""
    manifest = json.loads((src / "manifest.json").read_text())
    names = sorted(manifest["shards"], key=lambda k: manifest["shards"][k]["start"])[:n_shards]
    dst.mkdir(parents=True, exist_ok=True)
    for name in names:
        try:
            os.link(src / name, dst / name)
        except OSError:
            shutil.copy2(src / name, dst / name)
    (dst / "manifest.json").write_text(
        json.dumps({**manifest, "shards": {k: manifest["shards"][k] for k in names}}, indent=1)
    )
    return len(names)


def cmd_pack(args) -> int:
    """The dataset's shards as an xz tarball under the carry limit: all of them if they fit, else
    the first ones (by instance index) that do."""
    src, out = Path(args.data), Path(args.out)
    if not (src / "manifest.json").is_file():
        raise SystemExit(f"{src}: not a dataset directory (no manifest.json)")
    repo = Path(__file__).resolve().parents[1]
    limit = (
        CARRY_LIMIT - MARGIN - tree_bytes(repo)
        if args.max_mib is None
        else int(args.max_mib * 2**20)
    )
    n = len(json.loads((src / "manifest.json").read_text())["shards"])
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(4):
            d = Path(tmp) / f"{PACK_ROOT}-{n}"
            n = subset(src, d, n)
            part = out.with_name(out.name + ".part")
            t0 = time.perf_counter()
            with tarfile.open(part, "w:xz", preset=6) as tar:
                tar.add(d, arcname=PACK_ROOT)
            size = part.stat().st_size
            print(
                f"{n} shards: {size / 2**20:.1f} MiB (limit {limit / 2**20:.1f} MiB), {time.perf_counter() - t0:.0f} s"
            )
            if size <= limit:
                part.replace(out)
                kept = sum(
                    s["kept"]
                    for s in json.loads((d / "manifest.json").read_text())["shards"].values()
                )
                print(f"{out}: {n} shards, {kept} instances; carry it to the GPU machine")
                return 0
            n = max(1, int(n * limit / size * 0.98))
        part.unlink(missing_ok=True)
    raise SystemExit("the pack does not fit under the carry limit; pass fewer shards (--max-mib)")


def _train_once(
    data: Path,
    out: Path,
    preset_name: str,
    device: str,
    steps: int,
    seed: int,
    progress: bool,
    val=None,
):
    """One training run of ``preset_name``'s network; with ``val`` (the validation tokens that
    ``train.prepare`` builds for ``data``), keep the weights of the lowest loss on them."""
    from tradespace.model.train import evaluate, train

    selector = None
    if val is not None:

        def selector(ckpt) -> dict[str, float]:
            loss = evaluate(ckpt.net, val, device)
            return {"score": loss, "val_loss": loss}

    tcfg = gpu_train_config(steps, seed, keep_best_val=val is not None)
    return train(
        data,
        out,
        preset_name=preset_name,
        device=device,
        seed=seed,
        progress=progress,
        train_config=tcfg,
        select_every=tcfg.select_every,
        selector=selector,
    )


def cmd_train(args) -> int:
    """Calibrate, train, and leave the kept weights in parts under ``--out`` with run.json."""
    import torch

    from tradespace.model import checkpoint
    from tradespace.model.network import preset
    from tradespace.model.train import prepare

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.device == "cuda" and not torch.cuda.is_available():
        raise SystemExit("--device cuda: torch sees no CUDA device")
    info = {
        "torch": torch.__version__,
        "python": platform.python_version(),
        "device": args.device,
        "device_name": torch.cuda.get_device_name(0)
        if args.device == "cuda"
        else platform.processor(),
    }
    print(json.dumps(info))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t0 = time.perf_counter()
        try:
            with tarfile.open(args.pack, "r:xz") as tar:
                if f"{PACK_ROOT}/manifest.json" not in tar.getnames():
                    raise tarfile.TarError(f"no {PACK_ROOT}/manifest.json in it")
                tar.extractall(tmp, filter="data")
        except (OSError, tarfile.TarError) as exc:
            raise SystemExit(f"{args.pack}: not a pack written by the pack step ({exc})") from None
        data = tmp / PACK_ROOT
        print(f"extracted {args.pack} in {time.perf_counter() - t0:.1f} s")
        t0 = time.perf_counter()
        prep = prepare(
            data, preset(args.preset)
        )  # the split and normalization train() builds again
        n_seq = len(prep.train)
        print(
            f"{prep.n_train_instances} training instances ({n_seq} sequences), {prep.n_val_instances} "
            f"validation; tokenized in {time.perf_counter() - t0:.1f} s"
        )
        epoch_steps = n_seq / min(BATCH, n_seq)  # train() caps the batch too
        steps = args.steps
        if steps is None:
            cal = tmp / "calibration"
            subset(data, cal / "data", 2)
            r = _train_once(
                cal / "data",
                cal / "run",
                args.preset,
                args.device,
                args.calibration_steps,
                args.seed,
                False,
            )
            step_s = r.wall_s / r.steps
            steps = max(1, min(int(args.budget_s / step_s), int(args.max_epochs * epoch_steps)))
            info.update(calibration_step_s=step_s)
            print(
                f"calibration: {step_s * 1e3:.1f} ms per step; training {steps} steps "
                f"({steps / epoch_steps:.1f} epochs of {n_seq} sequences)"
            )
        res = _train_once(
            data, tmp / "run", args.preset, args.device, steps, args.seed, not args.quiet, prep.val
        )
        info.update(
            steps=res.steps,
            epochs=res.steps / epoch_steps,
            train_sequences=n_seq,
            wall_s=res.wall_s,
            budget_s=args.budget_s,
            max_epochs=args.max_epochs,
            seed=args.seed,
            kept=res.selection,
            final_val_loss=res.val_loss,
            train=asdict(gpu_train_config(steps, args.seed)),
        )
        run = tmp / "run"
        blob = (run / checkpoint.WEIGHTS).read_bytes()
        for i in range(0, len(blob), PART_BYTES):
            (out / f"{checkpoint.WEIGHTS}.part{i // PART_BYTES}").write_bytes(
                blob[i : i + PART_BYTES]
            )
        for name in (checkpoint.CONFIG, "history.json", "loss.png"):
            shutil.copy2(run / name, out / name)
        (out / "run.json").write_text(json.dumps(info, indent=1))
    print(
        f"{res.steps} steps in {res.wall_s:.0f} s; kept step {res.selection['step']} "
        f"(validation loss {res.selection['val_loss']:.4f}); files in {out}"
    )
    return 0


def cmd_unpack(args) -> int:
    """Join the weight parts, copy the rest, and load the checkpoint (which checks its SHA-256)."""
    from tradespace.model import checkpoint

    src, out = Path(args.files), Path(args.out)
    parts = sorted(
        src.glob(f"{checkpoint.WEIGHTS}.part*"), key=lambda p: int(p.name.rsplit("part", 1)[1])
    )
    if not parts or not (src / checkpoint.CONFIG).is_file():
        raise SystemExit(
            f"{src}: no weight parts or no {checkpoint.CONFIG} (the files of the train step)"
        )
    if (out / checkpoint.CONFIG).exists():
        raise SystemExit(f"{out}: already holds a checkpoint")
    blob = b"".join(p.read_bytes() for p in parts)
    recorded = json.loads((src / checkpoint.CONFIG).read_text()).get(checkpoint.CHECKSUM)
    if hashlib.sha256(blob).hexdigest() != recorded:  # checked before anything is written
        raise SystemExit(
            f"{src}: the {len(parts)} weight parts do not join into the weights config.json records "
            "(a part is missing, truncated or damaged); nothing written"
        )
    out.mkdir(parents=True, exist_ok=True)
    (out / checkpoint.WEIGHTS).write_bytes(blob)
    for name in (checkpoint.CONFIG, "history.json", "loss.png", "run.json"):
        if (src / name).is_file():
            shutil.copyfile(src / name, out / name)
    ck = checkpoint.load(out)
    print(
        f"{out}: {ck.net.n_params() / 1e6:.2f} M parameters, {ck.meta.get('steps')} steps, "
        f"weights {ck.weights_sha256[:12]}… verified"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("pack", help="here: the dataset as a tarball that fits the carry limit")
    p.add_argument("--data", required=True)
    p.add_argument(
        "--out", required=True, help="the tarball (under data/: git-ignored, so carry can name it)"
    )
    p.add_argument(
        "--max-mib",
        type=positive(float, "--max-mib"),
        default=None,
        help="size limit (default: what the repo leaves free)",
    )
    p.set_defaults(func=cmd_pack)
    t = sub.add_parser("train", help="on the GPU machine: calibrate and train")
    t.add_argument("--pack", required=True)
    t.add_argument("--out", required=True, help="where the files to bring back go ($OUT)")
    t.add_argument("--device", choices=["cuda", "cpu"], default="cuda")
    t.add_argument(
        "--preset",
        choices=["paper", "cpu"],
        default="paper",
        help="the network (cpu: the small one, for a quick check of the whole path on a CPU)",
    )
    t.add_argument(
        "--budget-s",
        type=positive(float, "--budget-s"),
        default=420.0,
        help="training time, s (default 420)",
    )
    t.add_argument(
        "--max-epochs",
        type=positive(float, "--max-epochs"),
        default=40.0,
        help="cap on passes over the training sequences",
    )
    t.add_argument(
        "--steps",
        type=positive(int, "--steps"),
        default=None,
        help="train exactly this many steps (no calibration)",
    )
    t.add_argument("--calibration-steps", type=positive(int, "--calibration-steps"), default=150)
    t.add_argument("--seed", type=non_negative_int("--seed"), default=0)
    t.add_argument("--quiet", action="store_true")
    t.set_defaults(func=cmd_train)
    u = sub.add_parser("unpack", help="here: join the returned parts into a checkpoint directory")
    u.add_argument(
        "--files", required=True, help="the folder the device tool put the returned files in"
    )
    u.add_argument("--out", required=True)
    u.set_defaults(func=cmd_unpack)
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except TradespaceError as exc:  # a bad dataset or checkpoint: one line, as the CLI says it
        raise SystemExit(f"error: {exc}") from None


if __name__ == "__main__":
    sys.exit(main())
