"""Batched autoregressive ART rollout with the dynamics in the loop.

For B problems at once (different horizons, even different chiefs), step k:
feed [g, x_k, r_k, c_k = 0, (o_k)] → the control head gives u_k (clipped to ‖u‖ ≤ u_max) →
x_{k+1} = Φ_k (x_k + Γ_k u_k) with the very matrices the optimizer uses → feed u_k. The RTG starts
at the CVX optimum of each problem (a lower bound on its cost) and is decremented by ‖u_k‖; the
time to go counts down; the CTG is held at zero (condition on a violation-free future). Shorter
problems are padded at the end: under causal attention their finished rows never influence the
others, and a key/value cache makes every step cost O(tokens so far).

Final step: autoregression leaves a terminal miss (the errors of every predicted impulse drift
along-track). The trajectory is closed by the least-norm correction δu of the last m impulses that
makes x_N + Γ_N u_N = x_f exactly (6 equations, 3m unknowns), so what SCP receives is dynamically
feasible and reaches the waypoint. Default m = the whole horizon: spread over every impulse the
correction is small. Measured on 20 LEO instances with a half-trained model (raw miss 1.8 km):
m = 3 tripled the Δv (3.1× CVX) and SCP then converged in 85 % of cases; m = 10 gave 1.65× and
95 %; m = N gave 1.22× (raw rollout: 1.14×) and 95 % in fewer iterations. ``close_terminal = 0``
returns the raw rollout.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch

from tradespace.dynamics import LinearDynamics
from tradespace.model.checkpoint import Checkpoint
from tradespace.model.network import KVCache
from tradespace.model.tokens import observation
from tradespace.optimize.result import Solution
from tradespace.optimize.result import rollout as propagate
from tradespace.scenarios import Problem


@dataclass
class RolloutResult:
    """B rolled-out trajectories padded to N_max: states (B, N_max, 6) m, controls (B, N_max, 3) m/s,
    n_steps (B,), dv (B,) m/s, terminal_error (B,) m (before closing), runtime_s (whole batch)."""

    states: np.ndarray
    controls: np.ndarray
    n_steps: np.ndarray
    dv: np.ndarray
    terminal_error: np.ndarray
    runtime_s: float

    def solution(self, b: int) -> Solution:
        n = int(self.n_steps[b])
        return Solution(method="art", status="optimal", states=self.states[b, :n].copy(),
                        controls=self.controls[b, :n].copy(), cost=float(self.dv[b]),
                        runtime_s=self.runtime_s / len(self.n_steps))


def _close_terminal(lin: LinearDynamics, x0, u, xf, m: int) -> np.ndarray:
    """Least-norm correction of the last m impulses so that the terminal constraint holds."""
    n = u.shape[0]
    m = min(m, n)
    # effect of u_j on z = x_{N-1} + Γ_{N-1} u_{N-1}: T_j Γ_j with T_j = Φ_{N-2}⋯Φ_j (T_{N-1} = I)
    T = np.eye(6)
    cols = []
    for j in range(n - 1, n - 1 - m, -1):
        cols.append(T @ lin.cim[j])
        if j > 0:
            T = T @ lin.stm[j - 1]
    A = np.concatenate(cols[::-1], axis=1)  # (6, 3m) for u_{N-m} .. u_{N-1}
    x_last = propagate(lin, x0, u)[-1]
    miss = x_last + lin.cim[n - 1] @ u[n - 1] - xf
    du = -np.linalg.lstsq(A, miss, rcond=None)[0]
    out = u.copy()
    out[n - m:] += du.reshape(m, 3)
    return out


def rollout(ckpt: Checkpoint, problems: list[Problem], rtg0: np.ndarray, lins: list[LinearDynamics] | None = None,
            close_terminal: int | None = None, device: str = "cpu") -> RolloutResult:
    """Roll out ART on ``problems``; ``rtg0`` (B,) m/s initial reward-to-go (the CVX optima)."""
    t0 = time.perf_counter()
    model, norm, cfg = ckpt.model, ckpt.norm, ckpt.config
    B = len(problems)
    lins = [p.dynamics() for p in problems] if lins is None else lins
    n = np.array([p.n_steps for p in problems])
    N = int(n.max())
    if N > cfg.context:
        raise ValueError(f"horizon {N} exceeds the model context of {cfg.context} steps")
    stm = np.zeros((B, N, 6, 6))
    cim = np.zeros((B, N, 6, 3))
    for b, lin in enumerate(lins):
        stm[b, : n[b] - 1] = lin.stm
        cim[b, : n[b]] = lin.cim
    xf = np.stack([p.xf for p in problems])
    u_max = np.array([p.u_max for p in problems])
    obs = None
    if cfg.obs_dim:
        obs = observation(np.stack([p.chief.as_array() for p in problems]), np.array([p.dt for p in problems]), N)
    f32 = lambda a: torch.as_tensor(np.asarray(a), dtype=torch.float32, device=device)  # noqa: E731
    goal = f32(norm.state(xf))
    ctg = torch.zeros((B, 1), device=device)
    x = np.stack([p.x0 for p in problems]).astype(float)
    states = np.zeros((B, N, 6))
    controls = np.zeros((B, N, 3))
    rtg = np.asarray(rtg0, dtype=float).copy()
    cache = KVCache(cfg.n_layer)
    model.eval()
    for k in range(N):
        states[:, k] = x
        r = norm.rtg(rtg, np.maximum(n - k, 0))
        u_n = model.predict_control(cache, k, goal, f32(norm.state(x)), f32(r), ctg,
                                    None if obs is None else f32(obs[:, k]))
        u = norm.control_inverse(u_n.cpu().numpy().astype(float))
        mag = np.linalg.norm(u, axis=1)
        u *= np.minimum(1.0, u_max / np.maximum(mag, 1e-12))[:, None]
        active = k < n
        u[~active] = 0.0
        controls[:, k] = u
        model.feed_control(cache, k, f32(norm.control(u)))
        rtg = np.maximum(rtg - np.linalg.norm(u, axis=1), 0.0)
        x = np.einsum("bij,bj->bi", stm[:, k], x + np.einsum("bij,bj->bi", cim[:, k], u))
    term = np.array([np.linalg.norm(states[b, n[b] - 1] + cim[b, n[b] - 1] @ controls[b, n[b] - 1] - xf[b])
                     for b in range(B)])
    if close_terminal is None or close_terminal > 0:
        for b in range(B):
            m = int(n[b]) if close_terminal is None else close_terminal
            u_b = _close_terminal(lins[b], problems[b].x0, controls[b, : n[b]], xf[b], m)
            controls[b, : n[b]] = u_b
            states[b, : n[b]] = propagate(lins[b], problems[b].x0, u_b)
    dv = np.array([np.linalg.norm(controls[b, : n[b]], axis=1).sum() for b in range(B)])
    return RolloutResult(states, controls, n, dv, term, time.perf_counter() - t0)
