"""Training ART on a dataset directory: seeded, resumable, with validation and loss curves.

Data: both copies of every instance (CVX: c_k > 0 where it violates; SCP: c_k = 0) of the
training split; validation on the validation split; normalization fitted on the training split
only (:mod:`tradespace.model.batches`). Loss (the paper's): mean squared error of the normalized
controls plus that of the normalized next states, each averaged over real (unpadded) steps.

Files in the output directory: ``model.safetensors`` + ``config.json`` (the checkpoint, rewritten
at every checkpoint interval and at the end), ``resume.pt`` (optimizer, step, random states: what
``--resume`` needs), ``history.json`` and ``loss.png`` (train/validation loss against step); see
:mod:`tradespace.model.resume`.

Closed-loop selection (``select_every`` with a ``selector``, e.g.
:func:`tradespace.evaluation.selection.score`): every ``select_every`` steps and at the end the
network is scored by the selector (lower ``score`` is better); the checkpoint files then hold the
best-scoring network so far (config.json's ``selection`` says at which step and with what
metrics), ``resume.pt`` the latest, and ``history.json`` every score.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch

from tradespace import __version__
from tradespace.atomic import output_directory
from tradespace.dataset.store import read_manifest
from tradespace.errors import InputError
from tradespace.model import checkpoint
from tradespace.model.batches import Prepared, epoch_order, prepare, tensors
from tradespace.model.network import ART, ARTConfig, preset
from tradespace.model.resume import RESUME, Progress, restore, save, save_checkpoint
from tradespace.model.tokens import TokenArrays, observation_width


@dataclass(frozen=True)
class TrainConfig:
    lr: float
    batch_size: int
    grad_accum: int
    grad_clip: float = 1.0
    weight_decay: float = 1e-4
    warmup_steps: int = 0
    max_steps: int = 10000
    eval_every: int = 250
    eval_sequences: int = 512
    checkpoint_every: int = 1000
    seed: int = 0
    decay_from: int | None = None  # linear learning-rate decay from this step to max_steps ...
    final_lr_fraction: float = 0.1  # ... down to this fraction of lr (None: constant after warm-up)
    # closed-loop selection interval, steps (None: keep the last network)
    select_every: int | None = None


def learning_rate(cfg: TrainConfig, step: int) -> float:
    """The learning rate at optimizer step ``step`` (0-based): linear warm-up, constant, then the
    optional linear decay to ``final_lr_fraction``·lr at ``max_steps``."""
    lr = cfg.lr * min(1.0, (step + 1) / cfg.warmup_steps) if cfg.warmup_steps else cfg.lr
    if cfg.decay_from is not None and step >= cfg.decay_from and cfg.max_steps > cfg.decay_from:
        frac = (step - cfg.decay_from) / (cfg.max_steps - cfg.decay_from)
        lr *= 1.0 - (1.0 - cfg.final_lr_fraction) * min(frac, 1.0)
    return lr


TRAIN_PRESETS: dict[str, TrainConfig] = {
    # The paper's appendix: AdamW lr 3e-5, batch 4, gradient accumulation 8, clip 1.0, no lr decay.
    "paper": TrainConfig(lr=3e-5, batch_size=4, grad_accum=8, max_steps=100000),
    # Larger batches and learning rate for the small model (docs/model.md).
    "cpu": TrainConfig(lr=5e-4, batch_size=32, grad_accum=1, warmup_steps=200, max_steps=12000),
}


def mixed_precision(device: str):
    """The context the network runs its training and validation passes in: bf16 autocast on CUDA
    (weights, optimizer and the loss stay fp32), plain fp32 on the CPU, where bf16 is slower and
    every shipped model was trained (docs/model.md)."""
    return torch.autocast(
        device_type="cuda", dtype=torch.bfloat16, enabled=str(device).startswith("cuda")
    )


def loss_fn(net: ART, b: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
    """The paper's loss on a batch from :func:`batches.tensors` (normalized units): the control
    error plus the next-state error, squared, summed over components and averaged over real steps."""
    with mixed_precision(b["state"].device.type):
        u_hat, x_hat = net(b["goal"], b["state"], b["rtg"], b["ctg"], b["obs"], b["control"])
    u_hat, x_hat = u_hat.float(), x_hat.float()
    m, nm = b["mask"], b["next_mask"]
    lu = ((u_hat - b["control"]) ** 2).sum(-1)[m].mean()
    lx = ((x_hat - b["next_state"]) ** 2).sum(-1)[nm].mean()
    return lu + lx, {"control": float(lu.detach()), "state": float(lx.detach())}


@torch.no_grad()
def evaluate(
    net: ART, tok: TokenArrays, device, batch_size: int = 128, limit: int | None = None
) -> float:
    """Mean loss over ``tok`` (eval mode), or over ``limit`` sequences evenly spread through it (the
    arrays hold the CVX copies first, then the SCP copies: a prefix would see only CVX ones)."""
    net.eval()
    n = len(tok)
    rows = (
        np.arange(n)
        if limit is None or limit >= n
        else np.unique(np.linspace(0, n - 1, limit).astype(int))
    )
    total, weight = 0.0, 0
    for a in range(0, len(rows), batch_size):
        b = tensors(tok, rows[a : a + batch_size], device)
        loss, _ = loss_fn(net, b)
        w = int(b["mask"].shape[0])
        total += float(loss) * w
        weight += w
    net.train()
    return total / max(weight, 1)


@dataclass
class TrainResult:
    out: Path
    steps: int
    train_loss: float
    val_loss: float
    wall_s: float
    n_params: int
    # the selected network's closed-loop record (step, score, metrics)
    selection: dict | None = None


def _check_request(out: Path, resume: bool, tcfg: TrainConfig, device: str, cfg: ARTConfig) -> None:
    """Refuse a run that would overwrite a checkpoint, resume nothing or another model (a run started
    with another preset or ``zem`` setting), or cannot start (InputError), before any data is read."""
    if (out / checkpoint.CONFIG).exists() and not resume:
        raise InputError(
            f"{out}: already holds a checkpoint; pass --resume to continue it or choose another --out"
        )
    if resume and not (out / RESUME).exists():
        raise InputError(f"{out}: nothing to resume (no {RESUME})")
    if resume:
        try:
            saved = {"zem": False, **json.loads((out / checkpoint.CONFIG).read_text())["model"]}
        except (OSError, ValueError, KeyError, TypeError):
            saved = None  # no readable config.json yet: resume.pt's weights are checked when loaded
        # obs_dim follows the dataset
        asked = {k: v for k, v in cfg.to_dict().items() if k != "obs_dim"}
        differ = [] if saved is None else sorted(k for k, v in asked.items() if saved.get(k) != v)
        if differ:
            was = ", ".join(f"{k} = {saved.get(k)}" for k in differ)
            raise InputError(
                f"{out}: was started with another model ({was}); resume it with the options it was "
                "started with, or train into another --out"
            )
    if tcfg.decay_from is not None and not 0 <= tcfg.decay_from < tcfg.max_steps:
        raise InputError(
            f"--lr-decay-from must be in [0, max steps = {tcfg.max_steps}), got {tcfg.decay_from}"
        )
    if device == "cuda" and not torch.cuda.is_available():
        raise InputError("--device cuda: no CUDA device available")


def _select(net: ART, data: Prepared, selector: Callable, prog: Progress) -> tuple[dict, bool]:
    """Score the network in its current state, in eval mode; (the record, whether it is the best so far)."""
    net.eval()
    metrics = {
        k: float(v)
        for k, v in selector(
            checkpoint.Checkpoint(net, net.cfg, data.norm, data.scenario, {})
        ).items()
    }
    rec = {"step": prog.step, **metrics}
    better = prog.best is None or metrics["score"] < prog.best["score"]
    if better:
        prog.best = rec
    return rec, better


def _optimizer_step(
    net: ART,
    opt: torch.optim.Optimizer,
    tcfg: TrainConfig,
    data: Prepared,
    prog: Progress,
    rng: np.random.Generator,
    lengths: np.ndarray,
    bs: int,
    device: str,
) -> None:
    """One optimizer step over ``grad_accum`` batches; advances ``prog`` (step, epoch position, running loss)."""
    for g in opt.param_groups:
        g["lr"] = learning_rate(tcfg, prog.step)
    opt.zero_grad(set_to_none=True)
    acc = 0.0
    for _ in range(tcfg.grad_accum):
        if prog.pos + bs > len(prog.order):
            prog.order, prog.pos = epoch_order(rng, lengths, bs), 0
        idx = np.sort(prog.order[prog.pos : prog.pos + bs])
        prog.pos += bs
        loss, _ = loss_fn(net, tensors(data.train, idx, device))
        (loss / tcfg.grad_accum).backward()
        acc += float(loss.detach()) / tcfg.grad_accum
    torch.nn.utils.clip_grad_norm_(net.parameters(), tcfg.grad_clip)
    opt.step()
    prog.step += 1
    prog.running = acc if prog.running is None else 0.98 * prog.running + 0.02 * acc


def train(
    data_dir: Path | str,
    out: Path | str,
    preset_name: str = "cpu",
    device: str = "cpu",
    max_steps: int | None = None,
    resume: bool = False,
    seed: int = 0,
    progress: bool = True,
    decay_from: int | None = None,
    model_config: ARTConfig | None = None,
    train_config: TrainConfig | None = None,
    select_every: int | None = None,
    selector: Callable | None = None,
    zem: bool = False,
    init: Path | str | None = None,
    lr: float | None = None,
) -> TrainResult:
    """Train (or resume) an ART model on ``data_dir`` into ``out``; see the module docstring. ``out``
    is created, checked writable and locked for the run (:func:`tradespace.atomic.output_directory`).
    ``selector``: a function Checkpoint → {"score": lower is better, ...} for closed-loop selection
    every ``select_every`` steps. ``zem``: observe the zero-effort miss (a preset's model; a given
    ``model_config`` says it itself). ``init``: fine-tune the checkpoint in that directory (its
    network, weights and normalization; a fresh optimizer and step count; the same ``init`` again
    to resume). ``lr``: the peak learning rate instead of the preset's."""
    if (select_every is None) != (selector is None):
        raise InputError("closed-loop selection needs both a selection interval and a selector")
    if lr is not None and not (np.isfinite(lr) and lr > 0):
        raise InputError(f"the learning rate must be finite and > 0, got {lr}")
    # before ``out`` is created: a bad one leaves nothing
    start = None if init is None else checkpoint.load(init)
    with output_directory(out) as out:
        return _train(
            data_dir,
            out,
            preset_name,
            device,
            max_steps,
            resume,
            seed,
            progress,
            decay_from,
            model_config,
            train_config,
            select_every,
            selector,
            zem,
            start,
            lr,
        )


