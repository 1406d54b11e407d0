"""Training ART on a dataset directory: seeded, resumable, with validation and loss curves.

Data: both copies of every instance (CVX: c_k > 0 where it violates; SCP: c_k = 0) of the
training split; validation on the validation split; normalization fitted on the training split
only. Loss (the paper's): mean squared error of the normalized controls plus that of the
normalized next states, each averaged over real (unpadded) steps.

Files in the output directory: ``model.safetensors`` + ``config.json`` (the checkpoint, rewritten
at every checkpoint interval and at the end), ``resume.pt`` (optimizer, step, random states: what
``--resume`` needs), ``history.json`` and ``loss.png`` (train/validation loss against step).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch

from tradespace import __version__
from tradespace.atomic import atomic_write
from tradespace.dataset import load as load_split
from tradespace.dataset import manifest_hash
from tradespace.dataset.store import read_manifest
from tradespace.model import checkpoint
from tradespace.model.network import ART, ARTConfig, preset
from tradespace.model.tokens import Normalization, TokenArrays, tokenize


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
    out = {k: torch.from_numpy(np.ascontiguousarray(getattr(t, k)[:, :n])).to(device) for k in
           ("goal", "state", "rtg", "ctg", "control", "next_state", "mask", "next_mask")}
    out["obs"] = None if t.obs is None else torch.from_numpy(np.ascontiguousarray(t.obs[:, :n])).to(device)
    return out


def epoch_order(rng: np.random.Generator, lengths: np.ndarray, batch_size: int) -> np.ndarray:
    """A shuffled epoch in which consecutive batches hold similar horizons (less padding).

    Shuffle; sort each chunk of 64 batches by horizon; cut into batches; shuffle the batches.
    """
    perm = rng.permutation(len(lengths))
    chunk = 64 * batch_size
    parts = [p[np.argsort(lengths[p], kind="stable")] for p in np.split(perm, range(chunk, len(perm), chunk))]
    flat = np.concatenate(parts)
    n_full = len(flat) // batch_size
    batches = flat[: n_full * batch_size].reshape(n_full, batch_size)
    return batches[rng.permutation(n_full)].ravel()


def loss_fn(model: ART, b: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
    u_hat, x_hat = model(b["goal"], b["state"], b["rtg"], b["ctg"], b["obs"], b["control"])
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


def prepare(data_dir: Path | str, context: int) -> Prepared:
    """Token arrays for the training and validation splits (CVX and SCP copies of each instance)."""
    data_dir = Path(data_dir)
    tr = {m: load_split(data_dir, m, split="train") for m in ("cvx", "scp")}
    va = {m: load_split(data_dir, m, split="val") for m in ("cvx", "scp")}
    scenario = tr["scp"].scenario
    if len(tr["scp"]) == 0:
        raise ValueError(f"{data_dir}: the training split is empty")
    if int(tr["scp"].n_steps.max()) > context:
        raise ValueError(f"{data_dir}: horizons up to {tr['scp'].n_steps.max()} exceed the context {context}")
    rows_x = np.concatenate([t.states[t.mask] for t in tr.values()])
    rows_u = np.concatenate([t.controls[t.mask] for t in tr.values()])
    costs = np.concatenate([t.cost for t in tr.values()])
    norm = Normalization.fit(rows_x, rows_u, costs, context)
    elliptic = scenario == "elliptic"

    def tok(t):
        if len(t) == 0:
            return None
        return tokenize(t.states, t.controls, t.violated, t.mask, t.xf, norm,
                        chief=t.chief if elliptic else None, dt=t.dt if elliptic else None)

    def cat(parts):
        parts = [p for p in parts if p is not None]
        n_max = max(p.state.shape[1] for p in parts)

        def pad(a):
            if a is None:
                return None
            w = [(0, 0)] * a.ndim
            w[1] = (0, n_max - a.shape[1])
            return np.pad(a, w)

        fields = ("goal", "state", "rtg", "ctg", "obs", "control", "next_state", "mask", "next_mask")
        return TokenArrays(*(None if getattr(parts[0], f) is None else
                             np.concatenate([pad(getattr(p, f)) for p in parts]) for f in fields))

    train = cat([tok(tr["cvx"]), tok(tr["scp"])])
    val = cat([tok(va["cvx"]), tok(va["scp"])]) if len(va["scp"]) else train.take(slice(0, min(64, len(train))))
    return Prepared(scenario, norm, train, val, manifest_hash(data_dir), len(tr["scp"]), len(va["scp"]))


@torch.no_grad()
def evaluate(model: ART, tok: TokenArrays, device, batch_size: int = 128, limit: int | None = None) -> float:
    """Mean loss over ``tok`` (eval mode), or over ``limit`` sequences evenly spread through it (the
    arrays hold the CVX copies first, then the SCP copies: a prefix would see only CVX ones)."""
    model.eval()
    n = len(tok)
    rows = np.arange(n) if limit is None or limit >= n else np.unique(np.linspace(0, n - 1, limit).astype(int))
    total, weight = 0.0, 0
    for a in range(0, len(rows), batch_size):
        b = _tensors(tok, rows[a: a + batch_size], device)
        loss, _ = loss_fn(model, b)
        w = int(b["mask"].shape[0])
        total += float(loss) * w
        weight += w
    model.train()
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


def train(data_dir: Path | str, out: Path | str, preset_name: str = "cpu", device: str = "cpu",
          max_steps: int | None = None, resume: bool = False, seed: int = 0, progress: bool = True,
          decay_from: int | None = None,
          model_config: ARTConfig | None = None, train_config: TrainConfig | None = None) -> TrainResult:
    """Train (or resume) an ART model on ``data_dir`` into ``out``; see the module docstring."""
    out = Path(out)
    resume_path = out / "resume.pt"
    if (out / checkpoint.CONFIG).exists() and not resume:
        raise ValueError(f"{out}: already holds a checkpoint; pass --resume to continue it or choose another --out")
    if resume and not resume_path.exists():
        raise ValueError(f"{out}: nothing to resume (no resume.pt)")
    tcfg = train_config or TRAIN_PRESETS[preset_name]
    tcfg = replace(tcfg, seed=seed, max_steps=max_steps if max_steps is not None else tcfg.max_steps,
                   decay_from=decay_from if decay_from is not None else tcfg.decay_from)
    if tcfg.decay_from is not None and not 0 <= tcfg.decay_from < tcfg.max_steps:
        raise ValueError(f"--lr-decay-from must be in [0, max steps = {tcfg.max_steps}), got {tcfg.decay_from}")
    if device == "cuda" and not torch.cuda.is_available():
        raise ValueError("--device cuda: no CUDA device available")
    data = prepare(data_dir, (model_config or preset(preset_name)).context)
    obs_dim = 10 if data.scenario == "elliptic" else 0
    cfg = replace(model_config, obs_dim=obs_dim) if model_config else preset(preset_name, obs_dim)
    torch.manual_seed(tcfg.seed)
    model = ART(cfg).to(device)
    opt = torch.optim.AdamW(model.parameters(), lr=tcfg.lr, weight_decay=tcfg.weight_decay)
    rng = np.random.default_rng(tcfg.seed)
    lengths = data.train.mask.sum(1)
    bs = min(tcfg.batch_size, len(data.train))
    step, history, order, pos, wall_before = 0, [], epoch_order(rng, lengths, bs), 0, 0.0
    if resume:
        st = torch.load(resume_path, map_location=device, weights_only=False)
        if st["data_hash"] != data.data_hash:
            raise ValueError(f"{out}: was trained on another dataset (manifest hash differs); cannot resume")
        model.load_state_dict(st["model"])
        opt.load_state_dict(st["optimizer"])
        step, history, order, pos, wall_before = st["step"], st["history"], st["order"], st["pos"], st["wall_s"]
        rng.bit_generator.state = st["numpy_rng"]
        torch.set_rng_state(st["torch_rng"])
        running_resumed = st.get("running")
    out.mkdir(parents=True, exist_ok=True)
    meta_base = {"preset": preset_name, "train": asdict(tcfg), "data": {
        "dir": str(data_dir), "seed": int(read_manifest(Path(data_dir))["seed"]), "manifest_hash": data.data_hash,
        "train_instances": data.n_train_instances,
        "val_instances": data.n_val_instances, "train_sequences": len(data.train)}, "tradespace_version": __version__}

    def save_all(train_loss, val_loss, wall):
        meta = {**meta_base, "steps": step, "train_loss": train_loss, "val_loss": val_loss, "wall_s": wall,
                "n_params": model.n_params()}
        checkpoint.save(out, model, data.norm, data.scenario, meta)
        state = {"model": model.state_dict(), "optimizer": opt.state_dict(), "step": step, "history": history,
                 "order": order, "pos": pos, "wall_s": wall, "numpy_rng": rng.bit_generator.state,
                 "torch_rng": torch.get_rng_state(), "data_hash": data.data_hash, "running": running}
        atomic_write(resume_path, lambda p: torch.save(state, p))
        atomic_write(out / "history.json", lambda p: Path(p).write_text(json.dumps(history)))
        plot_history(history, out / "loss.png", f"{data.scenario}: ART {preset_name} preset, "
                                                 f"{model.n_params() / 1e6:.2f} M parameters")

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=tcfg.max_steps, initial=step, unit="step", desc=f"train {data.scenario}")
    t0 = time.perf_counter()
    running, val_loss = (running_resumed if resume else None), float("nan")
    model.train()
    try:
        while step < tcfg.max_steps:
            for g in opt.param_groups:
                g["lr"] = learning_rate(tcfg, step)
            opt.zero_grad(set_to_none=True)
            acc = 0.0
            for _ in range(tcfg.grad_accum):
                if pos + bs > len(order):
                    order, pos = epoch_order(rng, lengths, bs), 0
                idx = np.sort(order[pos: pos + bs])
                pos += bs
                loss, _ = loss_fn(model, _tensors(data.train, idx, device))
                (loss / tcfg.grad_accum).backward()
                acc += float(loss.detach()) / tcfg.grad_accum
            torch.nn.utils.clip_grad_norm_(model.parameters(), tcfg.grad_clip)
            opt.step()
            step += 1
            running = acc if running is None else 0.98 * running + 0.02 * acc
            rec = {"step": step, "train": running}
            if step % tcfg.eval_every == 0 or step == tcfg.max_steps:
                val_loss = evaluate(model, data.val, device, limit=tcfg.eval_sequences)
                rec["val"] = val_loss
            history.append(rec)
            if bar is not None:
                bar.update(1)
                bar.set_postfix(train=f"{running:.4f}", val=f"{val_loss:.4f}")
            if step % tcfg.checkpoint_every == 0:
                save_all(running, val_loss, wall_before + time.perf_counter() - t0)
        final_val = evaluate(model, data.val, device)
        history[-1]["val"] = final_val
        wall = wall_before + time.perf_counter() - t0
        save_all(running, final_val, wall)
    finally:
        if bar is not None:
            bar.close()
    return TrainResult(out, step, float(running if running is not None else np.nan), final_val, wall, model.n_params())
