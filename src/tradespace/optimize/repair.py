"""Safety repair: the smallest re-balancing of a trajectory's burns that keeps its arrival at the
waypoint and moves its violated passive-safety steps to the safe side, then a least-fuel polish.

Why: ART's terminal closing puts the rollout on the waypoint but breaks most of its passive
safety, and the fast answer must be passively safe (docs/decisions/0005-safety-repair-of-art.md).

The controls are flown on the model's trajectory model (:class:`_Flight`): on the LTV model the
states are affine in the controls (x = x_free + X u) and the arrival is held; on the exact
secular-J2 model (single shooting, as SCvx*'s) each round is linearized about the current
controls, and the arrival is first put back on the waypoint (Newton steps of least weighted Δv,
``CLOSE_STEPS``). Each round takes the controls u′ of least Σ‖u′_j‖²/w_j, w_j = ‖u_j‖ +
``IDLE_WEIGHT`` × the mean impulse (idle epochs stay idle), subject to

* the terminal equality, linearized, and
* the clearance deficit φ_k (m; :meth:`SafetyModel.linearize_clearance`, the 3σ-inflated sphere's
  radius minus the drift's distance: h's gradient vanishes near the target's centre, φ's does not)
  at −``margin``·r_k/2 at every step that has come within ``margin`` of violation (an active set
  that only grows),

one dense (6 + K_active) × 3N equality-constrained least-squares solve. A round is taken only if
it lowers Σ_k max(h_k, 0) and keeps the Δv within ``dv_cap`` of the start (full step, half,
quarter); on the exact model a candidate may leave the waypoint by at most ``MISS_TOL``. The
repair never returns more violation than it started from.

Once nothing is violated, up to ``POLISH`` least-fuel rounds (one SOCP each: min Σ_j ‖u′_j‖ at the
waypoint, the linearized φ_k held at every step with h above −``POLISH_BAND``, an ∞-norm trust
radius) lower the Δv, each kept only if nothing becomes violated and the Δv falls by at least
``POLISH_GAIN``. Units: states a·ROE m, controls RTN m/s. Evidence: ``experiments/safety_repair.py``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from tradespace.dynamics import LinearDynamics
from tradespace.optimize.closing import IDLE_WEIGHT
from tradespace.optimize.conic import Block, solve
from tradespace.optimize.model import Model
from tradespace.optimize.result import Solution, control_cost
from tradespace.optimize.safety import SafetyModel

MARGIN = (
    0.01  # h target of a repaired step (dimensionless: ≈ 0.5 % of the sphere's radius in clearance)
)
ROUNDS = 8  # rounds at most
DV_CAP = 1.3  # a round may not take the Δv above this multiple of the repair's starting Δv
STEP_FRACTIONS = (1.0, 0.5, 0.25)  # the line search over each round's step
POLISH = 4  # least-fuel rounds at most (accepted or not) that lower the Δv of a repaired (violation-free) trajectory
POLISH_GAIN = 1e-4  # ... each accepted only if it lowers the Δv by at least this fraction
POLISH_BAND = (
    0.3  # the polish holds every step with h above −this (dimensionless) at its linearized margin
)
POLISH_RADIUS = 0.3  # the polish's first trust radius, of the largest control component ...
POLISH_SHRINK = 0.3  # ... multiplied by this after a round that no step fraction passes
MISS_TOL = 1.0  # m: on the exact model, a round may leave the arrival this far from the waypoint (or as far as it was)
CLOSE_STEPS = 3  # Newton steps on the exact model's arrival before the repair (the LTV closing's miss flown there)


@dataclass
class Repaired:
    """A repaired trajectory: states ``(N, 6)`` a·ROE m (the safety model's flight of the controls:
    LTV or exact secular-J2), controls ``(N, 3)`` RTN m/s, c₁ before (on the exact model: after the
    closing) and after, on the safety model given, and the rounds taken."""

    states: np.ndarray
    controls: np.ndarray
    c1_before: (
        int | None
    )  # None: the safety model could not evaluate the trajectory (returned as given)
    c1_after: int | None
    rounds: int


def chained(
    A: np.ndarray, Bu: np.ndarray, Tx: np.ndarray, Tu: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The step maps x_{k+1} = A_k x_k + Bu_k u_k + c_k (A ``(n−1, 6, 6)``, Bu ``(n−1, 6, 3)``) and
    the arrival x⁺ = Tx x_{n−1} + Tu u_{n−1} (``(6, 6)``, ``(6, 3)``) chained into X ``(n, 6, 3n)``
    (∂x_k/∂u, the pre-maneuver states' dependence on the stacked controls) and T ``(6, 3n)`` (the
    arrival's)."""
    n = A.shape[0] + 1
    X = np.zeros((n, 6, 3 * n))
    for k in range(n - 1):
        X[k + 1] = A[k] @ X[k]
        X[k + 1][:, 3 * k : 3 * k + 3] += Bu[k]
    T = Tx @ X[n - 1]
    T[:, 3 * (n - 1) :] += Tu
    return X, T