def _configs(
    preset_name: str,
    max_steps: int | None,
    seed: int,
    decay_from: int | None,
    model_config: ARTConfig | None,
    train_config: TrainConfig | None,
    select_every: int | None,
    selector: Callable | None,
    zem: bool,
    start: checkpoint.Checkpoint | None,
    lr: float | None,
) -> tuple[TrainConfig, ARTConfig]:
    """The run's training config (the preset's or the given one, with the overrides) and its
    model config (a fine-tune's checkpoint's, else the given one or the preset's)."""
    tcfg = train_config or TRAIN_PRESETS[preset_name]
    tcfg = replace(
        tcfg,
        seed=seed,
        max_steps=max_steps if max_steps is not None else tcfg.max_steps,
        decay_from=decay_from if decay_from is not None else tcfg.decay_from,
        select_every=select_every if select_every is not None else tcfg.select_every,
        lr=lr if lr is not None else tcfg.lr,
    )
    if tcfg.select_every is not None and selector is None:
        raise InputError(
            "the training config asks for closed-loop selection but no selector was given"
        )
    if start is None:
        return tcfg, model_config or preset(preset_name, zem=zem)
    if model_config is not None or zem != start.config.zem:
        raise InputError(
            f"--init {start.directory}: the network is the checkpoint's (zem = {start.config.zem}); "
            "do not give another model"
        )
    return tcfg, start.config


