"""Catalog sweep: rank candidate targets by the Δv ART predicts over a range of flight times.

Every target gets the same relative boundary conditions (the servicer's start, by default the
representative scenario's mean element offsets, which are the same kind of approach about every
target: :class:`tradespace.scenarios.Start`; and the terminal RTN waypoint) and the same flight
times; for each (target, flight time) the pipeline is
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

from tradespace import roe
from tradespace.atomic import atomic_write, atomic_write_text
from tradespace.fidelity import DEFAULT_FIDELITY, PAPER_FIDELITY
from tradespace.mission.catalog import CatalogEntry
from tradespace.mission.pareto import MAX_MEAN_ANOMALY_OFFSET_RAD, TradeSpec
from tradespace.optimize.result import MethodResult
from tradespace.scenarios import Start

CHUNK_TARGETS = 25  # targets per task: a rollout batch of 25 × count trajectories


@dataclass(frozen=True)
class SweepSpec:
    """The study applied to every target: the servicer's start (element offsets or a·eROE, m,
    resolved per target: :class:`tradespace.scenarios.Start`), xf_rtn m and m/s, flight times s."""

    start: Start
    xf_rtn: np.ndarray
    tof_min_s: float
    tof_max_s: float
    count: int
    refine: bool = False
    # The model the refinement and c₁ use (tradespace.mission.pipeline). None: mean-j2 with
    # ``refine`` (what a user flies), linear without: an unrefined sweep is a screening by ART's Δv,
    # and its c₁ then counts the rollout's violations on the LTV model it was rolled out on (25 %
    # of an unrefined sweep's time went to the exact drift model).
    fidelity: str | None = None

    def __post_init__(self):
        if self.fidelity is None:
            object.__setattr__(
                self, "fidelity", DEFAULT_FIDELITY if self.refine else PAPER_FIDELITY
            )

    def trade(self, entry: CatalogEntry) -> TradeSpec:
        return TradeSpec(
            entry.elements,
            self.start.x0(entry.elements),
            self.xf_rtn,
            self.tof_min_s,
            self.tof_max_s,
            self.count,
            name=entry.name,
        )


def validate(
    spec: SweepSpec,
    ckpt,
    a_range_km: tuple[float, float],
    e_range: tuple[float, float],
    entries: list[CatalogEntry],
    force: bool = False,
) -> list[str]:
    """Validate a sweep before any work, as :func:`tradespace.mission.pareto.validate` does a study
    (the first target's horizons are every target's); the trained-range test covers the a and e
    filters and the flight times. Returns the warnings (issues under ``force``, and how many
    targets the start state does not fit: :func:`start_offsets`)."""
    trade = spec.trade(entries[0])
    ckpt.config.check_horizon(
        max(p.n_steps for p in trade.problems()), trade.dt, what="the longest flight time"
    )
    found = ckpt.trained_range.admit(
        a_range_km, e_range, (spec.tof_min_s / 3600, spec.tof_max_s / 3600), force
    )
    dM = np.abs(start_offsets(spec, entries))
    bad = dM > MAX_MEAN_ANOMALY_OFFSET_RAD
    if bad.any():
        e = np.array([float(t.elements.e) for t in entries])[bad]
        found.append(
            f"{int(bad.sum())} of {len(entries)} targets (e {e.min():.3g} .. {e.max():.3g}) need the servicer's "
            f"mean anomaly more than {MAX_MEAN_ANOMALY_OFFSET_RAD:g} rad from the target's for this start "
            f"state (up to {dM.max():.2f} rad; trained: 0.03): the linear models are first order in it, so "
            f"their Δv are unreliable (column start_dM_rad in sweep.csv; --e-range or --initial-elements avoid it)"
        )
    return found


def start_offsets(spec: SweepSpec, entries: list[CatalogEntry]) -> np.ndarray:
    """Per target ``(T,)``: the servicer's mean-anomaly offset (rad) that the start state implies
    (:func:`tradespace.roe.eroe_mean_anomaly_offset`; large on near-circular targets)."""
    if spec.start.form == "elements":  # the offsets' own δM, whatever the target
        return np.full(len(entries), spec.start.values[5])
    return np.array(
        [
            float(
                roe.eroe_mean_anomaly_offset(
                    t.elements, spec.start.x0(t.elements) / float(t.elements.a)
                )
            )
            if float(t.elements.e) > 0.0
            else np.inf
            for t in entries
        ]
    )  # e = 0: no eROE at all


@dataclass
class SweepPoint:
    """One flight time of one target: the records of CVX, the ART rollout and, with refinement,
    ART-SCP (``scp``); None where a method did not run (CVX infeasible: nothing after it)."""

    tof_h: float
    n_steps: int
    cvx: MethodResult | None
    art: MethodResult | None = None
    scp: MethodResult | None = None


@dataclass
class TargetResult:
    """One target: its elements (a km, i deg) and one :class:`SweepPoint` per flight time."""

    norad_id: int
    name: str
    a_km: float
    e: float
    i_deg: float
    points: list[SweepPoint] = field(default_factory=list)
    refined: bool = False
    status: str = "ok"
    start_dM_rad: float = float(
        "nan"
    )  # the servicer's mean-anomaly offset the start state implies (start_offsets)

    @property
    def tof_h(self) -> list[float]:
        return [p.tof_h for p in self.points]

    def costs(self, method: str) -> np.ndarray:
        """Σ‖Δv‖ (m/s) of ``method`` ("cvx", "art", "scp") per flight time; NaN where it did not
        run or has no finite cost (an unconverged SCP keeps its cost: see ``converged``)."""
        return np.array(
            [np.nan if getattr(p, method) is None else getattr(p, method).cost for p in self.points]
        )

    def converged(self) -> np.ndarray:
        """Per flight time: whether the refinement converged (all False without refinement)."""
        return np.array([p.scp is not None and p.scp.converged for p in self.points], dtype=bool)

    @property
    def best_source(self) -> str:
        """What :meth:`best` is: "art-scp" (the converged refinement) with refinement, else "art"
        (the rollout's delivered Δv, after its terminal closing and safety repair)."""
        return "art-scp" if self.refined else "art"

    def best(self) -> tuple[float, float]:
        """(lowest Δv m/s, its flight time h): refined and converged if refined, else ART's."""
        dv = (
            np.where(self.converged(), self.costs("scp"), np.nan)
            if self.refined
            else self.costs("art")
        )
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
        res = TargetResult(
            entry.norad_id,
            entry.name,
            float(oe.a) / 1e3,
            float(oe.e),
            float(np.degrees(oe.i)),
            refined=task.spec.refine,
            start_dM_rad=float(start_offsets(task.spec, [entry])[0]),
        )
        results.append(res)
        try:
            mine = task.spec.trade(entry).problems()
        except ValueError as exc:
            res.status = f"failed: {exc}"
            continue
        problems += mine
        owner += [res] * len(mine)
    stages = pipeline.Stages(
        art_scp=task.spec.refine,
        precision=task.precision,
        trajectories=False,
        fidelity=task.spec.fidelity,
        cvx_c1=False,
    )
    for res, o in zip(owner, pipeline.run(problems, ckpt, stages).outcomes):
        res.points.append(
            SweepPoint(
                o.problem.tof / 3600,
                o.problem.n_steps,
                o.result("cvx"),
                o.result("art"),
                o.result("art_scp"),
            )
        )
        if o.error and res.status == "ok":
            res.status = f"failed: {o.error}"
    for res in results:
        if res.status == "ok" and not any(np.isfinite(res.costs("cvx"))):
            res.status = "infeasible: no flight time admits a transfer within the control bound"
    return results


@dataclass
class SweepResult:
    spec: SweepSpec
    targets: list[TargetResult]  # ranked
    elapsed_s: float
    workers: str


def sweep(
    entries: list[CatalogEntry],
    spec: SweepSpec,
    model_dir: str,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    precision: str = "fp32",
    chunk_targets: int = CHUNK_TARGETS,
) -> SweepResult:
    """Run the study on every entry in parallel and rank the targets (see the module docstring)."""
    from tradespace.parallel import default_workers, run_tasks

    t0 = time.perf_counter()
    chunks = [entries[i : i + chunk_targets] for i in range(0, len(entries), chunk_targets)]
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
    out.sort(
        key=lambda r: (
            not np.isfinite(r.best()[0]),
            r.best()[0] if np.isfinite(r.best()[0]) else 0.0,
            r.norad_id,
        )
    )
    where = f"Dask {scheduler}" if scheduler else f"{workers or default_workers()} local processes"
    return SweepResult(spec, out, time.perf_counter() - t0, where)


def write_csv(result: SweepResult, path: Path) -> Path:
    """One row per target, ranked: best Δv, its flight time and what it is (``best_dv_source``:
    "art-scp", the converged refinement, or "art", the rollout), the status, the start state's
    servicer mean-anomaly offset (``start_dM_rad``: beyond ±0.1 rad the numbers are unreliable,
    :func:`check`), then Δv and c₁ at each flight time."""
    n_tof = max((len(t.tof_h) for t in result.targets), default=0)
    tofs = next((t.tof_h for t in result.targets if len(t.tof_h) == n_tof), [])
    refined = result.spec.refine
    header = [
        "rank",
        "norad_id",
        "name",
        "a_km",
        "e",
        "i_deg",
        "best_dv_mps",
        "best_tof_h",
        "best_dv_source",
        "status",
        "start_dM_rad",
    ]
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
        row = [
            rank,
            t.norad_id,
            t.name,
            f"{t.a_km:.3f}",
            f"{t.e:.6f}",
            f"{t.i_deg:.4f}",
            fmt(dv),
            fmt(tof),
            t.best_source if np.isfinite(dv) else "",
            t.status,
            fmt(t.start_dM_rad),
        ]
        for p in t.points:
            row += [
                fmt(np.nan if p.art is None else p.art.cost),
                "" if p.art is None else p.art.c1,
                fmt(np.nan if p.cvx is None else p.cvx.cost),
            ]
            if refined:
                row += [
                    fmt(np.nan if p.scp is None else p.scp.cost),
                    int(p.scp is not None and p.scp.converged),
                ]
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
        ax1.scatter(
            a[~ok], e[~ok], marker="x", color="tab:red", s=14, label="no feasible flight time"
        )
        ax1.legend(fontsize=8)
    ax1.set_xlabel("a [km]")
    ax1.set_ylabel("e")
    ax1.set_title(f"{len(result.targets)} candidate targets")
    ax1.grid(alpha=0.3)
    key = "scp" if result.spec.refine else "art"
    for t in [t for t in result.targets if np.isfinite(t.best()[0])][:top]:
        ax2.plot(t.tof_h, t.costs(key), "o-", ms=3, label=f"{t.name or t.norad_id} ({t.norad_id})")
    ax2.set_xlabel("flight time [h]")
    ax2.set_ylabel(("refined" if result.spec.refine else "ART-predicted") + " Δv [m/s]")
    ax2.set_title(f"top {top} targets")
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=6, ncol=2)
    return save(fig, path)


