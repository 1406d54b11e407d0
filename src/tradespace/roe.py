"""Relative orbital elements (ROE): definitions, exact inverses, and exact maps to/from RTN.

Two sets, selected by ``kind``:

* ``"qns"``: quasi-nonsingular ROE (D'Amico 2010), for near-circular chiefs::

      δa  = (a_d − a)/a
      δλ  = (M_d + ω_d) − (M + ω) + (Ω_d − Ω) cos i
      δe_x = e_d cos ω_d − e cos ω,    δe_y = e_d sin ω_d − e sin ω
      δi_x = i_d − i,                  δi_y = (Ω_d − Ω) sin i

* ``"eroe"``: the paper's elliptic ROE (DeLurgio 2024), first-order equivalent to the
  Yamanaka–Ankersen integration constants, with η = sqrt(1 − e²) of the chief::

      δa  = η² (a_d − a)/a
      δλ  = (M_d − M)/η + η² [(ω_d − ω) + (Ω_d − Ω) cos i]
      δe_x = (e_d − e) cos ω + (e/η)(M_d − M) sin ω
      δe_y = (e_d − e) sin ω − (e/η)(M_d − M) cos ω
      δi_x = η² (i_d − i),             δi_y = η² (Ω_d − Ω) sin i

All ROE here are dimensionless (rad); the dynamics state elsewhere is a·ROE in metres. Angle
differences are wrapped to (−π, π] before use. Singularities: both inverses divide by sin i
(undefined for an exactly equatorial chief); the eROE inverse also divides by e (undefined for an
exactly circular chief: use ``"qns"`` there).

The maps to and from the RTN relative state are exact and nonlinear (elements → ECI → rotating
RTN frame); the relative velocity is the time derivative of the RTN components.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from tradespace.errors import InputError
from tradespace.orbits import (
    OrbitalElements,
    elements_to_rv,
    rv_to_elements,
    wrap_to_pi,
)

Kind = Literal["qns", "eroe"]
KINDS: tuple[str, ...] = ("qns", "eroe")


def check_kind(kind: str) -> str:
    """Return ``kind`` if it names a supported ROE set, else raise ValueError."""
    if kind not in KINDS:
        raise InputError(f"unknown ROE kind {kind!r}; expected one of {', '.join(KINDS)}")
    return kind


# ----- nonlinear definitions and their exact inverses -----------------------------------------


def from_elements(
    chief: OrbitalElements, deputy: OrbitalElements, kind: Kind = "qns"
) -> np.ndarray:
    """ROE of the deputy relative to the chief, ``(..., 6)``, dimensionless."""
    check_kind(kind)
    a, e, i, w = chief.a, chief.e, chief.i, chief.argp
    dM = wrap_to_pi(deputy.M - chief.M)
    dw = wrap_to_pi(deputy.argp - chief.argp)
    dO = wrap_to_pi(deputy.raan - chief.raan)
    if kind == "qns":
        x = [
            (deputy.a - a) / a,
            wrap_to_pi(dM + dw + dO * np.cos(i)),
            deputy.e * np.cos(deputy.argp) - e * np.cos(w),
            deputy.e * np.sin(deputy.argp) - e * np.sin(w),
            deputy.i - i,
            dO * np.sin(i),
        ]
    else:
        eta = chief.eta
        de = deputy.e - e
        x = [
            eta**2 * (deputy.a - a) / a,
            dM / eta + eta**2 * (dw + dO * np.cos(i)),
            de * np.cos(w) + (e / eta) * dM * np.sin(w),
            de * np.sin(w) - (e / eta) * dM * np.cos(w),
            eta**2 * (deputy.i - i),
            eta**2 * dO * np.sin(i),
        ]
    return np.stack(np.broadcast_arrays(*x), axis=-1)


def to_elements(chief: OrbitalElements, x, kind: Kind = "qns") -> OrbitalElements:
    """Deputy elements from the chief and ROE x ``(..., 6)``; the exact inverse of from_elements."""
    check_kind(kind)
    x = np.asarray(x, dtype=float)
    if x.shape[-1:] != (6,):
        raise ValueError(f"ROE must have shape (..., 6), got {x.shape}")
    x1, x2, x3, x4, x5, x6 = np.moveaxis(x, -1, 0)
    a, e, i, O, w, M = (
        np.asarray(v) for v in (chief.a, chief.e, chief.i, chief.raan, chief.argp, chief.M)
    )
    si = np.sin(i)
    if np.any(np.abs(si) < 1e-300):
        raise InputError("ROE inverse is singular for an exactly equatorial chief (sin i = 0)")
    if kind == "qns":
        a_d = a * (1.0 + x1)
        i_d = i + x5
        dO = x6 / si
        exd = e * np.cos(w) + x3
        eyd = e * np.sin(w) + x4
        e_d = np.hypot(exd, eyd)
        w_d = np.where(e_d > 0.0, np.arctan2(eyd, exd), 0.0)
        u_d = M + w + x2 - dO * np.cos(i)
        M_d = u_d - w_d
    else:
        if np.any(e <= 0.0):
            raise InputError(
                "eROE inverse is singular for a circular chief (e = 0); use kind='qns'"
            )
        eta = np.sqrt(1.0 - e**2)
        a_d = a * (1.0 + x1 / eta**2)
        i_d = i + x5 / eta**2
        dO = x6 / (eta**2 * si)
        de = np.cos(w) * x3 + np.sin(w) * x4
        dM = eroe_mean_anomaly_offset(chief, x)
        dw = (x2 - dM / eta) / eta**2 - dO * np.cos(i)
        e_d = e + de
        w_d = w + dw
        M_d = M + dM
    return OrbitalElements(a_d, e_d, i_d, O + dO, w_d, M_d)


def eroe_mean_anomaly_offset(chief: OrbitalElements, x) -> np.ndarray:
    """The deputy's mean-anomaly offset M_d − M (rad, ``(...)``) that the eROE x ``(..., 6)`` imply.

    The eROE carry ΔM only through (e/η)·ΔM in δe, so on a near-circular chief a modest a·δe
    needs ΔM of radians (a·δe = 53 km at a = 9,500 km and e = 0.001: ΔM ≈ 5.6 rad), far beyond the
    first-order reach of the linear models and of the training data (ΔM = −0.03 rad). Not wrapped:
    its size is the point. Same formula as :func:`to_elements`; InputError for e = 0."""
    x = np.asarray(x, dtype=float)
    e, w = np.asarray(chief.e, dtype=float), np.asarray(chief.argp, dtype=float)
    if np.any(e <= 0.0):
        raise InputError("eROE inverse is singular for a circular chief (e = 0); use kind='qns'")
    return np.sqrt(1.0 - e**2) * (np.sin(w) * x[..., 2] - np.cos(w) * x[..., 3]) / e


# ----- exact maps to and from the RTN relative state ------------------------------------------


def _rtn_basis(r, v):
    """RTN unit vectors ``(..., 3, 3)`` (rows R, T, N) and frame rate |h|/r² (rad/s)."""
    rn = np.linalg.norm(r, axis=-1, keepdims=True)
    h = np.cross(r, v)
    hn = np.linalg.norm(h, axis=-1, keepdims=True)
    R = r / rn
    N = h / hn
    T = np.cross(N, R)
    return np.stack([R, T, N], axis=-2), (hn / rn**2)[..., 0]


def eci_to_rtn(r_c, v_c, r_d, v_d) -> np.ndarray:
    """Deputy state relative to the chief in the chief's rotating RTN frame, ``(..., 6)`` [m, m/s]."""
    C, w = _rtn_basis(r_c, v_c)
    dr = np.einsum("...ij,...j->...i", C, r_d - r_c)
    dv = np.einsum("...ij,...j->...i", C, v_d - v_c)
    omega = np.zeros_like(dr)
    omega[..., 2] = w
    return np.concatenate([dr, dv - np.cross(omega, dr)], axis=-1)


