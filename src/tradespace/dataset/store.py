"""On-disk format of a dataset: HDF5 shards plus a JSON manifest, written atomically.

Why HDF5 (h5py) and not Zarr: a shard is one file, so "written completely or not at all" is a
single ``os.replace`` of a finished temporary file, which a directory store cannot offer; and HDF5
files open anywhere (h5py, MATLAB, C) without this package.

Layout of a dataset directory::

    DIR/manifest.json          what was asked (scenario, seed, count, shard size) and, per finished
                               shard, its instance range, counts, failures by status and SHA-256
    DIR/shard-000000.h5        instances [0, shard_size), ...

Schema of one shard (M kept instances, S = Σ N over them, F failed instances)::

    attrs   format = "tradespace-dataset-shard", version = 1, scenario, seed, start, stop,
            tradespace_version
    index      (M,)   int64    instance id (the sampler index; with the seed it regenerates the problem)
    n_steps    (M,)   int32    horizon N
    offset     (M+1,) int64    rows [offset[j], offset[j+1]) of the step arrays belong to instance j
    problem    (M,)   str      the full Problem as JSON (chief, Δt, N, x0, xf, u_max, safety, uncertainty)
    chief      (M,6)  float64  mean chief elements [a m, e, i rad, Ω rad, ω rad, M rad] at t_1
    dt         (M,)   float64  s
    x0, xf     (M,6)  float64  a·ROE, m
    label_from (M,)   str      what the SCP label was refined from: "cvx" (generated), or "art" where
                               data aggregation found a cheaper refinement from a model's rollout
                               (:mod:`tradespace.model.aggregate`); absent in older shards: "cvx"
    cvx/ and scp/ (one group per method):
        states    (S,6) float64  a·ROE, m          controls (S,3) float64  RTN Δv, m/s
        violated  (S,)  bool     per-step chance-constraint violation (the CTG is its reverse cumsum)
        cost (M,) m/s   c1 (M,) int32   iterations (M,) int32   converged (M,) bool
        status (M,) str   runtime_s (M,) float64
    failed/index (F,) int64, failed/status (F,) str    instances not kept, and why (SCP status)

Only instances whose SCP converged are kept (the paper's rule); both their CVX and SCP
trajectories are stored.
"""

from __future__ import annotations

import hashlib
import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from tradespace import __version__
from tradespace.atomic import atomic_write_bytes, file_sha256
from tradespace.errors import TradespaceError

SHARD_FORMAT = "tradespace-dataset-shard"
MANIFEST_FORMAT = "tradespace-dataset"
VERSION = 1
METHODS = ("cvx", "scp")


class DatasetError(TradespaceError):
    """A dataset directory or shard that cannot be used (corrupt, foreign, inconsistent)."""


def shard_name(shard_id: int) -> str:
    return f"shard-{shard_id:06d}.h5"


# ----- what one instance yields ------------------------------------------------------------------


@dataclass
class MethodRecord:
    """One method's trajectory for one instance (states (N,6) m, controls (N,3) m/s)."""

    states: np.ndarray
    controls: np.ndarray
    violated: np.ndarray
    cost: float
    c1: int
    iterations: int
    converged: bool
    status: str
    runtime_s: float


@dataclass
class InstanceRecord:
    index: int
    problem_json: str
    chief: np.ndarray
    dt: float
    x0: np.ndarray
    xf: np.ndarray
    cvx: MethodRecord
    scp: MethodRecord
    label_from: str = "cvx"  # the warm start the SCP label was refined from: "cvx" or "art"

    @property
    def n_steps(self) -> int:
        return int(self.cvx.states.shape[0])


@dataclass
class ShardData:
    """Everything one shard holds, as produced by a worker (kept instances and failures)."""

    scenario: str
    seed: int
    shard_id: int
    start: int
    stop: int
    kept: list[InstanceRecord] = field(default_factory=list)
    failed: list[tuple[int, str]] = field(default_factory=list)
    runtime_s: float = 0.0


# ----- shard files -------------------------------------------------------------------------------


