"""The paper's RQ1/RQ2 experiments: CVX-SCP against ART-SCP on test scenarios disjoint from training.

Experiments (``EXPERIMENTS``): ``leo`` and ``elliptic`` draw ``scenarios.sample(scenario, seed, i)``
with a seed other than the model's training seed; ``debris`` takes catalog objects as chiefs with
the elliptic scenario's boundary conditions (``scenarios.elliptic_problem``).

Per scenario (one JSON-able record, see :func:`evaluate_scenarios`): CVX, c₁ of the CVX solution,
the ART rollout (RTG₀ = CVX cost), CVX-SCP and ART-SCP (cost, converged, iterations, runtime, c₁).

Debris sampling (the paper: "targets are chosen in proportion to the logarithmic density across
semimajor axis and eccentricity within each (a, e) grid cell"). Reading fixed here: objects with
6500 < a < 10000 km and 1e-3 < e < 0.3 are binned on ``DEBRIS_GRID`` (a linear, e logarithmic);
a cell holding n_c objects is drawn with probability ∝ log(1 + n_c), uniformly among its objects,
i.e. object weight log(1 + n_c)/n_c; ``DEBRIS_TARGETS`` objects are drawn without replacement. The
sampled cell density is then ~ the logarithm of the raw one. Scenario i takes object
``rng(seed, i).integers(500)`` as its chief and ``elliptic_problem(seed, i, chief)``.

Runner (:func:`run`): chunks of consecutive indices are independent tasks
(:func:`tradespace.parallel.run_tasks`); each finished chunk is written atomically to
``OUT/chunks/<start>-<stop>.json``; ``OUT/manifest.json`` pins experiment, seed, model weights and
(debris) catalog, and must match on resume. ``--count`` may grow on resume: only indices not yet in
a chunk file are solved. The optional checks (Monte Carlo of the chance constraint, nonlinear
two-body + J2 flight) run afterwards on the first K converged ART-SCP scenarios by index, each
written to ``OUT/checks/<index>.json``.

Summary (:func:`summarize`): c₁ bins ``C1_BINS`` of the CVX solution; per bin and overall the SCP
success rate (converged / scenarios whose CVX solved), median ΔJ = J_SCP − J_CVX and iterations
over converged runs. Median cost is reported on the scenarios where BOTH methods converged (the
comparison) and over each method's own converged set. Cost prediction: J* = lowest converged SCP
cost of the scenario; relative offsets (J − J*)/J* of ART and CVX.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from tradespace import roe, scenarios
from tradespace.atomic import atomic_write
from tradespace.orbits import OrbitalElements, elements_to_rv
from tradespace.scenarios import Problem

EXPERIMENTS: tuple[str, ...] = ("leo", "elliptic", "debris")
SCENARIO_OF = {"leo": "leo", "elliptic": "elliptic", "debris": "elliptic"}
DEFAULT_SEED = 1000
CHUNK_SIZE = 20  # scenarios per task and per chunk file
C1_BINS: tuple[tuple[int, int | None], ...] = ((0, 0), (1, 2), (3, 5), (6, 10), (11, 20), (21, None))
"""CVX c₁ bins, inclusive; None: no upper bound."""
MIN_BIN_SAMPLES = 30  # a bin's success rates enter the targets only from this many scenarios
DEBRIS_A_RANGE_M = (6.5e6, 1.0e7)
DEBRIS_E_RANGE = (1e-3, 0.3)
DEBRIS_TARGETS = 500
DEBRIS_GRID = (14, 15)  # (a bins, linear, 250 km wide; e bins, logarithmic)
MC_SAMPLES = 20_000  # Monte Carlo samples per constrained maneuver (binomial s.e. at Δ = 0.003: 3.9e-4)
_DEBRIS_SALT = 31
_MC_SALT = 32
FORMAT = "tradespace-evaluation"
VERSION = 1


class EvaluationError(Exception):
    """A user-facing problem with an evaluation directory or its inputs (one line)."""


# ----- scenarios -------------------------------------------------------------------------------

@dataclass(frozen=True)
class DebrisTarget:
    """A catalog object used as chief: NORAD id, name, mean elements (SI)."""

    norad_id: int
    name: str
    elements: OrbitalElements

    def to_dict(self) -> dict[str, Any]:
        oe = self.elements
        return {"norad_id": self.norad_id, "name": self.name, "a_km": float(oe.a) / 1e3, "e": float(oe.e),
                "i_deg": float(np.degrees(oe.i)), "raan_deg": float(np.degrees(oe.raan)),
                "argp_deg": float(np.degrees(oe.argp)), "M_deg": float(np.degrees(oe.M))}


@dataclass(frozen=True)
class ScenarioSource:
    """How scenario ``index`` of an experiment is built (picklable; sent to every task)."""

    experiment: str
    seed: int
    targets: tuple[DebrisTarget, ...] = ()

    def target_index(self, index: int) -> int | None:
        """Debris: which of ``targets`` is the chief of scenario ``index`` (a function of (seed, index))."""
        if self.experiment != "debris":
            return None
        rng = np.random.default_rng(np.random.SeedSequence([int(self.seed), int(index), _DEBRIS_SALT]))
        return int(rng.integers(len(self.targets)))

    def problem(self, index: int) -> Problem:
        if self.experiment == "debris":
            return scenarios.elliptic_problem(self.seed, index, chief=self.targets[self.target_index(index)].elements)
        return scenarios.sample(SCENARIO_OF[self.experiment], self.seed, index)


def debris_cells(a_m: np.ndarray, e: np.ndarray, grid: tuple[int, int] = DEBRIS_GRID) -> np.ndarray:
    """Flat (a, e) grid cell index ``(n,)`` of objects ``a_m`` (m) and ``e``, both ``(n,)``, on the
    debris range: a linear, e logarithmic (``grid`` = (a bins, e bins))."""
    a_edges = np.linspace(*DEBRIS_A_RANGE_M, grid[0] + 1)
    e_edges = np.geomspace(*DEBRIS_E_RANGE, grid[1] + 1)
    ia = np.clip(np.searchsorted(a_edges, a_m, side="right") - 1, 0, grid[0] - 1)
    ie = np.clip(np.searchsorted(e_edges, e, side="right") - 1, 0, grid[1] - 1)
    return ia * grid[1] + ie


def debris_weights(a_m: np.ndarray, e: np.ndarray, grid: tuple[int, int] = DEBRIS_GRID) -> np.ndarray:
    """Sampling probability ``(n,)`` of each object: log(1 + n_c)/n_c for its cell's count n_c, normalized."""
    cells = debris_cells(a_m, e, grid)
    counts = np.bincount(cells, minlength=grid[0] * grid[1])[cells].astype(float)
    w = np.log1p(counts) / counts
    return w / w.sum()


