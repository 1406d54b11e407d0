"""SCvx* (Oguri 2023) for the chance-constrained, passively safe rendezvous problem.

The subproblem at reference z̄ = (x̄, ū) is an SOCP with a diagonal quadratic penalty::

    min  Σ t_k + λᵀξ + (w/2)‖ξ‖² + μᵀζ + (w/2)‖ζ‖²
    s.t. x_1 = x_i,  x_{k+1} = Φ_k (x_k + Γ_k u_k)                 (exact: the dynamics are linear)
         (x_N + Γ_N u_N − x_f) / 1 m = ξ                            (terminal constraint, softened)
         h̄_k + ∇h̄_kᵀ (x_k + Γ_k u_k − x̄_k⁺) ≤ ζ_k,  ζ ≥ 0          (safety: smooth max over step k's epochs)
         ‖u_k‖ ≤ t_k ≤ u_max
         |x_kj − x̄_kj| ≤ r s_x,j,  |u_kj − ū_kj| ≤ r s_u            (trust region, ∞-norm, scaled)

Scaling: every variable is normalized by the initial guess — s_x,j = max_k |x_kj| of the guess
(per ROE component, floored at 1 m) and s_u = max |u| of the guess (floored at 1 mm/s) — so that
the trust radius r is in units of "fraction of the guess's range", as the paper does. The
terminal residual enters the penalty in metres (divided by TERMINAL_UNIT = 1 m): scaled by the
state range instead, a 1 % terminal miss on a 300 km approach would cost less than the Δv it saves
and SCvx* would spend its iterations walking back to the waypoint. With 1 m, ε = 1e-3 means the
converged trajectory reaches the waypoint within about a millimetre. A guess that misses the
waypoint by more than TERMINAL_SPAN = 100 m (an extreme case: the ART rollout closes its terminal
state) uses miss/100 as the unit instead, so the first penalty stays within 10⁴ of the cost; a
penalty 10⁸ times the cost leaves the interior-point solver without the precision to converge.

Worst-epoch reduction: one multiplier μ_k per maneuver; h_k(z) = max_i h_{k,i}(z) over ALL drift
epochs is used in J and χ, and only the active epoch i*_k (at the reference) is linearized.

Iteration (the authors' reference order): solve; J(z*) and L; ΔJ = J(z̄) − J(z*), ΔL = J(z̄) − L,
ρ = ΔJ/ΔL; stop if |ΔJ| ≤ ε and χ(z*) ≤ ε; update r by ρ; accept if ρ ≥ ρ0 and then, if
|ΔJ| < δ, update λ, μ, w, δ. One shortcut with the same iterates: after a rejection nothing but
r changes, so while the shrunk radius still admits the rejected step (the trust region was not
active) the next subproblem would return that step again; those iterations are counted without
being solved.

The exact model (``mean-j2``) is single shooting: a candidate's states are the exact propagation
of the subproblem's controls, whose arrival then misses the waypoint by the dynamics' second-order
term (≈ step²/a: metres to kilometres on a long step of a 300 km approach), and J would judge the
step by that penalty. So each candidate first gets a second-order correction
(:meth:`_Subproblem.corrected`, as in trust-region SQP, Nocedal & Wright §18.3): the controls
moved by the least-weighted δu that cancels, to first order with the reference's sensitivity
∂x⁺_{N−1}/∂u, the deviation of the exact arrival from the subproblem's own (the waypoint plus the
terminal slack it kept); kept only if it lowers that deviation; ρ still compares with the
subproblem's predicted L. The LTV model needs none (its arrival is exact).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from tradespace.optimize import conic
from tradespace.optimize.closing import IDLE_WEIGHT
from tradespace.optimize.model import Model, Motion
from tradespace.optimize.result import Solution, control_cost
from tradespace.optimize.safety import SafetyModel
from tradespace.scenarios import Problem

TERMINAL_UNIT = 1.0  # m: unit of the softened terminal residual in the penalty ...
TERMINAL_SPAN = 100.0  # ... unless the guess misses the waypoint by more than 100 units (see above)
_SAME_STEP = 1e-3  # a trust radius above the rejected step by this fraction admits the same step


@dataclass(frozen=True)
class SCvxParams:
    """SCvx* hyperparameters; defaults are the paper's appendix table (Oguri's notation)."""

    eps: float = 1e-3
    rho0: float = 0.0
    rho1: float = 0.25
    rho2: float = 0.7
    alpha1: float = 2.0
    alpha2: float = 2.0
    beta: float = 1.5
    gamma: float = 0.9
    r_init: float = 0.5
    r_min: float = 1e-6
    r_max: float = 10.0
    w_init: float = 10.0
    w_max: float = 1e9
    max_iter: int = 50


class _Subproblem:
    """Static conic blocks of one problem plus the per-iteration rows of SCvx*."""

    def __init__(
        self,
        problem: Problem,
        motion: Motion,
        safety: SafetyModel,
        s_x: np.ndarray,
        s_u: float,
        terminal_unit: float,
    ):
        self.problem, self.motion, self.safety = problem, motion, safety
        self.n = problem.n_steps
        self.K = len(safety.steps)
        self.layout = conic.Layout(self.n, n_extra=6 + self.K)
        self.xi_cols = self.layout.extra0 + np.arange(6)
        self.zeta_cols = self.layout.extra0 + 6 + np.arange(self.K)
        self.s_x, self.s_u, self.terminal_unit = s_x, s_u, terminal_unit
        self.scale = self.layout.scale(s_x, s_u)
        self.zero = self._zero_rows() if motion.exact is None else None
        self._last_zero = (
            None  # (x̄, ū, rows, terminal sensitivity) of the exact model's last affine rows
        )
        self.static_nonneg = conic.Block.stack(
            [
                conic.control_bound_block(self.layout, problem.u_max),
                conic.Block(
                    np.arange(self.K), self.zeta_cols, -np.ones(self.K), np.zeros(self.K)
                ),  # ζ ≥ 0
            ]
        )
        self.soc = conic.epigraph_block(self.layout)
        # Trust-region rows are ±I on (x, u): fixed sparsity, right-hand side changes.
        nxu = 9 * self.n
        self.tr_cols = np.concatenate(
            [self.layout.x_index().ravel(), self.layout.u_index().ravel()]
        )
        self.tr_scale = np.concatenate([np.tile(s_x, self.n), np.full(3 * self.n, s_u)])
        self.tr_rows = np.arange(2 * nxu)
        self.tr_vals = np.concatenate([np.ones(nxu), -np.ones(nxu)])
        steps = safety.steps
        # h̄_k depends on (x_k, u_k) of the constrained steps: their columns.
        self.safety_cols = np.concatenate(
            [self.layout.x_index()[steps], self.layout.u_index()[steps]], axis=1
        )

    def solve(self, x_ref, u_ref, h_ref, grad_x, grad_u, lam, mu, w, r) -> conic.ConicSolution:
        steps = self.safety.steps
        # ∇ₓᵀx_k + ∇ᵤᵀu_k − ζ_k ≤ ∇ₓᵀx̄_k + ∇ᵤᵀū_k − h̄_k
        coef = np.concatenate([grad_x, grad_u], axis=1)  # (K, 9)
        rows = np.repeat(np.arange(self.K), 9)
        safety = conic.Block(
            np.concatenate([rows, np.arange(self.K)]),
            np.concatenate([self.safety_cols.ravel(), self.zeta_cols]),
            np.concatenate([coef.ravel(), -np.ones(self.K)]),
            np.einsum("ki,ki->k", grad_x, x_ref[steps])
            + np.einsum("ki,ki->k", grad_u, u_ref[steps])
            - h_ref,
        )
        ref = np.concatenate([x_ref.ravel(), u_ref.ravel()])
        tr = conic.Block(
            self.tr_rows,
            np.concatenate([self.tr_cols, self.tr_cols]),
            self.tr_vals,
            np.concatenate([ref + r * self.tr_scale, -ref + r * self.tr_scale]),
        )
        nonneg = conic.Block.stack([self.static_nonneg, safety, tr])
        zero = self.zero if self.zero is not None else self._exact_zero_rows(x_ref, u_ref)
        q = np.zeros(self.layout.size)
        q[self.layout.t_index()] = 1.0
        q[self.xi_cols] = lam
        q[self.zeta_cols] = mu
        P = np.zeros(self.layout.size)
        P[self.xi_cols] = w
        P[self.zeta_cols] = w
        # The terminal slack is as large as the reference's terminal miss (up to 10⁴ in 1 m units for a
        # guess that ignores the waypoint): scale its columns by that, so the solver sees O(1).
        g_ref = self.terminal_residual(x_ref, u_ref)
        scale = self.scale.copy()
        scale[self.xi_cols] = max(1.0, float(np.max(np.abs(g_ref))))
        return conic.solve(
            self.layout.size, q, zero, nonneg, self.soc, self.n, P_diag=P, scale=scale
        )

    def _zero_rows(self, x_ref=None, u_ref=None) -> conic.Block:
        """Dynamics and softened terminal rows: constant for the LTV model; for the exact model the
        affine model about the reference (x̄ the propagation of ū, so it carries no defect there)."""
        motion, layout, xi_cols = self.motion, self.layout, self.xi_cols
        lin, p, scale = motion.lin, self.problem, np.full(6, self.terminal_unit)
        if motion.exact is None:
            return conic.Block.stack(
                [
                    conic.dynamics_block(layout, p.x0, lin.stm, lin.stm @ lin.cim[:-1]),
                    conic.terminal_block(layout, p.xf, lin.cim[-1], None, xi_cols, scale),
                ]
            )
        J = motion.exact.jacobians(
            x_ref, u_ref
        )  # the safety gradients' at this reference: computed once
        A, Bu, f = J.A, J.B, J.f
        c = f - np.einsum("kij,kj->ki", A, x_ref[:-1]) - np.einsum("kij,kj->ki", Bu, u_ref[:-1])
        arr, jx, ju = J.x_plus[-1], J.d_plus_dx[-1], J.d_plus_du[-1]
        return conic.Block.stack(
            [
                conic.dynamics_block(layout, p.x0, A, Bu, c),
                conic.terminal_block(
                    layout, p.xf - (arr - jx @ x_ref[-1] - ju @ u_ref[-1]), ju, jx, xi_cols, scale
                ),
            ]
        )

    def _exact_zero_rows(self, x_ref, u_ref) -> conic.Block:
        """The exact model's affine rows about (x̄, ū), kept for the next solve: after a rejected
        step the reference is the same (about half the solves near convergence), and so are they."""
        last = self._last_zero
        if last is not None and np.array_equal(last[0], x_ref) and np.array_equal(last[1], u_ref):
            return last[2]
        rows = self._zero_rows(x_ref, u_ref)
        self._last_zero = (
            x_ref.copy(),
            u_ref.copy(),
            rows,
            self.motion.terminal_sensitivity(x_ref, u_ref),
        )
        return rows

    def corrected(self, x, u, xi):
        """The exact model's second-order correction of a candidate (x, u) (states ``(N, 6)`` the
        propagation of controls ``(N, 3)``; xi ``(6,)`` the subproblem's terminal slack): on its
        affine dynamics the subproblem arrives at x_f + unit·ξ, the exact dynamics miss that by
        O(step²). The correction δu of least Σ‖δu_j‖²/w_j, w_j = ‖u_j‖ + IDLE_WEIGHT × the mean impulse
        (idle epochs stay idle), that cancels this deviation to first order (with the reference's
        sensitivity), kept if it lowers it; the slack the subproblem chose to keep stays its own.
        Why: without it a long step is judged by a terminal penalty of its own nonlinearity, and
        SCvx* shrinks its trust region for it (module docstring). Returns (x, u)."""
        S = self._last_zero[3]
        predicted = (
            self.problem.xf + self.terminal_unit * xi
        )  # the subproblem's own arrival (its slack kept)
        miss = self.motion.arrival(x, u) - predicted
        mag = np.linalg.norm(u, axis=1)
        w = np.repeat(mag + IDLE_WEIGHT * mag.mean() + 1e-12, 3)
        try:
            du = -w * (S.T @ np.linalg.solve((S * w) @ S.T, miss))
        except np.linalg.LinAlgError:
            return x, u
        u_c = u + du.reshape(u.shape)
        try:
            x_c = self.motion.propagate(u_c)
        except (
            ValueError
        ):  # the corrected controls leave the model's domain: keep the candidate as it is
            return x, u
        if np.max(np.abs(self.motion.arrival(x_c, u_c) - predicted)) < np.max(np.abs(miss)):
            return x_c, u_c
        return x, u

    def step_length(self, x_ref, u_ref, res: conic.ConicSolution) -> float:
        """The subproblem step's scaled ∞-norm max(|x − x̄|/s_x, |u − ū|/s_u): the smallest trust
        radius that admits it (dimensionless, like r)."""
        x, u, _, _ = self.layout.split(res.z)
        return float(
            max(np.max(np.abs(x - x_ref) / self.s_x), np.max(np.abs(u - u_ref)) / self.s_u)
        )

    def terminal_residual(self, x, u) -> np.ndarray:
        """g(z) = (x_N⁺ − x_f)/terminal_unit, dimensionless (6,): the arrival miss."""
        return (self.motion.arrival(x, u) - self.problem.xf) / self.terminal_unit


@dataclass(frozen=True)
class SCvxState:
    """Where an SCvx* run stopped, to continue from on a nearby problem (the osculating closure's
    re-solve: the same problem with slightly biased constraints): the multipliers λ ``(6,)`` and
    μ ``(K,)``, the weight w, the threshold δ, the trust radius r, and the scaling the run used
    (state ranges s_x ``(6,)`` m, control range s_u m/s, terminal unit m), so that λ, μ, w and r
    keep their meaning."""

    lam: np.ndarray
    mu: np.ndarray
    w: float
    delta: float
    r: float
    s_x: np.ndarray
    s_u: float
    terminal_unit: float

    def to_dict(self) -> dict:
        """JSON-able (an evaluation record keeps it for its checks' closure); δ = ∞ (never set) is null."""
        return {
            "lam": self.lam.tolist(),
            "mu": self.mu.tolist(),
            "w": self.w,
            "delta": None if np.isinf(self.delta) else self.delta,
            "r": self.r,
            "s_x": self.s_x.tolist(),
            "s_u": self.s_u,
            "terminal_unit": self.terminal_unit,
        }

    @classmethod
    def from_dict(cls, d: dict) -> SCvxState:
        return cls(
            np.asarray(d["lam"], dtype=float),
            np.asarray(d["mu"], dtype=float),
            float(d["w"]),
            np.inf if d["delta"] is None else float(d["delta"]),
            float(d["r"]),
            np.asarray(d["s_x"], dtype=float),
            float(d["s_u"]),
            float(d["terminal_unit"]),
        )


@dataclass
class _Penalty:
    """The augmented Lagrangian's multipliers λ (terminal), μ (safety), weight w and threshold δ."""

    lam: np.ndarray
    mu: np.ndarray
    w: float
    delta: float = np.inf

    def cost(self, cost: float, g: np.ndarray, h: np.ndarray) -> float:
        return _penalized_cost(cost, g, h, self.lam, self.mu, self.w)

    def update(self, g: np.ndarray, h: np.ndarray, dJ: float, params: SCvxParams) -> None:
        """SCvx*'s update on an accepted step with |ΔJ| < δ."""
        if abs(dJ) < self.delta:
            self.lam = self.lam + self.w * g
            self.mu = np.maximum(0.0, self.mu + self.w * h)
            self.w = min(params.beta * self.w, params.w_max)
            self.delta = abs(dJ) if np.isinf(self.delta) else params.gamma * self.delta


def _timed(clock: dict[str, float], fn, *args):
    """fn(*args), its wall time added to clock["model"] (the safety model's share of the runtime)."""
    t0 = time.perf_counter()
    out = fn(*args)
    clock["model"] += time.perf_counter() - t0
    return out


def _violation(g, h) -> float:
    """χ = ‖[g; h₊]‖₂: terminal residual and positive parts of the safety values (their smooth
    maximum over the drift epochs, ≥ the worst epoch's: SafetyEvaluation.smooth)."""
    return float(np.linalg.norm(np.concatenate([g, np.maximum(h, 0.0)])))


def _penalized_cost(cost, g, h, lam, mu, w) -> float:
    hp = np.maximum(h, 0.0)
    return float(cost + lam @ g + 0.5 * w * g @ g + mu @ hp + 0.5 * w * hp @ hp)


def _guess(problem: Problem, initial: Solution) -> tuple[np.ndarray, np.ndarray]:
    """Copies of the initial states (N, 6) and controls (N, 3); ValueError if they do not fit the problem."""
    x, u = np.array(initial.states, dtype=float), np.array(initial.controls, dtype=float)
    if x.shape != (problem.n_steps, 6) or u.shape != (problem.n_steps, 3):
        raise ValueError(
            f"initial guess must have states ({problem.n_steps}, 6) and controls "
            f"({problem.n_steps}, 3), got {x.shape} and {u.shape}"
        )
    return x, u


def _unusable(x: np.ndarray, u: np.ndarray, t_start: float) -> Solution:
    """The result for a guess SCvx* cannot start from (non-finite, or outside the exact model's
    domain): "numerical", no iteration, the guess itself."""
    return Solution(
        method="scp",
        status="numerical",
        states=x,
        controls=u,
        cost=float("nan"),
        runtime_s=time.perf_counter() - t_start,
        converged=False,
        iterations=0,
    )


def _candidate(motion: Motion, safety: SafetyModel, sub: _Subproblem, res: conic.ConicSolution):
    """The subproblem's solution as a candidate (x, u, its safety evaluation); the states are the
    exact propagation of its controls for the exact model. None if it leaves the model's domain."""
    x_new, u_new, _, extra = sub.layout.split(res.z)
    try:
        if motion.exact is not None:
            x_new, u_new = sub.corrected(motion.propagate(u_new), u_new, extra[:6])
        return x_new, u_new, safety.evaluate(x_new, u_new)
    except ValueError:
        return None


def _trust_radius(r: float, rho: float, params: SCvxParams) -> float:
    """SCvx*'s trust-region update from the ratio ρ of actual to predicted decrease."""
    if rho < params.rho1:
        return max(r / params.alpha1, params.r_min)
    if rho >= params.rho2:
        return min(params.alpha2 * r, params.r_max)
    return r


def solve_scp(
    model: Model,
    initial: Solution,
    params: SCvxParams = SCvxParams(),
    log: Callable[[str], None] | None = None,
    resume: SCvxState | None = None,
) -> Solution:
    """Refine ``initial`` (any trajectory: a CVX solution, an ART rollout) into a passively safe one
    on ``model`` (:class:`tradespace.optimize.model.Model`: its trajectory model and safety model).

    On the exact secular-J2 model (fidelity ``mean-j2``) this is single shooting: the states are
    always the exact propagation of the controls, and the subproblem uses the step Jacobians at the
    reference. Never raises for a numerical or solver failure; the result's status says why it
    stopped: "converged", "iteration_limit", "solver_failure" or "numerical". ``log`` receives one
    line per iteration (J, L, ΔJ, ΔL, ρ, r, χ, w) when given. ``resume``: continue from where an
    earlier run stopped (its ``Solution.scvx_state``: multipliers, weight, trust radius and scaling)
    instead of the paper's initial w and r, for a problem close to that run's (ValueError if its
    number of constrained maneuvers differs); the result's ``scvx_state`` is where this run stopped.
    """
    t_start = time.perf_counter()
    problem, safety, motion = model.problem, model.safety, model.motion
    if resume is not None and len(resume.mu) != len(safety.steps):
        raise ValueError(
            f"resume: the state has {len(resume.mu)} safety multipliers, the problem "
            f"{len(safety.steps)} constrained maneuvers"
        )
    x_ref, u_ref = _guess(problem, initial)
    try:
        if not (np.all(np.isfinite(x_ref)) and np.all(np.isfinite(u_ref))):
            raise ValueError("non-finite initial guess")
        if (
            motion.exact is not None
        ):  # single shooting: the guess's states are those of its controls
            x_ref = motion.propagate(u_ref)
    except ValueError:  # ... or it leaves the exact model's domain (servicer e < 0 or ≥ 1)
        return _unusable(x_ref, u_ref, t_start)
    if resume is None:
        s_x = np.maximum(np.max(np.abs(x_ref), axis=0), 1.0)
        s_u = max(float(np.max(np.abs(u_ref))), 1e-2 * problem.u_max)
        miss = float(np.max(np.abs(motion.arrival(x_ref, u_ref) - problem.xf)))
        unit = max(TERMINAL_UNIT, miss / TERMINAL_SPAN)
        pen, r = _Penalty(np.zeros(6), np.zeros(len(safety.steps)), params.w_init), params.r_init
    else:
        s_x, s_u, unit = resume.s_x, resume.s_u, resume.terminal_unit
        pen = _Penalty(resume.lam.copy(), resume.mu.copy(), resume.w, resume.delta)
        r = float(np.clip(resume.r, params.r_min, params.r_max))
    sub = _Subproblem(problem, motion, safety, s_x, s_u, unit)
    clock = {"setup": time.perf_counter() - t_start, "solver": 0.0, "model": 0.0}
    try:
        ev = _timed(clock, safety.evaluate, x_ref, u_ref)
        lin_ref = _timed(clock, safety.linearize_smooth, x_ref, u_ref, ev)
    except (
        ValueError
    ):  # the guess's drifts, or the differences of its Jacobian, leave the exact model's domain
        return _unusable(x_ref, u_ref, t_start)
    g_ref = sub.terminal_residual(x_ref, u_ref)
    J_ref = pen.cost(control_cost(u_ref), g_ref, ev.smooth)
    cost_history, chi_history = [control_cost(u_ref)], [_violation(g_ref, ev.smooth)]
    status, converged, it = "iteration_limit", False, 0
    while it < params.max_iter:
        it += 1
        res = sub.solve(x_ref, u_ref, *lin_ref, pen.lam, pen.mu, pen.w, r)
        clock["solver"] += res.solve_time_s
        if not res.status.startswith("optimal"):
            status, it = "solver_failure", it - 1
            break
        candidate = _timed(clock, _candidate, motion, safety, sub, res)
        if (
            candidate is None
        ):  # the step leaves the exact model's domain: reject it, shrink the trust region
            r = max(r / params.alpha1, params.r_min)
            cost_history.append(control_cost(u_ref))
            chi_history.append(_violation(g_ref, ev.smooth))
            if r <= params.r_min:
                status = "numerical"
                break
            continue
        x_new, u_new, ev_new = candidate
        g_new, cost_new = sub.terminal_residual(x_new, u_new), control_cost(u_new)
        J_new, L = pen.cost(cost_new, g_new, ev_new.smooth), res.objective
        dJ, dL = J_ref - J_new, J_ref - L
        if not np.isfinite(J_new) or not np.isfinite(L):
            status = "numerical"
            break
        rho = 1.0 if abs(dL) < 1e-12 else dJ / dL
        chi = _violation(g_new, ev_new.smooth)
        if log is not None:
            log(
                f"it {it:2d} J {J_new:10.5f} L {L:10.5f} dJ {dJ:+.3e} dL {dL:+.3e} rho {rho:+.3f} "
                f"r {r:.2e} chi {chi:.3e} w {pen.w:.1e} cost {cost_new:.4f} c1 {ev_new.c1} "
                f"viol {np.flatnonzero(ev_new.worst > 0).tolist()}"
            )
        if abs(dJ) <= params.eps and chi <= params.eps:
            x_ref, u_ref, ev = x_new, u_new, ev_new
            cost_history.append(cost_new)
            chi_history.append(chi)
            status, converged = "converged", True
            break
        r = _trust_radius(r, rho, params)
        if rho >= params.rho0:
            x_ref, u_ref, ev, g_ref = x_new, u_new, ev_new, g_new
            pen.update(g_new, ev_new.smooth, dJ, params)
            try:
                lin_ref = _timed(clock, safety.linearize_smooth, x_ref, u_ref, ev)
            except (
                ValueError
            ):  # the Jacobian's differences leave the exact model's domain at the new reference
                status = "numerical"
                break
            J_ref = pen.cost(control_cost(u_ref), g_ref, ev.smooth)
        else:
            # Rejected: the reference and the penalty stay, so while the shrunk radius still admits
            # this step the next subproblem has the same solution and is rejected again. Those
            # iterations are counted (the iterates are the reference algorithm's) but not solved.
            step = sub.step_length(x_ref, u_ref, res)
            while it < params.max_iter and r > params.r_min and r >= step * (1.0 + _SAME_STEP):
                it += 1
                cost_history.append(control_cost(u_ref))
                chi_history.append(_violation(g_ref, ev.smooth))
                if log is not None:
                    log(
                        f"it {it:2d} same candidate (the step {step:.2e} < r {r:.2e}): rejected again"
                    )
                r = max(r / params.alpha1, params.r_min)
        cost_history.append(control_cost(u_ref))
        chi_history.append(_violation(g_ref, ev.smooth))
        if r <= params.r_min and rho < params.rho1:
            status = "numerical"  # trust region collapsed: the linearization cannot make progress
            break
    # The returned trajectory is re-propagated from the controls so it satisfies the dynamics exactly.
    x_out = motion.propagate(u_ref)
    elapsed = time.perf_counter() - t_start
    return Solution(
        method="scp",
        status=status,
        states=x_out,
        controls=u_ref.copy(),
        cost=control_cost(u_ref),
        runtime_s=elapsed,
        violations=int(safety.evaluate(x_out, u_ref).c1),
        converged=converged,
        iterations=it,
        cost_history=cost_history,
        violation_history=chi_history,
        runtime_split={**clock, "other": elapsed - sum(clock.values())},
        scvx_state=SCvxState(pen.lam.copy(), pen.mu.copy(), pen.w, pen.delta, r, s_x, s_u, unit),
    )
