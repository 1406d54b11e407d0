"""The result every trajectory method returns (CVX, SCP, and later ART and ART-SCP)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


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

    @property
    def ok(self) -> bool:
        """A usable trajectory (solver finished with finite numbers)."""
        return self.status in ("optimal", "optimal_inaccurate", "converged") and bool(np.all(np.isfinite(self.states)))

    def to_dict(self, trajectory: bool = True) -> dict:
        d = {"method": self.method, "status": self.status, "converged": self.converged, "cost": self.cost,
             "iterations": self.iterations, "runtime_s": self.runtime_s, "violations": self.violations,
             "cost_history": self.cost_history, "violation_history": self.violation_history,
             "runtime_split": self.runtime_split}
        if trajectory:
            d["states"] = np.asarray(self.states).tolist()
            d["controls"] = np.asarray(self.controls).tolist()
        return d


def control_cost(controls: np.ndarray) -> float:
    """Σ_k ‖u_k‖₂, m/s, of controls (N, 3)."""
    return float(np.sum(np.linalg.norm(controls, axis=-1)))


def rollout(lin, x_init: np.ndarray, controls: np.ndarray) -> np.ndarray:
    """States (N, 6) from x_init through x[k+1] = Φ_k (x[k] + Γ_k u[k])."""
    n = controls.shape[0]
    x = np.empty((n, 6))
    x[0] = x_init
    for k in range(n - 1):
        x[k + 1] = lin.stm[k] @ (x[k] + lin.cim[k] @ controls[k])
    return x