def _meta(
    preset_name: str,
    tcfg: TrainConfig,
    data_dir: Path | str,
    data: Prepared,
    start: checkpoint.Checkpoint | None,
) -> dict:
    """The training record config.json keeps: preset, training config, dataset, version, the
    checkpoint a fine-tune started from, and the seeds of every dataset behind the weights."""
    meta = {
        "preset": preset_name,
        "train": asdict(tcfg),
        "data": {
            "dir": str(data_dir),
            "seed": int(read_manifest(Path(data_dir))["seed"]),
            "manifest_hash": data.data_hash,
            "train_instances": data.n_train_instances,
            "val_instances": data.n_val_instances,
            "train_sequences": len(data.train),
        },
        "tradespace_version": __version__,
    }
    if start is not None:  # what it was fine-tuned from
        meta["init"] = {
            "dir": str(start.directory),
            "weights_sha256": start.weights_sha256,
            "steps": start.meta.get("steps"),
            "data": start.meta.get("data"),
        }
    # every dataset behind the weights, so that an evaluation can refuse test scenarios of any of them
    meta["training_seeds"] = sorted(
        {meta["data"]["seed"], *(start.training_seeds if start is not None else ())}
    )
    return meta


def _train(
    data_dir: Path | str,
    out: Path,
    preset_name: str,
    device: str,
    max_steps: int | None,
    resume: bool,
    seed: int,
    progress: bool,
    decay_from: int | None,
    model_config: ARTConfig | None,
    train_config: TrainConfig | None,
    select_every: int | None,
    selector: Callable | None,
    zem: bool,
    start: checkpoint.Checkpoint | None,
    lr: float | None,
) -> TrainResult:
    tcfg, cfg = _configs(
        preset_name,
        max_steps,
        seed,
        decay_from,
        model_config,
        train_config,
        select_every,
        selector,
        zem,
        start,
        lr,
    )
    _check_request(out, resume, tcfg, device, cfg)
    data = prepare(data_dir, cfg, None if start is None else start.norm)
    if start is not None and start.scenario != data.scenario:
        raise InputError(
            f"--init {start.directory}: a {start.scenario} model cannot be fine-tuned on "
            f"{data.scenario} data"
        )
    cfg = replace(cfg, obs_dim=observation_width(data.scenario, cfg.zem))
    torch.manual_seed(tcfg.seed)
    net = ART(cfg).to(device)
    if start is not None:
        net.load_state_dict(start.net.state_dict())
    opt = torch.optim.AdamW(net.parameters(), lr=tcfg.lr, weight_decay=tcfg.weight_decay)
    rng = np.random.default_rng(tcfg.seed)
    lengths = data.train.mask.sum(1)
    bs = min(tcfg.batch_size, len(data.train))
    prog = (
        restore(out, net, opt, rng, data.data_hash, device)
        if resume
        else Progress(0, [], epoch_order(rng, lengths, bs), 0, None, 0.0)
    )
    meta = _meta(preset_name, tcfg, data_dir, data, start)
    title = f"{data.scenario}: ART {preset_name} preset, {net.n_params() / 1e6:.2f} M parameters"
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=tcfg.max_steps, initial=prog.step, unit="step", desc=f"train {data.scenario}"
        )
    try:
        final_val, wall = _loop(
            out, net, opt, rng, tcfg, data, prog, lengths, bs, device, meta, title, selector, bar
        )
    finally:
        if bar is not None:
            bar.close()
    return TrainResult(
        out,
        prog.step,
        float(prog.running if prog.running is not None else np.nan),
        final_val,
        wall,
        net.n_params(),
        prog.best,
    )


