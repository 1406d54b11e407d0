"""Monte Carlo checks of the passive-safety chance constraint.

Two checks, each counting, per constrained maneuver k and dense drift epoch i, the fraction of
samples whose drift is inside the active sphere (the quantity the chance constraint bounds by Δ):

* :func:`monte_carlo` samples the post-maneuver state from the model's own Gaussian Σ_{k,0} and
  drifts the deviation with the LTV Φ about the model's mean drift: it checks the quantile and
  drift algebra of the surrogate, not the covariance model.
* :func:`monte_carlo_sources` samples the uncertainty SOURCES of the paper's table (navigation
  error with its range-dependent σ at the pre-maneuver state, the Gates execution error of each
  burn, the process noise at the paper's drift epochs) and maps them through the model's own
  impulse and drift (the exact secular-J2 ones for a mean-j2 model: their Jacobians about the mean
  trajectory, the deviations being metres): it checks the covariance model Σ_{k,0} = Σ_nav +
  Γ Σ_exe Γᵀ with the LTV propagation that the surrogate uses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tradespace.optimize.safety import SafetyModel
from tradespace.optimize.uncertainty import execution_covariance, navigation_std


@dataclass(frozen=True)
class MonteCarloResult:
    """Empirical keep-out/approach-sphere entry rates of the drift trajectories.

    per_epoch:     ``(K, N_s)`` fraction of samples inside the active sphere at drift epoch i. This
                   is the quantity the chance constraint bounds by Δ (one constraint per (k, i)).
    per_step:      ``(K,)`` fraction of samples inside at ANY epoch of drift k. It is not what the
                   chance constraint bounds and may legitimately exceed Δ (union over N_s epochs).
    max_per_epoch: max over (k, i) of per_epoch.
    max_per_step:  max over k of per_step.
    stderr:        ``(K, N_s)`` binomial standard error sqrt(p̂(1−p̂)/n) of per_epoch.
    stderr_per_step: ``(K,)`` the same for per_step.
    stderr_delta:  sqrt(Δ(1−Δ)/n), the standard error of a rate whose true value is Δ.
    n_samples:     samples per constrained step; delta: the risk level Δ; steps: ``(K,)`` indices.
    """

    per_epoch: np.ndarray
    per_step: np.ndarray
    max_per_epoch: float
    max_per_step: float
    stderr: np.ndarray
    stderr_per_step: np.ndarray
    stderr_delta: float
    n_samples: int
    delta: float
    steps: np.ndarray


def _psd_sqrt(cov: np.ndarray) -> np.ndarray:
    """L with L Lᵀ = cov for PSD ``cov`` ``(..., n, n)`` (eigen-decomposition, tolerant of rank loss)."""
    cov = 0.5 * (cov + np.swapaxes(cov, -1, -2))
    w, v = np.linalg.eigh(cov)
    return v * np.sqrt(np.maximum(w, 0.0))[..., None, :]


def monte_carlo(
    safety: SafetyModel, states, controls, n_samples: int, rng=None, chunk: int | None = None
) -> MonteCarloResult:
    """Entry rates with the post-maneuver state sampled from the model's own Σ_{k,0}.

    ``states``: ``(N, 6)`` a·ROE, m; ``controls``: ``(N, 3)`` RTN Δv, m/s; ``n_samples`` per step;
    ``rng``: ``numpy.random.Generator`` (or a seed for ``default_rng``); ``chunk``: samples per
    vectorized batch (default about 4M doubles per state array).

    For each constrained step k: the deviation δ ~ N(0, Σ_{k,0}) (Σ at this trajectory) of the
    post-maneuver state, mapped to the drifted RTN position with B_{k,i} = Ψ_pos Φ (the surrogate's
    own map), plus a process noise N(0, q_process I₆) added at the paper's drift epochs and drifted
    with Φ_step, around the mean drift's position r_{k,i} (the model's own: linear or exact); counted
    inside where |r| < r_k at epoch i. The chance constraint is one per (k, i): compare
    ``per_epoch`` with Δ (h ≤ 0 guarantees a true per-epoch rate ≤ Δ under the linear-Gaussian
    model). ``per_step`` (entry at any epoch) is a union over the epochs and may exceed Δ legitimately.
    """
    L = _psd_sqrt(safety.initial_covariance(states, controls))  # (K, 6, 6), L Lᵀ = Σ_{k,0}

    def sample(z: np.ndarray) -> np.ndarray:
        return L @ z[:, :6]

    return _entry_rates(
        safety, safety.positions(states, controls), safety.B, sample, 6, n_samples, rng, chunk
    )


def monte_carlo_sources(
    safety: SafetyModel, states, controls, n_samples: int, rng=None, chunk: int | None = None
) -> MonteCarloResult:
    """Entry rates with the uncertainty sources sampled and flown through the model's own dynamics.

    Per constrained maneuver k and sample: a navigation error ν of the pre-maneuver state, ν_j ~
    N(0, (ρ_k s_j(ρ_k))²) (a·ROE, m; ρ_k its range, the table's s); an execution error ε of the
    burn from the Gates model (magnitude along û, pointing across it; the isotropic blend for a
    burn below σ_m1, as :func:`tradespace.optimize.uncertainty.execution_covariance` states it); the
    post-maneuver deviation D_x ν + D_u ε with D the impulse's Jacobians in the model's dynamics
    (LTV: I and Γ_k; mean-j2: the exact impulse's); the drift of that deviation with the model's
    drift Jacobian (LTV: B; mean-j2: the exact drift's ∂r/∂x⁺ at every dense epoch) about the mean
    drift, and the process noise as in :func:`monte_carlo`. The deviations are metres on 10⁴ km
    orbits, so first order in them is exact to ~1e-6 of themselves.
    """
    xk, uk = safety.at_constrained_steps(states, controls)
    rho = np.linalg.norm(np.einsum("kij,kj->ki", safety.psi_pos, xk), axis=-1)
    nav_sd = navigation_std(rho, safety.uncertainty)  # (K, 6), m
    exe_L = _psd_sqrt(execution_covariance(uk, safety.uncertainty))  # (K, 3, 3), m/s
    if safety.exact is None:
        d_x, d_u, J = np.broadcast_to(np.eye(6), (safety.n_constrained, 6, 6)), safety.cim, safety.B
    else:
        xplus, _, d_x, d_u = safety.exact.impulse(safety.steps, xk, uk, jacobian=True)
        _, J = safety.exact.drift_positions(
            safety.steps, xplus, safety.tau, jacobian=True, frames=safety.exact_frames
        )

    def sample(z: np.ndarray) -> np.ndarray:
        return d_x @ (nav_sd[:, :, None] * z[:, :6]) + d_u @ (exe_L @ z[:, 6:])

    return _entry_rates(
        safety, safety.positions(states, controls), J, sample, 9, n_samples, rng, chunk
    )


def _entry_rates(
    safety: SafetyModel,
    r_mean: np.ndarray,
    J: np.ndarray,
    sample,
    n_draw: int,
    n_samples: int,
    rng,
    chunk: int | None,
) -> MonteCarloResult:
    """Count entries of r_mean ``(K, M, 3)`` + J ``(K, M, 3, 6)`` δ + process noise, δ = sample(z)
    ``(K, 6, m)`` from standard normals z ``(K, n_draw, m)``, per (maneuver, epoch)."""
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    n_samples = int(n_samples)
    if n_samples < 1:
        raise ValueError(f"n_samples must be >= 1, got {n_samples!r}")
    K, ns = safety.n_constrained, safety.tau.shape[0]
    chunk = min(int(chunk) if chunk else max(1, (1 << 22) // max(1, 6 * K)), n_samples)
    r2 = (safety.radius**2)[:, None]
    sq = np.float32(np.sqrt(safety.q_process))
    hits = np.zeros((K, ns), dtype=np.int64)
    hits_any = np.zeros(K, dtype=np.int64)
    done = 0
    while done < n_samples:
        m = min(chunk, n_samples - done)
        dx = sample(rng.standard_normal((K, n_draw, m)))  # the post-maneuver deviation, (K, 6, m)
        noise = np.zeros((K, 6, m))  # the process noise's own deviation, drifted with Φ_step
        w = np.empty((K, 6, m), dtype=np.float32)
        any_in = np.zeros((K, m), dtype=bool)
        for i in range(ns):
            r = J[:, i] @ dx + r_mean[:, i, :, None]
            if i > 0:
                r += safety.psi_drift[:, i] @ noise
            inside = np.einsum("kcm,kcm->km", r, r) < r2
            hits[:, i] += inside.sum(axis=1)
            any_in |= inside
            if i < ns - 1:
                noise = safety.phi_step[:, i] @ noise
                if (
                    sq > 0.0 and safety.noise_epochs[i + 1]
                ):  # N(0, q I6); float32 draws (its std is ~1 mm)
                    rng.standard_normal(w.shape, dtype=np.float32, out=w)
                    noise += sq * w
        hits_any += any_in.sum(axis=1)
        done += m
    p = hits / n_samples
    p_any = hits_any / n_samples
    return MonteCarloResult(
        per_epoch=p,
        per_step=p_any,
        max_per_epoch=float(p.max(initial=0.0)),
        max_per_step=float(p_any.max(initial=0.0)),
        stderr=np.sqrt(p * (1.0 - p) / n_samples),
        stderr_per_step=np.sqrt(p_any * (1.0 - p_any) / n_samples),
        stderr_delta=float(np.sqrt(safety.delta * (1.0 - safety.delta) / n_samples)),
        n_samples=n_samples,
        delta=safety.delta,
        steps=safety.steps,
    )
