"""The evaluation's worker tasks: one chunk of scenarios, and the checks of one scenario.

Per scenario (one JSON-able record, see :func:`evaluate_scenarios`): CVX, c₁ of the CVX solution,
the ART rollout (RTG₀ = CVX cost), CVX-SCP and ART-SCP (cost, converged, iterations, runtime, c₁).

Checks (:func:`run_check`, beyond the paper) re-solve one scenario deterministically (CVX → ART →
ART-SCP) and, if ART-SCP converged, run the Monte Carlo of the chance constraint
(``MC_SAMPLES`` samples per constrained maneuver) and/or the nonlinear two-body + J2 flight
(:func:`tradespace.flight.fly_impulses`).

Both task types are picklable dataclasses run by :func:`tradespace.parallel.run_tasks`; each
worker loads the model itself, with one torch thread.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from tradespace.evaluation.sources import ScenarioSource
from tradespace.fidelity import DEFAULT_FIDELITY
from tradespace.optimize.closure import osculating_closure
from tradespace.optimize.result import MethodResult
from tradespace.optimize.scp import SCvxState

MC_SAMPLES = 20_000
"""Monte Carlo samples per constrained maneuver by default (binomial s.e. at Δ = 0.003: 3.9e-4)."""
_MC_SALT = 32
_MC_SOURCES_SALT = 33


def _mc_record(mc) -> dict[str, Any]:
    """A Monte Carlo result as a check record: the worst rates, their s.e. at Δ, and how many of the
    (maneuver, epoch) cells lie above Δ and above Δ + 3 s.e."""
    return {
        "n_samples": mc.n_samples,
        "delta": mc.delta,
        "max_per_epoch": mc.max_per_epoch,
        "max_per_step": mc.max_per_step,
        "stderr_delta": mc.stderr_delta,
        "cells_over_delta": int(np.sum(mc.per_epoch > mc.delta)),
        "cells_over_delta_3se": int(np.sum(mc.per_epoch > mc.delta + 3.0 * mc.stderr_delta)),
        "cells": int(mc.per_epoch.size),
    }


def evaluate_scenarios(
    source: ScenarioSource, indices: Iterable[int], ckpt, fidelity: str = DEFAULT_FIDELITY
) -> list[dict[str, Any]]:
    """The whole comparison for scenarios ``indices``; one ART rollout batch for all of them.

    Record keys: index, n_steps, tof_s, chief {a_km, e, i_deg}, norad_id (debris), status ("ok",
    "cvx_failed", "failed: …"), and per method cvx, art, cvx_scp, art_scp the method's
    :meth:`tradespace.optimize.result.MethodResult.to_dict` (status, converged, cost, iterations,
    runtime_s, c1); art adds terminal_error_m (the rollout's miss before closing, m) and raw_cost
    (its own Δv before closing, m/s). A failed CVX has c1 null: it has no trajectory to check.
    """
    from tradespace.mission import pipeline

    records, problems = [], []
    for index in indices:
        p = source.problem(index)
        rec: dict[str, Any] = {
            "index": int(index),
            "n_steps": p.n_steps,
            "tof_s": p.tof,
            "chief": {
                "a_km": float(p.chief.a) / 1e3,
                "e": float(p.chief.e),
                "i_deg": float(np.degrees(p.chief.i)),
            },
            "status": "ok",
        }
        t = source.target_index(index)
        if t is not None:
            rec["norad_id"] = source.targets[t].norad_id
        records.append(rec)
        problems.append(p)
    stages = pipeline.Stages(art_scp=True, cvx_scp=True, fidelity=fidelity)
    for rec, o in zip(records, pipeline.run(problems, ckpt, stages).outcomes):
        if o.error:
            rec["status"] = f"failed: {o.error}"
            continue
        rec["cvx"] = o.result("cvx").to_dict()
        if o.art is None:
            rec["status"] = "cvx_failed"
            continue
        rec["art"] = {
            **o.result("art").to_dict(),
            "terminal_error_m": o.art_terminal_error,
            "raw_cost": o.art_raw_dv,
            "closed_cost": o.art_closed_dv,
        }
        rec["cvx_scp"] = o.result("cvx_scp").to_dict()
        rec["art_scp"] = o.result("art_scp").to_dict()
        if (
            o.art_scp.converged
        ):  # the checks fly exactly this trajectory (a re-solve may not reproduce it)
            rec["art_scp"]["controls_mps"] = np.asarray(o.art_scp.controls).tolist()
            rec["art_scp"]["scvx_state"] = (
                o.art_scp.scvx_state.to_dict()
            )  # the closure continues from it
    return records


@dataclass(frozen=True)
class ChunkTask:
    """Scenarios start..stop−1 of ``source`` with the checkpoint in ``model_dir``."""

    source: ScenarioSource
    start: int
    stop: int
    model_dir: str
    fidelity: str = DEFAULT_FIDELITY


@dataclass
class ChunkResult:
    """The records of one finished chunk (one :func:`evaluate_scenarios` record per index)."""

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
    records = evaluate_scenarios(task.source, range(task.start, task.stop), ckpt, task.fidelity)
    return ChunkResult(task.start, task.stop, records, time.perf_counter() - t0)


@dataclass(frozen=True)
class CheckTask:
    """Re-solve scenario ``index`` (CVX → ART → ART-SCP) and run the requested checks."""

    source: ScenarioSource
    index: int
    model_dir: str
    monte_carlo: bool
    nonlinear: bool
    fidelity: str = DEFAULT_FIDELITY
    controls: list | None = (
        None  # the chunk record's converged ART-SCP controls (N, 3) m/s, if it kept them
    )
    scvx_state: dict | None = (
        None  # and where its SCvx* stopped (SCvxState.to_dict), if it kept that
    )
    mc_samples: int = MC_SAMPLES  # Monte Carlo samples per constrained maneuver


def _recorded(p, controls: np.ndarray, fidelity: str):
    """The recorded converged ART-SCP trajectory of ``p`` (states propagated from its controls on
    the fidelity's trajectory model) and its :class:`tradespace.optimize.model.Model`."""
    from tradespace.optimize.model import Model
    from tradespace.optimize.result import Solution, control_cost

    model = Model.build(p, fidelity)
    states = model.motion.propagate(controls)
    sol = Solution(
        "art_scp", "converged", states, controls, control_cost(controls), 0.0, converged=True
    )
    return sol, model


def run_check(task: CheckTask) -> dict[str, Any]:
    """A worker's task: {"index", "art_scp_cost", "monte_carlo"?, "nonlinear"?} (JSON-able)."""
    import torch

    from tradespace.mission import pipeline
    from tradespace.model.checkpoint import load
    from tradespace.optimize.montecarlo import monte_carlo, monte_carlo_sources

    torch.set_num_threads(1)
    p = task.source.problem(task.index)
    if task.controls is not None:
        sol, model = _recorded(p, np.asarray(task.controls, dtype=float), task.fidelity)
        if task.scvx_state is not None:
            sol.scvx_state = SCvxState.from_dict(task.scvx_state)
    else:  # a record written before the controls were kept: re-solve (CVX → ART → ART-SCP)
        (o,) = pipeline.run(
            [p], load(task.model_dir), pipeline.Stages(art_scp=True, fidelity=task.fidelity)
        ).outcomes
        if o.art_scp is None:
            return {"index": task.index, "art_scp_cost": None, "converged": False}
        sol, model = o.art_scp, o.model
    safety = model.safety
    out: dict[str, Any] = {
        "index": task.index,
        "art_scp_cost": MethodResult.of(sol, safety).to_dict()["cost"],
        "converged": bool(sol.converged),
    }
    if not sol.converged:
        return out
    if task.monte_carlo:  # the model's Σ sampled, and the uncertainty sources sampled and flown
        for key, sampler, salt in (
            ("monte_carlo", monte_carlo, _MC_SALT),
            ("monte_carlo_sources", monte_carlo_sources, _MC_SOURCES_SALT),
        ):
            rng = np.random.default_rng(
                np.random.SeedSequence([task.source.seed, task.index, salt])
            )
            out[key] = _mc_record(
                sampler(safety, sol.states, sol.controls, task.mc_samples, rng=rng)
            )
    if task.nonlinear:  # flown, and closed on the flight where it shows the model's error
        try:
            closed = osculating_closure(model, sol)
            out["nonlinear"], out["nonlinear_open"] = (
                closed.flown.to_dict(),
                closed.open_flown.to_dict(),
            )
            out["closure_rounds"] = closed.rounds
        except (
            ValueError,
            RuntimeError,
        ) as exc:  # a check that cannot run must not end the evaluation
            out["nonlinear_error"] = str(exc)
    return out
