"""Catalog sweep: rank candidate targets by the Δv ART predicts over a range of flight times.

Every target gets the same relative boundary conditions (the servicer's initial a·eROE and the
terminal RTN waypoint) and the same flight times; for each (target, flight time) the pipeline is
the one of :mod:`tradespace.mission.pareto`: CVX (the RTG's initial value), the ART rollout, the
passive-safety check c₁ of the rollout and, with ``refine``, SCvx* from the rollout.

Parallel over targets: targets are cut into chunks; each chunk is one task that runs the whole
pipeline (its ART rollout is one batch over all its targets and flight times) on a local worker
process or a Dask worker (:mod:`tradespace.parallel`). Each worker loads the checkpoint itself and
uses one torch thread, so K workers use K cores. A target whose dynamics or solvers fail is kept
in the results with its reason, never dropped silently and never fatal for the others.

Ranking: by the lowest predicted Δv over the flight times (the refined, converged SCP Δv with
``refine``); ties and failed targets last.
"""

from __future__ import annotations

import csv
import io
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tradespace.atomic import atomic_write
from tradespace.mission.catalog import CatalogEntry
from tradespace.mission.pareto import TradeSpec

CHUNK_TARGETS = 25  # targets per task: a rollout batch of 25 × count trajectories


@dataclass(frozen=True)
class SweepSpec:
    """The study applied to every target: x0 a·eROE m, xf_rtn m and m/s, flight times s."""

    x0: np.ndarray
    xf_rtn: np.ndarray
    tof_min_s: float
    tof_max_s: float
    count: int
    refine: bool = False

    def trade(self, entry: CatalogEntry) -> TradeSpec:
        return TradeSpec(entry.elements, self.x0, self.xf_rtn, self.tof_min_s, self.tof_max_s, self.count,
                         name=entry.name)


@dataclass
class TargetResult:
    """One target: per flight time (lists of equal length) the CVX Δv, the ART Δv and c₁, and with
    refinement the SCP Δv and whether it converged (Δv in m/s; NaN where a method failed)."""

    norad_id: int
    name: str
    a_km: float
    e: float
    i_deg: float
    tof_h: list[float] = field(default_factory=list)
    n_steps: list[int] = field(default_factory=list)
    cvx_dv: list[float] = field(default_factory=list)
    art_dv: list[float] = field(default_factory=list)
    art_c1: list[int] = field(default_factory=list)
    scp_dv: list[float] = field(default_factory=list)
    scp_converged: list[bool] = field(default_factory=list)
    status: str = "ok"

    def best(self) -> tuple[float, float]:
        """(lowest Δv m/s, its flight time h): refined and converged if refined, else ART's."""
        if self.scp_dv:
            dv = np.where(self.scp_converged, self.scp_dv, np.nan)
        else:
            dv = np.asarray(self.art_dv, dtype=float)
        if dv.size == 0 or not np.any(np.isfinite(dv)):
            return float("nan"), float("nan")
        j = int(np.nanargmin(dv))
        return float(dv[j]), float(self.tof_h[j])


@dataclass(frozen=True)
class SweepTask:
    entries: list[CatalogEntry]
    spec: SweepSpec
    model_dir: str
    precision: str = "fp32"


def run_chunk(task: SweepTask) -> list[TargetResult]:
    """The whole pipeline for one chunk of targets (a worker's task; loads the model itself)."""
    import torch

    from tradespace.mission import pipeline
    from tradespace.model.checkpoint import load

    torch.set_num_threads(1)
    ckpt = load(task.model_dir)
    results, problems, owner = [], [], []  # owner[j]: the result that problem j belongs to
    for entry in task.entries:
        oe = entry.elements
        res = TargetResult(entry.norad_id, entry.name, float(oe.a) / 1e3, float(oe.e), float(np.degrees(oe.i)))
        results.append(res)
        try:
            mine = task.spec.trade(entry).problems()
        except ValueError as exc:
            res.status = f"failed: {exc}"
            continue
        problems += mine
        owner += [res] * len(mine)
    outcomes, _ = pipeline.run(problems, ckpt, art_scp=task.spec.refine, precision=task.precision)
    nan = float("nan")
    for res, o in zip(owner, outcomes):
        res.tof_h.append(o.problem.tof / 3600)
        res.n_steps.append(o.problem.n_steps)
        res.cvx_dv.append(o.cvx.cost if o.cvx is not None and o.cvx.ok else nan)
        res.art_dv.append(nan if o.art is None else float(o.art.cost))
        res.art_c1.append(-1 if o.art is None else int(o.art.violations))
        if task.spec.refine:
            scp = o.art_scp
            res.scp_dv.append(float(scp.cost) if scp is not None and np.isfinite(scp.cost) else nan)
            res.scp_converged.append(scp is not None and bool(scp.converged))
        if o.error and res.status == "ok":
            res.status = f"failed: {o.error}"
    for res in results:
        if res.status == "ok" and not any(np.isfinite(res.cvx_dv)):
            res.status = "infeasible: no flight time admits a transfer within the control bound"
    return results


