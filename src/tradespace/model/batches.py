"""A dataset directory as training data: token arrays of its splits, epochs of batches, tensors.

:func:`prepare` tokenizes both copies of every instance (CVX and SCP) of the training and
validation splits with a normalization fitted on the training split only; :func:`epoch_order`
shuffles an epoch into batches of similar horizons; :func:`tensors` turns one batch into padded
tensors trimmed to its longest horizon. See docs/model.md (Training).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from tradespace.dataset import Trajectories, manifest_hash
from tradespace.dataset import load as load_split
from tradespace.dynamics import discretize
from tradespace.errors import InputError
from tradespace.model.config import ARTConfig
from tradespace.model.tokens import Normalization, TokenArrays, drift_to_end, tokenize
from tradespace.orbits import OrbitalElements
from tradespace.scenarios import spec

FIELDS = ("goal", "state", "rtg", "ctg", "obs", "control", "next_state", "mask", "next_mask")
"""The fields of :class:`~tradespace.model.tokens.TokenArrays`, in its order."""


def tensors(tok: TokenArrays, idx, device) -> dict[str, torch.Tensor]:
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

    Shuffle and leave out the remainder of a whole number of batches (a random one, so that every
    sequence is trained on); sort each chunk of 64 batches by horizon; cut into batches; shuffle
    the batches.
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


@dataclass
class Prepared:
    """A dataset's training data: its scenario, the normalization, the training and validation
    token arrays (CVX copies first, then SCP copies), the manifest hash and the instance counts."""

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


def concatenate(parts: list[TokenArrays | None]) -> TokenArrays:
    """The token arrays of ``parts`` (None: an empty split, skipped) one after the other, each
    zero-padded along the step axis to the longest horizon."""
    parts = [p for p in parts if p is not None]
    n_max = max(p.state.shape[1] for p in parts)

    def pad(a):
        if a is None:
            return None
        w = [(0, 0)] * a.ndim
        w[1] = (0, n_max - a.shape[1])
        return np.pad(a, w)

    return TokenArrays(
        *(
            None
            if getattr(parts[0], f) is None
            else np.concatenate([pad(getattr(p, f)) for p in parts])
            for f in FIELDS
        )
    )


def _tokens(
    t: Trajectories, norm: Normalization, elliptic: bool, drift: np.ndarray | None
) -> TokenArrays | None:
    """One copy of a split as tokens (None if empty); the elliptic scenario observes the chief."""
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

    def drift(split):  # one split's maps, shared by its CVX and SCP copies (same instances, order)
        return drift_maps(split["scp"]) if cfg.zem and len(split["scp"]) else None

    d_tr, d_va = drift(tr), drift(va)
    train = concatenate(
        [_tokens(tr["cvx"], norm, elliptic, d_tr), _tokens(tr["scp"], norm, elliptic, d_tr)]
    )
    val = (
        concatenate(
            [_tokens(va["cvx"], norm, elliptic, d_va), _tokens(va["scp"], norm, elliptic, d_va)]
        )
        if len(va["scp"])
        else train.take(slice(0, min(64, len(train))))
    )
    return Prepared(
        scenario, norm, train, val, manifest_hash(data_dir), len(tr["scp"]), len(va["scp"])
    )
