"""A training run's files: where it stands (``resume.pt``), its history and loss curve, its checkpoint.

``resume.pt`` holds the weights, the optimizer, the step, the epoch order and position, the
running loss, numpy's and torch's random states and the best closed-loop score: what ``--resume``
needs to continue the run as if it had never stopped. ``history.json`` and ``loss.png`` hold the
train/validation loss against step. Every file is written atomically.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from tradespace import jsonio
from tradespace.atomic import atomic_write_bytes, atomic_write_text
from tradespace.errors import InputError
from tradespace.model import checkpoint
from tradespace.model.batches import Prepared
from tradespace.model.network import ART

RESUME = "resume.pt"  # optimizer, step, random states: what --resume needs


@dataclass
class Progress:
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


def restore(
    out: Path,
    net: ART,
    opt: torch.optim.Optimizer,
    rng: np.random.Generator,
    data_hash: str,
    device: str,
) -> Progress:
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
    return Progress(
        st["step"],
        st["history"],
        st["order"],
        st["pos"],
        st.get("running"),
        st["wall_s"],
        st.get("best"),
    )


def save(
    out: Path,
    net: ART,
    opt: torch.optim.Optimizer,
    rng: np.random.Generator,
    data: Prepared,
    prog: Progress,
    meta: dict,
    val_loss: float,
    wall_s: float,
    title: str,
    weights: bool = True,
) -> None:
    """The checkpoint (unless not ``weights``: closed-loop selection writes it only for a new best),
    ``resume.pt``, ``history.json`` and ``loss.png``, each written atomically."""
    if weights:
        save_checkpoint(out, net, data, prog, meta, val_loss, wall_s)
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
    # serialized in memory: a full disk is then one clean OSError, not a torch RuntimeError
    buf = io.BytesIO()
    torch.save(state, buf)
    atomic_write_bytes(out / RESUME, buf.getvalue())
    atomic_write_text(out / "history.json", jsonio.dumps(prog.history))
    plot_history(prog.history, out / "loss.png", title)


def save_checkpoint(
    out: Path, net: ART, data: Prepared, prog: Progress, meta: dict, val_loss: float, wall_s: float
) -> None:
    """The checkpoint of the network as it is now, with the run's record (``meta``, the step, the
    losses, the wall time in s, the closed-loop selection if any) in its config.json."""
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


def plot_history(history: list[dict], path: Path, title: str) -> None:
    """``loss.png``: the running training loss and the validation losses against step, log scale."""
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
