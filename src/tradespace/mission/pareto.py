"""The Δv–flight-time trade for one target: the main job of tradespace.

Given a target (chief mean elements), the servicer's initial relative state, a terminal waypoint
and a range of flight times, :func:`run` builds one problem per flight time and returns, for each:

* ``cvx``     the convex relaxation (no passive safety): the lower bound and the ART's initial RTG;
* ``art``     the transformer's rollout, all flight times in one batched pass (:mod:`model.rollout`);
* ``art_scp`` SCvx* refined from the rollout, and ``cvx_scp`` SCvx* from the relaxation
  (with ``refine``).

Flight time t_f = (N−1)·Δt with the elliptic scenario's Δt = 440.8 s, so a requested flight time
is rounded to the nearest step (``n_steps = round(t_f/Δt) + 1``) and repeated horizons are merged:
the table reports the flight time actually flown. The scenario's table supplies everything the
designer does not: Δt, ‖Δv‖ ≤ 7 m/s per impulse, the safety geometry and the uncertainty model.

The trained range (what the shipped elliptic model has seen): chief a 6500–11000 km, e 0.001–0.35,
any inclination, horizons N = 35–50 (t_f 4.16–6.0 h); the checkpoint states it
(:class:`tradespace.model.checkpoint.TrainedRange`). :func:`check` refuses a request outside it
unless ``force`` is given, and then returns the issues as warnings for the report.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass, field, replace

import numpy as np

from tradespace import jit, roe, scenarios
from tradespace.dynamics import LinearDynamics, discretize
from tradespace.errors import InputError
from tradespace.fidelity import DEFAULT_FIDELITY
from tradespace.flight import NonlinearCheck
from tradespace.mission import pipeline
from tradespace.mission.pipeline import METHODS, REFINED, Outcome
from tradespace.optimize.result import MethodResult
from tradespace.orbits import OrbitalElements
from tradespace.parallel import LocalPool, Work, default_workers
from tradespace.scenarios import Problem

SCENARIO = "elliptic"  # the template: Δt, control bound, safety, uncertainty
LABELS = {"cvx": "CVX", "art": "ART", "art_scp": "ART-SCP", "cvx_scp": "CVX-SCP"}
FORMAT, VERSION = (
    "tradespace-pareto",
    2,
)  # pareto.json; version 2 added the target's epoch and frame


@dataclass(frozen=True)
class TradeSpec:
    """A trade study. chief: target mean elements at t0 (SI); x0: a·eROE at t0, m; xf_rtn: the
    terminal waypoint in the target's RTN frame at arrival (m, m/s); flight times in s."""

    chief: OrbitalElements
    x0: np.ndarray
    xf_rtn: np.ndarray
    tof_min_s: float
    tof_max_s: float
    count: int
    name: str = "target"
    epoch_utc: str | None = (
        None  # ISO 8601 UTC epoch of the elements (a catalog's element set), if known
    )
    # the inertial frame of the elements: TEME for SGP4 catalog elements; typed ones are taken as GCRF
    frame: str = "GCRF"

    def __post_init__(self):
        for what, v in (("x0", self.x0), ("xf_rtn", self.xf_rtn)):
            v = np.asarray(v, dtype=float)
            if v.shape != (6,) or not np.all(np.isfinite(v)):
                raise InputError(f"{what} must be 6 finite numbers, got {v.tolist()}")
        if not (np.isfinite(self.tof_min_s) and np.isfinite(self.tof_max_s)) or self.tof_min_s <= 0:
            raise InputError(
                f"flight times must be positive and finite, got {self.tof_min_s} .. {self.tof_max_s} s"
            )
        if self.tof_max_s < self.tof_min_s:
            raise InputError(
                f"the longest flight time ({self.tof_max_s / 3600:g} h) is shorter than the shortest "
                f"({self.tof_min_s / 3600:g} h)"
            )
        if int(self.count) != self.count or self.count < 1:
            raise InputError(
                f"the number of flight times must be an integer >= 1, got {self.count!r}"
            )

    @property
    def dt(self) -> float:
        return float(scenarios.ELLIPTIC.dt)

    def horizons(self) -> np.ndarray:
        """Distinct horizons N (sorted) for ``count`` flight times spread over the range."""
        tofs = np.linspace(self.tof_min_s, self.tof_max_s, int(self.count))
        return np.unique(np.rint(tofs / self.dt).astype(int) + 1)

    def problems(self) -> list[Problem]:
        """One problem per horizon (:meth:`problem`)."""
        out = []
        for j, n in enumerate(self.horizons()):
            if n < 2:
                raise InputError(
                    f"flight time {self.tof_min_s / 3600:g} h is shorter than one step "
                    f"({self.dt:g} s)"
                )
            out.append(self.problem(int(n), j))
        return out

    def problem(self, n_steps: int, index: int = 0) -> Problem:
        """The problem of horizon N = ``n_steps``; the waypoint is mapped to a·ROE with the model's Ψ
        at arrival."""
        table = scenarios.ELLIPTIC
        p = Problem(
            scenario=SCENARIO,
            seed=0,
            index=index,
            chief=self.chief,
            kind=table.kind,
            dt=self.dt,
            n_steps=int(n_steps),
            x0=np.asarray(self.x0, dtype=float),
            xf=np.zeros(6),
            u_max=table.u_max,
            safety=table.safety,
        )
        # Ψ at arrival alone: the same map a discretization of all N steps ends with (t_N = (N−1)·Δt)
        psi_f = discretize(p.chief, p.tof, 2, p.kind, p.j2).psi[-1]
        return replace(p, xf=np.linalg.solve(psi_f, np.asarray(self.xf_rtn, dtype=float)))


