"""The terminal closing: the least change of a trajectory's burns that puts its arrival on the
waypoint on the LTV model (x_N + Γ_N u_N = x_f exactly), batched over trajectories of one horizon.

Why: an autoregressive rollout drifts off the waypoint (the errors of every predicted impulse
accumulate along-track), and what the repair and SCvx* receive must reach it. "least-dv" (the
default) re-balances the rollout's own burns by iteratively reweighted least squares towards the
least-fuel plan on its burn epochs, keeping idle epochs idle; "least-norm" spreads the correction
over every epoch. Decision and evidence: docs/decisions/0004-least-dv-terminal-closing.md.
Units: states a·ROE m, controls RTN m/s.
"""

from __future__ import annotations

import numpy as np

from tradespace.dynamics import propagate

CLOSINGS = ("least-dv", "least-norm")
IDLE_WEIGHT = 0.02
"""An idle epoch's weight, as a fraction of the trajectory's mean impulse: the reweighting of the
least-dv closing, and of the safety repair's and SCvx*'s second-order correction, which follow it."""
LEAST_DV_STEPS: dict[str, int] = {"leo": 1, "elliptic": 4}
"""Reweighted steps of the least-dv closing per model scenario, chosen by the closed-loop score on
the validation scenarios (docs/decisions/0004)."""


def arrival(x_last: np.ndarray, cim_last: np.ndarray, u_last: np.ndarray) -> np.ndarray:
    """The post-maneuver state at the last epoch, x_N + Γ_N u_N ``(B, 6)``: what must equal x_f."""
    return x_last + np.einsum("bij,bj->bi", cim_last, u_last)


def _least_norm(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The least-norm solutions x of A x = b, A ``(G, 6, k)`` of full row rank, b ``(G, 6)``: Aᵀ(AAᵀ)⁻¹b
    through the 6 × 6 normal matrices (a tenth of the time of the pseudo-inverse's SVD of A), with
    the pseudo-inverse for a batch where one of them is singular."""
    try:
        return np.einsum(
            "gji,gj->gi", A, np.linalg.solve(A @ A.transpose(0, 2, 1), b[..., None])[..., 0]
        )
    except np.linalg.LinAlgError:
        return np.einsum("gij,gj->gi", np.linalg.pinv(A), b)


def close_terminal(
    stm: np.ndarray,
    cim: np.ndarray,
    x0: np.ndarray,
    u: np.ndarray,
    xf: np.ndarray,
    m: int,
    closing: str = "least-dv",
    steps: int = 1,
) -> np.ndarray:
    """The last m impulses of G same-horizon trajectories corrected so that x_N + Γ_N u_N = x_f
    holds exactly. stm ``(G, N−1, 6, 6)``, cim ``(G, N, 6, 3)``, x0/xf ``(G, 6)`` m, u ``(G, N, 3)``
    m/s; returns the corrected controls ``(G, N, 3)``.

    ``closing``: "least-norm", the correction δ of least Σ‖δ_j‖²; or "least-dv", ``steps`` steps of
    iteratively reweighted least squares started from the given burns, each taking the controls u′
    of least Σ‖u′_j‖²/w_j that reach the waypoint, w_j = ‖u_j‖ + ``IDLE_WEIGHT`` × the mean impulse
    of the previous step's controls (the first step minimizes the second-order expansion of the
    delivered Σ‖u_j + δ_j‖ under the terminal equality).
    """
    G, n = u.shape[:2]
    m = min(m, n)
    # effect of u_j on z = x_{N-1} + Γ_{N-1} u_{N-1}: T_j Γ_j with T_j = Φ_{N-2}⋯Φ_j (T_{N-1} = I)
    T = np.broadcast_to(np.eye(6), (G, 6, 6))
    cols = []
    for j in range(n - 1, n - 1 - m, -1):
        cols.append(T @ cim[:, j])
        if j > 0:
            T = T @ stm[:, j - 1]
    A = np.concatenate(cols[::-1], axis=2)  # (G, 6, 3m) for u_{N-m} .. u_{N-1}
    miss = arrival(propagate(stm, cim, x0, u)[:, -1], cim[:, n - 1], u[:, n - 1]) - xf
    out = u.copy()
    if closing == "least-norm":
        out[:, n - m :] -= _least_norm(A, miss).reshape(G, m, 3)
        return out
    target = (
        np.einsum("gij,gj->gi", A, u[:, n - m :].reshape(G, 3 * m)) - miss
    )  # what the m impulses must do
    v = u[:, n - m :]
    for _ in range(steps):  # each step reweighted by the last one's burns
        mag = np.linalg.norm(v, axis=2)  # (G, m)
        root = np.repeat(
            np.sqrt(mag + IDLE_WEIGHT * mag.mean(axis=1, keepdims=True) + 1e-12), 3, axis=1
        )  # W^(1/2)
        v = (root * _least_norm(A * root[:, None, :], target)).reshape(G, m, 3)
    out[:, n - m :] = v
    return out
