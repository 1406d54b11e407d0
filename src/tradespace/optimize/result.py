"""What trajectory methods return: the full :class:`Solution` of one method, and the
:class:`MethodResult` record every report is built from (pareto.json, sweep.csv, evaluation records)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from tradespace.optimize.safety import SafetyModel


@dataclass
class Solution:
    """A trajectory and how it was obtained.

    states: (N, 6) a·ROE, m. controls: (N, 3) RTN Δv, m/s. cost: Σ‖u_k‖, m/s.
    status: why the method stopped ("optimal", "converged", "iteration_limit", "solver_failure",
    "numerical", "infeasible", ...). runtime_s: wall time of the method itself (s), with
    ``runtime_split`` (setup / solver / model evaluation, s) where meaningful.
    violations: c_1, the number of maneuver steps whose chance constraint is violated (None if
    not evaluated). SCP also fills converged, iterations and the per-iteration histories.
    """

    method: str
    status: str
    states: np.ndarray
    controls: np.ndarray
    cost: float
    runtime_s: float
    violations: int | None = None
    converged: bool = False
    iterations: int = 0
    cost_history: list[float] = field(default_factory=list)
    violation_history: list[float] = field(default_factory=list)
    runtime_split: dict[str, float] = field(default_factory=dict)
    scvx_state: Any = field(
        default=None, repr=False
    )  # SCvx*: where it stopped (tradespace.optimize.scp.SCvxState), to continue from
    restarted: bool = False  # a refinement that converged from its second start (tradespace.mission.pipeline.refine)

    @property
    def ok(self) -> bool:
        """A usable trajectory (solver finished with finite numbers)."""
        return self.status in ("optimal", "optimal_inaccurate", "converged") and bool(
            np.all(np.isfinite(self.states))
        )

    def to_dict(self, trajectory: bool = True) -> dict:
        d = {
            "method": self.method,
            "status": self.status,
            "converged": self.converged,
            "cost": self.cost,
            "iterations": self.iterations,
            "runtime_s": self.runtime_s,
            "violations": self.violations,
            "restarted": self.restarted,
            "cost_history": self.cost_history,
            "violation_history": self.violation_history,
            "runtime_split": self.runtime_split,
        }
        if trajectory:
            d["states"] = np.asarray(self.states).tolist()
            d["controls"] = np.asarray(self.controls).tolist()
        return d


def control_cost(controls: np.ndarray) -> float:
    """Σ_k ‖u_k‖₂, m/s, of controls (N, 3)."""
    return float(np.sum(np.linalg.norm(controls, axis=-1)))


@dataclass(frozen=True)
class MethodResult:
    """One method's result on one problem, as every report states it.

    method, status, converged, iterations, runtime_s: as in :class:`Solution` (an ART rollout's
    runtime is its share of the batch). usable: the solution's ``ok`` (solver finished, finite
    trajectory). cost: Σ‖Δv‖, m/s, NaN if not finite. c1: the number of maneuvers whose chance
    constraint the trajectory violates (None when unknown: no usable trajectory, or one the exact
    secular-J2 model cannot represent, its servicer leaving 0 ≤ e < 1). states ``(N, 6)``
    a·ROE m and controls ``(N, 3)`` RTN Δv m/s; None when built with ``trajectory=False``.
    """

    method: str
    status: str
    usable: bool
    cost: float
    c1: int | None
    converged: bool
    iterations: int
    runtime_s: float
    states: np.ndarray | None = None
    controls: np.ndarray | None = None
    restarted: bool = False

    @classmethod
    def of(
        cls, sol: Solution, safety: SafetyModel, trajectory: bool = True, count: bool = True
    ) -> MethodResult:
        """The record of ``sol``; c₁ is the solver's own where it reported one (SCvx*, even when it
        stopped unconverged), else evaluated with ``safety`` (the problem's passive-safety model) for
        a usable trajectory (unless not ``count``), else None. This is the one place c₁ is filled in."""
        c1 = sol.violations
        if c1 is None and sol.ok and count:
            try:
                c1 = int(safety.evaluate(sol.states, sol.controls).c1)
            except (
                ValueError
            ):  # the trajectory leaves the exact model's domain (servicer e < 0 or ≥ 1)
                c1 = None
        cost = float(sol.cost)
        return cls(
            sol.method,
            sol.status,
            sol.ok,
            cost if np.isfinite(cost) else float("nan"),
            c1,
            bool(sol.converged),
            int(sol.iterations),
            float(sol.runtime_s),
            np.asarray(sol.states) if trajectory else None,
            np.asarray(sol.controls) if trajectory else None,
            bool(sol.restarted),
        )

    def to_dict(self) -> dict[str, Any]:
        """The JSON record (no trajectory): status, converged, cost (m/s, null if not finite),
        iterations, runtime_s, c1, restarted. The evaluation's chunk records store exactly this."""
        return {
            "status": self.status,
            "converged": self.converged,
            "cost": self.cost if np.isfinite(self.cost) else None,
            "iterations": self.iterations,
            "runtime_s": self.runtime_s,
            "c1": self.c1,
            "restarted": self.restarted,
        }
