"""Conic data for the trajectory problems, assembled directly as sparse arrays, solved by Clarabel.

A problem is data (cvxpy/Clarabel style): minimize ½ zᵀPz + qᵀz subject to A z + s = b with s in a
product of cones (zero, nonnegative, second-order), in that row order. There is no modelling
language in the hot path: every block is built from index arrays in one vectorized call.

Decision vector layout for an N-step trajectory (``Layout``)::

    z = [ x (N·6, a·ROE m) | u (N·3, m/s RTN) | t (N, m/s: epigraph of ‖u_k‖) | extra ... ]
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import clarabel
import numpy as np
import scipy.sparse as sp

from tradespace.optimize.conic_loops import csc_from_coo


@dataclass(frozen=True)
class Layout:
    """Index map of the decision vector for N steps plus ``n_extra`` trailing variables."""

    n_steps: int
    n_extra: int = 0

    @property
    def x0(self) -> int:
        return 0

    @property
    def u0(self) -> int:
        return 6 * self.n_steps

    @property
    def t0(self) -> int:
        return 9 * self.n_steps

    @property
    def extra0(self) -> int:
        return 10 * self.n_steps

    @property
    def size(self) -> int:
        return 10 * self.n_steps + self.n_extra

    def x_index(self) -> np.ndarray:
        """(N, 6) column indices of the states."""
        return self.x0 + np.arange(6 * self.n_steps).reshape(self.n_steps, 6)

    def u_index(self) -> np.ndarray:
        """(N, 3) column indices of the controls."""
        return self.u0 + np.arange(3 * self.n_steps).reshape(self.n_steps, 3)

    def t_index(self) -> np.ndarray:
        return self.t0 + np.arange(self.n_steps)

    def scale(self, s_x: np.ndarray, s_u: float, s_extra: np.ndarray | float = 1.0) -> np.ndarray:
        """Per-variable magnitudes (size,): s_x (6,) for every state, s_u for u and t (one value, so
        that the second-order cones survive the scaling), s_extra for the trailing variables."""
        return np.concatenate(
            [
                np.tile(s_x, self.n_steps),
                np.full(4 * self.n_steps, float(s_u)),
                np.broadcast_to(np.asarray(s_extra, dtype=float), (self.n_extra,)),
            ]
        )

    def split(self, z: np.ndarray):
        """(states (N,6), controls (N,3), epigraph (N,), extra (n_extra,)) views of z."""
        n = self.n_steps
        return (
            z[: 6 * n].reshape(n, 6),
            z[6 * n : 9 * n].reshape(n, 3),
            z[9 * n : 10 * n],
            z[10 * n :],
        )


@dataclass
class Block:
    """Rows of A z + s = b belonging to one cone type: A (COO parts) and b."""

    rows: np.ndarray
    cols: np.ndarray
    vals: np.ndarray
    b: np.ndarray

    @property
    def n_rows(self) -> int:
        return int(self.b.shape[0])

    @staticmethod
    def stack(blocks: list[Block]) -> Block:
        offset, rows = 0, []
        for blk in blocks:
            rows.append(blk.rows + offset)
            offset += blk.n_rows
        return Block(
            np.concatenate(rows),
            np.concatenate([b.cols for b in blocks]),
            np.concatenate([b.vals for b in blocks]),
            np.concatenate([b.b for b in blocks]),
        )


def _dense_rows(row0: np.ndarray, cols: np.ndarray, mats: np.ndarray):
    """COO parts of blocks: mats (K, r, c) placed at rows row0[k]+0..r−1 and columns cols (K, c)."""
    K, r, c = mats.shape
    rows = (row0[:, None, None] + np.arange(r)[None, :, None]) * np.ones((1, 1, c), dtype=int)
    cc = np.broadcast_to(cols[:, None, :], (K, r, c))
    return rows.ravel(), cc.ravel(), mats.ravel()


def dynamics_block(
    layout: Layout, x_init: np.ndarray, A: np.ndarray, Bu: np.ndarray, c: np.ndarray | None = None
) -> Block:
    """Zero-cone rows: x_0 = x_init and x_{k+1} − A_k x_k − Bu_k u_k = c_k (6N rows).

    A ``(N−1, 6, 6)``, Bu ``(N−1, 6, 3)``, c ``(N−1, 6)`` (default 0): the LTV model is A = Φ,
    Bu = ΦΓ, c = 0; SCvx* on the exact model passes its step Jacobians at the reference and
    c_k = f_k(x̄_k, ū_k) − A_k x̄_k − Bu_k ū_k.
    """
    n = layout.n_steps
    xi, ui = layout.x_index(), layout.u_index()
    eye_rows = np.arange(6 * n)
    parts = [(eye_rows, xi.ravel(), np.ones(6 * n))]  # +x_0 and +x_{k+1}
    row0 = 6 + 6 * np.arange(n - 1)
    parts.append(_dense_rows(row0, xi[:-1], -A))
    parts.append(_dense_rows(row0, ui[:-1], -Bu))
    b = np.zeros(6 * n)
    b[:6] = x_init
    if c is not None:
        b[6:] = np.asarray(c).ravel()
    return Block(*(np.concatenate(p) for p in zip(*parts)), b)


def terminal_block(
    layout: Layout,
    x_final: np.ndarray,
    Ju: np.ndarray,
    Jx: np.ndarray | None = None,
    slack_cols: np.ndarray | None = None,
    slack_scale: np.ndarray | None = None,
) -> Block:
    """Zero-cone rows Jx x_{N−1} + Ju u_{N−1} (− diag(scale) ξ) = x_final (6 rows): the post-maneuver
    state at arrival, x_{N−1} + Γ_{N−1} u_{N−1} in the LTV model (Jx = I, Ju = Γ_{N−1})."""
    xi, ui = layout.x_index(), layout.u_index()
    x_part = (
        (np.arange(6), xi[-1], np.ones(6))
        if Jx is None
        else _dense_rows(np.array([0]), xi[-1:], Jx[None])
    )
    parts = [x_part, _dense_rows(np.array([0]), ui[-1:], np.asarray(Ju)[None])]
    if slack_cols is not None:
        parts.append((np.arange(6), slack_cols, -slack_scale))
    return Block(*(np.concatenate(p) for p in zip(*parts)), np.asarray(x_final, dtype=float).copy())


def control_bound_block(layout: Layout, u_max: float) -> Block:
    """Nonnegative rows t_k ≤ u_max (N rows); with the SOC rows this is ‖u_k‖ ≤ u_max."""
    n = layout.n_steps
    return Block(np.arange(n), layout.t_index(), np.ones(n), np.full(n, float(u_max)))


def epigraph_block(layout: Layout) -> Block:
    """Second-order rows (t_k, u_k) ∈ SOC(4) for every k (4N rows, N cones)."""
    n = layout.n_steps
    cols = np.concatenate([layout.t_index()[:, None], layout.u_index()], axis=1).ravel()
    return Block(np.arange(4 * n), cols, -np.ones(4 * n), np.zeros(4 * n))


@dataclass
class ConicSolution:
    status: str  # "optimal", "optimal_inaccurate", "infeasible", "solver_failure"
    z: np.ndarray
    objective: float
    solve_time_s: float
    iterations: int


_STATUS = {
    "Solved": "optimal",
    "AlmostSolved": "optimal_inaccurate",
    "PrimalInfeasible": "infeasible",
    "AlmostPrimalInfeasible": "infeasible",
    "DualInfeasible": "unbounded",
    "AlmostDualInfeasible": "unbounded",
}


def settings(tol: float = 1e-8) -> clarabel.DefaultSettings:
    """Clarabel settings for these small problems.

    Iterative refinement is off: on these ~500-variable KKT systems it doubles the time per
    interior-point iteration (measured 8.9 → 5.0 ms on an SCvx* subproblem) without changing the
    optimum beyond 1e-9; the CVXPY agreement test guards the accuracy.
    """
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = tol
    s.max_threads = 1
    s.iterative_refinement_enable = False
    return s


def solve(
    n_vars: int,
    q: np.ndarray,
    zero: Block,
    nonneg: Block,
    soc: Block,
    n_soc: int,
    P_diag: np.ndarray | None = None,
    scale: np.ndarray | None = None,
    tol: float = 1e-8,
) -> ConicSolution:
    """Solve min ½zᵀdiag(P)z + qᵀz over the three row blocks with Clarabel.

    ``soc`` holds ``n_soc`` cones of dimension 4 (one per step). ``scale`` (n_vars,) is the
    typical magnitude of each variable: the solver works on z/scale, and every zero-cone and
    nonnegative row is normalized to unit ∞-norm, which is what keeps the interior-point
    iteration count low when states are 10⁵ m and controls 10⁻² m/s. The returned z and
    objective are in the original units. Never raises for a solver failure: the status says
    what happened.
    """
    blk = Block.stack([zero, nonneg, soc])
    scale = np.ones(n_vars) if scale is None else np.asarray(scale, dtype=float)
    vals = blk.vals * scale[blk.cols]
    n_lin = zero.n_rows + nonneg.n_rows
    row_norm = np.ones(blk.n_rows)
    row_max = np.zeros(blk.n_rows)
    np.maximum.at(row_max, blk.rows, np.abs(vals))
    row_norm[:n_lin] = np.where(row_max[:n_lin] > 0, row_max[:n_lin], 1.0)
    vals = vals / row_norm[blk.rows]
    b = blk.b / row_norm
    A = sp.csc_matrix(
        csc_from_coo(blk.rows.astype(np.int64), blk.cols.astype(np.int64), vals, n_vars)[::-1],
        shape=(blk.n_rows, n_vars),
    )
    q = np.asarray(q, dtype=float) * scale
    idx = np.arange(n_vars)
    P_scaled = np.zeros(n_vars) if P_diag is None else np.asarray(P_diag, dtype=float) * scale**2
    P = sp.csc_matrix(
        (P_scaled, idx, np.arange(n_vars + 1)), shape=(n_vars, n_vars)
    )  # diagonal, zeros kept
    cones = [clarabel.ZeroConeT(zero.n_rows), clarabel.NonnegativeConeT(nonneg.n_rows)]
    cones += [clarabel.SecondOrderConeT(4)] * n_soc
    t0 = time.perf_counter()
    try:
        solver = clarabel.DefaultSolver(P, q, A, b, cones, settings(tol))
        sol = solver.solve()
    except Exception:  # noqa: BLE001 - a failure of the solver is a result, not a crash
        return ConicSolution(
            "solver_failure", np.full(n_vars, np.nan), np.nan, time.perf_counter() - t0, 0
        )
    elapsed = time.perf_counter() - t0
    status = _STATUS.get(str(sol.status).split(".")[-1], "solver_failure")
    z = np.asarray(sol.x) * scale
    if status.startswith("optimal") and not np.all(np.isfinite(z)):
        status = "solver_failure"
    return ConicSolution(status, z, float(sol.obj_val), elapsed, int(sol.iterations))
