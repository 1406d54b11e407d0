"""SCvx*'s convex subproblem at a reference z̄ = (x̄, ū): the static conic blocks of one problem, the
per-iteration rows (linearized safety, trust region, the exact model's affine dynamics), and the exact
model's second-order correction of a candidate. The formulation and its scaling are in
:mod:`tradespace.optimize.scp`'s docstring and docs/optimization.md. Units: states a·ROE m,
controls RTN m/s.
"""

from __future__ import annotations

import numpy as np

from tradespace.optimize import conic
from tradespace.optimize.closing import IDLE_WEIGHT
from tradespace.optimize.model import Motion
from tradespace.optimize.safety import SafetyModel
from tradespace.scenarios import Problem


class Subproblem:
    """Static conic blocks of one problem plus the per-iteration rows of SCvx*, at the scaling s_x
    ``(6,)`` m, s_u m/s and terminal unit m of one run."""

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
        # (x̄, ū, rows, terminal sensitivity) of the exact model's last affine rows
        self._last_zero = None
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
        """The subproblem at the reference x̄ ``(N, 6)`` m, ū ``(N, 3)`` m/s with the safety values
        h̄ ``(K,)`` and gradients ``(K, 6)``, ``(K, 3)`` of its constrained steps, multipliers λ
        ``(6,)``, μ ``(K,)``, weight w and trust radius r (dimensionless), solved by Clarabel."""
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
        # the safety gradients' at this reference: computed once
        J = motion.exact.jacobians(x_ref, u_ref)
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
        SCvx* shrinks its trust region for it (:mod:`tradespace.optimize.scp`). Returns (x, u)."""
        S = self._last_zero[3]
        predicted = self.problem.xf + self.terminal_unit * xi  # the subproblem's own arrival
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
        except ValueError:  # the corrected controls leave the model's domain: keep the candidate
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
