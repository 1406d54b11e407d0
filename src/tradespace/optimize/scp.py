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
(``subproblem.Subproblem.corrected``, as in trust-region SQP, Nocedal & Wright §18.3): the controls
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
from tradespace.optimize.model import Model, Motion
from tradespace.optimize.result import Solution, control_cost
from tradespace.optimize.safety import SafetyEvaluation, SafetyModel
from tradespace.optimize.subproblem import Subproblem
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


def _candidate(motion: Motion, safety: SafetyModel, sub: Subproblem, res: conic.ConicSolution):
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


def _scaling(problem: Problem, motion: Motion, x_ref, u_ref, params: SCvxParams, n_safety: int):
    """(s_x ``(6,)`` m, s_u m/s, terminal unit m, penalty, trust radius) of a fresh run: the guess's
    ranges, its terminal unit, and the paper's initial w and r (module docstring)."""
    s_x = np.maximum(np.max(np.abs(x_ref), axis=0), 1.0)
    s_u = max(float(np.max(np.abs(u_ref))), 1e-2 * problem.u_max)
    miss = float(np.max(np.abs(motion.arrival(x_ref, u_ref) - problem.xf)))
    unit = max(TERMINAL_UNIT, miss / TERMINAL_SPAN)
    pen, r = _Penalty(np.zeros(6), np.zeros(n_safety), params.w_init), params.r_init
    return s_x, s_u, unit, pen, r


def _resumed(resume: SCvxState, params: SCvxParams):
    """:func:`_scaling`'s tuple where a run continues from ``resume`` (its radius clipped to r's range)."""
    s_x, s_u, unit = resume.s_x, resume.s_u, resume.terminal_unit
    pen = _Penalty(resume.lam.copy(), resume.mu.copy(), resume.w, resume.delta)
    r = float(np.clip(resume.r, params.r_min, params.r_max))
    return s_x, s_u, unit, pen, r


@dataclass
class _Run:
    """One SCvx* run between iterations: the reference z̄ = (x̄ ``(N, 6)`` m, ū ``(N, 3)`` m/s), its
    safety evaluation, terminal residual g, penalized cost J and safety linearization, the penalty,
    the trust radius r, the iteration count, the histories and the wall-time clock (s)."""

    model: Model
    sub: Subproblem
    params: SCvxParams
    log: Callable[[str], None] | None
    clock: dict[str, float]
    pen: _Penalty
    r: float
    x_ref: np.ndarray
    u_ref: np.ndarray
    ev: SafetyEvaluation
    g_ref: np.ndarray
    J_ref: float
    lin_ref: tuple
    cost_history: list[float]
    chi_history: list[float]
    status: str = "iteration_limit"
    converged: bool = False
    it: int = 0

    def record(self) -> None:
        """Append the reference's Δv and violation χ to the histories."""
        self.cost_history.append(control_cost(self.u_ref))
        self.chi_history.append(_violation(self.g_ref, self.ev.smooth))

    def stop(self, status: str) -> bool:
        """Set the status the run stopped with; True (for ``iterate``'s return)."""
        self.status = status
        return True

    def iterate(self) -> bool:
        """One SCvx* iteration (already counted in ``it``): solve, candidate, ρ, accept or reject
        (module docstring). True where the run stops."""
        p, pen, clock = self.params, self.pen, self.clock
        res = self.sub.solve(self.x_ref, self.u_ref, *self.lin_ref, pen.lam, pen.mu, pen.w, self.r)
        clock["solver"] += res.solve_time_s
        if not res.status.startswith("optimal"):
            self.status, self.it = "solver_failure", self.it - 1
            return True
        safety, motion = self.model.safety, self.model.motion
        candidate = _timed(clock, _candidate, motion, safety, self.sub, res)
        if candidate is None:  # the step leaves the exact model's domain: reject it, shrink r
            self.r = max(self.r / p.alpha1, p.r_min)
            self.record()
            return self.r <= p.r_min and self.stop("numerical")
        x_new, u_new, ev_new = candidate
        g_new, cost_new = self.sub.terminal_residual(x_new, u_new), control_cost(u_new)
        J_new, L = pen.cost(cost_new, g_new, ev_new.smooth), res.objective
        dJ, dL = self.J_ref - J_new, self.J_ref - L
        if not np.isfinite(J_new) or not np.isfinite(L):
            return self.stop("numerical")
        rho = 1.0 if abs(dL) < 1e-12 else dJ / dL
        chi = _violation(g_new, ev_new.smooth)
        if self.log is not None:
            self.log(
                f"it {self.it:2d} J {J_new:10.5f} L {L:10.5f} dJ {dJ:+.3e} dL {dL:+.3e} "
                f"rho {rho:+.3f} r {self.r:.2e} chi {chi:.3e} w {pen.w:.1e} cost {cost_new:.4f} "
                f"c1 {ev_new.c1} viol {np.flatnonzero(ev_new.worst > 0).tolist()}"
            )
        if abs(dJ) <= p.eps and chi <= p.eps:
            self.x_ref, self.u_ref, self.ev = x_new, u_new, ev_new
            self.cost_history.append(cost_new)
            self.chi_history.append(chi)
            self.status, self.converged = "converged", True
            return True
        self.r = _trust_radius(self.r, rho, p)
        if rho >= p.rho0:
            if not self.accept(x_new, u_new, ev_new, g_new, dJ):
                return self.stop("numerical")
        else:
            self.skip_rejections(self.sub.step_length(self.x_ref, self.u_ref, res))
        self.record()
        # the trust region collapsed: the linearization cannot make progress
        return self.r <= p.r_min and rho < p.rho1 and self.stop("numerical")

    def accept(self, x_new, u_new, ev_new, g_new, dJ: float) -> bool:
        """Make the candidate the reference, update the penalty and relinearize; False where the
        Jacobian's differences leave the exact model's domain at the new reference."""
        self.x_ref, self.u_ref, self.ev, self.g_ref = x_new, u_new, ev_new, g_new
        self.pen.update(g_new, ev_new.smooth, dJ, self.params)
        try:
            args = (self.x_ref, self.u_ref, self.ev)
            self.lin_ref = _timed(self.clock, self.model.safety.linearize_smooth, *args)
        except ValueError:
            return False
        self.J_ref = self.pen.cost(control_cost(self.u_ref), self.g_ref, self.ev.smooth)
        return True

    def skip_rejections(self, step: float) -> None:
        """After a rejection the reference and the penalty stay, so while the shrunk radius still
        admits this step (its scaled length) the next subproblem has the same solution and is
        rejected again: those iterations are counted (the reference algorithm's iterates), not solved."""
        p = self.params
        while self.it < p.max_iter and self.r > p.r_min and self.r >= step * (1.0 + _SAME_STEP):
            self.it += 1
            self.record()
            if self.log is not None:
                self.log(
                    f"it {self.it:2d} same candidate (the step {step:.2e} < r {self.r:.2e}): "
                    "rejected again"
                )
            self.r = max(self.r / p.alpha1, p.r_min)

    def solution(self, t_start: float) -> Solution:
        """The result: the reference's controls, their states re-propagated (the dynamics hold
        exactly), where the run stopped, and the runtime split (s)."""
        x_out = self.model.motion.propagate(self.u_ref)
        elapsed = time.perf_counter() - t_start
        pen, sub, clock = self.pen, self.sub, self.clock
        state = SCvxState(
            pen.lam.copy(),
            pen.mu.copy(),
            pen.w,
            pen.delta,
            self.r,
            sub.s_x,
            sub.s_u,
            sub.terminal_unit,
        )
        return Solution(
            method="scp",
            status=self.status,
            states=x_out,
            controls=self.u_ref.copy(),
            cost=control_cost(self.u_ref),
            runtime_s=elapsed,
            violations=int(self.model.safety.evaluate(x_out, self.u_ref).c1),
            converged=self.converged,
            iterations=self.it,
            cost_history=self.cost_history,
            violation_history=self.chi_history,
            runtime_split={**clock, "other": elapsed - sum(clock.values())},
            scvx_state=state,
        )


