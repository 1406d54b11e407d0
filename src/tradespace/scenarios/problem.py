"""One rendezvous instance as plain data (:class:`Problem`), with its passive-safety geometry
(:class:`SafetyParams`) and uncertainty model (:class:`Uncertainty`); JSON round trip.

Flight time is t_f = (N−1)·Δt, from the first impulse to the last one, which lands on the
waypoint. Drift epochs of the safety check are τ_i = linspace(0, τ^s, N_s) after each maneuver
(the safety model checks 16 dense epochs per interval of them: the whole drift), the first being
the post-maneuver state itself (docs/optimization.md).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from tradespace import roe
from tradespace.dynamics import LinearDynamics, discretize
from tradespace.orbits import OrbitalElements


@dataclass(frozen=True)
class SafetyParams:
    """Passive safety after every maneuver: drift over τ^s, checked at N_s epochs.

    The active domain at maneuver epoch t_k is the approach ellipsoid (sphere, radius r_ae) while
    t_k < t_switch, the keep-out zone (sphere, radius r_koz) afterwards.
    """

    tau_s: float  # drift horizon, s
    n_s: int  # number of drift epochs
    r_ae: float  # approach-ellipsoid radius, m
    r_koz: float  # keep-out-zone radius, m
    t_switch: float  # switch time, s from the first epoch
    relax_final: bool  # no safety check after the final maneuver (elliptic scenario)

    def drift_times(self) -> np.ndarray:
        """τ_i, s, shape (N_s,): linspace(0, τ^s, N_s)."""
        return np.linspace(0.0, self.tau_s, self.n_s)


@dataclass(frozen=True)
class Uncertainty:
    """Navigation, execution (Gates) and process noise, and the risk level (paper, appendix).

    Navigation: per-component standard deviation ρ·s_j of the a·ROE state (m), ρ the range (m),
    s interpolated between s1 (ρ ≥ ρ1) and s2 (ρ ≤ ρ2). This is the dimensionally consistent
    reading of the paper's Σ_nav = ρ s sᵀ (which, read literally, is rank one with units m³): the
    covariance used is diag((ρ s)²) in m².
    """

    s1: tuple[float, ...] = (4e-5, 400e-5, 4e-5, 2e-5, 2e-5, 4e-5)
    s2: tuple[float, ...] = (1e-4, 40e-4, 20e-4, 20e-4, 20e-4, 20e-4)
    rho1: float = 1e4  # m
    rho2: float = 1e3  # m
    sigma_m1: float = 2e-3  # m/s, magnitude error (fixed part)
    sigma_m2: float = 3e-4  # magnitude error proportional to ‖u‖
    sigma_p1: float = 0.3e-3  # m/s, pointing error (fixed part)
    sigma_p2: float = 3e-4  # pointing error proportional to ‖u‖
    q_process: float = 1e-6  # m², process noise Q = q I₆ added per drift step
    delta: float = 0.003  # risk level Δ


@dataclass(frozen=True)
class Problem:
    """One rendezvous instance; x0 and xf are a·ROE in m, u_max in m/s, dt in s."""

    scenario: str
    seed: int
    index: int
    chief: OrbitalElements
    kind: str
    dt: float
    n_steps: int
    x0: np.ndarray
    xf: np.ndarray
    u_max: float
    safety: SafetyParams
    uncertainty: Uncertainty = field(default_factory=Uncertainty)
    j2: bool = True

    @property
    def tof(self) -> float:
        """Flight time (N−1)·Δt, s: first to last impulse (the paper's table: N = 50 ↔ 140 / 360 min)."""
        return (self.n_steps - 1) * self.dt

    def dynamics(self) -> LinearDynamics:
        """The discretized model this problem is posed on."""
        return discretize(self.chief, self.dt, self.n_steps, self.kind, self.j2)

    def with_steps(self, n_steps: int) -> Problem:
        """The same problem with another horizon; the RTN terminal waypoint is kept."""
        d = self.to_dict()
        d["n_steps"] = int(n_steps)
        new = Problem.from_dict(d)
        lin_old, lin_new = self.dynamics(), new.dynamics()
        rtn_f = lin_old.psi[-1] @ self.xf
        d["xf"] = np.linalg.solve(lin_new.psi[-1], rtn_f).tolist()
        return Problem.from_dict(d)

    # ----- plain-data round trip ------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "scenario": self.scenario,
            "seed": self.seed,
            "index": self.index,
            "chief": dict(
                zip(("a", "e", "i", "raan", "argp", "M"), map(float, self.chief.as_array()))
            ),
            "kind": self.kind,
            "dt": self.dt,
            "n_steps": self.n_steps,
            "x0": np.asarray(self.x0).tolist(),
            "xf": np.asarray(self.xf).tolist(),
            "u_max": self.u_max,
            "safety": asdict(self.safety),
            "uncertainty": {
                k: list(v) if isinstance(v, tuple) else v
                for k, v in asdict(self.uncertainty).items()
            },
            "j2": self.j2,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Problem:
        unc = {
            k: tuple(v) if isinstance(v, list) else v for k, v in d.get("uncertainty", {}).items()
        }
        return cls(
            scenario=d["scenario"],
            seed=int(d["seed"]),
            index=int(d["index"]),
            chief=OrbitalElements(**d["chief"]),
            kind=roe.check_kind(d["kind"]),
            dt=float(d["dt"]),
            n_steps=int(d["n_steps"]),
            x0=np.asarray(d["x0"], dtype=float),
            xf=np.asarray(d["xf"], dtype=float),
            u_max=float(d["u_max"]),
            safety=SafetyParams(**d["safety"]),
            uncertainty=Uncertainty(**unc),
            j2=bool(d.get("j2", True)),
        )

    def to_json(self) -> str:
        return json.dumps(self.to_dict())

    @classmethod
    def from_json(cls, text: str) -> Problem:
        return cls.from_dict(json.loads(text))