def representative(count: int = scenarios.REPRESENTATIVE.count) -> TradeSpec:
    """The paper's representative scenario: a = 9500 km, e = 0.195, 4.16 h ≤ t_f ≤ 6.0 h."""
    rep = scenarios.REPRESENTATIVE
    lo, hi = rep.tof_h
    return TradeSpec(
        rep.chief,
        rep.x0,
        scenarios.ELLIPTIC_TERMINAL_RTN.astype(float),
        lo * 3600,
        hi * 3600,
        count,
        name="representative (paper)",
    )


# The largest servicer mean-anomaly offset ΔM (rad) a start state may imply before the study warns
# that its numbers are unreliable (:func:`tradespace.roe.eroe_mean_anomaly_offset`). The training
# data all have ΔM = −0.03 rad; the eROE are first order in ΔM. A choice, from a catalog sweep
# with the paper's start state (docs/model.md): ART and CVX ranked 80 targets with e > 0.05 at
# Spearman 0.98–0.99 against the refined ranking, but 80 targets with e > 0.001 at 0.34–0.40,
# where the linear and the exact model disagreed by factors. For that start the median |ΔM| is
# 0.08 rad at 0.05 < e < 0.1, 0.28 rad at 0.01–0.03 and 0.8–1.8 rad below e = 0.01.
MAX_MEAN_ANOMALY_OFFSET_RAD = 0.1


def start_issue(chief: OrbitalElements, x0: np.ndarray) -> str | None:
    """Why the start state x0 (a·eROE, m) is not a small offset from ``chief`` for the linear models,
    or None: it implies a servicer mean anomaly more than ``MAX_MEAN_ANOMALY_OFFSET_RAD`` from the
    target's (near-circular targets: the eROE's e·ΔM terms)."""
    dM = float(roe.eroe_mean_anomaly_offset(chief, np.asarray(x0, dtype=float) / float(chief.a)))
    if abs(dM) <= MAX_MEAN_ANOMALY_OFFSET_RAD:
        return None
    return (
        f"the start state puts the servicer's mean anomaly {dM:+.2f} rad from the target's (e = "
        f"{float(chief.e):.4g}; trained: -0.03 rad, reliable to about ±{MAX_MEAN_ANOMALY_OFFSET_RAD:g}): "
        f"the linear models are first order in it, so the Δv are unreliable"
    )


def validate(spec: TradeSpec, ckpt, force: bool = False) -> list[str]:
    """Validate a study against the model before any work: InputError if a flight time is not a
    valid horizon or exceeds the model's context, or (unless ``force``) leaves the trained range;
    returns the trained-range issues and a start state the linear models cannot represent
    (:func:`start_issue`) as warnings (empty if neither)."""
    longest = max(p.n_steps for p in spec.problems())
    ckpt.config.check_horizon(longest, spec.dt, what="the longest flight time")
    found = ckpt.trained_range.admit(
        spec.chief.a / 1e3,
        float(spec.chief.e),
        (spec.tof_min_s / 3600, spec.tof_max_s / 3600),
        force,
    )
    issue = start_issue(spec.chief, spec.x0)
    return found + ([issue] if issue else [])


