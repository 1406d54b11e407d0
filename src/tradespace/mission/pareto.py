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
any inclination, horizons N = 35–50 (t_f 4.16–6.0 h). :func:`trained_range_issues` lists how a
request leaves it; the CLI refuses such a request unless ``--force`` is given, and then warns.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from tradespace import scenarios
from tradespace.dynamics import LinearDynamics
from tradespace.mission import pipeline
from tradespace.optimize.result import Solution
from tradespace.orbits import OrbitalElements
from tradespace.scenarios import Problem

SCENARIO = "elliptic"  # the template: Δt, control bound, safety, uncertainty
METHODS = ("cvx", "art", "art_scp", "cvx_scp")
LABELS = {"cvx": "CVX", "art": "ART", "art_scp": "ART-SCP", "cvx_scp": "CVX-SCP"}

# The paper's representative scenario (its Eq. "rep_scenario"): a·x_e(t0) in km.
REPRESENTATIVE_CHIEF = OrbitalElements(9.50e6, 0.195, 0.629, 0.0, 4.40, 2.51)
REPRESENTATIVE_X0 = np.array([-15.1, -300.0, 53.1, -19.6, 3.05, -0.18]) * 1e3  # a·eROE, m
REPRESENTATIVE_TOF_H = (4.16, 6.0)
REPRESENTATIVE_COUNT = 6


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

    def __post_init__(self):
        for what, v in (("x0", self.x0), ("xf_rtn", self.xf_rtn)):
            v = np.asarray(v, dtype=float)
            if v.shape != (6,) or not np.all(np.isfinite(v)):
                raise ValueError(f"{what} must be 6 finite numbers, got {v.tolist()}")
        if not (np.isfinite(self.tof_min_s) and np.isfinite(self.tof_max_s)) or self.tof_min_s <= 0:
            raise ValueError(f"flight times must be positive and finite, got {self.tof_min_s} .. {self.tof_max_s} s")
        if self.tof_max_s < self.tof_min_s:
            raise ValueError(f"the longest flight time ({self.tof_max_s / 3600:g} h) is shorter than the shortest "
                             f"({self.tof_min_s / 3600:g} h)")
        if int(self.count) != self.count or self.count < 1:
            raise ValueError(f"the number of flight times must be an integer >= 1, got {self.count!r}")

    @property
    def dt(self) -> float:
        return float(scenarios.ELLIPTIC["dt"])

    def horizons(self) -> np.ndarray:
        """Distinct horizons N (sorted) for ``count`` flight times spread over the range."""
        tofs = np.linspace(self.tof_min_s, self.tof_max_s, int(self.count))
        return np.unique(np.rint(tofs / self.dt).astype(int) + 1)

    def problems(self) -> list[Problem]:
        """One problem per horizon; the waypoint is mapped to a·ROE with the model's Ψ at arrival."""
        spec = scenarios.ELLIPTIC
        out = []
        for j, n in enumerate(self.horizons()):
            if n < 2:
                raise ValueError(f"flight time {self.tof_min_s / 3600:g} h is shorter than one step "
                                 f"({self.dt:g} s)")
            p = Problem(scenario=SCENARIO, seed=0, index=j, chief=self.chief, kind=spec["kind"], dt=self.dt,
                        n_steps=int(n), x0=np.asarray(self.x0, dtype=float), xf=np.zeros(6), u_max=spec["u_max"],
                        safety=spec["safety"])
            xf = np.linalg.solve(p.dynamics().psi[-1], np.asarray(self.xf_rtn, dtype=float))
            out.append(replace(p, xf=xf))
        return out


def representative(count: int = REPRESENTATIVE_COUNT) -> TradeSpec:
    """The paper's representative scenario: a = 9500 km, e = 0.195, 4.16 h ≤ t_f ≤ 6.0 h."""
    lo, hi = REPRESENTATIVE_TOF_H
    return TradeSpec(REPRESENTATIVE_CHIEF, REPRESENTATIVE_X0, scenarios.ELLIPTIC_TERMINAL_RTN.astype(float),
                     lo * 3600, hi * 3600, count, name="representative (paper)")


def trained_range() -> dict[str, tuple[float, float]]:
    """What the shipped elliptic model was trained on (the scenario's randomization table)."""
    g = scenarios.ELLIPTIC_CHIEF_GRID
    hz = scenarios.ELLIPTIC["horizons"]
    dt = float(scenarios.ELLIPTIC["dt"])
    return {"a_km": (float(g["a"].min()) / 1e3, float(g["a"].max()) / 1e3), "e": (float(g["e"].min()), float(g["e"].max())),
            "tof_h": ((min(hz) - 1) * dt / 3600, (max(hz) - 1) * dt / 3600)}


def trained_range_issues(spec: TradeSpec, tol: float = 0.01) -> list[str]:
    """How ``spec`` leaves the trained range (empty if inside); ``tol`` relative slack on each bound."""
    rng = trained_range()
    issues = []

    def check(what, value, lo, hi, fmt):
        if value < lo * (1 - tol) or value > hi * (1 + tol):
            issues.append(f"{what} {value:{fmt}} is outside the trained range {lo:{fmt}} .. {hi:{fmt}}")

    check("target a [km]", spec.chief.a / 1e3, *rng["a_km"], ".0f")
    check("target e", float(spec.chief.e), *rng["e"], ".3g")
    check("shortest flight time [h]", spec.tof_min_s / 3600, *rng["tof_h"], ".2f")
    check("longest flight time [h]", spec.tof_max_s / 3600, *rng["tof_h"], ".2f")
    return issues


