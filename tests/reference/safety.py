"""The numpy forms of the passive-safety loops (:mod:`tradespace.optimize.safety_loops`):
the navigation covariance and its range derivative, the execution covariance's burn derivative
(the pieces :func:`~tradespace.optimize.safety_loops.initial_covariance` and
:func:`~tradespace.optimize.safety_loops.chance_gradients` transcribe), and the chance
constraint's h with its pieces (:func:`~tradespace.optimize.safety_loops.chance_values`).
Units SI: ranges m, Δv m/s, covariances m² (a·ROE) or (m/s)² (RTN), h dimensionless."""

from __future__ import annotations

import numpy as np

from tradespace.optimize.uncertainty import U_EPS, navigation_scale, navigation_std


def navigation_variance_rate(rho, unc) -> np.ndarray:
    """d(ρ s(ρ))²/dρ per component, m, shape ``(..., 6)``: the derivative of Σ_nav's diagonal
    (:func:`tradespace.optimize.uncertainty.navigation_std`; one-sided where s(ρ) has a kink, at ρ1 and
    ρ2: the outer segment's)."""
    rho = np.asarray(rho, dtype=float)
    scale, d_scale = navigation_scale(rho, unc)
    return 2.0 * rho[..., None] * scale * (scale + rho[..., None] * d_scale)


def execution_quadratic_gradient(u, w, unc) -> np.ndarray:
    """∂(wᵀ Σ_exe(u) w)/∂u, (m/s) per unit w², shape ``(..., 3)``: how the Gates covariance
    (:func:`tradespace.optimize.uncertainty.execution_covariance`, its blend included) seen along a fixed
    direction w ``(..., 3)`` changes with the burn u ``(..., 3)`` m/s."""
    u, w = np.asarray(u, dtype=float), np.asarray(w, dtype=float)
    s = np.sum(u * u, axis=-1)[..., None]
    c = np.sum(u * w, axis=-1)[..., None]
    W = np.sum(w * w, axis=-1)[..., None]
    e2 = max(unc.sigma_m1, U_EPS) ** 2
    a_m = unc.sigma_m1**2 + unc.sigma_m2**2 * s
    b_p = unc.sigma_p1**2 + unc.sigma_p2**2 * s
    da, db = 2.0 * unc.sigma_m2**2 * u, 2.0 * unc.sigma_p2**2 * u
    blend = s / (s + e2)
    dblend = 2.0 * e2 * u / (s + e2) ** 2
    s_safe = np.maximum(s, U_EPS**2)
    proj = c * c / s_safe  # (û·w)²
    dproj = 2.0 * c * w / s_safe - np.where(s > U_EPS**2, 2.0 * c * c * u / s_safe**2, 0.0)
    aligned = b_p * W + (a_m - b_p) * proj
    daligned = W * db + (da - db) * proj + (a_m - b_p) * dproj
    iso = (a_m + 2.0 * b_p) * W / 3.0
    diso = (da + 2.0 * db) * W / 3.0
    return dblend * (aligned - iso) + blend * daligned + (1.0 - blend) * diso


def navigation_covariance(rho, unc) -> np.ndarray:
    """Σ_nav = diag((ρ s(ρ))²), m², shape ``(..., 6, 6)``; ``rho`` in m, shape ``(...)``."""
    sd = navigation_std(rho, unc)
    return sd[..., :, None] ** 2 * np.eye(6)


def terms(model, r, sigma_r):
    """h and its pieces from drifted positions r ``(K, N_s, 3)`` (m) and their covariance ``sigma_r``
    ``(K, N_s, 3, 3)`` (m²) of a :class:`tradespace.optimize.safety.SafetyModel`:
    (h, r, Σ_r r, sqrt(rᵀPΣ_rPr), 1/r_k²)."""
    inv_r2 = 1.0 / model.radius**2  # P = inv_r2 I
    quad = inv_r2[:, None] * np.sum(r * r, axis=-1)
    sr = np.einsum("kicd,kid->kic", sigma_r, r)  # Σ_r r
    var = inv_r2[:, None] ** 2 * np.sum(r * sr, axis=-1)  # rᵀPΣ_rPr ≥ 0
    std = np.sqrt(np.maximum(var, 0.0))
    h = 1.0 - quad + 2.0 * model.q * std
    return h, r, sr, std, inv_r2


def surrogate(model, xplus, sigma_r) -> np.ndarray:
    """h_{k,i} ``(K, N_s)`` of the LTV drift from post-maneuver states ``xplus`` ``(K, 6)`` (m) with
    the drifted position covariance ``sigma_r`` ``(K, N_s, 3, 3)`` (m²) held as given."""
    return terms(
        model, np.einsum("kicj,kj->kic", model.B, np.asarray(xplus, dtype=float)), sigma_r
    )[0]