def _loop(
    out: Path,
    net: ART,
    opt: torch.optim.Optimizer,
    rng: np.random.Generator,
    tcfg: TrainConfig,
    data: Prepared,
    prog: Progress,
    lengths: np.ndarray,
    bs: int,
    device: str,
    meta: dict,
    title: str,
    selector: Callable | None,
    bar,
) -> tuple[float, float]:
    """The optimizer steps from ``prog.step`` to ``max_steps``, with validation, closed-loop
    selection and the files written at their intervals and at the end; (the final validation
    loss over the whole validation split, the run's training wall time in s)."""
    wall_before, val_loss = prog.wall_s, float("nan")
    t0 = time.perf_counter()
    net.train()
    while prog.step < tcfg.max_steps:
        _optimizer_step(net, opt, tcfg, data, prog, rng, lengths, bs, device)
        rec = {"step": prog.step, "train": prog.running}
        if prog.step % tcfg.eval_every == 0 or prog.step == tcfg.max_steps:
            val_loss = evaluate(net, data.val, device, limit=tcfg.eval_sequences)
            rec["val"] = val_loss
        selecting = selector is not None and (
            prog.step % tcfg.select_every == 0 or prog.step == tcfg.max_steps
        )
        improved = False
        if selecting:
            rec["select"], improved = _select(net, data, selector, prog)
            net.train()
        prog.history.append(rec)
        if bar is not None:
            bar.update(1)
            best = prog.best
            shown = {"best": f"{best['score']:.3f}@{best['step']}"} if best else {}
            bar.set_postfix(train=f"{prog.running:.4f}", val=f"{val_loss:.4f}", **shown)
        wall = wall_before + time.perf_counter() - t0
        if improved:
            save_checkpoint(out, net, data, prog, meta, val_loss, wall)
        if prog.step % tcfg.checkpoint_every == 0:
            weights = selector is None
            save(out, net, opt, rng, data, prog, meta, val_loss, wall, title, weights=weights)
    final_val = evaluate(net, data.val, device)
    prog.history[-1]["val"] = final_val
    wall = wall_before + time.perf_counter() - t0
    save(out, net, opt, rng, data, prog, meta, final_val, wall, title, weights=selector is None)
    return final_val, wall
