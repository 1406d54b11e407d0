"""Training ART on a dataset directory: seeded, resumable, with validation and loss curves.

Data: both copies of every instance (CVX: c_k > 0 where it violates; SCP: c_k = 0) of the
training split; validation on the validation split; normalization fitted on the training split
only. Loss (the paper's): mean squared error of the normalized controls plus that of the
normalized next states, each averaged over real (unpadded) steps.

Files in the output directory: ``model.safetensors`` + ``config.json`` (the checkpoint, rewritten
at every checkpoint interval and at the end), ``resume.pt`` (optimizer, step, random states: what
``--resume`` needs), ``history.json`` and ``loss.png`` (train/validation loss against step).

Closed-loop selection (``select_every`` with a ``selector``, e.g.
:func:`tradespace.evaluation.selection.score`): every ``select_every`` steps and at the end the
network is scored by the selector (lower ``score`` is better); the checkpoint files then hold the
best-scoring network so far (config.json's ``selection`` says at which step and with what
metrics), ``resume.pt`` the latest, and ``history.json`` every score.
"""

from __future__ import annotations

import io
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch

from tradespace import __version__, jsonio
from tradespace.atomic import atomic_write_bytes, atomic_write_text, output_directory
from tradespace.dataset import Trajectories, manifest_hash
from tradespace.dataset import load as load_split
from tradespace.dataset.store import read_manifest
from tradespace.dynamics import discretize
from tradespace.errors import InputError
from tradespace.model import checkpoint
from tradespace.model.network import ART, ARTConfig, preset
from tradespace.model.tokens import (
    Normalization,
    TokenArrays,
    drift_to_end,
    observation_width,
    tokenize,
)
from tradespace.orbits import OrbitalElements
from tradespace.scenarios import spec

RESUME = "resume.pt"  # optimizer, step, random states: what --resume needs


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
    select_every: int | None = (
        None  # closed-loop selection interval, steps (None: keep the last network)
    )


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


def _tensors(tok: TokenArrays, idx, device) -> dict[str, torch.Tensor]:
    """A batch as tensors, trimmed to its longest horizon (the rest is padding)."""
    t = tok.take(idx)
    n = int(t.mask.sum(1).max())
    out = {
        k: torch.from_numpy(np.ascontiguousarray(getattr(t, k)[:, :n])).to(device)
        for k in ("goal", "state", "rtg", "ctg", "control", "next_state", "mask", "next_mask")
    }
    out["obs"] = (
        None if t.obs is None else torch.from_numpy(np.ascontiguousarray(t.obs[:, :n])).to(device)
    )
    return out


def epoch_order(rng: np.random.Generator, lengths: np.ndarray, batch_size: int) -> np.ndarray:
    """A shuffled epoch in which consecutive batches hold similar horizons (less padding).

    Shuffle and leave out the remainder of a whole number of batches (a random one); sort each
    chunk of 64 batches by horizon; cut into batches; shuffle the batches. (The remainder used to be
    cut after the sort: the longest horizons of the last chunk, so on a dataset of fewer than 64
    batches the same longest sequences were never trained on.)
    """
    n_full = len(lengths) // batch_size
    perm = rng.permutation(len(lengths))[: n_full * batch_size]
    chunk = 64 * batch_size
    parts = [
        p[np.argsort(lengths[p], kind="stable")]
        for p in np.split(perm, range(chunk, len(perm), chunk))
    ]
    batches = np.concatenate(parts).reshape(n_full, batch_size)
    return batches[rng.permutation(n_full)].ravel()


def mixed_precision(device: str):
    """The context the network runs its training and validation passes in: bf16 autocast on CUDA
    (weights, optimizer and the loss stay fp32; about twice fp32's throughput on a recent GPU), plain
    fp32 on the CPU, where bf16 is slower and every shipped model was trained."""
    return torch.autocast(
        device_type="cuda", dtype=torch.bfloat16, enabled=str(device).startswith("cuda")
    )


