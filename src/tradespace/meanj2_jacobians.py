"""Analytic Jacobians of the exact secular-J2 model's three maps (:mod:`tradespace.meanj2`).

One step of the secular model is servicer elements → ECI state (the burn) → secular propagation →
ROE; these are the chain rule's factors: ∂(r, v)/∂elements (:func:`rv_jacobian`), the secular
propagation I + τ ∂(Ω̇, ω̇, Ṁ)/∂(a, e, i) (:func:`propagation_jacobian`) and ∂ROE/∂(servicer
elements) (:func:`roe_jacobian`). :class:`tradespace.meanj2.MeanJ2Dynamics` uses them with the
secular impulse (``short_period=False``); as the separation → 0 they give the STM Φ and ΦΓ of
:mod:`tradespace.dynamics` (tested). Units: SI (m, s, rad, m/s); batched over leading axes.
"""

from __future__ import annotations

import numpy as np

from tradespace.constants import MU_EARTH
from tradespace.orbits import OrbitalElements, j2_kappa, mean_to_true

__all__ = ["rate_jacobian", "propagation_jacobian", "roe_jacobian", "rv_jacobian"]


def rate_jacobian(oe: OrbitalElements, j2: bool = True) -> np.ndarray:
    """∂(Ω̇, ω̇, Ṁ)/∂(a, e, i) ``(..., 3, 3)`` (rad/s per m, per 1, per rad) of the secular rates."""
    a, e, i = (np.asarray(v, dtype=float) for v in (oe.a, oe.e, oe.i))
    n = np.sqrt(MU_EARTH / a**3)
    out = np.zeros(np.broadcast(a, e, i).shape + (3, 3))
    out[..., 2, 0] = -1.5 * n / a
    if not j2:
        return out
    kappa = j2_kappa(oe)
    eta2 = 1.0 - e**2
    eta = np.sqrt(eta2)
    dk_da, dk_de = -3.5 * kappa / a, 4.0 * kappa * e / eta2  # κ ∝ a^(−7/2) η^(−4)
    c, s = np.cos(i), np.sin(i)
    P, Q = 3.0 * c**2 - 1.0, 5.0 * c**2 - 1.0
    out[..., 0, :] = np.stack([-2.0 * c * dk_da, -2.0 * c * dk_de, 2.0 * kappa * s], axis=-1)
    out[..., 1, :] = np.stack([Q * dk_da, Q * dk_de, -10.0 * kappa * c * s], axis=-1)
    out[..., 2, 0] += eta * P * dk_da
    out[..., 2, 1] = P * (eta * dk_de - kappa * e / eta)
    out[..., 2, 2] = -6.0 * kappa * eta * c * s
    return out


def propagation_jacobian(oe: OrbitalElements, tau, j2: bool = True) -> np.ndarray:
    """∂ propagate_mean(oe, τ) / ∂oe ``(..., 6, 6)``: I + τ ∂(Ω̇, ω̇, Ṁ)/∂(a, e, i) (τ in s, broadcast)."""
    rj = rate_jacobian(oe, j2)
    tau = np.asarray(tau, dtype=float)
    shape = np.broadcast_shapes(rj.shape[:-2], tau.shape)
    out = np.broadcast_to(np.eye(6), shape + (6, 6)).copy()
    out[..., 3:, :3] += tau[..., None, None] * rj
    return out


def roe_jacobian(chief: OrbitalElements, deputy: OrbitalElements, kind: str) -> np.ndarray:
    """∂ from_elements(chief, deputy) / ∂(a_d, e_d, i_d, Ω_d, ω_d, M_d) ``(..., 6, 6)`` (ROE per m, per rad).

    eROE is affine in the deputy's elements (chief-dependent coefficients); qns only through
    (e_d cos ω_d, e_d sin ω_d)."""
    a, e, i, w = (np.asarray(v, dtype=float) for v in (chief.a, chief.e, chief.i, chief.argp))
    e_d, w_d = np.asarray(deputy.e, dtype=float), np.asarray(deputy.argp, dtype=float)
    shape = np.broadcast(a, e, i, w, e_d, w_d).shape
    J = np.zeros(shape + (6, 6))
    ci, si = np.cos(i), np.sin(i)
    if kind == "qns":
        J[..., 0, 0] = 1.0 / a
        J[..., 1, 3], J[..., 1, 4], J[..., 1, 5] = ci, 1.0, 1.0
        J[..., 2, 1], J[..., 2, 4] = np.cos(w_d), -e_d * np.sin(w_d)
        J[..., 3, 1], J[..., 3, 4] = np.sin(w_d), e_d * np.cos(w_d)
        J[..., 4, 2] = 1.0
        J[..., 5, 3] = si
        return J
    eta2 = 1.0 - e**2
    eta = np.sqrt(eta2)
    J[..., 0, 0] = eta2 / a
    J[..., 1, 3], J[..., 1, 4], J[..., 1, 5] = eta2 * ci, eta2, 1.0 / eta
    J[..., 2, 1], J[..., 2, 5] = np.cos(w), e / eta * np.sin(w)
    J[..., 3, 1], J[..., 3, 5] = np.sin(w), -e / eta * np.cos(w)
    J[..., 4, 2] = eta2
    J[..., 5, 3] = eta2 * si
    return J


