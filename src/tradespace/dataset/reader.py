"""Reading a dataset: verified shards → padded trajectory arrays, the split rule, and summaries.

Split (deterministic, by instance id): u = first 8 hex digits of SHA-256("{seed}:{index}") / 16⁸;
train if u < 0.90, validation if u < 0.95, test otherwise. An instance's CVX and SCP copies share
its id, so they always land in the same split; adding instances never moves existing ones.
Normalization statistics come from the training split only (:func:`statistics`).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from tradespace.atomic import file_sha256
from tradespace.dataset.store import (
    METHODS,
    DatasetError,
    check_shard,
    label_from,
    manifest_chiefs,
    manifest_fidelity,
    read_manifest,
)

SPLITS = ("train", "val", "test")
SPLIT_FRACTIONS = (0.90, 0.05, 0.05)


def split_of(seed: int, index) -> np.ndarray:
    """Split name(s) of instance id(s) ``index`` of a dataset generated with ``seed``."""
    idx = np.atleast_1d(np.asarray(index, dtype=np.int64))
    u = np.array(
        [int(hashlib.sha256(f"{seed}:{i}".encode()).hexdigest()[:8], 16) / 16**8 for i in idx]
    )
    edges = np.cumsum(SPLIT_FRACTIONS)
    names = np.array(SPLITS)[np.searchsorted(edges[:-1], u, side="right")]
    return names if np.ndim(index) else names[0]


@dataclass
class Trajectories:
    """Trajectories of one method, padded to the longest horizon.

    index (M,) instance ids; n_steps (M,); states (M, N_max, 6) a·ROE m; controls (M, N_max, 3) m/s;
    violated (M, N_max) bool; mask (M, N_max) True on real steps; chief (M, 6); dt (M,); x0, xf (M, 6);
    cost (M,) m/s; c1 (M,); iterations (M,); problem (M,) JSON strings; label_from (M,) what the SCP
    label was refined from ("cvx", or "art" in an aggregated dataset). Padding is zero.
    """

    scenario: str
    seed: int
    method: str
    index: np.ndarray
    n_steps: np.ndarray
    states: np.ndarray
    controls: np.ndarray
    violated: np.ndarray
    mask: np.ndarray
    chief: np.ndarray
    dt: np.ndarray
    x0: np.ndarray
    xf: np.ndarray
    cost: np.ndarray
    c1: np.ndarray
    iterations: np.ndarray
    problem: np.ndarray
    label_from: np.ndarray  # (M,) str: the SCP label's warm start, "cvx" or "art" (aggregated data)

    def __len__(self) -> int:
        return int(self.index.shape[0])


def verified_shards(directory: Path) -> tuple[dict, list[Path]]:
    directory = Path(directory)
    manifest = read_manifest(directory)
    if manifest is None:
        raise DatasetError(f"{directory}: no manifest.json (not a dataset directory)")
    paths = []
    for name, entry in sorted(manifest["shards"].items()):
        path = directory / name
        again = (
            f"rerun `tradespace dataset generate --scenario {manifest['scenario']} --seed {manifest['seed']} "
            f"--shard-size {manifest['shard_size']} --count {manifest['count']} --out {directory}` to solve it again"
        )
        if not path.exists():
            raise DatasetError(f"{directory / name}: listed in the manifest but missing; {again}")
        if file_sha256(path) != entry["sha256"]:
            raise DatasetError(
                f"{directory / name}: checksum does not match the manifest (corrupt); {again} "
                "(the corrupt file is kept as .corrupt)"
            )
        check_shard(path, manifest["scenario"], manifest["seed"], entry["start"], entry["stop"])
        paths.append(path)
    return manifest, paths


def load(directory: Path | str, method: str = "scp", split: str | None = None) -> Trajectories:
    """All kept instances of ``method`` ("cvx" or "scp"), optionally one split only."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if split is not None and split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    manifest, paths = verified_shards(Path(directory))
    parts: dict[str, list] = {
        k: []
        for k in (
            "index",
            "n_steps",
            "chief",
            "dt",
            "x0",
            "xf",
            "cost",
            "c1",
            "iterations",
            "problem",
            "label_from",
            "states",
            "controls",
            "violated",
        )
    }
    for path in paths:
        with h5py.File(path, "r") as f:
            off = f["offset"][:]
            g = f[method]
            st, ct, vi = g["states"][:], g["controls"][:], g["violated"][:]
            for key in ("index", "n_steps", "chief", "dt", "x0", "xf"):
                parts[key].append(f[key][:])
            parts["problem"].append(f["problem"].asstr()[:])
            parts["label_from"].append(label_from(f))
            for key in ("cost", "c1", "iterations"):
                parts[key].append(g[key][:])
            parts["states"] += [st[a:b] for a, b in zip(off[:-1], off[1:])]
            parts["controls"] += [ct[a:b] for a, b in zip(off[:-1], off[1:])]
            parts["violated"] += [vi[a:b] for a, b in zip(off[:-1], off[1:])]
    cat = {
        k: (np.concatenate(v) if v else np.zeros(0))
        for k, v in parts.items()
        if k not in ("states", "controls", "violated")
    }
    index = cat["index"].astype(np.int64)
    keep = (
        np.ones(len(index), bool) if split is None else split_of(manifest["seed"], index) == split
    )
    sel = np.flatnonzero(keep)
    n = cat["n_steps"].astype(int)[sel]
    n_max = int(n.max()) if len(n) else 0
    M = len(sel)
    states = np.zeros((M, n_max, 6))
    controls = np.zeros((M, n_max, 3))
    violated = np.zeros((M, n_max), bool)
    mask = np.arange(n_max)[None, :] < n[:, None]
    for j, src in enumerate(sel):
        states[j, : n[j]] = parts["states"][src]
        controls[j, : n[j]] = parts["controls"][src]
        violated[j, : n[j]] = parts["violated"][src]
    return Trajectories(
        scenario=manifest["scenario"],
        seed=int(manifest["seed"]),
        method=method,
        index=index[sel],
        n_steps=n,
        states=states,
        controls=controls,
        violated=violated,
        mask=mask,
        chief=cat["chief"].reshape(-1, 6)[sel],
        dt=cat["dt"][sel],
        x0=cat["x0"].reshape(-1, 6)[sel],
        xf=cat["xf"].reshape(-1, 6)[sel],
        cost=cat["cost"][sel],
        c1=cat["c1"].astype(int)[sel],
        iterations=cat["iterations"].astype(int)[sel],
        problem=cat["problem"][sel],
        label_from=cat["label_from"][sel],
    )