def write_html(result: SweepResult, png: Path, path: Path, top: int = 20) -> Path:
    """sweep.html: one self-contained page (offline) with the interactive targets in (a, e), the
    ranking's first ``top`` rows and the PNG."""
    import base64
    import html

    from tradespace.mission import interactive

    esc = html.escape
    rows = []
    for rank, t in enumerate(result.targets[:top], 1):
        dv, tof = t.best()
        rows.append(
            f"<tr><td>{rank}</td><td>{t.norad_id}</td><td>{esc(t.name)}</td><td>{t.a_km:.1f}</td>"
            f"<td>{t.e:.4f}</td><td>{'' if not np.isfinite(dv) else f'{dv:.3f}'}</td>"
            f"<td>{'' if not np.isfinite(tof) else f'{tof:.2f}'}</td><td>{esc(t.status)}</td></tr>"
        )
    body = f"""<h1>Catalog sweep: {len(result.targets)} targets ranked by {"refined" if result.spec.refine else "ART-predicted"} Δv</h1>
{interactive.sweep_figure(result)}
<h2>Ranking (first {min(top, len(result.targets))}; all in sweep.csv)</h2>
<table><thead><tr><th>rank</th><th>NORAD</th><th>name</th><th>a [km]</th><th>e</th><th>best Δv [m/s]</th>
<th>at t_f [h]</th><th>status</th></tr></thead><tbody>{"".join(rows)}</tbody></table>
<p>Best Δv: {"the converged ART-SCP refinement" if result.spec.refine else "ART's delivered rollout (after its terminal closing and safety repair), not refined"}.</p>
<p>Every target's start: {esc(result.spec.start.describe())}; terminal waypoint RTN {esc(", ".join(f"{v:g}" for v in result.spec.xf_rtn))} (m, m/s).</p>
<h2>Figure</h2>
<img alt="sweep" src="data:image/png;base64,{base64.b64encode(Path(png).read_bytes()).decode()}"/>"""
    doc = interactive.page(f"tradespace sweep: {len(result.targets)} targets", body)
    atomic_write_text(path, doc)
    return path