def method_dict(
    r: MethodResult | None,
    trajectory: bool = True,
    flown: NonlinearCheck | None = None,
    closure_rounds: int | None = None,
) -> dict | None:
    """One method in pareto.json: dv (Σ‖Δv‖ m/s) and violations (c₁) only for a usable
    trajectory (else null), runtime_s, status, converged, iterations, states_m, controls_mps, and
    for a refined one ``osculating``: its flight through two-body + J2 (:class:`NonlinearCheck`)
    after the osculating closure, with ``closure_rounds`` (0: the first flight needed none)."""
    if r is None:
        return None
    d = {
        "dv": r.cost if r.usable else None,
        "violations": r.c1 if r.usable else None,
        "runtime_s": r.runtime_s,
        "status": r.status,
        "converged": r.converged,
        "iterations": r.iterations,
    }
    if flown is not None:
        d["osculating"] = {**flown.to_dict(), "closure_rounds": closure_rounds}
    if trajectory and r.states is not None:
        d["states_m"] = r.states.tolist()
        d["controls_mps"] = r.controls.tolist()
    return d


@dataclass
class ParetoPoint:
    """All methods at one flight time; a method that was not run is None."""

    tof_h: float
    n_steps: int
    cvx: MethodResult | None
    art: MethodResult | None = None
    art_scp: MethodResult | None = None
    cvx_scp: MethodResult | None = None
    flown: dict[str, NonlinearCheck] = field(
        default_factory=dict
    )  # refined methods through two-body + J2
    closure_rounds: dict[str, int] = field(
        default_factory=dict
    )  # osculating-closure rounds per refined method

    @classmethod
    def of(cls, o: Outcome) -> ParetoPoint:
        """The point of one flight time's pipeline outcome."""
        return cls(
            o.problem.tof / 3600,
            o.problem.n_steps,
            **o.results,
            flown=dict(o.flown),
            closure_rounds=dict(o.closure_rounds),
        )

    def method(self, name: str) -> MethodResult | None:
        return getattr(self, name)

    def best_refined(self) -> str | None:
        """The paper's SCP-min at this flight time: the refinement ("art_scp" or "cvx_scp") with the
        lowest Δv among those that converged passively safe (c₁ = 0), whichever warm start reached
        it; None if neither did. What the front, the "cheapest" line and ``--export`` use."""
        ok = [
            m
            for m in REFINED
            if (r := self.method(m)) is not None and r.converged and r.usable and r.c1 == 0
        ]
        return min(ok, key=lambda m: self.method(m).cost, default=None)

    def to_dict(self, trajectory: bool = True) -> dict:
        best = self.best_refined()
        return {
            "tof_h": self.tof_h,
            "n_steps": self.n_steps,
            **{
                m: method_dict(
                    self.method(m), trajectory, self.flown.get(m), self.closure_rounds.get(m)
                )
                for m in METHODS
            },
            "best_refined": None
            if best is None
            else {"method": best, "dv": self.method(best).cost},
        }