def loss_fn(net: ART, b: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
    """The paper's loss on a batch from :func:`_tensors` (normalized units): the control error plus
    the next-state error, squared, summed over components and averaged over real steps."""
    with mixed_precision(b["state"].device.type):
        u_hat, x_hat = net(b["goal"], b["state"], b["rtg"], b["ctg"], b["obs"], b["control"])
    u_hat, x_hat = u_hat.float(), x_hat.float()
    m, nm = b["mask"], b["next_mask"]
    lu = ((u_hat - b["control"]) ** 2).sum(-1)[m].mean()
    lx = ((x_hat - b["next_state"]) ** 2).sum(-1)[nm].mean()
    return lu + lx, {"control": float(lu.detach()), "state": float(lx.detach())}


@dataclass
class Prepared:
    scenario: str
    norm: Normalization
    train: TokenArrays
    val: TokenArrays
    data_hash: str
    n_train_instances: int
    n_val_instances: int


def drift_maps(t: Trajectories) -> np.ndarray:
    """The free-drift maps to the last epoch, T_k ``(M, N_max, 6, 6)`` (:func:`tokens.drift_to_end`),
    of a split's trajectories: their LTV models rebuilt from the stored chiefs and Δt, as
    :meth:`tradespace.scenarios.Problem.dynamics` builds them for the rollout (one vectorized
    discretization per distinct Δt)."""
    M, N = t.mask.shape
    out = np.empty((M, N, 6, 6))
    for dt in np.unique(t.dt):
        g = np.flatnonzero(t.dt == dt)
        lin = discretize(
            OrbitalElements.from_array(t.chief[g]), float(dt), N, spec(t.scenario).kind
        )
        out[g] = drift_to_end(lin.stm, t.n_steps[g])
    return out


def prepare(data_dir: Path | str, cfg: ARTConfig, norm: Normalization | None = None) -> Prepared:
    """Token arrays for the training and validation splits (CVX and SCP copies of each instance);
    ``cfg.zem`` adds the zero-effort miss to the observation. ``norm``: a given normalization (a
    fine-tuned checkpoint's own) instead of the one fitted on the training split."""
    data_dir = Path(data_dir)
    tr = {m: load_split(data_dir, m, split="train") for m in ("cvx", "scp")}
    va = {m: load_split(data_dir, m, split="val") for m in ("cvx", "scp")}
    scenario = tr["scp"].scenario
    if len(tr["scp"]) == 0:
        raise InputError(f"{data_dir}: the training split is empty")
    cfg.check_horizon(int(tr["scp"].n_steps.max()), what=f"{data_dir}: its longest horizon")
    rows_x = np.concatenate([t.states[t.mask] for t in tr.values()])
    rows_u = np.concatenate([t.controls[t.mask] for t in tr.values()])
    costs = np.concatenate([t.cost for t in tr.values()])
    norm = Normalization.fit(rows_x, rows_u, costs, cfg.context) if norm is None else norm
    elliptic = scenario == "elliptic"

    def tok(t, drift):
        if len(t) == 0:
            return None
        return tokenize(
            t.states,
            t.controls,
            t.violated,
            t.mask,
            t.xf,
            norm,
            chief=t.chief if elliptic else None,
            dt=t.dt if elliptic else None,
            drift=drift,
        )

    def drift(
        split,
    ):  # one split's maps, shared by its CVX and SCP copies (the same instances, same order)
        return drift_maps(split["scp"]) if cfg.zem and len(split["scp"]) else None

    def cat(parts):
        parts = [p for p in parts if p is not None]
        n_max = max(p.state.shape[1] for p in parts)

        def pad(a):
            if a is None:
                return None
            w = [(0, 0)] * a.ndim
            w[1] = (0, n_max - a.shape[1])
            return np.pad(a, w)

        fields = (
            "goal",
            "state",
            "rtg",
            "ctg",
            "obs",
            "control",
            "next_state",
            "mask",
            "next_mask",
        )
        return TokenArrays(
            *(
                None
                if getattr(parts[0], f) is None
                else np.concatenate([pad(getattr(p, f)) for p in parts])
                for f in fields
            )
        )

    d_tr, d_va = drift(tr), drift(va)
    train = cat([tok(tr["cvx"], d_tr), tok(tr["scp"], d_tr)])
    val = (
        cat([tok(va["cvx"], d_va), tok(va["scp"], d_va)])
        if len(va["scp"])
        else train.take(slice(0, min(64, len(train))))
    )
    return Prepared(
        scenario, norm, train, val, manifest_hash(data_dir), len(tr["scp"]), len(va["scp"])
    )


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
        b = _tensors(tok, rows[a : a + batch_size], device)
        loss, _ = loss_fn(net, b)
        w = int(b["mask"].shape[0])
        total += float(loss) * w
        weight += w
    net.train()
    return total / max(weight, 1)


def plot_history(history: list[dict], path: Path, title: str) -> None:
    from tradespace.plotting import pyplot, save

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.6), dpi=120)
    st = [h["step"] for h in history if "train" in h]
    ax.plot(st, [h["train"] for h in history if "train" in h], lw=1, label="train (running mean)")
    sv = [h["step"] for h in history if "val" in h]
    ax.plot(sv, [h["val"] for h in history if "val" in h], "o-", ms=3, label="validation")
    ax.set_yscale("log")
    ax.set_xlabel("optimizer step")
    ax.set_ylabel("loss (normalized MSE, u + x)")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend()
    save(fig, path, dpi=None)


