"""`tradespace verify FILE`: an independent check of saved trajectories, flown through two-body + J2.

A file is either a trade study's ``pareto.json`` (format ``tradespace-pareto``, the current
version only) or one trajectory as ``tradespace solve --json`` prints it (its ``problem`` and
``controls``). Verify reads only the states it is given and recomputes every figure from them: the
problem of every trajectory is rebuilt from the scenario's table (Δt, u_max, the safety geometry and
the uncertainty model: the elliptic scenario's for a study, the named scenario's for a solve file,
which is refused if it states other values), the file's target elements, initial a·eROE, terminal
RTN waypoint and each trajectory's horizon ``n_steps``. Each trajectory's controls are flown from the
osculating states whose one-orbit means are the problem's chief and x0
(:func:`tradespace.flight.fly_batch`, the flight `pareto` and `evaluate` report), with the free
drift after every constrained maneuver. The file's states, stored verdicts (``osculating``,
``violations``, ``status``, ``converged``) and ``method`` are not used.

A trajectory **passes** when

* every burn is at most u_max (+ :data:`U_MAX_TOLERANCE_MPS`); one that is not is not flown;
* a stored Δv (``dv`` and its point's ``best_refined``, a solve file's ``cost``) is Σ‖Δv‖ of its
  controls (± :data:`DV_TOLERANCE_MPS`);
* its flight ends within :data:`MAX_TERMINAL_MISS_M` and :data:`MAX_TERMINAL_VELOCITY_MISS_MPS` of the
  waypoint after the last burn;
* it is **passively safe**: no drift enters its active sphere (the approach ellipsoid, then the
  keep-out zone) and no controlled coast enters the keep-out zone.

Every point's every method that has controls is checked. A study's refinements (ART-SCP, CVX-SCP)
and a solve file's trajectory, whatever its ``method``, claim to pass; a study's ART rollouts and
relaxations (``everything``) are reported and make no claim. A malformed file, another format or
version, a horizon that is not an integer, or non-finite numbers are refused in one line
(:class:`InputError`) when the file is read (:mod:`tradespace.mission.saved`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from tradespace.flight import NonlinearCheck, fly_batch, osculating_start
from tradespace.mission.saved import Trajectory, check_format, load, parse, read
from tradespace.optimize.safety import SafetyModel

__all__ = [
    "DV_TOLERANCE_MPS",
    "MAX_TERMINAL_MISS_M",
    "MAX_TERMINAL_VELOCITY_MISS_MPS",
    "U_MAX_TOLERANCE_MPS",
    "Trajectory",
    "Verified",
    "burns",
    "check_format",
    "load",
    "parse",
    "read",
    "verify",
]


MAX_TERMINAL_MISS_M = 10.0
"""The largest terminal position miss, m, of a passing trajectory: |flown − waypoint| in RTN after
the last burn. The refined trajectories of the default study (`tradespace pareto`, after the
osculating closure) miss by at most 1.5 m. `solve` does not run the osculating closure: its LEO
refinements miss by at most 1.8 m, its elliptic ones by up to about 80 m (48 sampled
trajectories, 13 of them beyond 10 m), and those fail."""

MAX_TERMINAL_VELOCITY_MISS_MPS = 0.01
"""The largest terminal velocity miss, m/s, of a passing trajectory (the default study's refined
trajectories: at most 0.0013 m/s; `solve`'s elliptic refinements: up to 0.03 m/s)."""

U_MAX_TOLERANCE_MPS = 1e-6
"""How far, m/s, a burn may exceed the scenario's u_max (the conic solvers' tolerance)."""

DV_TOLERANCE_MPS = 1e-6
"""How far, m/s, a stored Δv may differ from Σ‖Δv‖ of the stored controls."""


def burns(controls: np.ndarray) -> np.ndarray:
    """‖Δv_k‖, m/s, of controls ``(N, 3)``, without overflow for absurd values."""
    u = np.asarray(controls, dtype=float)
    return np.hypot(np.hypot(u[:, 0], u[:, 1]), u[:, 2])


@dataclass(frozen=True)
class Verified:
    """A trajectory, its flight (None when a burn above u_max kept it on the ground) and the checks
    it fails: ``(check, message)`` pairs, check one of "u_max", "dv", "flight", "terminal miss",
    "terminal velocity", "passive safety"."""

    trajectory: Trajectory
    flown: NonlinearCheck | None
    failures: tuple[tuple[str, str], ...] = ()

    @property
    def safe(self) -> bool:
        """Flown and passively safe (no drift in the active sphere, no coast in the keep-out zone)."""
        f = self.flown
        return f is not None and not (
            f.drift_enters_active or f.drift_enters_koz or f.controlled_enters_koz
        )

    @property
    def passed(self) -> bool:
        return not self.failures

    @property
    def failed_checks(self) -> list[str]:
        return [c for c, _ in self.failures]

    @property
    def max_burn_mps(self) -> float:
        return float(burns(self.trajectory.controls).max(initial=0.0))

    @property
    def dv_mps(self) -> float:
        with np.errstate(over="ignore"):
            return float(burns(self.trajectory.controls).sum())

    def to_dict(self) -> dict:
        flown = (
            self.flown.to_dict()
            if self.flown is not None
            else {**{f.name: None for f in fields(NonlinearCheck)}, "relative_miss": None}
        )
        return {
            "label": self.trajectory.label,
            "n_steps": self.trajectory.problem.n_steps,
            "claimed": self.trajectory.refined,
            "passed": self.passed,
            "failures": [m for _, m in self.failures],
            "failed_checks": self.failed_checks,
            "safe": self.safe,
            "dv_mps": self.dv_mps,
            "stored_dv_mps": self.trajectory.stored_dv,
            "max_burn_mps": self.max_burn_mps,
            "u_max_mps": self.trajectory.problem.u_max,
            **flown,
        }


# ----- the checks ------------------------------------------------------------------------------------


def _ground_checks(tr: Trajectory) -> list[tuple[str, str]]:
    """The checks made before flying: u_max and the stored Δv."""
    out = []
    norms = burns(tr.controls)
    u_max = tr.problem.u_max
    above = np.flatnonzero(~(norms <= u_max + U_MAX_TOLERANCE_MPS))
    if above.size:
        k = int(above[np.argmax(norms[above])])
        out.append(
            (
                "u_max",
                f"burn {k + 1} of {len(norms)} is {norms[k]:.6g} m/s, above u_max {u_max:g} m/s"
                + (f" ({above.size} burns above it)" if above.size > 1 else ""),
            )
        )
    with np.errstate(over="ignore"):
        dv = float(norms.sum())
    for what, stored in (("stored dv", tr.stored_dv), ("best_refined's dv", tr.best_dv)):
        if stored is not None and not abs(stored - dv) <= DV_TOLERANCE_MPS:
            out.append(("dv", f"{what} {stored:g} m/s, its controls give {dv:.6g} m/s"))
    return out


def _flight_checks(f: NonlinearCheck) -> list[tuple[str, str]]:
    """The checks of a flight: terminal position and velocity, passive safety."""
    values = (
        f.terminal_miss_m,
        f.terminal_velocity_miss_mps,
        f.min_drift_range_m,
        f.min_drift_margin_m,
        f.min_controlled_range_m,
    )
    if not all(math.isfinite(v) or v == math.inf for v in values):
        return [("flight", "its flight is not finite")]
    out = []
    if f.terminal_miss_m > MAX_TERMINAL_MISS_M:
        out.append(
            (
                "terminal miss",
                f"terminal miss {f.terminal_miss_m:.1f} m > {MAX_TERMINAL_MISS_M:g} m",
            )
        )
    if f.terminal_velocity_miss_mps > MAX_TERMINAL_VELOCITY_MISS_MPS:
        out.append(
            (
                "terminal velocity",
                f"terminal velocity miss {f.terminal_velocity_miss_mps:.4f} m/s > "
                f"{MAX_TERMINAL_VELOCITY_MISS_MPS:g} m/s",
            )
        )
    why = []
    if f.drift_enters_active:
        why.append(f"a drift enters the active sphere (margin {f.min_drift_margin_m:.1f} m)")
    if f.drift_enters_koz:
        why.append(f"a drift enters the keep-out zone (margin {f.koz_margin_m:.1f} m)")
    if f.controlled_enters_koz:
        why.append(
            f"a controlled coast enters the keep-out zone (closest {f.min_controlled_range_m:.1f} m)"
        )
    if why:
        out.append(("passive safety", "not passively safe: " + "; ".join(why)))
    return out


def verify(trajectories: list[Trajectory]) -> list[Verified]:
    """Check every trajectory (the module docstring): those whose burns are within u_max are flown,
    those that share a chief, x0 and Δt (a study's) from one osculating start and as one system
    (:func:`tradespace.flight.fly_batch`); results in the given order."""
    ground = [_ground_checks(tr) for tr in trajectories]
    groups: dict[bytes, list[int]] = {}
    for j, tr in enumerate(trajectories):
        if any(c == "u_max" for c, _ in ground[j]):
            continue  # not flown: its burns are beyond what the force model is asked to fly
        p = tr.problem
        key = (
            p.chief.as_array().tobytes()
            + np.asarray(p.x0, dtype=float).tobytes()
            + np.float64(p.dt).tobytes()
            + p.kind.encode()
            + bytes([p.j2])
        )
        groups.setdefault(key, []).append(j)
    flown: list[NonlinearCheck | None] = [None] * len(trajectories)
    with np.errstate(all="ignore"):  # a flight that is not finite fails its check
        for members in groups.values():
            try:
                _fly(trajectories, members, flown)
            except RuntimeError as exc:  # the integrator gave up (a state near the Earth's centre)
                if not str(exc).startswith("integration failed"):
                    raise
                for j in members:
                    ground[j].append(("flight", f"its flight cannot be integrated ({exc})"))
    return [
        Verified(tr, f, tuple(g + ([] if f is None else _flight_checks(f))))
        for tr, f, g in zip(trajectories, flown, ground)
    ]


def _fly(trajectories: list[Trajectory], members: list[int], flown: list) -> None:
    """Fly ``trajectories[j]`` for j in ``members`` (one chief, x0 and Δt) into ``flown[j]``."""
    probs = [trajectories[j].problem for j in members]
    p = probs[0]
    start = osculating_start(p.chief, p.x0, p.kind, p.j2)
    lins = [q.dynamics() for q in probs]
    safeties = [
        SafetyModel.build(q, lin) for q, lin in zip(probs, lins)
    ]  # the drift grid and the spheres
    paths = fly_batch(probs, lins, [trajectories[j].controls for j in members], safeties, start)
    for j, q, safety, path in zip(members, probs, safeties, paths):
        flown[j] = path.assess(q, safety)