def rtn_to_eci(r_c, v_c, rtn) -> tuple[np.ndarray, np.ndarray]:
    """Deputy ECI position (m) and velocity (m/s) from the chief ECI state and an RTN state."""
    rtn = np.asarray(rtn, dtype=float)
    C, w = _rtn_basis(r_c, v_c)
    dr, dv = rtn[..., :3], rtn[..., 3:]
    omega = np.zeros_like(dr)
    omega[..., 2] = w
    dv_inertial = dv + np.cross(omega, dr)
    return (
        r_c + np.einsum("...ji,...j->...i", C, dr),
        v_c + np.einsum("...ji,...j->...i", C, dv_inertial),
    )


def to_rtn(chief: OrbitalElements, x, kind: Kind = "qns") -> np.ndarray:
    """Exact RTN relative state ``(..., 6)`` [m, m/s] of ROE x (dimensionless) about the chief."""
    deputy = to_elements(chief, x, kind)
    r_c, v_c = elements_to_rv(chief)
    r_d, v_d = elements_to_rv(deputy)
    return eci_to_rtn(r_c, v_c, r_d, v_d)


def from_rtn(chief: OrbitalElements, rtn, kind: Kind = "qns") -> np.ndarray:
    """ROE (dimensionless, ``(..., 6)``) of an RTN relative state [m, m/s]; inverse of to_rtn."""
    check_kind(kind)
    r_c, v_c = elements_to_rv(chief)
    r_d, v_d = rtn_to_eci(r_c, v_c, rtn)
    return from_elements(chief, rv_to_elements(r_d, v_d), kind)