def sample_debris(entries: list, seed: int, n: int = DEBRIS_TARGETS) -> tuple[DebrisTarget, ...]:
    """``n`` catalog entries (already filtered to the debris range) drawn without replacement with
    :func:`debris_weights`, from ``seed``; all of them if there are fewer."""
    a = np.array([float(x.elements.a) for x in entries])
    e = np.array([float(x.elements.e) for x in entries])
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), _DEBRIS_SALT]))
    pick = np.sort(rng.choice(len(entries), size=min(n, len(entries)), replace=False, p=debris_weights(a, e)))
    return tuple(DebrisTarget(int(entries[j].norad_id), str(entries[j].name), entries[j].elements) for j in pick)


def normalized_entropy(cells: np.ndarray, n_cells: int) -> float:
    """Shannon entropy of the cell histogram divided by log(#occupied cells): 1 is perfectly flat."""
    counts = np.bincount(cells, minlength=n_cells)
    p = counts[counts > 0] / counts.sum()
    return float(-(p * np.log(p)).sum() / np.log(max(len(p), 2)))


# ----- one chunk of scenarios ------------------------------------------------------------------

def _num(x) -> float | None:
    """A JSON number, None for NaN/inf."""
    x = float(x)
    return x if np.isfinite(x) else None


def _method_record(sol, model) -> dict[str, Any]:
    """cost m/s, converged, iterations, runtime s, status and c₁ of one solution."""
    c1 = sol.violations
    if c1 is None and np.all(np.isfinite(sol.states)) and np.all(np.isfinite(sol.controls)):
        c1 = int(model.evaluate(sol.states, sol.controls).c1)
    return {"status": sol.status, "converged": bool(sol.converged), "cost": _num(sol.cost),
            "iterations": int(sol.iterations), "runtime_s": float(sol.runtime_s), "c1": c1}


def evaluate_scenarios(source: ScenarioSource, indices: Iterable[int], ckpt) -> list[dict[str, Any]]:
    """The whole comparison for scenarios ``indices``; one ART rollout batch for all of them.

    Record keys: index, n_steps, tof_s, chief {a_km, e, i_deg}, norad_id (debris), status ("ok",
    "cvx_failed", "failed: …"), and per method cvx, art, cvx_scp, art_scp a dict of
    :func:`_method_record` (art adds terminal_error_m, the rollout's miss before closing).
    """
    from tradespace.mission import pipeline

    records, problems = [], []
    for index in indices:
        p = source.problem(index)
        rec: dict[str, Any] = {"index": int(index), "n_steps": p.n_steps, "tof_s": p.tof,
                               "chief": {"a_km": float(p.chief.a) / 1e3, "e": float(p.chief.e),
                                         "i_deg": float(np.degrees(p.chief.i))}, "status": "ok"}
        t = source.target_index(index)
        if t is not None:
            rec["norad_id"] = source.targets[t].norad_id
        records.append(rec)
        problems.append(p)
    outcomes, _ = pipeline.run(problems, ckpt, art_scp=True, cvx_scp=True)
    for rec, o in zip(records, outcomes):
        if o.error:
            rec["status"] = f"failed: {o.error}"
            continue
        rec["cvx"] = _method_record(o.cvx, o.safety)
        if o.art is None:
            rec["status"] = "cvx_failed"
            continue
        rec["art"] = {**_method_record(o.art, o.safety), "terminal_error_m": o.art_terminal_error,
                      "raw_cost": o.art_raw_dv}
        rec["cvx_scp"] = _method_record(o.cvx_scp, o.safety)
        rec["art_scp"] = _method_record(o.art_scp, o.safety)
    return records


@dataclass(frozen=True)
class ChunkTask:
    """Scenarios start..stop−1 of ``source`` with the checkpoint in ``model_dir``."""

    source: ScenarioSource
    start: int
    stop: int
    model_dir: str


@dataclass
class ChunkResult:
    start: int
    stop: int
    records: list[dict[str, Any]]
    elapsed_s: float  # wall time of the task, s (one core)


def run_chunk(task: ChunkTask) -> ChunkResult:
    """A worker's task: load the model (one torch thread) and evaluate the chunk."""
    import torch

    from tradespace.model.checkpoint import load

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    ckpt = load(task.model_dir)
    records = evaluate_scenarios(task.source, range(task.start, task.stop), ckpt)
    return ChunkResult(task.start, task.stop, records, time.perf_counter() - t0)


# ----- nonlinear flight ------------------------------------------------------------------------

_RTOL = 1e-11
_ATOL = (1e-5, 1e-8)  # m, m/s
SEGMENT_SAMPLES = 9  # range samples per coast arc, ends included
DRIFT_OVERSAMPLE = 4  # drift range samples per interval of the model's drift epochs