def _start(
    model: Model, initial: Solution, params: SCvxParams, log, resume: SCvxState | None, t_start
) -> _Run | Solution:
    """The run at the guess (single shooting on the exact model: the states of its controls), or
    :func:`_unusable`'s result where the guess is non-finite or leaves the exact model's domain."""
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
        if motion.exact is not None:  # single shooting: the guess's states are its controls'
            x_ref = motion.propagate(u_ref)
    except ValueError:  # ... or it leaves the exact model's domain (servicer e < 0 or ≥ 1)
        return _unusable(x_ref, u_ref, t_start)
    if resume is None:
        s_x, s_u, unit, pen, r = _scaling(problem, motion, x_ref, u_ref, params, len(safety.steps))
    else:
        s_x, s_u, unit, pen, r = _resumed(resume, params)
    sub = Subproblem(problem, motion, safety, s_x, s_u, unit)
    clock = {"setup": time.perf_counter() - t_start, "solver": 0.0, "model": 0.0}
    try:
        ev = _timed(clock, safety.evaluate, x_ref, u_ref)
        lin_ref = _timed(clock, safety.linearize_smooth, x_ref, u_ref, ev)
    except ValueError:  # the guess's drifts or its Jacobian's differences leave the model's domain
        return _unusable(x_ref, u_ref, t_start)
    g_ref = sub.terminal_residual(x_ref, u_ref)
    J_ref = pen.cost(control_cost(u_ref), g_ref, ev.smooth)
    histories = [control_cost(u_ref)], [_violation(g_ref, ev.smooth)]
    return _Run(
        model, sub, params, log, clock, pen, r, x_ref, u_ref, ev, g_ref, J_ref, lin_ref, *histories
    )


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
    run = _start(model, initial, params, log, resume, t_start)
    if isinstance(run, Solution):
        return run
    while run.it < params.max_iter:
        run.it += 1
        if run.iterate():
            break
    return run.solution(t_start)