@dataclass
class TrainResult:
    out: Path
    steps: int
    train_loss: float
    val_loss: float
    wall_s: float
    n_params: int
    selection: dict | None = (
        None  # the selected network's closed-loop record (step, score, metrics)
    )


@dataclass
class _Progress:
    """Where a run stands: everything ``resume.pt`` keeps besides the weights and optimizer.

    step: optimizer steps done; history: [{"step", "train", "val"?}]; order/pos: this epoch's
    sequence order and position in it; running: the training loss's running mean; wall_s: training
    wall time before this process, s.
    """

    step: int
    history: list[dict]
    order: np.ndarray
    pos: int
    running: float | None
    wall_s: float
    best: dict | None = None  # the best closed-loop score so far: {"step", metrics...}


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
        asked = {
            k: v for k, v in cfg.to_dict().items() if k != "obs_dim"
        }  # obs_dim follows the dataset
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


def _restore(
    out: Path,
    net: ART,
    opt: torch.optim.Optimizer,
    rng: np.random.Generator,
    data_hash: str,
    device: str,
) -> _Progress:
    """Load ``resume.pt`` into ``net``, ``opt``, ``rng`` and torch's generator; the run's progress."""
    st = torch.load(out / RESUME, map_location=device, weights_only=False)
    if st["data_hash"] != data_hash:
        raise InputError(
            f"{out}: was trained on another dataset (manifest hash differs); cannot resume"
        )
    try:
        net.load_state_dict(st["model"])
    except RuntimeError:
        raise InputError(
            f"{out}: its {RESUME} holds another model (another preset or --zem setting); resume it "
            "with the options it was started with, or train into another --out"
        ) from None
    opt.load_state_dict(st["optimizer"])
    rng.bit_generator.state = st["numpy_rng"]
    torch.set_rng_state(st["torch_rng"])
    return _Progress(
        st["step"],
        st["history"],
        st["order"],
        st["pos"],
        st.get("running"),
        st["wall_s"],
        st.get("best"),
    )