def propagate_bodies(r: np.ndarray, v: np.ndarray, duration: float, n_eval: int,
                     j2: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Two-body (+ J2 unless ``j2`` is False) flight of M independent bodies (ECI r m, v m/s, each ``(M, 3)``) over
    ``duration`` s, one DOP853 system so all take the same steps; returns r, v ``(n_eval, M, 3)``
    at ``linspace(0, duration, n_eval)``."""
    from scipy.integrate import solve_ivp

    from tradespace.verification import j2_acceleration

    m = r.shape[0]

    def rhs(_t, y):
        s = y.reshape(m, 6)
        return np.concatenate([s[:, 3:], j2_acceleration(s[:, :3], j2)], axis=1).ravel()

    atol = np.tile(np.r_[np.full(3, _ATOL[0]), np.full(3, _ATOL[1])], m)
    sol = solve_ivp(rhs, (0.0, float(duration)), np.concatenate([r, v], axis=1).ravel(), method="DOP853",
                    rtol=_RTOL, atol=atol, t_eval=np.linspace(0.0, float(duration), n_eval))
    if not sol.success:
        raise RuntimeError(f"integration failed: {sol.message}")
    y = sol.y.T.reshape(n_eval, m, 6)
    return y[..., :3], y[..., 3:]


def osculating_start(chief: OrbitalElements, x0: np.ndarray, kind: str, j2: bool = True,
                     iterations: int = 4) -> tuple[OrbitalElements, np.ndarray]:
    """Osculating chief elements and ROE (dimensionless ``(6,)``) at t_0 whose one-orbit means
    (:func:`tradespace.verification.one_orbit_means`) are ``chief`` and ``x0`` (a·ROE, m): a
    fixed-point iteration on the measured mean (each step one integration over ±0.6 orbit)."""
    from tradespace.orbits import wrap_to_pi
    from tradespace.verification import averaging_window, integrate_pair, one_orbit_means

    target = np.asarray(x0, dtype=float) / float(chief.a)
    c_osc, x_osc = chief, target.copy()
    if not j2:
        return c_osc, x_osc  # Keplerian: mean = osculating
    period = averaging_window(chief, "keplerian")
    # the chief is corrected in nonsingular elements (a, e cos ω, e sin ω, i, Ω, ω + M): with e and ω
    # separately, a near-circular chief's correction can push e below zero
    goal = _nonsingular(chief)
    for _ in range(iterations):
        r_c, v_c = elements_to_rv(c_osc)
        r_d, v_d = elements_to_rv(roe.to_elements(c_osc, x_osc, kind))
        traj = integrate_pair(r_c, v_c, r_d, v_d, -0.6 * period, 0.6 * period)
        c_mean, x_mean = one_orbit_means(traj, [0.0], period, kind)
        dc = goal - _nonsingular(c_mean[0])
        dc[3:] = wrap_to_pi(dc[3:])
        dx = target - x_mean[0]
        dx[1] = wrap_to_pi(dx[1])
        c_osc, x_osc = _from_nonsingular(_nonsingular(c_osc) + dc), x_osc + dx
    return c_osc, x_osc


def _nonsingular(oe: OrbitalElements) -> np.ndarray:
    """(a, e cos ω, e sin ω, i, Ω, ω + M) of one set of elements."""
    a, e, i, raan, w, m = (float(v) for v in oe.as_array())
    return np.array([a, e * np.cos(w), e * np.sin(w), i, raan, w + m])


def _from_nonsingular(z: np.ndarray) -> OrbitalElements:
    from tradespace.orbits import wrap_to_2pi

    e = float(np.hypot(z[1], z[2]))
    w = float(np.arctan2(z[2], z[1]))
    return OrbitalElements(z[0], e, z[3], wrap_to_2pi(z[4]), wrap_to_2pi(w), wrap_to_2pi(z[5] - w))


@dataclass(frozen=True)
class NonlinearCheck:
    """An impulse sequence flown through two-body + J2 (the problem's force model), started from
    the osculating states whose one-orbit means are the problem's chief and x0 (:func:`osculating_start`).

    terminal_miss_m / terminal_velocity_miss_mps: |flown − waypoint| after the last impulse, RTN
    position (m) and velocity (m/s), waypoint Ψ_N x_f; initial_separation_m: |r_RTN(t_0)|, m;
    min_controlled_range_m: closest approach along the controlled coasts, m; min_drift_margin_m:
    min over constrained maneuvers k and drift samples of (range − active radius r_k), m; flags:
    whether the controlled path / any drift enters the keep-out sphere, a drift the active sphere.
    """

    terminal_miss_m: float
    terminal_velocity_miss_mps: float
    initial_separation_m: float
    min_controlled_range_m: float
    controlled_enters_koz: bool
    min_drift_range_m: float
    min_drift_margin_m: float
    drift_enters_active: bool
    drift_enters_koz: bool

    @property
    def relative_miss(self) -> float:
        return self.terminal_miss_m / self.initial_separation_m

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "relative_miss": self.relative_miss}


def fly_impulses(problem: Problem, lin, controls: np.ndarray, model) -> NonlinearCheck:
    """Fly ``controls`` ``(N, 3)`` (RTN Δv, m/s, applied at t_k in the chief's RTN frame) from x0
    (mean a·ROE about the mean chief, see :func:`osculating_start`) and drift after every constrained
    maneuver over τ^s (``model``: the problem's SafetyModel)."""
    chief, x_osc = osculating_start(problem.chief, problem.x0, problem.kind, problem.j2)
    r_c, v_c = elements_to_rv(chief)
    r_d, v_d = elements_to_rv(roe.to_elements(chief, x_osc, problem.kind))
    sep0 = float(np.linalg.norm(roe.eci_to_rtn(r_c, v_c, r_d, v_d)[:3]))
    n = problem.n_steps
    post = np.empty((n, 4, 3))  # post-burn r_c, v_c, r_d, v_d at each t_k
    ranges = []
    for k in range(n):
        v_d = v_d + roe.rtn_to_eci(r_c, v_c, np.r_[0.0, 0.0, 0.0, controls[k]])[1] - v_c
        post[k] = r_c, v_c, r_d, v_d
        if k == n - 1:
            break
        r, v = propagate_bodies(np.stack([r_c, r_d]), np.stack([v_c, v_d]), problem.dt, SEGMENT_SAMPLES, problem.j2)
        ranges.append(np.linalg.norm(roe.eci_to_rtn(r[:, 0], v[:, 0], r[:, 1], v[:, 1])[:, :3], axis=-1))
        r_c, v_c, r_d, v_d = r[-1, 0], v[-1, 0], r[-1, 1], v[-1, 1]
    final = roe.eci_to_rtn(*post[-1])
    target = lin.psi[-1] @ problem.xf
    k_s = model.steps
    n_eval = DRIFT_OVERSAMPLE * (len(model.tau) - 1) + 1
    r, v = propagate_bodies(np.concatenate([post[k_s, 0], post[k_s, 2]]), np.concatenate([post[k_s, 1], post[k_s, 3]]),
                            float(model.tau[-1]), n_eval, problem.j2)
    K = len(k_s)
    drift = np.linalg.norm(roe.eci_to_rtn(r[:, :K], v[:, :K], r[:, K:], v[:, K:])[..., :3], axis=-1)  # (n_eval, K)
    ctrl = np.concatenate(ranges) if ranges else np.array([np.inf])
    koz = problem.safety.r_koz
    margin = drift - model.radius[None, :]
    return NonlinearCheck(
        terminal_miss_m=float(np.linalg.norm(final[:3] - target[:3])),
        terminal_velocity_miss_mps=float(np.linalg.norm(final[3:] - target[3:])),
        initial_separation_m=sep0, min_controlled_range_m=float(ctrl.min()),
        controlled_enters_koz=bool(ctrl.min() < koz), min_drift_range_m=float(drift.min()),
        min_drift_margin_m=float(margin.min()), drift_enters_active=bool(margin.min() < 0),
        drift_enters_koz=bool(drift.min() < koz))


# ----- checks on converged ART-SCP solutions ---------------------------------------------------

@dataclass(frozen=True)
class CheckTask:
    """Re-solve scenario ``index`` (CVX → ART → ART-SCP) and run the requested checks."""

    source: ScenarioSource
    index: int
    model_dir: str
    monte_carlo: bool
    nonlinear: bool


def run_check(task: CheckTask) -> dict[str, Any]:
    """A worker's task: {"index", "art_scp_cost", "monte_carlo"?, "nonlinear"?} (JSON-able)."""
    import torch

    from tradespace.mission import pipeline
    from tradespace.model.checkpoint import load
    from tradespace.optimize.safety import monte_carlo

    torch.set_num_threads(1)
    ckpt = load(task.model_dir)
    p = task.source.problem(task.index)
    (o,), _ = pipeline.run([p], ckpt, art_scp=True)
    if o.art_scp is None:
        return {"index": task.index, "art_scp_cost": None, "converged": False}
    sol, lin, model = o.art_scp, o.lin, o.safety
    out: dict[str, Any] = {"index": task.index, "art_scp_cost": _num(sol.cost), "converged": bool(sol.converged)}
    if not sol.converged:
        return out
    if task.monte_carlo:
        rng = np.random.default_rng(np.random.SeedSequence([task.source.seed, task.index, _MC_SALT]))
        mc = monte_carlo(model, sol.states, sol.controls, MC_SAMPLES, rng=rng)
        out["monte_carlo"] = {"n_samples": mc.n_samples, "delta": mc.delta, "max_per_epoch": mc.max_per_epoch,
                              "max_per_step": mc.max_per_step, "stderr_delta": mc.stderr_delta,
                              "cells_over_delta": int(np.sum(mc.per_epoch > mc.delta)),
                              "cells": int(mc.per_epoch.size)}
    if task.nonlinear:
        try:
            out["nonlinear"] = fly_impulses(p, lin, sol.controls, model).to_dict()
        except (ValueError, RuntimeError) as exc:  # a check that cannot run must not end the evaluation
            out["nonlinear_error"] = str(exc)
    return out


# ----- summary ---------------------------------------------------------------------------------

def bin_label(lo: int, hi: int | None) -> str:
    return f">{lo - 1}" if hi is None else (str(lo) if lo == hi else f"{lo}-{hi}")


def bin_of(c1: int, bins: tuple[tuple[int, int | None], ...] = C1_BINS) -> int:
    """Index of the bin holding c₁."""
    for j, (lo, hi) in enumerate(bins):
        if c1 >= lo and (hi is None or c1 <= hi):
            return j
    raise ValueError(f"c1 = {c1} is in no bin")


def _values(records: list[dict], method: str, key: str) -> np.ndarray:
    return np.array([np.nan if r[method][key] is None else float(r[method][key]) for r in records], dtype=float)


def _median(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.median(x)) if x.size else None


def _stats(x: np.ndarray) -> dict[str, float | None]:
    x = x[np.isfinite(x)]
    if not x.size:
        return {"n": 0, "median": None, "mean": None, "p10": None, "p90": None, "min": None, "max": None}
    return {"n": int(x.size), "median": float(np.median(x)), "mean": float(np.mean(x)),
            "p10": float(np.percentile(x, 10)), "p90": float(np.percentile(x, 90)),
            "min": float(x.min()), "max": float(x.max())}


def _method_stats(records: list[dict], method: str) -> dict[str, Any]:
    """Success rate, ΔJ and iterations of one SCP method over ``records`` (all with CVX solved)."""
    conv = np.array([r[method]["converged"] for r in records], dtype=bool)
    dj = _values(records, method, "cost") - _values(records, "cvx", "cost")
    it = _values(records, method, "iterations")
    return {"n": len(records), "n_converged": int(conv.sum()),
            "success_rate": float(conv.mean()) if records else None,
            "median_delta_j": _median(dj[conv]), "median_iterations": _median(it[conv])}


def bin_records(records: list[dict], bins: tuple[tuple[int, int | None], ...] = C1_BINS) -> list[dict[str, Any]]:
    """Per CVX-c₁ bin: n and, for each SCP method, success rate, median ΔJ (m/s) and iterations
    over its converged runs. ``records``: the "ok" records (CVX solved)."""
    groups: list[list[dict]] = [[] for _ in bins]
    for r in records:
        groups[bin_of(int(r["cvx"]["c1"]), bins)].append(r)
    return [{"label": bin_label(lo, hi), "lo": lo, "hi": hi, "n": len(g),
             "art_scp": _method_stats(g, "art_scp"), "cvx_scp": _method_stats(g, "cvx_scp")}
            for (lo, hi), g in zip(bins, groups)]


def cost_prediction(records: list[dict]) -> dict[str, Any]:
    """ART and CVX as predictors of J* (lowest converged SCP cost): relative offsets (J − J*)/J*,
    absolute offsets (m/s) and the fraction of scenarios where ART is strictly closer to J*.

    Two ART costs: ``art`` is the delivered trajectory's (after the rollout's terminal closing);
    ``art_raw`` the raw rollout's own Δv, before closing (the paper's "ART-inferred control cost";
    NaN for records written before it was recorded).
    """
    j_art, j_cvx = _values(records, "art", "cost"), _values(records, "cvx", "cost")
    j_raw = np.array([np.nan if r["art"].get("raw_cost") is None else float(r["art"]["raw_cost"]) for r in records])
    scp = np.stack([np.where([r[m]["converged"] for r in records], _values(records, m, "cost"), np.nan)
                    for m in ("art_scp", "cvx_scp")]) if records else np.zeros((2, 0))
    has = np.any(np.isfinite(scp), axis=0)
    j_star = np.where(has, np.nanmin(np.where(np.isfinite(scp), scp, np.inf), axis=0), np.nan)
    ok = has & (j_star > 0) & np.isfinite(j_art)
    d_art, d_cvx = (j_art - j_star)[ok], (j_cvx - j_star)[ok]
    out = {"n": int(ok.sum()), "art_relative_offset": _stats(d_art / j_star[ok]),
           "cvx_relative_offset": _stats(d_cvx / j_star[ok]),
           "art_abs_offset_mps": _stats(np.abs(d_art)), "cvx_abs_offset_mps": _stats(np.abs(d_cvx)),
           "fraction_art_closer": float(np.mean(np.abs(d_art) < np.abs(d_cvx))) if ok.any() else None,
           "mean_improvement_mps": float(np.mean(np.abs(d_cvx) - np.abs(d_art))) if ok.any() else None}
    raw = ok & np.isfinite(j_raw)
    d_raw, d_cvx_r = (j_raw - j_star)[raw], (j_cvx - j_star)[raw]
    out.update({"n_raw": int(raw.sum()), "art_raw_relative_offset": _stats(d_raw / j_star[raw]),
                "art_raw_abs_offset_mps": _stats(np.abs(d_raw)),
                "fraction_art_raw_closer": float(np.mean(np.abs(d_raw) < np.abs(d_cvx_r))) if raw.any() else None,
                "mean_improvement_raw_mps": float(np.mean(np.abs(d_cvx_r) - np.abs(d_raw))) if raw.any() else None})
    return out


def _check_summary(checks: list[dict]) -> dict[str, Any]:
    mc = [c["monte_carlo"] for c in checks if "monte_carlo" in c]
    nl = [c["nonlinear"] for c in checks if "nonlinear" in c]
    out: dict[str, Any] = {"nonlinear_errors": [f"{c['index']}: {c['nonlinear_error']}" for c in checks
                                                if "nonlinear_error" in c]}
    if mc:
        mx = np.array([m["max_per_epoch"] for m in mc])
        out["monte_carlo"] = {
            "k": len(mc), "n_samples": mc[0]["n_samples"], "delta": mc[0]["delta"],
            "stderr_delta": mc[0]["stderr_delta"], "max_per_epoch": _stats(mx),
            "trajectories_with_max_le_delta": int(np.sum(mx <= mc[0]["delta"])),
            "trajectories_with_max_le_delta_3se": int(np.sum(mx <= mc[0]["delta"] + 3 * mc[0]["stderr_delta"])),
            "cells_over_delta": int(sum(m["cells_over_delta"] for m in mc)),
            "cells": int(sum(m["cells"] for m in mc)),
            "max_per_step": _stats(np.array([m["max_per_step"] for m in mc]))}
    if nl:
        get = lambda key: np.array([float(x[key]) for x in nl])  # noqa: E731
        out["nonlinear"] = {
            "k": len(nl), "terminal_miss_m": _stats(get("terminal_miss_m")),
            "relative_miss": _stats(get("relative_miss")),
            "terminal_velocity_miss_mps": _stats(get("terminal_velocity_miss_mps")),
            "min_controlled_range_m": float(get("min_controlled_range_m").min()),
            "min_drift_margin_m": float(get("min_drift_margin_m").min()),
            "controlled_enters_koz": int(sum(x["controlled_enters_koz"] for x in nl)),
            "drift_enters_koz": int(sum(x["drift_enters_koz"] for x in nl)),
            "drift_enters_active": int(sum(x["drift_enters_active"] for x in nl))}
    return out


def _target(name: str, threshold: str, measured: Any, met: bool) -> dict[str, Any]:
    return {"name": name, "threshold": threshold, "measured": measured, "met": bool(met)}


def targets(summary: dict[str, Any]) -> list[dict[str, Any]]:
    """The targets to report, each with its measured value and whether it is met (never forced)."""
    art, cvx = summary["art_scp"], summary["cvx_scp"]
    big = [b for b in summary["bins"] if b["n"] >= MIN_BIN_SAMPLES]
    per_bin = {b["label"]: [b["art_scp"]["success_rate"], b["cvx_scp"]["success_rate"]] for b in big}
    out = [_target(f"ART-SCP success >= CVX-SCP in every c1 bin with >= {MIN_BIN_SAMPLES} scenarios",
                   "art >= cvx per bin (needs at least one such bin)", per_bin,
                   bool(big) and all(a >= c for a, c in per_bin.values()))]
    if art["success_rate"] is not None:
        gain = 100.0 * (art["success_rate"] - cvx["success_rate"])
        out.append(_target("ART-SCP success rate >= CVX-SCP + 5 points overall", ">= 5 points",
                           round(gain, 3), gain >= 5.0))
    a_c, c_c = art["median_cost_both"], cvx["median_cost_both"]
    out.append(_target("median ART-SCP cost <= CVX-SCP (scenarios where both converged), m/s", "art <= cvx",
                       [a_c, c_c], a_c is not None and c_c is not None and a_c <= c_c))
    a_i, c_i = art["median_iterations_both"], cvx["median_iterations_both"]
    out.append(_target("median ART-SCP iterations <= CVX-SCP (both converged)", "art <= cvx", [a_i, c_i],
                       a_i is not None and c_i is not None and a_i <= c_i))
    note = "" if SCENARIO_OF[summary["experiment"]] == "elliptic" else " (stated for the elliptic scenarios)"
    for key, what in (("fraction_art_raw_closer", "raw rollout Δv (the paper's ART cost)"),
                      ("fraction_art_closer", "delivered trajectory's Δv (after closing)")):
        frac = summary["cost_prediction"].get(key)
        out.append(_target(f"ART closer to J* than CVX, {what}{note}", ">= 0.70", frac,
                           frac is not None and frac >= 0.70))
    return out


def summarize(records: list[dict], experiment: str, checks: list[dict] | None = None,
              meta: dict[str, Any] | None = None) -> dict[str, Any]:
    """The experiment's summary (JSON-able; see the module docstring and docs/results.md)."""
    ok = [r for r in records if r["status"] == "ok"]
    both = [r for r in ok if r["art_scp"]["converged"] and r["cvx_scp"]["converged"]]
    summary: dict[str, Any] = {"experiment": experiment, **(meta or {}), "scenarios": len(records),
                               "evaluated": len(ok), "cvx_failed": sum(r["status"] == "cvx_failed" for r in records),
                               "failed": sum(r["status"].startswith("failed") for r in records),
                               "both_converged": len(both)}
    for m in ("art_scp", "cvx_scp"):
        st = _method_stats(ok, m)
        conv = [r for r in ok if r[m]["converged"]]
        st["median_cost"] = _median(_values(conv, m, "cost")) if conv else None
        st["median_cost_both"] = _median(_values(both, m, "cost")) if both else None
        st["median_delta_j_both"] = _median(_values(both, m, "cost") - _values(both, "cvx", "cost")) if both else None
        st["median_iterations_both"] = _median(_values(both, m, "iterations")) if both else None
        summary[m] = st
    summary["bins"] = bin_records(ok)
    summary["cost_prediction"] = cost_prediction(ok)
    summary["runtime"] = {m: _stats(_values(ok, m, "runtime_s")) if ok else _stats(np.array([]))
                          for m in ("cvx", "art", "cvx_scp", "art_scp")}
    summary["checks"] = _check_summary(checks or [])
    summary["targets"] = targets(summary)
    return summary


# ----- the resumable runner --------------------------------------------------------------------

@dataclass(frozen=True)
class EvaluationConfig:
    """One ``tradespace evaluate`` run: K checks (Monte Carlo, nonlinear) on converged ART-SCP cases."""

    experiment: str
    count: int
    out: Path
    model_dir: Path
    seed: int = DEFAULT_SEED
    catalog: Path | None = None
    workers: int | None = None
    scheduler: str | None = None
    monte_carlo: int = 20
    nonlinear: int = 20
    chunk_size: int = CHUNK_SIZE
    progress: bool = True


@dataclass
class EvaluationResult:
    summary: dict[str, Any]
    out: Path
    files: list[Path] = field(default_factory=list)
    solved: int = 0  # scenarios solved by this run (the rest came from chunk files)
    notes: list[str] = field(default_factory=list)


def _write_json(path: Path, obj: Any) -> None:
    text = json.dumps(obj, allow_nan=False, indent=None)
    atomic_write(path, lambda tmp: Path(tmp).write_text(text + "\n", encoding="utf-8"))


def _read_json(path: Path) -> Any | None:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None


def _debris_source(cfg: EvaluationConfig) -> tuple[ScenarioSource, dict[str, Any], dict[str, np.ndarray]]:
    """The debris source, its manifest entries and the filtered catalog's (a km, e, i deg) arrays."""
    from tradespace.dataset.store import sha256
    from tradespace.mission.catalog import CatalogError, filter_entries, read_catalog

    if cfg.catalog is None:
        raise EvaluationError("the debris experiment needs --catalog FILE (TLE/3LE or OMM)")
    try:
        catalog = read_catalog(cfg.catalog)
    except CatalogError as exc:
        raise EvaluationError(str(exc)) from None
    entries = filter_entries(catalog.entries, a_range_m=DEBRIS_A_RANGE_M, e_range=DEBRIS_E_RANGE)
    if not entries:
        raise EvaluationError(f"{cfg.catalog}: no object with {DEBRIS_A_RANGE_M[0] / 1e3:g} < a < "
                              f"{DEBRIS_A_RANGE_M[1] / 1e3:g} km and {DEBRIS_E_RANGE[0]:g} < e < {DEBRIS_E_RANGE[1]:g}")
    targets_ = sample_debris(entries, cfg.seed)
    pool = {"a_km": np.array([float(x.elements.a) / 1e3 for x in entries]),
            "e": np.array([float(x.elements.e) for x in entries]),
            "i_deg": np.array([float(np.degrees(x.elements.i)) for x in entries])}
    n_cells = DEBRIS_GRID[0] * DEBRIS_GRID[1]
    ta = np.array([float(t.elements.a) for t in targets_])
    te = np.array([float(t.elements.e) for t in targets_])
    info = {"catalog": str(cfg.catalog), "catalog_sha256": sha256(Path(cfg.catalog)), "read": len(catalog.entries),
            "skipped": len(catalog.errors), "filtered": len(entries), "targets": len(targets_),
            "grid": list(DEBRIS_GRID),
            "entropy_filtered": normalized_entropy(debris_cells(pool["a_km"] * 1e3, pool["e"]), n_cells),
            "entropy_sampled": normalized_entropy(debris_cells(ta, te), n_cells)}
    return ScenarioSource("debris", cfg.seed, targets_), info, pool


def _missing_ranges(done: set[int], count: int, chunk: int) -> list[tuple[int, int]]:
    """[start, stop) runs of indices < count not in ``done``, split at multiples of ``chunk``."""
    out: list[tuple[int, int]] = []
    for i in range(count):
        if i in done:
            continue
        if out and out[-1][1] == i and i % chunk:
            out[-1] = (out[-1][0], i + 1)
        else:
            out.append((i, i + 1))
    return out


def _progress(total: int, desc: str, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, unit="scenario", desc=desc, smoothing=0.1, disable=not enabled or total == 0)


def run(cfg: EvaluationConfig) -> EvaluationResult:
    """Evaluate (or resume) ``cfg.experiment`` into ``cfg.out``: chunks, checks, results.json, figures."""
    from tradespace.dataset.store import sha256
    from tradespace.evaluation import figures
    from tradespace.parallel import run_tasks

    if cfg.experiment not in EXPERIMENTS:
        raise EvaluationError(f"unknown experiment {cfg.experiment!r}; expected one of {', '.join(EXPERIMENTS)}")
    out = Path(cfg.out)
    for d in (out, out / "chunks", out / "checks"):
        try:
            d.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise EvaluationError(f"--out {out}: cannot create {d} ({exc.strerror})") from None
    debris_info, pool = None, None
    if cfg.experiment == "debris":
        source, debris_info, pool = _debris_source(cfg)
    else:
        source = ScenarioSource(cfg.experiment, cfg.seed)
    pinned = {"format": FORMAT, "version": VERSION, "experiment": cfg.experiment, "seed": cfg.seed,
              "model_sha256": sha256(Path(cfg.model_dir) / "model.safetensors")}
    if debris_info is not None:
        pinned["catalog_sha256"] = debris_info["catalog_sha256"]
        pinned["debris_targets"] = [t.norad_id for t in source.targets]
    manifest_path = out / "manifest.json"
    old = _read_json(manifest_path) if manifest_path.exists() else None
    if manifest_path.exists() and old is None:
        raise EvaluationError(f"{manifest_path}: unreadable; not an evaluation directory")
    if old is not None:
        for key, value in pinned.items():
            if old.get(key) != value:
                shown = "the debris targets" if key == "debris_targets" else f"{key} {old.get(key)!r}, not {value!r}"
                raise EvaluationError(f"{out} holds another evaluation ({shown}); use another --out")
    manifest = {**pinned, "model_path": str(cfg.model_dir), "count": max(cfg.count, (old or {}).get("count", 0))}
    _write_json(manifest_path, manifest)
    if debris_info is not None:
        _write_json(out / "debris_targets.json", [t.to_dict() for t in source.targets])

    # ----- chunks: load what exists, solve what is missing
    records: dict[int, dict] = {}
    work_s, work_n = 0.0, 0
    for path in sorted((out / "chunks").glob("*.json")):
        doc = _read_json(path)
        if doc is None:
            continue
        for r in doc["records"]:
            records[int(r["index"])] = r
        work_s += float(doc.get("elapsed_s", 0.0))
        work_n += len(doc["records"])
    missing = _missing_ranges(set(records), cfg.count, cfg.chunk_size)
    tasks = [ChunkTask(source, a, b, str(cfg.model_dir)) for a, b in missing]
    solved = 0
    with _progress(sum(b - a for a, b in missing), f"evaluate {cfg.experiment}", cfg.progress) as bar:
        for res in run_tasks(run_chunk, tasks, workers=cfg.workers, scheduler=cfg.scheduler):
            _write_json(out / "chunks" / f"{res.start:06d}-{res.stop:06d}.json",
                        {"start": res.start, "stop": res.stop, "elapsed_s": res.elapsed_s, "records": res.records})
            for r in res.records:
                records[int(r["index"])] = r
            work_s += res.elapsed_s
            work_n += len(res.records)
            solved += len(res.records)
            bar.update(len(res.records))
    recs = [records[i] for i in range(cfg.count)]

    # ----- checks on the first K converged ART-SCP scenarios
    conv = [r["index"] for r in recs if r["status"] == "ok" and r["art_scp"]["converged"]]
    want_mc, want_nl = set(conv[: cfg.monte_carlo]), set(conv[: cfg.nonlinear])
    checks: dict[int, dict] = {}
    check_tasks = []
    for i in sorted(want_mc | want_nl):
        have = _read_json(out / "checks" / f"{i:06d}.json") or {"index": i}
        checks[i] = have
        need_mc, need_nl = (i in want_mc and "monte_carlo" not in have,
                            i in want_nl and "nonlinear" not in have and "nonlinear_error" not in have)
        if need_mc or need_nl:
            check_tasks.append(CheckTask(source, i, str(cfg.model_dir), need_mc, need_nl))
    with _progress(len(check_tasks), "checks", cfg.progress) as bar:
        for res in run_tasks(run_check, check_tasks, workers=cfg.workers, scheduler=cfg.scheduler):
            merged = {**checks[res["index"]], **res}
            _write_json(out / "checks" / f"{res['index']:06d}.json", merged)
            checks[res["index"]] = merged
            bar.update(1)
    notes = []
    for i, c in sorted(checks.items()):
        if not c.get("converged", True):
            notes.append(f"check of scenario {i}: the re-solved ART-SCP did not converge (not reproducible)")
    use = []
    for i in sorted(want_mc | want_nl):
        c = checks[i]
        use.append({"index": i, **{k: c[k] for k, want in (("monte_carlo", want_mc), ("nonlinear", want_nl))
                                   if i in want and k in c}})

    meta = {"seed": cfg.seed, "count": cfg.count, "model": str(cfg.model_dir), "model_sha256": pinned["model_sha256"],
            "c1_bins": [list(b) for b in C1_BINS],
            "worker_seconds_per_scenario": work_s / work_n if work_n else None}
    if debris_info is not None:
        meta["debris"] = debris_info
    summary = summarize(recs, cfg.experiment, use, meta)
    files = figures.write_all(recs, summary, out, pool=pool,
                              targets=[t.to_dict() for t in source.targets] if pool is not None else None)
    _write_json(out / "results.json", {"manifest": manifest, "summary": summary,
                                       "figures": [p.name for p in files]})
    return EvaluationResult(summary, out, [out / "results.json", *files], solved, notes)


# ----- rendering -------------------------------------------------------------------------------

def _fmt(x: Any, spec: str = ".3f") -> str:
    return "–" if x is None else format(x, spec)


def _pct(x: float | None) -> str:
    return "–" if x is None else f"{100 * x:.1f} %"


def results_markdown(summary: dict[str, Any]) -> str:
    """Markdown tables of a summary (per c₁ bin, overall, cost prediction, checks, targets)."""
    s = summary
    lines = [f"### {s['experiment']}: {s['evaluated']} scenarios (seed {s.get('seed')}, "
             f"{s['cvx_failed']} CVX failures, {s['failed']} failed)", "",
             "| CVX c1 | n | success ART-SCP | success CVX-SCP | median ΔJ ART-SCP [m/s] | median ΔJ CVX-SCP [m/s] "
             "| median iter. ART-SCP | median iter. CVX-SCP |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for b in s["bins"]:
        a, c = b["art_scp"], b["cvx_scp"]
        lines.append(f"| {b['label']} | {b['n']} | {_pct(a['success_rate'])} | {_pct(c['success_rate'])} | "
                     f"{_fmt(a['median_delta_j'])} | {_fmt(c['median_delta_j'])} | {_fmt(a['median_iterations'], '.1f')} "
                     f"| {_fmt(c['median_iterations'], '.1f')} |")
    lines += ["", "| overall | ART-SCP | CVX-SCP |", "|---|---:|---:|"]
    rows = [("success rate", "success_rate", _pct), ("converged", "n_converged", lambda x: str(x)),
            ("median cost, both converged [m/s]", "median_cost_both", _fmt),
            ("median cost, own converged [m/s]", "median_cost", _fmt),
            ("median ΔJ, both converged [m/s]", "median_delta_j_both", _fmt),
            ("median iterations, both converged", "median_iterations_both", lambda x: _fmt(x, ".1f")),
            ("median iterations, own converged", "median_iterations", lambda x: _fmt(x, ".1f"))]
    for label, key, f in rows:
        lines.append(f"| {label} | {f(s['art_scp'][key])} | {f(s['cvx_scp'][key])} |")
    lines.append(f"| median runtime [s] | {_fmt(s['runtime']['art_scp']['median'], '.3f')} | "
                 f"{_fmt(s['runtime']['cvx_scp']['median'], '.3f')} |")
    cp = s["cost_prediction"]
    lines += ["", f"Cost prediction ({cp['n']} scenarios with a converged SCP; J* = lowest converged SCP cost):", "",
              "| predictor | median (J − J*)/J* | mean (J − J*)/J* | mean abs offset [m/s] |", "|---|---:|---:|---:|",
              f"| ART | {_fmt(cp['art_relative_offset']['median'], '.4f')} | {_fmt(cp['art_relative_offset']['mean'], '.4f')}"
              f" | {_fmt(cp['art_abs_offset_mps']['mean'])} |",
              f"| ART raw rollout (before closing) | {_fmt(cp['art_raw_relative_offset']['median'], '.4f')} | "
              f"{_fmt(cp['art_raw_relative_offset']['mean'], '.4f')} | {_fmt(cp['art_raw_abs_offset_mps']['mean'])} |",
              f"| CVX | {_fmt(cp['cvx_relative_offset']['median'], '.4f')} | {_fmt(cp['cvx_relative_offset']['mean'], '.4f')}"
              f" | {_fmt(cp['cvx_abs_offset_mps']['mean'])} |", "",
              f"ART closer to J* than CVX in {_pct(cp['fraction_art_closer'])} of the scenarios "
              f"(mean gain {_fmt(cp['mean_improvement_mps'])} m/s); the raw rollout's Δv in "
              f"{_pct(cp['fraction_art_raw_closer'])} (mean gain {_fmt(cp['mean_improvement_raw_mps'])} m/s)."]
    ch = s.get("checks", {})
    if "monte_carlo" in ch:
        m = ch["monte_carlo"]
        lines += ["", f"Monte Carlo ({m['k']} converged ART-SCP trajectories, {m['n_samples']} samples per maneuver): "
                  f"max per-(maneuver, epoch) entry rate median {_fmt(m['max_per_epoch']['median'], '.5f')}, worst "
                  f"{_fmt(m['max_per_epoch']['max'], '.5f')} vs Δ = {m['delta']:g} (s.e. {m['stderr_delta']:.1e}); "
                  f"{m['trajectories_with_max_le_delta']}/{m['k']} trajectories at or below Δ, "
                  f"{m['trajectories_with_max_le_delta_3se']}/{m['k']} within Δ + 3 s.e.; "
                  f"{m['cells_over_delta']} of {m['cells']} cells above Δ."]
    if "nonlinear" in ch:
        n = ch["nonlinear"]
        lines += ["", f"Nonlinear two-body + J2 flight ({n['k']} converged ART-SCP trajectories): terminal miss median "
                  f"{_fmt(n['terminal_miss_m']['median'], '.1f')} m (max {_fmt(n['terminal_miss_m']['max'], '.1f')} m; "
                  f"median {_pct(n['relative_miss']['median'])} of the initial separation); keep-out entries: "
                  f"controlled {n['controlled_enters_koz']}, drift {n['drift_enters_koz']}; drifts entering the "
                  f"active sphere: {n['drift_enters_active']}; min drift margin {n['min_drift_margin_m']:.0f} m."]
    lines += ["", "| target | measured | met |", "|---|---|:---:|"]
    for t in s["targets"]:
        lines.append(f"| {t['name']} ({t['threshold']}) | {_measured(t['measured'])} | {'yes' if t['met'] else 'no'} |")
    return "\n".join(lines) + "\n"


def _measured(value: Any) -> str:
    """A target's measured value for the table: per-bin success pairs as 'bin: ART/CVX %', numbers rounded."""
    if isinstance(value, dict):
        return "; ".join(f"{k}: {_pct(a)} / {_pct(c)}" for k, (a, c) in value.items()) + " (ART-SCP / CVX-SCP)"
    if isinstance(value, (list, tuple)):
        return " vs ".join(_fmt(v) for v in value)
    if isinstance(value, float):
        return f"{value:.3f}"
    return json.dumps(value)