def _shard_bytes(data: ShardData) -> bytes:
    """The shard as an HDF5 file image, built in memory: HDF5 never touches the disk, so a full disk
    is an ordinary OSError on the one write of these bytes (HDF5 writing to a full disk crashed)."""
    buf = io.BytesIO()
    with h5py.File(buf, "w") as f:
        f.attrs.update(
            format=SHARD_FORMAT,
            version=VERSION,
            scenario=data.scenario,
            seed=data.seed,
            start=data.start,
            stop=data.stop,
            tradespace_version=__version__,
        )
        recs = data.kept
        n = np.array([r.n_steps for r in recs], dtype=np.int32)
        f["index"] = np.array([r.index for r in recs], dtype=np.int64)
        f["n_steps"] = n
        f["offset"] = np.concatenate([[0], np.cumsum(n, dtype=np.int64)])
        f.create_dataset("problem", data=[r.problem_json for r in recs], dtype=h5py.string_dtype())
        f["chief"] = np.array([r.chief for r in recs], dtype=float).reshape(-1, 6)
        f["dt"] = np.array([r.dt for r in recs], dtype=float)
        f["x0"] = np.array([r.x0 for r in recs], dtype=float).reshape(-1, 6)
        f["xf"] = np.array([r.xf for r in recs], dtype=float).reshape(-1, 6)
        f.create_dataset("label_from", data=[r.label_from for r in recs], dtype=h5py.string_dtype())
        for m in METHODS:
            g = f.create_group(m)
            mr = [getattr(r, m) for r in recs]
            g["states"] = np.concatenate([x.states for x in mr]) if mr else np.zeros((0, 6))
            g["controls"] = np.concatenate([x.controls for x in mr]) if mr else np.zeros((0, 3))
            g["violated"] = (
                np.concatenate([x.violated for x in mr]).astype(bool) if mr else np.zeros(0, bool)
            )
            g["cost"] = np.array([x.cost for x in mr], dtype=float)
            g["c1"] = np.array([x.c1 for x in mr], dtype=np.int32)
            g["iterations"] = np.array([x.iterations for x in mr], dtype=np.int32)
            g["converged"] = np.array([x.converged for x in mr], dtype=bool)
            g.create_dataset("status", data=[x.status for x in mr], dtype=h5py.string_dtype())
            g["runtime_s"] = np.array([x.runtime_s for x in mr], dtype=float)
        fg = f.create_group("failed")
        fg["index"] = np.array([i for i, _ in data.failed], dtype=np.int64)
        fg.create_dataset("status", data=[s for _, s in data.failed], dtype=h5py.string_dtype())
    return buf.getvalue()


def write_shard(directory: Path, data: ShardData) -> dict[str, Any]:
    """Write a shard atomically; return its manifest entry (counts, failures, checksum)."""
    directory = Path(directory)
    path = directory / shard_name(data.shard_id)
    atomic_write_bytes(path, _shard_bytes(data))
    failed: dict[str, int] = {}
    for _, status in data.failed:
        failed[status] = failed.get(status, 0) + 1
    return {
        "file": path.name,
        "start": data.start,
        "stop": data.stop,
        "kept": len(data.kept),
        "failed": failed,
        "sha256": file_sha256(path),
        "runtime_s": data.runtime_s,
    }


def label_from(f: h5py.File) -> np.ndarray:
    """A shard's ``label_from`` column ``(M,)`` str; shards written before it existed: all "cvx"."""
    if "label_from" in f:
        return f["label_from"].asstr()[:]
    return np.full(len(f["index"]), "cvx", dtype=object)