@dataclass
class SweepResult:
    spec: SweepSpec
    targets: list[TargetResult]  # ranked
    elapsed_s: float
    workers: str


def sweep(entries: list[CatalogEntry], spec: SweepSpec, model_dir: str, workers: int | None = None,
          scheduler: str | None = None, progress: bool = True, precision: str = "fp32",
          chunk_targets: int = CHUNK_TARGETS) -> SweepResult:
    """Run the study on every entry in parallel and rank the targets (see the module docstring)."""
    from tradespace.parallel import default_workers, run_tasks

    t0 = time.perf_counter()
    chunks = [entries[i:i + chunk_targets] for i in range(0, len(entries), chunk_targets)]
    tasks = [SweepTask(c, spec, str(model_dir), precision) for c in chunks]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(entries), unit="target", desc="sweep", smoothing=0.1)
    out: list[TargetResult] = []
    try:
        for chunk_result in run_tasks(run_chunk, tasks, workers=workers, scheduler=scheduler):
            out.extend(chunk_result)
            if bar is not None:
                bar.update(len(chunk_result))
    finally:
        if bar is not None:
            bar.close()
    out.sort(key=lambda r: (not np.isfinite(r.best()[0]), r.best()[0] if np.isfinite(r.best()[0]) else 0.0,
                            r.norad_id))
    where = f"Dask {scheduler}" if scheduler else f"{workers or default_workers()} local processes"
    return SweepResult(spec, out, time.perf_counter() - t0, where)


def write_csv(result: SweepResult, path: Path) -> Path:
    """One row per target, ranked: best Δv and flight time, then Δv and c₁ at each flight time."""
    n_tof = max((len(t.tof_h) for t in result.targets), default=0)
    tofs = next((t.tof_h for t in result.targets if len(t.tof_h) == n_tof), [])
    refined = result.spec.refine
    header = ["rank", "norad_id", "name", "a_km", "e", "i_deg", "best_dv_mps", "best_tof_h", "status"]
    for tof in tofs:
        header += [f"art_dv_{tof:.2f}h", f"art_c1_{tof:.2f}h", f"cvx_dv_{tof:.2f}h"]
        if refined:
            header += [f"scp_dv_{tof:.2f}h", f"scp_converged_{tof:.2f}h"]
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(header)
    fmt = lambda v: "" if not np.isfinite(v) else f"{v:.4f}"  # noqa: E731
    for rank, t in enumerate(result.targets, 1):
        dv, tof = t.best()
        row = [rank, t.norad_id, t.name, f"{t.a_km:.3f}", f"{t.e:.6f}", f"{t.i_deg:.4f}", fmt(dv), fmt(tof), t.status]
        for k in range(len(t.tof_h)):
            row += [fmt(t.art_dv[k]), t.art_c1[k] if t.art_c1[k] >= 0 else "", fmt(t.cvx_dv[k])]
            if refined:
                row += [fmt(t.scp_dv[k]) if t.scp_dv else "", int(t.scp_converged[k]) if t.scp_dv else ""]
        w.writerow(row)
    text = buf.getvalue()
    atomic_write(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))
    return path


def plot(result: SweepResult, path: Path, top: int = 10) -> Path:
    """Left: targets in (a, e), coloured by their best Δv. Right: Δv against flight time of the top ones."""
    from tradespace.plotting import pyplot, save

    plt = pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.6))
    best = np.array([t.best()[0] for t in result.targets])
    a = np.array([t.a_km for t in result.targets])
    e = np.array([t.e for t in result.targets])
    ok = np.isfinite(best)
    if ok.any():
        sc = ax1.scatter(a[ok], e[ok], c=best[ok], cmap="viridis_r", s=14)
        fig.colorbar(sc, ax=ax1, label="best predicted Δv [m/s]")
    if (~ok).any():
        ax1.scatter(a[~ok], e[~ok], marker="x", color="tab:red", s=14, label="no feasible flight time")
        ax1.legend(fontsize=8)
    ax1.set_xlabel("a [km]")
    ax1.set_ylabel("e")
    ax1.set_title(f"{len(result.targets)} candidate targets")
    ax1.grid(alpha=0.3)
    key = "scp_dv" if result.spec.refine else "art_dv"
    for t in [t for t in result.targets if np.isfinite(t.best()[0])][:top]:
        ax2.plot(t.tof_h, getattr(t, key), "o-", ms=3, label=f"{t.name or t.norad_id} ({t.norad_id})")
    ax2.set_xlabel("flight time [h]")
    ax2.set_ylabel(("refined" if result.spec.refine else "ART-predicted") + " Δv [m/s]")
    ax2.set_title(f"top {top} targets")
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=6, ncol=2)
    return save(fig, path)