def _rotations(oe: OrbitalElements) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Perifocal → ECI rotation R = R3(Ω) R1(i) R3(ω) and its derivatives by Ω, i, ω, each ``(..., 3, 3)``."""

    def r3(t):
        c, s = np.cos(t), np.sin(t)
        m = np.zeros(np.shape(t) + (3, 3))
        m[..., 0, 0], m[..., 0, 1], m[..., 1, 0], m[..., 1, 1], m[..., 2, 2] = c, -s, s, c, 1.0
        d = np.zeros_like(m)
        d[..., 0, 0], d[..., 0, 1], d[..., 1, 0], d[..., 1, 1] = -s, -c, c, -s
        return m, d

    def r1(t):
        c, s = np.cos(t), np.sin(t)
        m = np.zeros(np.shape(t) + (3, 3))
        m[..., 0, 0], m[..., 1, 1], m[..., 1, 2], m[..., 2, 1], m[..., 2, 2] = 1.0, c, -s, s, c
        d = np.zeros_like(m)
        d[..., 1, 1], d[..., 1, 2], d[..., 2, 1], d[..., 2, 2] = -s, -c, c, -s
        return m, d

    (RO, dRO), (Ri, dRi), (Rw, dRw) = (
        r3(np.asarray(oe.raan, dtype=float)),
        r1(np.asarray(oe.i, dtype=float)),
        r3(np.asarray(oe.argp, dtype=float)),
    )
    return RO @ Ri @ Rw, dRO @ Ri @ Rw, RO @ dRi @ Rw, RO @ Ri @ dRw


def rv_jacobian(oe: OrbitalElements) -> np.ndarray:
    """∂(r, v)/∂(a, e, i, Ω, ω, M) ``(..., 6, 6)`` of :func:`tradespace.orbits.elements_to_rv`
    (m and m/s per m, per 1, per rad)."""
    a, e = np.asarray(oe.a, dtype=float), np.asarray(oe.e, dtype=float)
    f = mean_to_true(oe.M, e)
    cf, sf = np.cos(f), np.sin(f)
    p = a * (1.0 - e**2)
    den = 1.0 + e * cf
    r = p / den
    k = np.sqrt(MU_EARTH / p)
    zero = np.zeros_like(r)
    rp = np.stack([r * cf, r * sf, zero], -1)
    vp = np.stack([-k * sf, k * (e + cf), zero], -1)
    dr_f = r * e * sf / den  # dr/df
    rp_f = np.stack([dr_f * cf - r * sf, dr_f * sf + r * cf, zero], -1)
    vp_f = np.stack([-k * cf, -k * sf, zero], -1)
    dp_e = -2.0 * a * e
    dr_e = dp_e / den - p * cf / den**2
    dk_e = -0.5 * k / p * dp_e
    rp_e = np.stack([dr_e * cf, dr_e * sf, zero], -1)
    vp_e = np.stack([-dk_e * sf, dk_e * (e + cf) + k, zero], -1)
    eta2 = 1.0 - e**2
    df_e = sf * (2.0 + e * cf) / eta2  # at fixed M
    df_M = den**2 / eta2**1.5
    R, dR_O, dR_i, dR_w = _rotations(oe)
    cols_r = [
        rp / a[..., None],
        rp_e + rp_f * df_e[..., None],
        None,
        None,
        None,
        rp_f * df_M[..., None],
    ]
    cols_v = [
        -0.5 * vp / a[..., None],
        vp_e + vp_f * df_e[..., None],
        None,
        None,
        None,
        vp_f * df_M[..., None],
    ]
    J = np.empty(np.broadcast(a, e, oe.i, oe.raan, oe.argp).shape + (6, 6))
    for j, (cr, cv) in enumerate(zip(cols_r, cols_v)):
        if cr is not None:
            J[..., :3, j] = np.einsum("...ij,...j->...i", R, cr)
            J[..., 3:, j] = np.einsum("...ij,...j->...i", R, cv)
    for j, dR in ((2, dR_i), (3, dR_O), (4, dR_w)):
        J[..., :3, j] = np.einsum("...ij,...j->...i", dR, rp)
        J[..., 3:, j] = np.einsum("...ij,...j->...i", dR, vp)
    return J