# ----- first-order (linear) relations ---------------------------------------------------------


def element_jacobian(chief: OrbitalElements, kind: Kind = "qns") -> np.ndarray:
    """T ``(..., 6, 6)``: ROE ≈ T · [δa/a, δM, δe, δω, δi, δΩ] to first order.

    The basis of the Jacobian-composition route to every linear matrix (STM, Γ, Ψ) for any ROE
    set; see ``tradespace.dynamics``. Its inverse is singular at e = 0 (δω undefined).
    """
    check_kind(kind)
    e, i, w = np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in (chief.e, chief.i, chief.argp))
    )
    T = np.zeros(e.shape + (6, 6))
    ci, si, cw, sw = np.cos(i), np.sin(i), np.cos(w), np.sin(w)
    if kind == "qns":
        T[..., 0, 0] = 1.0
        T[..., 1, 1] = 1.0
        T[..., 1, 3] = 1.0
        T[..., 1, 5] = ci
        T[..., 2, 2] = cw
        T[..., 2, 3] = -e * sw
        T[..., 3, 2] = sw
        T[..., 3, 3] = e * cw
        T[..., 4, 4] = 1.0
        T[..., 5, 5] = si
    else:
        eta = np.sqrt(1.0 - e**2)
        T[..., 0, 0] = eta**2
        T[..., 1, 1] = 1.0 / eta
        T[..., 1, 3] = eta**2
        T[..., 1, 5] = eta**2 * ci
        T[..., 2, 1] = e / eta * sw
        T[..., 2, 2] = cw
        T[..., 3, 1] = -e / eta * cw
        T[..., 3, 2] = sw
        T[..., 4, 4] = eta**2
        T[..., 5, 5] = eta**2 * si
    return T


def qns_to_eroe_matrix(chief: OrbitalElements) -> np.ndarray:
    """M ``(..., 6, 6)`` with eROE = M · qnsROE to first order; nonsingular as e → 0.

    Equal to ``element_jacobian(chief, "eroe") @ inv(element_jacobian(chief, "qns"))`` but written
    so that no 1/e appears (the δω terms come in multiplied by e).
    """
    e, i, w = np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in (chief.e, chief.i, chief.argp))
    )
    eta = np.sqrt(1.0 - e**2)
    ci, si, cw, sw = np.cos(i), np.sin(i), np.cos(w), np.sin(w)
    cot = ci / si
    # (η³ − 1)/η written without cancellation, and the coefficient of e·δω in δλ_e.
    one_minus_eta3 = e**2 * (1.0 + eta + eta**2) / (1.0 + eta)
    g = -one_minus_eta3 / eta  # coefficient of δω (and cot i δi_y) in δλ_e
    h = -e * (1.0 + eta + eta**2) / ((1.0 + eta) * eta)  # g / e: coefficient of e·δω
    m = np.zeros(e.shape + (6, 6))
    m[..., 0, 0] = eta**2
    m[..., 1, 1] = 1.0 / eta
    m[..., 1, 2] = -h * sw
    m[..., 1, 3] = h * cw
    m[..., 1, 5] = g * cot
    m[..., 2, 1] = e / eta * sw
    m[..., 2, 2] = cw**2 + sw**2 / eta
    m[..., 2, 3] = sw * cw * (1.0 - 1.0 / eta)
    m[..., 2, 5] = -e / eta * sw * cot
    m[..., 3, 1] = -e / eta * cw
    m[..., 3, 2] = sw * cw * (1.0 - 1.0 / eta)
    m[..., 3, 3] = sw**2 + cw**2 / eta
    m[..., 3, 5] = e / eta * cw * cot
    m[..., 4, 4] = eta**2
    m[..., 5, 5] = eta**2
    return m
