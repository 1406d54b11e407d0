"""The passive-safety uncertainty model: navigation and execution covariances, the risk quantile.

The paper's appendix "Uncertainty models" (the reading of Σ_nav is the one fixed in
:class:`tradespace.scenarios.Uncertainty`):

* Navigation, at the PRE-maneuver state x_k: Σ_nav = diag((ρ_k s_j(ρ_k))²) in m² of a·ROE, ρ_k the
  range |r_RTN(x_k)| (m), s piecewise linear in ρ between s1 (ρ ≥ ρ1) and s2 (ρ ≤ ρ2).
* Execution (Gates), in RTN: Σ_exe = a_m ûûᵀ + b_p (I − ûûᵀ), a_m = σ_m1² + σ_m2²‖u‖²,
  b_p = σ_p1² + σ_p2²‖u‖² (m²/s²), û = u/‖u‖. For ‖u‖ < 1e-9 m/s the thrust direction is
  undefined; it is blended smoothly into the isotropic covariance of the same trace (see
  :func:`execution_covariance`).
* The chance constraint's risk level Δ enters as the quantile q(Δ) = Φ_N⁻¹(1 − Δ).

These are the numpy forms; :mod:`tradespace.optimize.safety` composes them into Σ_{k,0} in its
compiled loops (:mod:`tradespace.optimize.safety_loops`), which take the uncertainty's parameters
as :func:`loop_parameters` lists them.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtri  # the standard normal quantile (scipy.stats costs 1 s of import)

from tradespace.errors import InputError
from tradespace.jit import contiguous

__all__ = [
    "U_EPS",
    "risk_quantile",
    "navigation_std",
    "navigation_scale",
    "execution_covariance",
    "loop_parameters",
]

U_EPS = 1e-9  # m/s: guard of û = u/‖u‖ in the Gates covariance


def risk_quantile(delta: float) -> float:
    """q(Δ) = Φ_N⁻¹(1 − Δ), the one-sided standard-normal quantile (Δ = 0.003 → 2.748)."""
    delta = float(delta)
    if not 0.0 < delta < 1.0:
        raise InputError(f"risk level delta must lie in (0, 1), got {delta!r}")
    return float(ndtri(1.0 - delta))


def navigation_std(rho, unc) -> np.ndarray:
    """Navigation standard deviations ρ·s(ρ), m of a·ROE, shape ``(..., 6)``.

    ``rho``: range, m, shape ``(...)``. ``unc``: :class:`tradespace.scenarios.Uncertainty`.
    s = s1 for ρ ≥ ρ1, s2 for ρ ≤ ρ2, linear in between (the paper's table).
    """
    rho = np.asarray(rho, dtype=float)
    return rho[..., None] * navigation_scale(rho, unc)[0]


def navigation_scale(rho: np.ndarray, unc) -> tuple[np.ndarray, np.ndarray]:
    """s(ρ) ``(..., 6)`` (the paper's interpolation between s2 near and s1 far) and ds/dρ per m
    (zero outside ρ2 < ρ < ρ1: one-sided at the kinks, the outer segment's)."""
    s1, s2 = np.asarray(unc.s1, dtype=float), np.asarray(unc.s2, dtype=float)
    span = unc.rho1 - unc.rho2
    t = (rho - unc.rho2) / span
    w = np.clip(t, 0.0, 1.0)[..., None]
    dw = ((t > 0.0) & (t < 1.0)).astype(float)[..., None] / span
    return w * s1 + (1.0 - w) * s2, dw * (s1 - s2)


def execution_covariance(u, unc) -> np.ndarray:
    """Gates execution-error covariance in RTN, (m/s)², shape ``(..., 3, 3)``.

    ``u``: RTN Δv, m/s, shape ``(..., 3)``. Gates: Σ = a_m ûûᵀ + b_p (I − ûûᵀ) with
    a_m = σ_m1² + σ_m2²‖u‖² (magnitude, along û), b_p = σ_p1² + σ_p2²‖u‖² (pointing, across û).

    Choice (the paper is silent): the direction û of a burn much smaller than the magnitude noise
    σ_m1 is itself noise, and the raw model jumps discontinuously with it (an interior-point solver
    returns "zero" burns of 1e-7 m/s in arbitrary directions, and each would carry a 20:1
    anisotropic covariance). So the aligned covariance is blended with the isotropic one of the
    same trace, (a_m + 2 b_p)/3 · I, by the weight w = ‖u‖²/(‖u‖² + σ_m1²): Gates exactly for
    ‖u‖ ≫ σ_m1 (w = 0.96 at 10 mm/s), isotropic at ‖u‖ = 0, smooth in between
    (docs/optimization.md).
    """
    u = np.asarray(u, dtype=float)
    un2 = np.sum(u * u, axis=-1)
    a_m = unc.sigma_m1**2 + unc.sigma_m2**2 * un2
    b_p = unc.sigma_p1**2 + unc.sigma_p2**2 * un2
    blend = un2 / (un2 + max(unc.sigma_m1, U_EPS) ** 2)
    uhat = u / np.sqrt(np.maximum(un2, U_EPS**2))[..., None]
    outer = uhat[..., :, None] * uhat[..., None, :]
    eye = np.eye(3)
    aligned = b_p[..., None, None] * eye + (a_m - b_p)[..., None, None] * outer
    iso = ((a_m + 2.0 * b_p) / 3.0)[..., None, None] * eye
    return blend[..., None, None] * aligned + (1.0 - blend)[..., None, None] * iso


def loop_parameters(unc) -> tuple:
    """The :class:`tradespace.scenarios.Uncertainty`'s parameters in the order the compiled loops
    take them: s1, s2 ``(6,)`` (contiguous), ρ1, ρ2 (m), σ_m1, σ_m2, σ_p1, σ_p2, and U_EPS (m/s)."""
    return (
        contiguous(unc.s1),
        contiguous(unc.s2),
        float(unc.rho1),
        float(unc.rho2),
        float(unc.sigma_m1),
        float(unc.sigma_m2),
        float(unc.sigma_p1),
        float(unc.sigma_p2),
        U_EPS,
    )