def statistics(directory: Path | str) -> dict[str, list[float]]:
    """Normalization statistics from the TRAINING split only (both CVX and SCP copies).

    Per-component mean and standard deviation of states (m) and controls (m/s) over real steps.
    """
    rows_x, rows_u = [], []
    for method in METHODS:
        tr = load(directory, method, split="train")
        rows_x.append(tr.states[tr.mask])
        rows_u.append(tr.controls[tr.mask])
    x, u = np.concatenate(rows_x), np.concatenate(rows_u)
    if len(x) == 0:
        raise DatasetError(f"{directory}: the training split is empty")
    return {
        "state_mean": x.mean(0).tolist(),
        "state_std": x.std(0).tolist(),
        "control_mean": u.mean(0).tolist(),
        "control_std": u.std(0).tolist(),
    }


def info(directory: Path | str) -> dict:
    """Counts, failures by status, horizon distribution, c_1 histogram (CVX), cost statistics."""
    manifest, _ = verified_shards(Path(directory))
    scp = load(directory, "scp")
    cvx = load(directory, "cvx")
    failed: dict[str, int] = {}
    for e in manifest["shards"].values():
        for k, v in e["failed"].items():
            failed[k] = failed.get(k, 0) + v
    attempted = sum(e["stop"] - e["start"] for e in manifest["shards"].values())
    splits = split_of(manifest["seed"], scp.index) if len(scp) else np.array([])

    def hist(values) -> dict[str, int]:
        vals, counts = np.unique(np.asarray(values, dtype=int), return_counts=True)
        return {str(v): int(c) for v, c in zip(vals, counts)}

    def stats(values) -> dict[str, float]:
        v = np.asarray(values, dtype=float)
        if len(v) == 0:
            return {}
        return {
            "mean": float(v.mean()),
            "median": float(np.median(v)),
            "min": float(v.min()),
            "max": float(v.max()),
        }

    return {
        "directory": str(directory),
        "scenario": manifest["scenario"],
        "seed": manifest["seed"],
        "fidelity": manifest_fidelity(manifest),
        "chiefs": manifest_chiefs(manifest),
        "aggregated": manifest.get("aggregated"),
        "label_from": {
            str(k): int(v)
            for k, v in zip(*np.unique(scp.label_from.astype(str), return_counts=True))
        },
        "requested": manifest["count"],
        "attempted": attempted,
        "instances": len(scp),
        "instance_ids": scp.index.tolist(),
        "failed": failed,
        "shards": len(manifest["shards"]),
        "splits": {s: int(np.sum(splits == s)) for s in SPLITS},
        "n_steps": hist(scp.n_steps),
        "cvx_c1": hist(cvx.c1),
        "scp_iterations": stats(scp.iterations),
        "cvx_cost_mps": stats(cvx.cost),
        "scp_cost_mps": stats(scp.cost),
        "scp_minus_cvx_cost_mps": stats(scp.cost - cvx.cost),
    }