def sensitivities(lin: LinearDynamics, n: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`chained` on the LTV model (exact for it: x = x_free + X u, arrival x_free⁺ + T u)."""
    return chained(lin.stm[: n - 1], lin.stm[: n - 1] @ lin.cim[: n - 1], np.eye(6), lin.cim[n - 1])


class _Flight:
    """The model's trajectory model, as the repair flies it: on the LTV model the states are
    affine in the controls (X and T constant) and the arrival the given controls reach is held;
    on the exact secular-J2 model the states are the exact propagation of the controls and each
    round is linearized about the current controls, its terminal rows putting the arrival on the
    waypoint (the LTV-closed rollout misses it there by 0.2–2 km)."""

    def __init__(self, model: Model, v0: np.ndarray):
        problem, lin = model.problem, model.lin
        self.problem, self.exact, n = problem, model.exact, problem.n_steps
        self.motion = model.motion  # SCvx*'s: the same propagation and arrival
        if self.exact is None:
            self.X, self.T = sensitivities(lin, n)
            self.free = lin.propagate(problem.x0, np.zeros((n, 3)))
            self.hold = self.T @ v0  # the arrival the given controls reach (the waypoint), held

    def states(self, v: np.ndarray) -> np.ndarray:
        """States ``(N, 6)`` a·ROE m of the stacked controls ``v`` ``(3N,)`` m/s (ValueError where
        the exact model cannot propagate them)."""
        if self.exact is None:
            return self.free + self.X @ v
        return self.motion.propagate(v.reshape(-1, 3))

    def miss(self, x: np.ndarray, u: np.ndarray) -> float:
        """How far the arrival x⁺_{N−1} is from the waypoint, m (∞-norm of a·ROE)."""
        return float(np.max(np.abs(self.motion.arrival(x, u) - self.problem.xf)))

    def retarget(
        self, v: np.ndarray, x: np.ndarray, w: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(v, x) with the arrival put on the waypoint by up to ``CLOSE_STEPS`` Newton steps of
        least Σ Δv_i²/w_i (the exact model; each taken only if it lowers the miss)."""
        for _ in range(CLOSE_STEPS):
            miss = self.miss(x, v.reshape(-1, 3))
            if miss <= MISS_TOL / 10:
                break
            _, T, b = self.linearize(v, x, v.reshape(-1, 3))
            cand = _weighted_least_norm(T, b, w)
            xc = self.states(cand)
            if self.miss(xc, cand.reshape(-1, 3)) >= miss:
                break
            v, x = cand, xc
        return v, x

    def linearize(self, v, x, u) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(X ``(N, 6, 3N)``, T ``(6, 3N)``, b ``(6,)``): the states' and the arrival's sensitivities
        at ``v``, and the right-hand side of the terminal rows T u′ = b."""
        if self.exact is None:
            return self.X, self.T, self.hold
        J = self.exact.jacobians(x, u)
        X, T = chained(J.A, J.B, J.d_plus_dx[-1], J.d_plus_du[-1])
        return X, T, T @ v + (self.problem.xf - J.x_plus[-1])


def _weighted_least_norm(M: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """argmin Σ v_i²/w_i subject to M v = b (M ``(r, c)``, w ``(c,)`` > 0); least squares where
    the rows are dependent (a repaired step whose row repeats another)."""
    Mw = M * w[None, :]
    G = Mw @ M.T
    try:
        lam = np.linalg.solve(G, b)
    except np.linalg.LinAlgError:
        lam = np.linalg.lstsq(G, b, rcond=None)[0]
    return w * (M.T @ lam)


def _least_fuel_step(
    A: np.ndarray, b: np.ndarray, C: np.ndarray, d: np.ndarray, v: np.ndarray, radius: float
) -> np.ndarray | None:
    """argmin Σ_j ‖u′_j‖ subject to A u′ = b, C u′ ≤ d and ‖u′ − v‖_∞ ≤ radius (u′, v ``(3N,)`` m/s;
    A ``(6, 3N)``, C ``(r, 3N)``): the polish's step, one SOCP over z = [u′ | t (N)] solved by
    Clarabel; None where the solver does not reach an optimum."""
    m = v.shape[0]
    n = m // 3

    def dense(M: np.ndarray, rhs: np.ndarray) -> Block:
        rows, cols = np.indices(M.shape)
        return Block(rows.ravel(), cols.ravel(), M.ravel(), rhs)

    eye = np.arange(m)
    box = Block(
        np.concatenate([eye, m + eye]),
        np.concatenate([eye, eye]),
        np.r_[np.ones(m), -np.ones(m)],
        np.r_[v + radius, radius - v],
    )
    soc_cols = np.concatenate(
        [m + np.arange(n)[:, None], np.arange(m).reshape(n, 3)], axis=1
    ).ravel()
    soc = Block(
        np.arange(4 * n), soc_cols, -np.ones(4 * n), np.zeros(4 * n)
    )  # (t_j, u′_j) ∈ SOC(4)
    scale = np.full(4 * n, max(float(np.abs(v).max()), radius, 1e-9))
    res = solve(
        4 * n,
        np.r_[np.zeros(m), np.ones(n)],
        dense(A, b),
        Block.stack([dense(C, d), box]),
        soc,
        n,
        scale=scale,
    )
    return res.z[:m] if res.status.startswith("optimal") else None


def _excess(ev) -> float:
    """Σ_k max(h_k, 0) over the worst epochs: the total violation a round must lower."""
    return float(np.maximum(ev.worst, 0.0).sum())


def _weights(u: np.ndarray) -> np.ndarray:
    """The least-norm weights ``(3N,)`` of controls ``(N, 3)``: w_j = ‖u_j‖ + ``IDLE_WEIGHT`` × the
    mean impulse (idle epochs stay idle), repeated per component."""
    mag = np.linalg.norm(u, axis=1)
    return np.repeat(mag + IDLE_WEIGHT * mag.mean() + 1e-12, 3)


class _Repair:
    """One repair in progress: the flight, and the current trajectory (stacked controls ``v``
    ``(3N,)`` m/s, states ``x`` ``(N, 6)`` a·ROE m, controls ``uu`` ``(N, 3)``, its safety
    evaluation ``ev``) with the rounds taken; :meth:`rounds` and :meth:`polish` are the phases."""

    def __init__(self, safety: SafetyModel, flight: _Flight, margin: float):
        self.safety, self.n, self.margin = safety, flight.problem.n_steps, margin
        self.flight, self.taken = flight, 0

    def move(self, state) -> None:
        """Make ``state`` (:meth:`at`'s tuple) the current trajectory."""
        self.v, self.x, self.uu, self.ev = state

    def at(self, v):
        """(v, x, u, ev) of controls ``v``: on the exact model first put back on the waypoint
        (:meth:`_Flight.retarget`, a round's step moves the arrival by the model's curvature)."""
        flight = self.flight
        uu = v.reshape(self.n, 3)
        x = flight.states(v)
        if flight.exact is not None and flight.miss(x, uu) > MISS_TOL:
            v, x = flight.retarget(v, x, _weights(uu))
            uu = v.reshape(self.n, 3)
        return v, x, uu, self.safety.evaluate(x, uu)

    def rows(self, held: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The held steps' clearance rows: C ``(r, 3N)`` (∂φ_k/∂u, m per m/s) and C v − φ_k −
        margin·r_k/2, the right-hand side that puts φ_k at −margin·r_k/2 (≈ h = −margin)."""
        safety, v = self.safety, self.v
        # φ in m: h's gradient fails near the centre
        val, gx, gu = safety.linearize_clearance(self.x, self.uu, self.ev)
        ks = safety.steps[held]
        C = np.einsum("kj,kjc->kc", gx[held], X[ks])
        C[np.arange(len(ks))[:, None], 3 * ks[:, None] + np.arange(3)] += gu[held]
        return C, C @ v - val[held] - 0.5 * self.margin * safety.radius[held]

    def search(self, full: np.ndarray, accept) -> bool:
        """Take the first of the step fractions towards ``full`` whose trajectory ``accept``s and
        stays within the miss cap (the exact model's arrival may not drift off); False if none."""
        v, flight = self.v, self.flight
        miss_cap = max(MISS_TOL, flight.miss(self.x, self.uu))
        for frac in STEP_FRACTIONS:
            try:
                cand, xc, uc, evc = self.at(v + frac * (full - v))
            except ValueError:  # the candidate leaves the exact model's domain (e < 0 or ≥ 1)
                continue
            if accept(xc, uc, evc) and flight.miss(xc, uc) <= miss_cap:
                self.move((cand, xc, uc, evc))
                self.taken += 1
                return True
        return False

    def rounds(self, rounds: int, dv_cap: float) -> None:
        """The repair rounds: least Σ‖u′‖²/w at the waypoint with the active rows at −margin,
        each taken if it lowers the violation within ``dv_cap`` × the starting Δv."""
        dv0 = control_cost(self.uu)
        active = np.zeros(self.safety.n_constrained, dtype=bool)
        for _ in range(rounds):
            try:  # the full step
                active[:] |= self.ev.worst > -self.margin
                X, T, b = self.flight.linearize(self.v, self.x, self.uu)
                C, d = self.rows(active, X)
                full = _weighted_least_norm(
                    np.concatenate([T, C]), np.concatenate([b, d]), _weights(self.uu)
                )
            except ValueError:  # the exact model's Jacobian leaves its domain here
                break
            ev = self.ev
            if not self.search(
                full,
                lambda xc, uc, evc: _excess(evc) < _excess(ev) and control_cost(uc) <= dv_cap * dv0,
            ):
                break
            if _excess(self.ev) == 0.0:
                break

    def polish(self, polish: int) -> None:
        """The least-fuel rounds of a violation-free trajectory, the trust radius shrunk after a
        round that no step fraction passes."""
        radius = POLISH_RADIUS * float(np.abs(self.v).max())
        for _ in range(polish):
            try:
                X, T, b = self.flight.linearize(self.v, self.x, self.uu)
                C, d = self.rows(self.ev.worst > -POLISH_BAND, X)
            except ValueError:  # as in the repair rounds
                break
            full = _least_fuel_step(T, b, C, d, self.v, radius)
            dv_now = control_cost(self.uu)
            if full is None or not self.search(
                full,
                lambda xc, uc, evc: (
                    _excess(evc) == 0.0 and control_cost(uc) < (1.0 - POLISH_GAIN) * dv_now
                ),
            ):
                radius *= POLISH_SHRINK


def repair(
    model: Model,
    controls: np.ndarray,
    margin: float = MARGIN,
    rounds: int = ROUNDS,
    dv_cap: float = DV_CAP,
    polish: int = POLISH,
) -> Repaired:
    """Repair ``controls`` ``(N, 3)`` m/s (a trajectory of ``model.problem`` that reaches its
    waypoint on ``model.lin``) against ``model.safety``, then polish it if nothing is left violated
    (module docstring).
    ``polish`` = 0: controls that violate nothing come back as they are (on the exact model: put
    on the waypoint)."""
    problem, lin, safety = model.problem, model.lin, model.safety
    u = np.asarray(controls, dtype=float)
    v = u.reshape(-1).copy()
    run = _Repair(safety, _Flight(model, v), margin)
    try:
        run.move(run.at(v))
    except ValueError:  # the model cannot fly or evaluate the trajectory (it leaves its domain)
        return Repaired(lin.propagate(problem.x0, u), u.copy(), None, None, 0)
    c1_before = run.ev.c1
    if _excess(run.ev) > 0.0:
        run.rounds(rounds, dv_cap)
    if _excess(run.ev) == 0.0:
        run.polish(polish)
    return Repaired(run.x, run.uu.copy(), c1_before, run.ev.c1, run.taken)


def repaired_solution(model: Model, sol: Solution) -> Solution:
    """``sol`` (a closed rollout) with its states, controls and cost replaced by :func:`repair`'s,
    and the repair's wall time added to its runtime: what ART delivers and ART-SCP starts from."""
    t0 = time.perf_counter()
    fixed = repair(model, sol.controls)
    return replace(
        sol,
        states=fixed.states,
        controls=fixed.controls,
        cost=control_cost(fixed.controls),
        runtime_s=sol.runtime_s + time.perf_counter() - t0,
    )