@dataclass
class ParetoResult:
    spec: TradeSpec
    problems: list[Problem]
    lins: list[LinearDynamics]
    points: list[ParetoPoint]
    art_batch_runtime_s: float
    model: str
    warnings: list[str] = field(default_factory=list)
    total_runtime_s: float = 0.0
    # wall seconds of the study's phases: "cvx_and_art" (the relaxations, safety models, one ART
    # batch), "refinements" (SCvx* on the workers, until the last one ends; CVX-SCP starts during
    # the ART batch), "closure" (the osculating flights and re-solves)
    timing_s: dict[str, float] = field(default_factory=dict)
    fidelity: str = DEFAULT_FIDELITY  # the model SCvx* refined on and c₁ counts on

    def cheapest(self) -> tuple[ParetoPoint, str] | None:
        """(flight time, method) of the study's cheapest passively safe refined trajectory: the
        lowest :meth:`ParetoPoint.best_refined`; None if no refinement converged safe."""
        best = [(p, m) for p in self.points if (m := p.best_refined()) is not None]
        return min(best, key=lambda pm: pm[0].method(pm[1]).cost, default=None)

    def to_dict(self, trajectory: bool = True) -> dict:
        s = self.spec
        return {
            "format": FORMAT,
            "version": VERSION,
            "target": {
                "name": s.name,
                "a_km": float(s.chief.a) / 1e3,
                "e": float(s.chief.e),
                "i_deg": float(np.degrees(s.chief.i)),
                "raan_deg": float(np.degrees(s.chief.raan)),
                "argp_deg": float(np.degrees(s.chief.argp)),
                "M_deg": float(np.degrees(s.chief.M)),
                "epoch_utc": s.epoch_utc,
                "frame": s.frame,
            },
            "initial_roe_m": np.asarray(s.x0).tolist(),
            "final_rtn": np.asarray(s.xf_rtn).tolist(),
            "tof_range_h": [s.tof_min_s / 3600, s.tof_max_s / 3600],
            "dt_s": s.dt,
            "model": self.model,
            "art_batch_runtime_s": self.art_batch_runtime_s,
            "total_runtime_s": self.total_runtime_s,
            "timing_s": self.timing_s,
            "fidelity": self.fidelity,
            "warnings": self.warnings,
            "points": [p.to_dict(trajectory) for p in self.points],
        }


def _prepare_worker() -> None:
    """What a study's workers need before their first task: the exact model's compiled loops,
    loaded from their cache (compiled on a machine's first study). The pool is forked, so this runs
    once, in this process (which needs them too, for c₁), and the workers inherit them with every
    import (a spawned worker spent ≈ 2 s of CPU on both while this process ran CVX and ART)."""
    jit.load()


def run(
    spec: TradeSpec,
    ckpt,
    refine: bool = True,
    model_name: str = "",
    force: bool = True,
    fidelity: str = DEFAULT_FIDELITY,
    osculating: bool = True,
    workers: int | None = None,
    side_tasks: tuple[Callable[[], object], ...] = (),
) -> ParetoResult:
    """The trade study: its problems through :func:`tradespace.mission.pipeline.run` (CVX and ART
    for every flight time, ART in one batch; with ``refine`` also ART-SCP and CVX-SCP, and with
    ``osculating`` their osculating closure: each flown through two-body + J2 and corrected on its
    flight, the final flight in ``ParetoPoint.flown``).

    ``ckpt``: a loaded elliptic :class:`tradespace.model.checkpoint.Checkpoint`. A flight time whose
    relaxation is infeasible keeps its CVX status and no other method. Raises InputError when the
    request fails :func:`check` or the target's relative dynamics cannot be built. ``force``
    (default: a library call runs what it is asked) runs outside the trained range with the issues
    in ``warnings``. ``workers``: local processes for the per-trajectory stages (default all cores;
    1: everything in this process); the results do not depend on it. ``side_tasks``: callables run
    on a side thread while the workers refine (the report's imports).
    """
    t_start = time.perf_counter()
    warnings = validate(spec, ckpt, force)  # before any worker starts
    n_workers = default_workers() if workers is None else int(workers)
    stages = pipeline.Stages(
        art_scp=refine, cvx_scp=refine, closure=refine and osculating, fidelity=fidelity
    )
    problems = spec.problems()
    # forked before CVX and ART: before this process runs torch or the decoding graph's threads
    with (
        LocalPool(n_workers, warm=_prepare_worker, fork=True)
        if refine and n_workers > 1
        else nullcontext() as pool
    ):
        done = pipeline.run(problems, ckpt, stages, Work(pool), while_waiting=side_tasks)
    failed = next((o.error for o in done.outcomes if o.error), None)
    if failed:
        raise InputError(f"{spec.name}: {failed}")
    points = [ParetoPoint.of(o) for o in done.outcomes]
    return ParetoResult(
        spec,
        problems,
        [o.model.lin for o in done.outcomes],
        points,
        done.art_s,
        model_name,
        warnings,
        total_runtime_s=time.perf_counter() - t_start,
        fidelity=fidelity,
        timing_s=done.timing_s,
    )