@dataclass
class MethodResult:
    """One method at one flight time: dv (Σ‖Δv‖, m/s; NaN if it failed), violations c₁, runtime_s,
    status, and for SCP converged/iterations; states (N, 6) a·ROE m, controls (N, 3) m/s."""

    dv: float
    violations: int | None
    runtime_s: float
    status: str
    converged: bool = False
    iterations: int = 0
    states: np.ndarray | None = None
    controls: np.ndarray | None = None

    @classmethod
    def of(cls, sol: Solution) -> "MethodResult":
        """From a solution whose c₁ is in ``violations`` (shown only for a usable trajectory); an ART
        rollout's runtime is already its share of the batch."""
        return cls(float(sol.cost) if sol.ok else float("nan"), sol.violations if sol.ok else None,
                   float(sol.runtime_s), sol.status, bool(sol.converged),
                   int(sol.iterations), np.asarray(sol.states), np.asarray(sol.controls))

    @property
    def ok(self) -> bool:
        return bool(np.isfinite(self.dv))

    def to_dict(self, trajectory: bool = True) -> dict:
        d = {"dv": self.dv if self.ok else None, "violations": self.violations, "runtime_s": self.runtime_s,
             "status": self.status, "converged": self.converged, "iterations": self.iterations}
        if trajectory and self.states is not None:
            d["states_m"] = self.states.tolist()
            d["controls_mps"] = self.controls.tolist()
        return d


@dataclass
class ParetoPoint:
    """All methods at one flight time; a method that was not run is None."""

    tof_h: float
    n_steps: int
    cvx: MethodResult
    art: MethodResult | None = None
    art_scp: MethodResult | None = None
    cvx_scp: MethodResult | None = None

    def method(self, name: str) -> MethodResult | None:
        return getattr(self, name)

    def to_dict(self, trajectory: bool = True) -> dict:
        d = {"tof_h": self.tof_h, "n_steps": self.n_steps}
        for m in METHODS:
            r = self.method(m)
            d[m] = None if r is None else r.to_dict(trajectory)
        return d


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

    def to_dict(self, trajectory: bool = True) -> dict:
        s = self.spec
        return {
            "target": {"name": s.name, "a_km": float(s.chief.a) / 1e3, "e": float(s.chief.e),
                       "i_deg": float(np.degrees(s.chief.i)), "raan_deg": float(np.degrees(s.chief.raan)),
                       "argp_deg": float(np.degrees(s.chief.argp)), "M_deg": float(np.degrees(s.chief.M))},
            "initial_roe_m": np.asarray(s.x0).tolist(), "final_rtn": np.asarray(s.xf_rtn).tolist(),
            "tof_range_h": [s.tof_min_s / 3600, s.tof_max_s / 3600], "dt_s": s.dt, "model": self.model,
            "art_batch_runtime_s": self.art_batch_runtime_s, "total_runtime_s": self.total_runtime_s,
            "warnings": self.warnings, "points": [p.to_dict(trajectory) for p in self.points],
        }


def run(spec: TradeSpec, ckpt, refine: bool = True, model_name: str = "") -> ParetoResult:
    """CVX and ART for every flight time (ART in one batch); with ``refine`` also ART-SCP and CVX-SCP.

    ``ckpt``: a loaded elliptic :class:`tradespace.model.checkpoint.Checkpoint`. A flight time whose
    relaxation is infeasible (too short for the control bound) keeps its CVX status and no other
    method. Raises ValueError when the target's relative dynamics cannot be built.
    """
    t_start = time.perf_counter()
    problems = spec.problems()
    if max(p.n_steps for p in problems) > ckpt.config.context:
        raise ValueError(f"the longest flight time needs {max(p.n_steps for p in problems)} steps; the model's "
                         f"context is {ckpt.config.context} steps ({(ckpt.config.context - 1) * spec.dt / 3600:.2f} h)")
    outcomes, batch_s = pipeline.run(problems, ckpt, art_scp=refine, cvx_scp=refine)
    failed = next((o.error for o in outcomes if o.error), None)
    if failed:
        raise ValueError(f"{spec.name}: {failed}")
    points = []
    for o in outcomes:
        pt = ParetoPoint(o.problem.tof / 3600, o.problem.n_steps, MethodResult.of(o.cvx))
        if o.art is not None:
            pt.art = MethodResult.of(o.art)
            pt.art_scp = None if o.art_scp is None else MethodResult.of(o.art_scp)
            pt.cvx_scp = None if o.cvx_scp is None else MethodResult.of(o.cvx_scp)
        points.append(pt)
    return ParetoResult(spec, problems, [o.lin for o in outcomes], points, batch_s, model_name,
                        total_runtime_s=time.perf_counter() - t_start)