def _save(
    out: Path,
    net: ART,
    opt: torch.optim.Optimizer,
    rng: np.random.Generator,
    data: Prepared,
    prog: _Progress,
    meta: dict,
    val_loss: float,
    wall_s: float,
    title: str,
    weights: bool = True,
) -> None:
    """The checkpoint (unless not ``weights``: closed-loop selection writes it only for a new best),
    ``resume.pt``, ``history.json`` and ``loss.png``, each written atomically."""
    if weights:
        _save_checkpoint(out, net, data, prog, meta, val_loss, wall_s)
    state = {
        "model": net.state_dict(),
        "optimizer": opt.state_dict(),
        "step": prog.step,
        "history": prog.history,
        "order": prog.order,
        "pos": prog.pos,
        "wall_s": wall_s,
        "numpy_rng": rng.bit_generator.state,
        "torch_rng": torch.get_rng_state(),
        "data_hash": data.data_hash,
        "running": prog.running,
        "best": prog.best,
    }
    buf = (
        io.BytesIO()
    )  # serialized in memory: a full disk is then one clean OSError, not a torch RuntimeError
    torch.save(state, buf)
    atomic_write_bytes(out / RESUME, buf.getvalue())
    atomic_write_text(out / "history.json", jsonio.dumps(prog.history))
    plot_history(prog.history, out / "loss.png", title)


def _save_checkpoint(
    out: Path, net: ART, data: Prepared, prog: _Progress, meta: dict, val_loss: float, wall_s: float
) -> None:
    extra = {} if prog.best is None else {"selection": prog.best}
    checkpoint.save(
        out,
        net,
        data.norm,
        data.scenario,
        {
            **meta,
            "steps": prog.step,
            "train_loss": prog.running,
            "val_loss": val_loss,
            "wall_s": wall_s,
            "n_params": net.n_params(),
            **extra,
        },
    )


def _select(net: ART, data: Prepared, selector: Callable, prog: _Progress) -> tuple[dict, bool]:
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
    prog: _Progress,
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
        loss, _ = loss_fn(net, _tensors(data.train, idx, device))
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
    start = (
        None if init is None else checkpoint.load(init)
    )  # before ``out`` is created: a bad one leaves nothing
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
    init = None if start is None else start.directory
    if start is not None:
        if model_config is not None or zem != start.config.zem:
            raise InputError(
                f"--init {init}: the network is the checkpoint's (zem = {start.config.zem}); "
                "do not give another model"
            )
        cfg = start.config
    else:
        cfg = model_config or preset(preset_name, zem=zem)
    _check_request(out, resume, tcfg, device, cfg)
    data = prepare(data_dir, cfg, None if start is None else start.norm)
    if start is not None and start.scenario != data.scenario:
        raise InputError(
            f"--init {init}: a {start.scenario} model cannot be fine-tuned on {data.scenario} data"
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
        _restore(out, net, opt, rng, data.data_hash, device)
        if resume
        else _Progress(0, [], epoch_order(rng, lengths, bs), 0, None, 0.0)
    )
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
            "dir": str(init),
            "weights_sha256": start.weights_sha256,
            "steps": start.meta.get("steps"),
            "data": start.meta.get("data"),
        }
    # every dataset behind the weights, so that an evaluation can refuse test scenarios of any of them
    meta["training_seeds"] = sorted(
        {meta["data"]["seed"], *(start.training_seeds if start is not None else ())}
    )
    title = f"{data.scenario}: ART {preset_name} preset, {net.n_params() / 1e6:.2f} M parameters"
    wall_before, val_loss = prog.wall_s, float("nan")
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=tcfg.max_steps, initial=prog.step, unit="step", desc=f"train {data.scenario}"
        )
    t0 = time.perf_counter()
    net.train()
    try:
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
                bar.set_postfix(
                    train=f"{prog.running:.4f}",
                    val=f"{val_loss:.4f}",
                    **(
                        {"best": f"{prog.best['score']:.3f}@{prog.best['step']}"}
                        if prog.best
                        else {}
                    ),
                )
            wall = wall_before + time.perf_counter() - t0
            if improved:
                _save_checkpoint(out, net, data, prog, meta, val_loss, wall)
            if prog.step % tcfg.checkpoint_every == 0:
                _save(
                    out,
                    net,
                    opt,
                    rng,
                    data,
                    prog,
                    meta,
                    val_loss,
                    wall,
                    title,
                    weights=selector is None,
                )
        final_val = evaluate(net, data.val, device)
        prog.history[-1]["val"] = final_val
        wall = wall_before + time.perf_counter() - t0
        _save(
            out, net, opt, rng, data, prog, meta, final_val, wall, title, weights=selector is None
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