def read_shard(path: Path) -> ShardData:
    """A shard file back as the :class:`ShardData` a worker produced (the inverse of
    :func:`write_shard`; the caller checks the file first, :func:`check_shard`)."""
    with h5py.File(path, "r") as f:
        a = dict(f.attrs)
        shard_id = int(Path(path).stem.rsplit("-", 1)[1])  # shard-NNNNNN.h5
        data = ShardData(
            str(a["scenario"]), int(a["seed"]), shard_id, int(a["start"]), int(a["stop"])
        )
        off = f["offset"][:]
        top = {
            k: f[k][:] for k in ("index", "chief", "dt", "x0", "xf")
        }  # whole columns: one read each
        top["problem"], top["label_from"] = f["problem"].asstr()[:], label_from(f)
        groups = {
            m: {k: (f[m][k].asstr()[:] if k == "status" else f[m][k][:]) for k in f[m]}
            for m in METHODS
        }

        def method(m: str, j: int) -> MethodRecord:
            g, rows = groups[m], slice(off[j], off[j + 1])
            return MethodRecord(
                states=g["states"][rows],
                controls=g["controls"][rows],
                violated=g["violated"][rows],
                cost=float(g["cost"][j]),
                c1=int(g["c1"][j]),
                iterations=int(g["iterations"][j]),
                converged=bool(g["converged"][j]),
                status=str(g["status"][j]),
                runtime_s=float(g["runtime_s"][j]),
            )

        for j in range(len(top["index"])):
            data.kept.append(
                InstanceRecord(
                    index=int(top["index"][j]),
                    problem_json=str(top["problem"][j]),
                    chief=top["chief"][j],
                    dt=float(top["dt"][j]),
                    x0=top["x0"][j],
                    xf=top["xf"][j],
                    cvx=method("cvx", j),
                    scp=method("scp", j),
                    label_from=str(top["label_from"][j]),
                )
            )
        data.failed = [
            (int(i), str(s)) for i, s in zip(f["failed/index"][:], f["failed/status"].asstr()[:])
        ]
    return data


def check_shard(path: Path, scenario: str, seed: int, start: int, stop: int) -> None:
    """Raise DatasetError (naming the file) unless ``path`` is a readable shard of this dataset."""
    try:
        with h5py.File(path, "r") as f:
            a = dict(f.attrs)
            if a.get("format") != SHARD_FORMAT:
                raise DatasetError(f"{path.name}: not a tradespace dataset shard")
            got = (str(a["scenario"]), int(a["seed"]), int(a["start"]), int(a["stop"]))
            if got != (scenario, seed, start, stop):
                raise DatasetError(
                    f"{path.name}: belongs to another dataset (scenario, seed, range = {got}, "
                    f"expected {(scenario, seed, start, stop)})"
                )
            n = f["n_steps"][:]
            if f["offset"][-1] != n.sum() or f["scp/states"].shape[0] != n.sum():
                raise DatasetError(f"{path.name}: inconsistent step arrays")
    except DatasetError:
        raise
    except Exception as exc:  # noqa: BLE001 - any read failure means the file is unusable
        raise DatasetError(f"{path.name}: unreadable shard ({type(exc).__name__}: {exc})") from None


# ----- manifest ----------------------------------------------------------------------------------


def manifest_fidelity(manifest: dict) -> str:
    """The model a dataset's labels were solved on (manifests from before the field: linear)."""
    return str(manifest.get("fidelity", "linear"))


def manifest_chiefs(manifest: dict) -> str:
    """How a dataset's elliptic chiefs were drawn (manifests from before the field: the grid)."""
    return str(manifest.get("chiefs", "grid"))


def read_manifest(directory: Path) -> dict[str, Any] | None:
    path = Path(directory) / "manifest.json"
    if not path.exists():
        return None
    try:
        manifest = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{path}: unreadable manifest ({exc})") from None
    if manifest.get("format") != MANIFEST_FORMAT:
        raise DatasetError(f"{path}: not a tradespace dataset manifest")
    return manifest


def write_manifest(directory: Path, manifest: dict[str, Any]) -> None:
    atomic_write_bytes(
        Path(directory) / "manifest.json", (json.dumps(manifest, indent=1) + "\n").encode()
    )


def manifest_hash(directory: Path) -> str:
    """SHA-256 of the manifest's shard checksums: identifies the exact data a model was trained on."""
    manifest = read_manifest(directory)
    if manifest is None:
        raise DatasetError(f"{directory}: no manifest.json (not a dataset directory)")
    entries = sorted((s["file"], s["sha256"]) for s in manifest["shards"].values())
    return hashlib.sha256(
        json.dumps([manifest["scenario"], manifest["seed"], entries]).encode()
    ).hexdigest()
