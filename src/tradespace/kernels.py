"""Compiled loops of SCvx*'s hot paths: the exact secular-J2 model's burn, propagation and drift
positions (:mod:`tradespace.meanj2`), and the chance constraint's values on the dense drift grid
(:meth:`tradespace.optimize.safety.SafetyModel.values`), one row or one drift epoch at a time; and
the osculating two-body + J2 flight (:mod:`tradespace.flight`): its right-hand side, the DOP853
integration of each body alone (``fly_bodies``: scipy's stepping of 6M-state systems was most of a
trade study's closure, in dispatch) and the drifts' RTN positions; and the passive-safety model's dense drift maps (:meth:`tradespace.optimize.safety.SafetyModel.build`),
one (maneuver, drift epoch) at a time; and the pieces of the safety repair's inner loop: the
initial covariance Σ₀, the chance constraint's gradients at a few epochs, the highest epochs, and
the conic problems' COO → CSC assembly.

Why: the model's numpy form is a few dozen array operations per call on arrays of 50 rows (the
burns of a trajectory) or 2·10⁴ elements (46 drifts × 465 epochs). At this project's CPU speed each
operation costs 5–70 µs of dispatch and temporaries, so the exact model cost more per SCvx*
iteration than the conic solve. Here each row is a straight-line scalar computation compiled by
numba (``cache=True``: compiled once per machine and library version into ``__pycache__``, or
numba's user cache directory where that is not writable). Measured on the 2-core machine: the
first use on a fresh checkout compiles for ≈ 29 s of one core (:func:`load` splits it over two
processes; once), every later process loads the cache in ≈ 0.8 s after numba's own import
(≈ 0.6–0.9 s; both measured by timing ``import tradespace.kernels`` and ``load()`` in a fresh
clone, twice). ``error_model="numpy"``: a division by zero gives inf/NaN instead of raising
(every divisor here is checked or bounded away from zero).

The maths is that of :mod:`tradespace.orbits`, :mod:`tradespace.roe` and
:mod:`tradespace.shortperiod`, written for one element set: Kepler's equation by Newton's method to
rounding, the elements ↔ ECI maps, the ROE ↔ deputy elements maps (qns and eROE), the nonsingular
elements, the secular J2 rates. ``tests/test_kernels.py`` holds every kernel to those numpy
functions (to rounding, ~1e-9 m on a 10⁴ km orbit) and the invalid cases to the same ``ValueError``.

Layout of the per-epoch chief data (``ctx``, built by :meth:`tradespace.meanj2.MeanJ2Dynamics._ctx`):
``chief`` ``(N, 6)`` mean [a, e, i, Ω, ω, M], ``z_c``/``d_c`` ``(N, 6)``, ``S``/``L`` ``(N, 6, 6)``,
``axes`` ``(N, 3, 3)`` (rows R, T, N in ECI). Units SI (m, s, rad, m/s).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from numba import njit

from tradespace.constants import J2, MU_EARTH, R_EARTH

__all__ = ["load", "plain", "burn_rows", "jacobian_rows", "propagate", "drift_positions", "chance_values", "ltv_chance_values", "initial_covariance", "top_epochs", "chance_gradients", "csc_from_coo", "gravity_rhs", "fly_bodies", "rtn_offsets", "drift_maps",
           "process_noise", "chief_frames"]

_TWO_PI = 2.0 * np.pi
_QNS, _EROE = 0, 1
_KEPLER_TOL = 1e-15  # the stopping test of tradespace.orbits.mean_to_eccentric


def plain(v, shape: tuple | None = None, dtype=float) -> np.ndarray:
    """``v`` as a writable C-contiguous array of ``dtype`` and ``shape`` (broadcast to it if needed;
    default its own): the one array type each loop here is compiled for. A read-only or strided view
    (``np.broadcast_to``, a transposed slice) would compile, and cache, another specialization."""
    v = np.asarray(v, dtype=dtype)
    shape = v.shape if shape is None else tuple(shape)
    if v.shape == shape and v.flags.c_contiguous and v.flags.writeable:
        return v
    return np.array(np.broadcast_to(v, shape), dtype=dtype, order="C")


@njit(cache=True, error_model="numpy")
def _wrap_2pi(x):
    y = x % _TWO_PI
    return y if y >= 0.0 else y + _TWO_PI


@njit(cache=True, error_model="numpy")
def _wrap_pi(x):
    """(−π, π], as tradespace.orbits.wrap_to_pi."""
    y = (x + np.pi) % _TWO_PI - np.pi
    return np.pi if y == -np.pi else y


@njit(cache=True, error_model="numpy")
def _kepler(M, e):
    """E from M = E − e sin E (M wrapped to [0, 2π)); the series start and stopping test of
    tradespace.orbits.mean_to_eccentric."""
    M = _wrap_2pi(M)
    E = M + e * np.sin(M) * (1.0 + e * np.cos(M)) if e < 0.8 else np.pi
    gain = e / (2.0 * (1.0 - e))
    for _ in range(50):
        dE = (E - e * np.sin(E) - M) / (1.0 - e * np.cos(E))
        E -= dE
        if abs(dE) < 1e-3 and gain * dE * dE < _KEPLER_TOL:
            break
    return E


@njit(cache=True, error_model="numpy")
def _secular(a, e, i, j2):
    """(Ω̇, ω̇, Ṁ) rad/s of mean elements (tradespace.orbits.secular_rates)."""
    n = np.sqrt(MU_EARTH / a**3)
    if not j2:
        return 0.0, 0.0, n
    p = a * (1.0 - e * e)
    kappa = 0.75 * n * J2 * (R_EARTH / p) ** 2
    ci = np.cos(i)
    return -2.0 * kappa * ci, kappa * (5.0 * ci * ci - 1.0), n + kappa * np.sqrt(1.0 - e * e) * (3.0 * ci * ci - 1.0)


@njit(cache=True, error_model="numpy")
def _to_rv(oe, r, v):
    """ECI r (m), v (m/s) of elements oe [a, e, i, Ω, ω, M] into r, v (tradespace.orbits.elements_to_rv)."""
    E = _kepler(oe[5], oe[1])
    _to_rv_at(oe, np.cos(E), np.sin(E), r, v)


@njit(cache=True, error_model="numpy")
def _to_rv_at(oe, cE, sE, r, v):
    """:func:`_to_rv` with the eccentric anomaly's cosine and sine given."""
    a, e, i, raan, argp = oe[0], oe[1], oe[2], oe[3], oe[4]
    eta = np.sqrt(1.0 - e * e)
    cO, sO, cw, sw, ci, si = np.cos(raan), np.sin(raan), np.cos(argp), np.sin(argp), np.cos(i), np.sin(i)
    P0, P1, P2 = cO * cw - sO * sw * ci, sO * cw + cO * sw * ci, sw * si
    Q0, Q1, Q2 = -cO * sw - sO * cw * ci, -sO * sw + cO * cw * ci, cw * si
    xp, yp = a * (cE - e), a * eta * sE
    r[0], r[1], r[2] = xp * P0 + yp * Q0, xp * P1 + yp * Q1, xp * P2 + yp * Q2
    speed = np.sqrt(MU_EARTH * a) / (a * (1.0 - e * cE))
    vp, vq = -speed * sE, speed * eta * cE
    v[0], v[1], v[2] = vp * P0 + vq * Q0, vp * P1 + vq * Q1, vp * P2 + vq * Q2


@njit(cache=True, error_model="numpy")
def _from_rv(r, v, out):
    """Osculating elements of (r, v) into out (tradespace.orbits.rv_to_elements, its conventions)."""
    rx, ry, rz, vx, vy, vz = r[0], r[1], r[2], v[0], v[1], v[2]
    rn = np.sqrt(rx * rx + ry * ry + rz * rz)
    hx, hy, hz = ry * vz - rz * vy, rz * vx - rx * vz, rx * vy - ry * vx
    node_n = np.hypot(hx, hy)
    hn = np.sqrt(node_n * node_n + hz * hz)
    energy = 0.5 * (vx * vx + vy * vy + vz * vz) - MU_EARTH / rn
    if energy >= 0.0 or hn <= 0.0:
        raise ValueError("state is not a bound, non-degenerate orbit (energy >= 0 or zero angular momentum)")
    a = -MU_EARTH / (2.0 * energy)
    ex = (vy * hz - vz * hy) / MU_EARTH - rx / rn
    ey = (vz * hx - vx * hz) / MU_EARTH - ry / rn
    ez = (vx * hy - vy * hx) / MU_EARTH - rz / rn
    e = np.sqrt(ex * ex + ey * ey + ez * ez)
    i = np.arccos(min(1.0, max(-1.0, hz / hn)))
    raan = 0.0 if node_n < 1e-12 * hn else np.arctan2(hx, -hy)
    cO, sO = np.cos(raan), np.sin(raan)
    wx, wy, wz = hx / hn, hy / hn, hz / hn
    qx, qy, qz = -wz * sO, wz * cO, wx * sO - wy * cO
    argp = 0.0 if e < 1e-14 else np.arctan2(ex * qx + ey * qy + ez * qz, ex * cO + ey * sO)
    theta = np.arctan2(rx * qx + ry * qy + rz * qz, rx * cO + ry * sO)
    f = _wrap_2pi(theta - argp)
    beta = e / (1.0 + np.sqrt(1.0 - e * e))  # true → eccentric → mean, as tradespace.orbits.true_to_mean
    E = _wrap_2pi(f - 2.0 * np.arctan2(beta * np.sin(f), 1.0 + beta * np.cos(f)))
    out[0], out[1], out[2] = a, e, i
    out[3], out[4], out[5] = _wrap_2pi(raan), _wrap_2pi(argp), _wrap_2pi(E - e * np.sin(E))


@njit(cache=True, error_model="numpy")
def _nonsingular(oe, I, z):
    """Nonsingular elements of oe with orientation I = ±1 into z (tradespace.shortperiod.nonsingular)."""
    zeta = oe[4] + I * oe[3]
    t = np.tan(0.5 * (oe[2] if I > 0 else np.pi - oe[2]))
    z[0], z[1], z[2] = oe[0], oe[1] * np.cos(zeta), oe[1] * np.sin(zeta)
    z[3], z[4], z[5] = t * np.cos(oe[3]), t * np.sin(oe[3]), zeta + oe[5]


@njit(cache=True, error_model="numpy")
def _from_nonsingular(z, I, oe):
    """Inverse of _nonsingular into oe, angles in [0, 2π) (tradespace.shortperiod.from_nonsingular)."""
    raan = np.arctan2(z[4], z[3])
    half = np.arctan(np.hypot(z[3], z[4]))
    zeta = np.arctan2(z[2], z[1])
    oe[0], oe[1] = z[0], np.hypot(z[1], z[2])
    oe[2] = 2.0 * half if I > 0 else np.pi - 2.0 * half
    oe[3], oe[4], oe[5] = _wrap_2pi(raan), _wrap_2pi(zeta - I * raan), _wrap_2pi(z[5] - zeta)


@njit(cache=True, error_model="numpy")
def _roe_to_elements(c, x, kind, oe):
    """Deputy elements from chief c and dimensionless ROE x into oe, validated as
    tradespace.orbits.OrbitalElements would (ValueError outside 0 ≤ e < 1, 0 ≤ i ≤ π, a > 0)."""
    a, e, i, O, w, M = c[0], c[1], c[2], c[3], c[4], c[5]
    si, ci = np.sin(i), np.cos(i)
    if abs(si) < 1e-300:
        raise ValueError("ROE inverse is singular for an exactly equatorial chief (sin i = 0)")
    if kind == _QNS:
        a_d, i_d, dO = a * (1.0 + x[0]), i + x[4], x[5] / si
        exd, eyd = e * np.cos(w) + x[2], e * np.sin(w) + x[3]
        e_d = np.hypot(exd, eyd)
        w_d = np.arctan2(eyd, exd) if e_d > 0.0 else 0.0
        M_d = M + w + x[1] - dO * ci - w_d
    else:
        if e <= 0.0:
            raise ValueError("eROE inverse is singular for a circular chief (e = 0); use kind='qns'")
        eta2 = 1.0 - e * e
        eta = np.sqrt(eta2)
        a_d, i_d, dO = a * (1.0 + x[0] / eta2), i + x[4] / eta2, x[5] / (eta2 * si)
        cw, sw = np.cos(w), np.sin(w)
        dM = eta * (sw * x[2] - cw * x[3]) / e
        e_d = e + cw * x[2] + sw * x[3]
        w_d = w + (x[1] - dM / eta) / eta2 - dO * ci
        M_d = M + dM
    if not (np.isfinite(a_d) and np.isfinite(e_d) and np.isfinite(i_d) and np.isfinite(w_d) and np.isfinite(M_d)):
        raise ValueError("servicer elements are not finite")
    if a_d <= 0.0 or e_d < 0.0 or e_d >= 1.0 or i_d < 0.0 or i_d > np.pi:
        raise ValueError("servicer elements outside 0 <= e < 1, 0 <= i <= pi, a > 0")
    oe[0], oe[1], oe[2] = a_d, e_d, i_d
    oe[3], oe[4], oe[5] = _wrap_2pi(O + dO), _wrap_2pi(w_d), _wrap_2pi(M_d)


@njit(cache=True, error_model="numpy")
def _roe_from_elements(c, d, kind, x):
    """Dimensionless ROE of deputy d about chief c into x (tradespace.roe.from_elements)."""
    a, e, i, w = c[0], c[1], c[2], c[4]
    dM, dw, dO = _wrap_pi(d[5] - c[5]), _wrap_pi(d[4] - c[4]), _wrap_pi(d[3] - c[3])
    ci, si = np.cos(i), np.sin(i)
    if kind == _QNS:
        x[0] = (d[0] - a) / a
        x[1] = _wrap_pi(dM + dw + dO * ci)
        x[2] = d[1] * np.cos(d[4]) - e * np.cos(w)
        x[3] = d[1] * np.sin(d[4]) - e * np.sin(w)
        x[4] = d[2] - i
        x[5] = dO * si
    else:
        eta = np.sqrt(1.0 - e * e)
        eta2, de = eta * eta, d[1] - e
        cw, sw = np.cos(w), np.sin(w)
        x[0] = eta2 * (d[0] - a) / a
        x[1] = dM / eta + eta2 * (dw + dO * ci)
        x[2] = de * cw + (e / eta) * dM * sw
        x[3] = de * sw - (e / eta) * dM * cw
        x[4] = eta2 * (d[2] - i)
        x[5] = eta2 * dO * si


@njit(cache=True, error_model="numpy")
def _burn(c, x, u, a_ref, kind, osculating, I, z_c, d_c, S, L, C, out):
    """The servicer's mean elements after the Δv u (chief RTN, m/s) from state x (a·ROE, m) into out
    (tradespace.meanj2.MeanJ2Dynamics._burn, one row; z_c, d_c, S, L, C at this epoch)."""
    xs = np.empty(6)
    for j in range(6):
        xs[j] = x[j] / a_ref
    oe = np.empty(6)
    _roe_to_elements(c, xs, kind, oe)
    dv = np.empty(3)
    for j in range(3):
        dv[j] = C[0, j] * u[0] + C[1, j] * u[1] + C[2, j] * u[2]
    r, v = np.empty(3), np.empty(3)
    if not osculating:
        _to_rv(oe, r, v)
        for j in range(3):
            v[j] += dv[j]
        _from_rv(r, v, out)
        return
    z = np.empty(6)
    _nonsingular(oe, I, z)
    dz = np.empty(6)
    for j in range(6):
        dz[j] = z[j] - z_c[j]
    dz[5] = _wrap_pi(dz[5])
    z_osc = np.empty(6)
    for j in range(6):
        acc = z[j] + d_c[j]
        for m in range(6):
            acc += S[j, m] * dz[m]
        z_osc[j] = acc
    osc = np.empty(6)
    _from_nonsingular(z_osc, I, osc)
    _to_rv(osc, r, v)
    for j in range(3):
        v[j] += dv[j]
    _from_rv(r, v, osc)
    _nonsingular(osc, I, dz)
    for j in range(6):
        dz[j] -= z_osc[j]
    dz[5] = _wrap_pi(dz[5])
    for j in range(6):
        acc = z[j]
        for m in range(6):
            acc += L[j, m] * dz[m]
        z_osc[j] = acc
    _from_nonsingular(z_osc, I, out)


@njit(cache=True, error_model="numpy")
def burn_rows(k, x, u, chief, a_ref, kind, osculating, I, z_c, d_c, S, L, axes):
    """The servicer's mean elements ``(n, 6)`` after the Δv u ``(n, 3)`` at epochs k ``(n,)`` from
    states x ``(n, 6)``, and its state about the chief at that epoch, x⁺ = a·ROE ``(n, 6)`` m."""
    n = k.shape[0]
    out, x_plus, y = np.empty((n, 6)), np.empty((n, 6)), np.empty(6)
    for r in range(n):
        j = k[r]
        _burn(chief[j], x[r], u[r], a_ref, kind, osculating, I, z_c[j], d_c[j], S[j], L[j], axes[j], out[r])
        _roe_from_elements(chief[j], out[r], kind, y)
        for m in range(6):
            x_plus[r, m] = a_ref * y[m]
    return out, x_plus


@njit(cache=True, error_model="numpy")
def _coast(oe, chief_next, a_ref, kind, dt, j2, out):
    """The state a·ROE (m) into out of the servicer oe (mean elements, left unchanged) after a
    secular coast of dt s, about the chief's elements chief_next at the end of it."""
    dO, dw, dM = _secular(oe[0], oe[1], oe[2], j2)
    moved = oe.copy()
    moved[3] += dO * dt
    moved[4] += dw * dt
    moved[5] += dM * dt
    _roe_from_elements(chief_next, moved, kind, out)
    for m in range(6):
        out[m] *= a_ref


@njit(cache=True, error_model="numpy")
def _step(j, x, u, chief, a_ref, kind, osculating, I, z_c, d_c, S, L, axes, dt, j2, out):
    """f_j(x, u) into out: burn at t_j, secular coast of dt, state about the chief at t_{j+1}."""
    oe = np.empty(6)
    _burn(chief[j], x, u, a_ref, kind, osculating, I, z_c[j], d_c[j], S[j], L[j], axes[j], oe)
    _coast(oe, chief[j + 1], a_ref, kind, dt, j2, out)


@njit(cache=True, error_model="numpy")
def jacobian_rows(k, x, u, dx, du, coast, chief, a_ref, kind, osculating, I, z_c, d_c, S, L, axes, dt, j2):
    """The impulses at epochs k ``(n,)`` from states x ``(n, 6)`` m with Δv u ``(n, 3)`` m/s and their
    forward-difference Jacobians (steps dx m, du m/s; the same nine perturbed burns per row serve
    both sets): mean elements after the burn ``(n, 6)``, x⁺ = a·ROE ``(n, 6)`` m and ∂x⁺/∂(x, u)
    ``(n, 6, 9)``; with ``coast`` also the steps f_k(x, u) = the state at t_{k+1} ``(n, 6)`` and
    ∂f/∂(x, u) ``(n, 6, 9)`` (zeros where k is the grid's last epoch or without ``coast``)."""
    n = k.shape[0]
    oe_out, x_plus, f = np.empty((n, 6)), np.empty((n, 6)), np.zeros((n, 6))
    d_plus, d_f = np.empty((n, 6, 9)), np.zeros((n, 6, 9))
    xp, up, oe, y, z = np.empty(6), np.empty(3), np.empty(6), np.empty(6), np.empty(6)
    for r in range(n):
        j = k[r]
        c = chief[j]
        _burn(c, x[r], u[r], a_ref, kind, osculating, I, z_c[j], d_c[j], S[j], L[j], axes[j], oe_out[r])
        _roe_from_elements(c, oe_out[r], kind, y)
        for m in range(6):
            x_plus[r, m] = a_ref * y[m]
        coasts = coast and j + 1 < chief.shape[0]
        if coasts:
            _coast(oe_out[r], chief[j + 1], a_ref, kind, dt, j2, f[r])
        for q in range(9):  # ∂/∂x_0 … ∂/∂x_5, ∂/∂u_0 … ∂/∂u_2
            xp[:] = x[r]
            up[:] = u[r]
            h = dx if q < 6 else du
            if q < 6:
                xp[q] += h
            else:
                up[q - 6] += h
            _burn(c, xp, up, a_ref, kind, osculating, I, z_c[j], d_c[j], S[j], L[j], axes[j], oe)
            _roe_from_elements(c, oe, kind, y)
            if coasts:
                _coast(oe, chief[j + 1], a_ref, kind, dt, j2, z)
            for m in range(6):
                d_plus[r, m, q] = (a_ref * y[m] - x_plus[r, m]) / h
                if coasts:
                    d_f[r, m, q] = (z[m] - f[r, m]) / h
    return oe_out, x_plus, d_plus, f, d_f


@njit(cache=True, error_model="numpy")
def propagate(x0, u, chief, a_ref, kind, osculating, I, z_c, d_c, S, L, axes, dt, j2):
    """States ``(N, 6)`` from x0 ``(6,)`` under controls u ``(N, 3)``: the recursion x_{k+1} = f_k(x_k, u_k)."""
    n = u.shape[0]
    X = np.empty((n, 6))
    X[0] = x0
    for j in range(n - 1):
        _step(j, X[j], u[j], chief, a_ref, kind, osculating, I, z_c, d_c, S, L, axes, dt, j2, X[j + 1])
    return X


@njit(cache=True, error_model="numpy")
def _drift_constants(oe, j2):
    """What every epoch of one drift shares: the servicer's secular rates (Ω̇, ω̇, Ṁ), b = a·η,
    cos i, sin i and Kepler's stopping gain."""
    a, e, i = oe[0], oe[1], oe[2]
    dO, dw, dMdt = _secular(a, e, i, j2)
    return dO, dw, dMdt, a * np.sqrt(1.0 - e * e), np.cos(i), np.sin(i), e / (2.0 * (1.0 - e))


@njit(cache=True, error_model="numpy", inline="always")
def _kepler_start(oe, const, tau, e_r, E_r, s_r, c_r, k, m):
    """(M, the first-order start for E) of the servicer oe at drift epoch (k, m): from the chief's
    Kepler solution there, E_r + (ΔM + Δe sin E_r)/(1 − e cos E_r), off by O(ΔE²). The grids are
    indexed here, not sliced: a view per entry costs more than the arithmetic."""
    e = oe[1]
    t = tau[k, m]
    M_r = E_r[k, m] - e_r[k, m] * s_r[k, m]
    dMa = oe[5] + const[2] * t - M_r
    dMa -= _TWO_PI * np.rint(dMa / _TWO_PI)
    return M_r + dMa, E_r[k, m] + (dMa + (e - e_r[k, m]) * s_r[k, m]) / (1.0 - e * c_r[k, m])


@njit(cache=True, error_model="numpy", inline="always")
def _kepler_from(e, gain, Mk, E):
    """(sin E, cos E) of Kepler's equation M = E − e sin E by Newton's method from E, to rounding
    (the stopping test of tradespace.orbits.mean_to_eccentric; the last step, < 1e-7 rad, rotates
    sin E and cos E instead of new trigonometry)."""
    s, c = np.sin(E), np.cos(E)
    for _ in range(50):
        dE = (E - e * s - Mk) / (1.0 - e * c)
        E -= dE
        if abs(dE) < 1e-7 and gain * dE * dE < _KEPLER_TOL:
            half = 0.5 * dE * dE
            return s * (1.0 - half) - dE * c, c * (1.0 - half) + dE * s
        s, c = np.sin(E), np.cos(E)
    return s, c


@njit(cache=True, error_model="numpy", inline="always")
def _position_at(oe, const, t, s, c, r_c, C, k, m):
    """RTN position (m) of the servicer oe (const: its :func:`_drift_constants`) t s into the drift,
    at eccentric anomaly (sin E, cos E), relative to the chief at r_c[k, m] with axes C[k, m]."""
    a, e = oe[0], oe[1]
    dO, dw, _, b, ci, si, _ = const
    xp, yp = a * (c - e), b * s
    argp, raan = oe[4] + dw * t, oe[3] + dO * t
    cw, sw, cO, sO = np.cos(argp), np.sin(argp), np.cos(raan), np.sin(raan)
    xn, yn = xp * cw - yp * sw, xp * sw + yp * cw
    d0 = xn * cO - yn * ci * sO - r_c[k, m, 0]
    d1 = xn * sO + yn * ci * cO - r_c[k, m, 1]
    d2 = yn * si - r_c[k, m, 2]
    return (C[k, m, 0, 0] * d0 + C[k, m, 0, 1] * d1 + C[k, m, 0, 2] * d2,
            C[k, m, 1, 0] * d0 + C[k, m, 1, 1] * d1 + C[k, m, 1, 2] * d2,
            C[k, m, 2, 0] * d0 + C[k, m, 2, 1] * d1 + C[k, m, 2, 2] * d2)


@njit(cache=True, error_model="numpy", inline="always")
def _drift_position(oe, const, tau, r_c, C, e_r, E_r, s_r, c_r, k, m):
    """One entry of :func:`drift_positions`, on its own (the Jacobian's few epochs)."""
    Mk, E = _kepler_start(oe, const, tau, e_r, E_r, s_r, c_r, k, m)
    s, c = _kepler_from(oe[1], const[6], Mk, E)
    return _position_at(oe, const, tau[k, m], s, c, r_c, C, k, m)


@njit(cache=True, error_model="numpy")
def drift_positions(oe_plus, tau, r_c, C, e_r, E_r, s_r, c_r, j2):
    """RTN positions ``(K, M, 3)`` (m) of the servicers oe_plus ``(K, 6)`` (mean elements taken as
    osculating) after τ ``(K, M)`` s of secular motion, relative to the chief at r_c ``(K, M, 3)`` with
    axes C ``(K, M, 3, 3)``.

    Kepler's equation is started from the chief's solution at the same epoch (e_r, E_r, sin E_r,
    cos E_r) ``(K, M)`` (:func:`_kepler_start`), off by O(ΔE²) ≲ 1e-3 rad. Each drift's epochs then
    take three Newton steps together, branch-free, sin E and cos E rotated by each step (its sine
    and cosine by series, exact to rounding below 1e-2 rad) instead of new trigonometry: loops the
    compiler vectorizes, 1.9× faster than one epoch at a time (`benchmarks/bench_exact_model.py`). Newton's error goes ε → ~ε²e/2, so
    three steps reach rounding from ε < 1e-2; an epoch whose steps were larger, or whose last step
    fails the stopping test of :func:`_kepler_from`, is solved again by it, from the start."""
    K, M = tau.shape
    out = np.empty((K, M, 3))
    Mk, E, s, c, big, last = np.empty(M), np.empty(M), np.empty(M), np.empty(M), np.empty(M), np.empty(M)
    for k in range(K):
        oe = oe_plus[k]
        const = _drift_constants(oe, j2)
        e, gain = oe[1], const[6]
        for m in range(M):
            Mk[m], E[m] = _kepler_start(oe, const, tau, e_r, E_r, s_r, c_r, k, m)
        for m in range(M):
            s[m], c[m] = np.sin(E[m]), np.cos(E[m])
            big[m] = 0.0
        for _ in range(3):
            for m in range(M):
                dE = (E[m] - e * s[m] - Mk[m]) / (1.0 - e * c[m])
                E[m] -= dE
                d2 = dE * dE
                sd = dE * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0))  # sin dE, error < dE⁷/5040
                cd = 1.0 - 0.5 * d2 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0))  # cos dE, error < dE⁸/40320
                s[m], c[m] = s[m] * cd - c[m] * sd, c[m] * cd + s[m] * sd
                big[m] = max(big[m], abs(dE))
                last[m] = dE
        for m in range(M):
            if big[m] >= 1e-2 or not (abs(last[m]) < 1e-7 and gain * last[m] * last[m] < _KEPLER_TOL):
                start_M, start_E = _kepler_start(oe, const, tau, e_r, E_r, s_r, c_r, k, m)
                s[m], c[m] = _kepler_from(e, gain, start_M, start_E)
            out[k, m, 0], out[k, m, 1], out[k, m, 2] = _position_at(oe, const, tau[k, m], s[m], c[m], r_c, C, k, m)
    return out


@njit(cache=True, error_model="numpy")
def drift_jacobian(chief, x_plus, a_ref, kind, tau, r_c, C, e_r, E_r, s_r, c_r, j2, dx):
    """:func:`drift_positions` from post-maneuver states x_plus ``(K, 6)`` (a·ROE, m, about the chief
    elements ``(K, 6)`` at the maneuvers) at P epochs each (τ and the chief's frames ``(K, P)``), with
    ∂r/∂x⁺ ``(K, P, 3, 6)`` by central differences of step dx m (truncation ~(dx/a)², rounding
    ~1e-9 m / dx: both far below the gradient's use). Returns (positions ``(K, P, 3)`` m, ∂r/∂x⁺)."""
    K, P = tau.shape
    pos, jac = np.empty((K, P, 3)), np.empty((K, P, 3, 6))
    xs, oe = np.empty(6), np.empty(6)
    for k in range(K):
        for q in range(13):  # the state itself, then +dx and −dx on each component
            for m in range(6):
                xs[m] = x_plus[k, m]
            j = (q - 1) // 2
            if q > 0:
                xs[j] += dx if q % 2 == 1 else -dx
            for m in range(6):
                xs[m] /= a_ref
            _roe_to_elements(chief[k], xs, kind, oe)
            const = _drift_constants(oe, j2)
            for p in range(P):
                r0, r1, r2 = _drift_position(oe, const, tau, r_c, C, e_r, E_r, s_r, c_r, k, p)
                if q == 0:
                    pos[k, p, 0], pos[k, p, 1], pos[k, p, 2] = r0, r1, r2
                elif q % 2 == 1:
                    jac[k, p, 0, j], jac[k, p, 1, j], jac[k, p, 2, j] = r0, r1, r2
                else:
                    jac[k, p, 0, j] = (jac[k, p, 0, j] - r0) / (2.0 * dx)
                    jac[k, p, 1, j] = (jac[k, p, 1, j] - r1) / (2.0 * dx)
                    jac[k, p, 2, j] = (jac[k, p, 2, j] - r2) / (2.0 * dx)
    return pos, jac


@njit(cache=True, error_model="numpy", inline="always")
def _chance_at(r0, r1, r2, Bk, S, Q, inv_r2, q, w):
    """h of one drift epoch from its position (r0, r1, r2) m, B ``(3, 6)``, Σ₀ ``(6, 6)``, Q^pos
    ``(3, 3)`` and 1/r_k² (``w``: a scratch ``(6,)``)."""
    for j in range(6):
        w[j] = Bk[0, j] * r0 + Bk[1, j] * r1 + Bk[2, j] * r2
    var = 0.0
    for j in range(6):
        acc = 0.0
        for l in range(6):
            acc += S[j, l] * w[l]
        var += w[j] * acc
    var += (r0 * (Q[0, 0] * r0 + Q[0, 1] * r1 + Q[0, 2] * r2) + r1 * (Q[1, 0] * r0 + Q[1, 1] * r1 + Q[1, 2] * r2)
            + r2 * (Q[2, 0] * r0 + Q[2, 1] * r1 + Q[2, 2] * r2))
    var *= inv_r2 * inv_r2
    return 1.0 - inv_r2 * (r0 * r0 + r1 * r1 + r2 * r2) + 2.0 * q * np.sqrt(max(var, 0.0))


@njit(cache=True, error_model="numpy")
def chance_values(r, B, sigma0, q_pos, inv_r2, q):
    """h_{k,i} ``(K, M)`` of the chance-constrained keep-out surrogate (dimensionless) from drifted
    positions r ``(K, M, 3)`` (m): 1 − |r|²/r_k² + 2q·sqrt(rᵀPΣ_rPr), with Σ_r = B Σ₀ Bᵀ + Q^pos never
    formed: rᵀΣ_r r = (Bᵀr)ᵀ Σ₀ (Bᵀr) + rᵀQ^pos r. B ``(K, M, 3, 6)`` m/m, Σ₀ ``(K, 6, 6)`` m²,
    Q^pos ``(K, M, 3, 3)`` m², inv_r2 ``(K,)`` 1/r_k² (1/m²), q the risk quantile."""
    K, M = r.shape[0], r.shape[1]
    out = np.empty((K, M))
    w = np.empty(6)
    for k in range(K):
        for m in range(M):
            out[k, m] = _chance_at(r[k, m, 0], r[k, m, 1], r[k, m, 2], B[k, m], sigma0[k], q_pos[k, m], inv_r2[k], q, w)
    return out


@njit(cache=True, error_model="numpy")
def ltv_chance_values(x_plus, B, sigma0, q_pos, inv_r2, q):
    """:func:`chance_values` of the LTV drift, r = B x⁺ formed epoch by epoch from the post-maneuver
    states x_plus ``(K, 6)`` (a·ROE, m): B is read once instead of twice (once for the positions,
    once for Bᵀr), and no ``(K, M, 3)`` positions are stored. 2.6× faster than the positions'
    einsum and :func:`chance_values` together (49 steps × 465 epochs, docs/mission.md)."""
    K, M = B.shape[0], B.shape[1]
    out = np.empty((K, M))
    w = np.empty(6)
    for k in range(K):
        x = x_plus[k]
        for m in range(M):
            Bk = B[k, m]
            r0, r1, r2 = 0.0, 0.0, 0.0
            for j in range(6):
                r0 += Bk[0, j] * x[j]
                r1 += Bk[1, j] * x[j]
                r2 += Bk[2, j] * x[j]
            out[k, m] = _chance_at(r0, r1, r2, Bk, sigma0[k], q_pos[k, m], inv_r2[k], q, w)
    return out


@njit(cache=True, error_model="numpy")
def initial_covariance(psi_pos, cim, xk, uk, s1, s2, rho1, rho2, sigma_m1, sigma_m2, sigma_p1, sigma_p2, u_eps):
    """Σ_{k,0} = Σ_nav(x_k) + Γ_k Σ_exe(u_k) Γ_kᵀ ``(K, 6, 6)`` m² (a·ROE) of
    :meth:`tradespace.optimize.safety.SafetyModel.initial_covariance`, one step at a time: the
    navigation diag((ρ s(ρ))²) at the pre-maneuver range ρ = |Ψ_pos x_k| (m) and Gates's execution
    covariance of the burn u_k (m/s), blended toward its isotropic part below σ_m1
    (:func:`tradespace.optimize.safety.execution_covariance`). psi_pos ``(K, 3, 6)``, cim ``(K, 6, 3)``
    m per m/s, xk ``(K, 6)`` m, uk ``(K, 3)`` m/s, s1, s2 ``(6,)``; the rest the
    :class:`tradespace.scenarios.Uncertainty`'s scalars. Why compiled: the numpy form is ~30 array
    operations on (K, 3, 3) arrays, 0.6 ms per call, a tenth of the safety repair's time."""
    K = xk.shape[0]
    out = np.zeros((K, 6, 6))
    span = rho1 - rho2
    e2 = max(sigma_m1, u_eps) ** 2
    exe = np.empty((3, 3))
    for k in range(K):
        rho2_sum = 0.0
        for i in range(3):
            acc = 0.0
            for j in range(6):
                acc += psi_pos[k, i, j] * xk[k, j]
            rho2_sum += acc * acc
        rho = np.sqrt(rho2_sum)
        w = min(max((rho - rho2) / span, 0.0), 1.0)
        for j in range(6):
            sd = rho * (w * s1[j] + (1.0 - w) * s2[j])
            out[k, j, j] = sd * sd
        u0, u1, u2 = uk[k, 0], uk[k, 1], uk[k, 2]
        un2 = u0 * u0 + u1 * u1 + u2 * u2
        a_m = sigma_m1 * sigma_m1 + sigma_m2 * sigma_m2 * un2
        b_p = sigma_p1 * sigma_p1 + sigma_p2 * sigma_p2 * un2
        blend = un2 / (un2 + e2)
        inv = 1.0 / np.sqrt(max(un2, u_eps * u_eps))
        h0, h1, h2 = u0 * inv, u1 * inv, u2 * inv
        iso = (1.0 - blend) * ((a_m + 2.0 * b_p) / 3.0)
        ab = blend * (a_m - b_p)
        exe[0, 0], exe[0, 1], exe[0, 2] = ab * h0 * h0, ab * h0 * h1, ab * h0 * h2
        exe[1, 0], exe[1, 1], exe[1, 2] = exe[0, 1], ab * h1 * h1, ab * h1 * h2
        exe[2, 0], exe[2, 1], exe[2, 2] = exe[0, 2], exe[1, 2], ab * h2 * h2
        diag = blend * b_p + iso
        for i in range(3):
            exe[i, i] += diag
        G = cim[k]
        for i in range(6):
            g0 = G[i, 0] * exe[0, 0] + G[i, 1] * exe[1, 0] + G[i, 2] * exe[2, 0]
            g1 = G[i, 0] * exe[0, 1] + G[i, 1] * exe[1, 1] + G[i, 2] * exe[2, 1]
            g2 = G[i, 0] * exe[0, 2] + G[i, 1] * exe[1, 2] + G[i, 2] * exe[2, 2]
            for j in range(i, 6):  # the upper triangle, mirrored: Σ₀ symmetric to the bit
                out[k, i, j] += g0 * G[j, 0] + g1 * G[j, 1] + g2 * G[j, 2]
                if j > i:
                    out[k, j, i] = out[k, i, j]
    return out


@njit(cache=True, error_model="numpy", inline="always")
def _above(a, b):
    """a ranks above b in np.argmax's order: NaN above every number, then the larger."""
    if np.isnan(b):
        return False
    return np.isnan(a) or a > b


@njit(cache=True, error_model="numpy")
def top_epochs(h, p):
    """The ``p`` ≤ M highest drift epochs of every row of h ``(K, M)``, highest first (ties: the earlier
    epoch first; NaN above every number, as ``np.argmax``), one pass: indices ``(K, p)`` and their
    values ``(K, p)``. Column 0 is ``np.argmax(h, axis=1)``. Why: the smooth maximum's gradient needs
    the top three epochs; ``np.argpartition`` took 0.6 ms per call on the 2-core machine."""
    K, M = h.shape
    idx = np.empty((K, p), dtype=np.int64)
    val = np.empty((K, p))
    for k in range(K):
        n = 0
        for m in range(M):
            v = h[k, m]
            if n == p and not _above(v, val[k, p - 1]):
                continue
            j = n if n < p else p - 1  # the slot v takes, then bubbled up past the lower ones
            while j > 0 and _above(v, val[k, j - 1]):
                if j < p:
                    idx[k, j], val[k, j] = idx[k, j - 1], val[k, j - 1]
                j -= 1
            idx[k, j], val[k, j] = m, v
            if n < p:
                n += 1
    return idx, val


@njit(cache=True, error_model="numpy")
def chance_gradients(r, jx, ju, Bk, sigma0, q_k, inv_r2, q, xk, uk, psi_pos, cim, s1, s2, rho1, rho2,
                     sigma_m1, sigma_m2, sigma_p1, sigma_p2, u_eps, sqrt_eps):
    """h and its gradients at P drift epochs per constrained step, Σ₀'s own dependence on the
    trajectory included (:meth:`tradespace.optimize.safety.SafetyModel._gradients`, whose numpy
    form this is, term by term): values ``(K, P)``, ∂h/∂x_k ``(K, P, 6)`` per m, ∂h/∂u_k ``(K, P, 3)``
    per m/s. r ``(K, P, 3)`` m the drifted positions, jx ``(K, P, 3, 6)`` and ju ``(K, P, 3, 3)`` their
    Jacobians in x_k and u_k (linear: B and BΓ; mean-j2: the exact drift's), Bk ``(K, P, 3, 6)`` and
    q_k ``(K, P, 3, 3)`` m² the LTV maps and process noise of the covariance at those epochs, Σ₀
    ``(K, 6, 6)`` m², inv_r2 ``(K,)`` 1/m², xk ``(K, 6)`` m, uk ``(K, 3)`` m/s, psi_pos ``(K, 3, 6)``,
    cim ``(K, 6, 3)``; s1 … sigma_p2 the :class:`tradespace.scenarios.Uncertainty`'s. Why compiled:
    ~60 numpy operations on (K, 3, 3)-sized arrays, 1.9 ms per call, a fifth of the safety repair."""
    K, P = r.shape[0], r.shape[1]
    h = np.empty((K, P))
    gx = np.zeros((K, P, 6))
    gu = np.zeros((K, P, 3))
    span = rho1 - rho2
    e2 = max(sigma_m1, u_eps) ** 2
    sr, dr, v, S3, rate, drho, wv = np.empty(3), np.empty(3), np.empty(6), np.empty((3, 3)), np.empty(6), np.empty(6), np.empty(3)
    for k in range(K):
        # the navigation range and its rate (tradespace.optimize.safety.navigation_variance_rate)
        p0 = p1 = p2 = 0.0
        for j in range(6):
            p0 += psi_pos[k, 0, j] * xk[k, j]
            p1 += psi_pos[k, 1, j] * xk[k, j]
            p2 += psi_pos[k, 2, j] * xk[k, j]
        rng = np.sqrt(p0 * p0 + p1 * p1 + p2 * p2)
        inv_rng = 1.0 / max(rng, 1e-300)
        for j in range(6):
            drho[j] = (psi_pos[k, 0, j] * p0 + psi_pos[k, 1, j] * p1 + psi_pos[k, 2, j] * p2) * inv_rng
        t = (rng - rho2) / span
        w = min(max(t, 0.0), 1.0)
        dw = 1.0 / span if 0.0 < t < 1.0 else 0.0
        for j in range(6):
            scale = w * s1[j] + (1.0 - w) * s2[j]
            rate[j] = 2.0 * rng * scale * (scale + rng * (dw * (s1[j] - s2[j])))
        # the burn's execution-covariance terms (tradespace.optimize.safety.execution_quadratic_gradient)
        u0, u1, u2 = uk[k, 0], uk[k, 1], uk[k, 2]
        su = u0 * u0 + u1 * u1 + u2 * u2
        a_m = sigma_m1 * sigma_m1 + sigma_m2 * sigma_m2 * su
        b_p = sigma_p1 * sigma_p1 + sigma_p2 * sigma_p2 * su
        blend = su / (su + e2)
        s_safe = max(su, u_eps * u_eps)
        ir2 = inv_r2[k]
        for pp in range(P):
            B = Bk[k, pp]
            # Σ_r = B Σ₀ Bᵀ + Q, then h (SafetyModel._terms)
            for a in range(3):
                for b in range(3):
                    acc = 0.0
                    for i in range(6):
                        row = 0.0
                        for j in range(6):
                            row += sigma0[k, i, j] * B[b, j]
                        acc += B[a, i] * row
                    S3[a, b] = acc + q_k[k, pp, a, b]
            x0, x1, x2 = r[k, pp, 0], r[k, pp, 1], r[k, pp, 2]
            for a in range(3):
                sr[a] = S3[a, 0] * x0 + S3[a, 1] * x1 + S3[a, 2] * x2
            quad = ir2 * (x0 * x0 + x1 * x1 + x2 * x2)
            var = ir2 * ir2 * (x0 * sr[0] + x1 * sr[1] + x2 * sr[2])
            std = np.sqrt(max(var, 0.0))
            h[k, pp] = 1.0 - quad + 2.0 * q * std
            coef = 2.0 * q * ir2 * ir2 / std if std > sqrt_eps else 0.0
            dr[0] = -2.0 * ir2 * x0 + coef * sr[0]
            dr[1] = -2.0 * ir2 * x1 + coef * sr[1]
            dr[2] = -2.0 * ir2 * x2 + coef * sr[2]
            for j in range(6):
                gx[k, pp, j] = jx[k, pp, 0, j] * dr[0] + jx[k, pp, 1, j] * dr[1] + jx[k, pp, 2, j] * dr[2]
                v[j] = B[0, j] * x0 + B[1, j] * x1 + B[2, j] * x2
            for j in range(3):
                gu[k, pp, j] = ju[k, pp, 0, j] * dr[0] + ju[k, pp, 1, j] * dr[1] + ju[k, pp, 2, j] * dr[2]
            half = 0.5 * coef
            nav = 0.0
            for j in range(6):
                nav += v[j] * v[j] * rate[j]
            for j in range(6):
                gx[k, pp, j] += half * nav * drho[j]
            for a in range(3):
                acc = 0.0
                for i in range(6):
                    acc += cim[k, i, a] * v[i]
                wv[a] = acc
            c = u0 * wv[0] + u1 * wv[1] + u2 * wv[2]
            W = wv[0] * wv[0] + wv[1] * wv[1] + wv[2] * wv[2]
            proj = c * c / s_safe
            aligned = b_p * W + (a_m - b_p) * proj
            iso = (a_m + 2.0 * b_p) * W / 3.0
            for a in range(3):
                ua = uk[k, a]
                da, db = 2.0 * sigma_m2 * sigma_m2 * ua, 2.0 * sigma_p2 * sigma_p2 * ua
                dblend = 2.0 * e2 * ua / (su + e2) ** 2
                dproj = 2.0 * c * wv[a] / s_safe - (2.0 * c * c * ua / s_safe**2 if su > u_eps * u_eps else 0.0)
                daligned = W * db + (da - db) * proj + (a_m - b_p) * dproj
                diso = (da + 2.0 * db) * W / 3.0
                gu[k, pp, a] += half * (dblend * (aligned - iso) + blend * daligned + (1.0 - blend) * diso)
    return h, gx, gu


@njit(cache=True, error_model="numpy")
def csc_from_coo(rows, cols, vals, n_cols):
    """The compressed-sparse-column parts (indptr ``(n_cols + 1,)``, indices, data) of the COO
    entries ``rows``, ``cols``, ``vals`` (int64, int64, float): row indices sorted within each
    column, duplicates summed in input order (what ``scipy.sparse.csc_matrix((vals, (rows, cols)))``
    holds). Why: scipy's COO route cost 0.6 ms per matrix on the 2-core machine, about a tenth of
    each of the safety repair's small conic solves (:func:`tradespace.optimize.conic.solve`)."""
    n = rows.shape[0]
    start = np.zeros(n_cols + 1, dtype=np.int64)
    for e in range(n):
        start[cols[e] + 1] += 1
    for c in range(n_cols):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    r_out = np.empty(n, dtype=np.int64)
    v_out = np.empty(n)
    for e in range(n):  # scatter in input order, then an insertion sort per column (stable)
        c = cols[e]
        j = fill[c]
        fill[c] += 1
        while j > start[c] and r_out[j - 1] > rows[e]:
            r_out[j], v_out[j] = r_out[j - 1], v_out[j - 1]
            j -= 1
        r_out[j], v_out[j] = rows[e], vals[e]
    indptr = np.zeros(n_cols + 1, dtype=np.int64)
    m = 0
    for c in range(n_cols):  # merge repeated rows of a column
        for j in range(start[c], start[c + 1]):
            if m > indptr[c] and r_out[m - 1] == r_out[j]:
                v_out[m - 1] += v_out[j]
            else:
                r_out[m], v_out[m] = r_out[j], v_out[j]
                m += 1
        indptr[c + 1] = m
    return indptr, r_out[:m].copy(), v_out[:m].copy()


@njit(cache=True, error_model="numpy", inline="always")
def _accel(y, j2, out):
    """out = [v, a(r)] of one ECI state ``y`` ``(6,)``: the one body of :func:`gravity_rhs` and :func:`fly_bodies`."""
    x, yy, z = y[0], y[1], y[2]
    r2 = x * x + yy * yy + z * z
    rn = np.sqrt(r2)
    g = -MU_EARTH / (r2 * rn)
    ax, ay, az = g * x, g * yy, g * z
    if j2:
        z2 = z * z / r2
        k = 1.5 * J2 * MU_EARTH * R_EARTH * R_EARTH / (r2 * r2 * rn)
        f = 5.0 * z2 - 1.0
        ax += k * x * f
        ay += k * yy * f
        az += k * z * (5.0 * z2 - 3.0)
    out[0], out[1], out[2], out[3], out[4], out[5] = y[3], y[4], y[5], ax, ay, az


@njit(cache=True, error_model="numpy")
def gravity_rhs(y, j2):
    """d/dt of M stacked ECI states ``y`` ``(6M,)`` = [r_1, v_1, …, r_M, v_M] (m, m/s): [v_j, a(r_j)],
    a the point-mass + (if ``j2``) J2 acceleration of :func:`tradespace.flight.j2_acceleration`."""
    out = np.empty_like(y)
    for o in range(0, y.shape[0] - 5, 6):
        _accel(y[o:o + 6], j2, out[o:o + 6])
    return out


@njit(cache=True, error_model="numpy", inline="always")
def _rms(v, scale):
    acc = 0.0
    for c in range(6):
        acc += (v[c] / scale[c]) ** 2
    return np.sqrt(acc / 6.0)


@njit(cache=True, error_model="numpy", inline="always")
def _stages(y, h, A, K, first, stop, j2, yy):
    """The Runge–Kutta stages K[first:stop] of a step h from y (K[s] = f(y + h Σ_j<s A[s, j] K[j]))."""
    for s in range(first, stop):
        for c in range(6):
            acc = 0.0
            for j in range(s):
                acc += A[s, j] * K[j, c]
            yy[c] = y[c] + h * acc
        _accel(yy, j2, K[s])


@njit(cache=True, error_model="numpy")
def fly_bodies(y0, t_out, j2, rtol, atol, A, B, E3, E5, D):
    """Two-body (+ J2) flight of M independent bodies from their ECI states ``y0`` ``(M, 6)``
    [r m, v m/s] at t = 0, sampled at ``t_out`` ``(T,)`` s (monotone from 0, either sign):
    returns ``(T, M, 6)`` and, per body, whether it reached the end (False: the step size
    collapsed, or the state is not finite; its samples past that point are NaN).

    Each body is its own DOP853 problem (Hairer's 8(5,3) pair with its 7th-order dense output,
    the coefficients ``A``, ``B``, ``E3``, ``E5``, ``D`` of scipy's ``dop853_coefficients``; the
    nodes C are not needed, the right-hand side does not depend on time), with ``solve_ivp``'s
    step control: the initial step of ``select_initial_step``, the error norm of the 5th- and
    3rd-order estimates (RMS over the body's 6 components, scale ``atol + rtol·max(|y|, |y_new|)``,
    ``atol`` ``(6,)``), safety 0.9, step factors 0.2 … 10, exponent −1/8. So a body's flight is
    the one ``solve_ivp(method="DOP853")`` gives it flown alone, whatever else is in the batch."""
    M, T = y0.shape[0], t_out.shape[0]
    out = np.full((T, M, 6), np.nan)
    ok = np.zeros(M, dtype=np.bool_)
    t_end = t_out[T - 1]
    direction = 1.0 if t_end >= 0.0 else -1.0
    K = np.empty((16, 6))
    y, y_new, yy, f1, scale = np.empty(6), np.empty(6), np.empty(6), np.empty(6), np.empty(6)
    err5, err3, F = np.empty(6), np.empty(6), np.empty((7, 6))
    for b in range(M):
        for c in range(6):
            y[c] = y0[b, c]
            out[0, b, c] = y[c]
        nxt = 1
        t = 0.0
        _accel(y, j2, K[0])
        span = abs(t_end)
        if span == 0.0:
            for i in range(1, T):
                out[i, b] = y
            ok[b] = True
            continue
        # initial step (select_initial_step, order 7)
        for c in range(6):
            scale[c] = atol[c] + abs(y[c]) * rtol
        d0, d1 = _rms(y, scale), _rms(K[0], scale)
        h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
        h0 = min(h0, span)
        for c in range(6):
            yy[c] = y[c] + h0 * direction * K[0, c]
        _accel(yy, j2, f1)
        for c in range(6):
            err5[c] = f1[c] - K[0, c]
        d2 = _rms(err5, scale) / h0
        h1 = max(1e-6, h0 * 1e-3) if (d1 <= 1e-15 and d2 <= 1e-15) else (0.01 / max(d1, d2)) ** 0.125
        h_abs = min(100.0 * h0, h1, span)
        failed = False
        while nxt < T:
            min_step = 10.0 * abs(np.nextafter(t, direction * np.inf) - t)
            if h_abs < min_step:
                h_abs = min_step
            rejected = False
            while True:
                if not h_abs >= min_step:  # also NaN: a non-finite state never takes a step
                    failed = True
                    break
                t_new = t + h_abs * direction
                if direction * (t_new - t_end) > 0.0:
                    t_new = t_end
                h = t_new - t
                h_abs = abs(h)
                _stages(y, h, A, K, 1, 12, j2, yy)
                for c in range(6):
                    acc = 0.0
                    for j in range(12):
                        acc += B[j] * K[j, c]
                    y_new[c] = y[c] + h * acc
                _accel(y_new, j2, K[12])
                for c in range(6):
                    scale[c] = atol[c] + max(abs(y[c]), abs(y_new[c])) * rtol
                    a5, a3 = 0.0, 0.0
                    for j in range(13):
                        a5 += E5[j] * K[j, c]
                        a3 += E3[j] * K[j, c]
                    err5[c], err3[c] = a5 / scale[c], a3 / scale[c]
                n5, n3 = 0.0, 0.0
                for c in range(6):
                    n5 += err5[c] * err5[c]
                    n3 += err3[c] * err3[c]
                err = 0.0 if (n5 == 0.0 and n3 == 0.0) else h_abs * n5 / np.sqrt((n5 + 0.01 * n3) * 6.0)
                if err < 1.0:
                    factor = 10.0 if err == 0.0 else min(10.0, 0.9 * err ** -0.125)
                    if rejected:
                        factor = min(1.0, factor)
                    h_abs *= factor
                    break
                h_abs *= max(0.2, 0.9 * err ** -0.125) if np.isfinite(err) else 0.2
                rejected = True
            if failed:
                break
            if direction * (t_out[nxt] - t_new) <= 0.0:  # samples in (t, t_new]: the dense output
                _stages(y, h, A, K, 13, 16, j2, yy)
                for c in range(6):
                    dy = y_new[c] - y[c]
                    F[0, c] = dy
                    F[1, c] = h * K[0, c] - dy
                    F[2, c] = 2.0 * dy - h * (K[12, c] + K[0, c])
                    for i in range(4):
                        acc = 0.0
                        for j in range(16):
                            acc += D[i, j] * K[j, c]
                        F[3 + i, c] = h * acc
                while nxt < T and direction * (t_out[nxt] - t_new) <= 0.0:
                    if t_out[nxt] == t_new:
                        for c in range(6):
                            out[nxt, b, c] = y_new[c]
                    else:
                        x = (t_out[nxt] - t) / h
                        for c in range(6):
                            acc = 0.0
                            for i in range(6, -1, -1):
                                acc += F[i, c]
                                acc *= x if (6 - i) % 2 == 0 else 1.0 - x
                            out[nxt, b, c] = y[c] + acc
                    nxt += 1
            t = t_new
            for c in range(6):
                y[c] = y_new[c]
                K[0, c] = K[12, c]
        ok[b] = not failed
    return out, ok


@njit(cache=True, error_model="numpy")
def rtn_offsets(y, chief_of, n_chiefs):
    """Positions of deputies in their chiefs' RTN frames (rows R, T, N as tradespace.roe._rtn_basis),
    ``(T, K, 3)`` m, from flown ECI states ``y`` ``(T, n_chiefs + K, 6)`` (:func:`fly_bodies`'
    samples: the chiefs first, then the deputies); ``chief_of`` ``(K,)``: each deputy's chief."""
    T, K = y.shape[0], chief_of.shape[0]
    out = np.empty((T, K, 3))
    C = np.empty((n_chiefs, 3, 3))
    for t in range(T):
        for c in range(n_chiefs):
            rx, ry, rz, vx, vy, vz = y[t, c, 0], y[t, c, 1], y[t, c, 2], y[t, c, 3], y[t, c, 4], y[t, c, 5]
            rn = np.sqrt(rx * rx + ry * ry + rz * rz)
            hx, hy, hz = ry * vz - rz * vy, rz * vx - rx * vz, rx * vy - ry * vx
            hn = np.sqrt(hx * hx + hy * hy + hz * hz)
            R0, R1, R2, N0, N1, N2 = rx / rn, ry / rn, rz / rn, hx / hn, hy / hn, hz / hn
            C[c, 0, 0], C[c, 0, 1], C[c, 0, 2] = R0, R1, R2
            C[c, 1, 0], C[c, 1, 1], C[c, 1, 2] = N1 * R2 - N2 * R1, N2 * R0 - N0 * R2, N0 * R1 - N1 * R0
            C[c, 2, 0], C[c, 2, 1], C[c, 2, 2] = N0, N1, N2
        for d in range(K):
            c = chief_of[d]
            dx, dy, dz = y[t, n_chiefs + d, 0] - y[t, c, 0], y[t, n_chiefs + d, 1] - y[t, c, 1], y[t, n_chiefs + d, 2] - y[t, c, 2]
            for i in range(3):
                out[t, d, i] = C[c, i, 0] * dx + C[c, i, 1] * dy + C[c, i, 2] * dz
    return out


@njit(cache=True, error_model="numpy")
def drift_maps(chief, tau, j2):
    """B ``(K, M, 3, 6)`` = Ψ_pos(t_k + τ_i) Φ(t_k + τ_i, t_k) / a of the qns ROE (1/1 per a·ROE m:
    drifted RTN position per a·ROE): the position rows of :func:`tradespace.dynamics.rtn_matrix` at
    the chief's mean elements after τ_i s times the J2 STM :func:`tradespace.dynamics.stm` over τ_i,
    from the chief's mean elements ``chief`` ``(K, 6)`` at the maneuvers and the drift epochs
    ``tau`` ``(M,)`` s. The same sums as those two (eccentric chief, not the near-circular form)."""
    K, M = chief.shape[0], tau.shape[0]
    out = np.empty((K, M, 3, 6))
    P = np.zeros((3, 6))
    F = np.zeros((6, 6))
    for k in range(K):
        a, e, inc, w, M0 = chief[k, 0], chief[k, 1], chief[k, 2], chief[k, 4], chief[k, 5]
        _, _, M_dot = _secular(a, e, inc, j2)
        n = np.sqrt(MU_EARTH / a**3)
        p = a * (1.0 - e * e)
        kappa = 0.75 * n * J2 * (R_EARTH / p) ** 2 if j2 else 0.0
        eta = np.sqrt(1.0 - e * e)
        Ec, Fc, G = 1.0 + eta, 4.0 + 3.0 * eta, 1.0 / eta**2
        ci, si = np.cos(inc), np.sin(inc)
        Pc, Q, S, T = 3.0 * ci**2 - 1.0, 5.0 * ci**2 - 1.0, np.sin(2.0 * inc), si**2
        exi, eyi = e * np.cos(w), e * np.sin(w)
        cot = ci / si
        beta = e / (1.0 + eta)
        eta2 = eta * eta
        for m in range(M):
            t = tau[m]
            wdt = kappa * Q * t
            wf = w + wdt
            cwf, swf = np.cos(wf), np.sin(wf)
            exf, eyf = e * cwf, e * swf
            c, s = np.cos(wdt), np.sin(wdt)
            kt = kappa * t
            F[0, 0] = 1.0
            F[1, 0] = -(1.5 * n + 3.5 * kappa * Ec * Pc) * t
            F[1, 1] = 1.0
            F[1, 2] = kt * exi * Fc * G * Pc
            F[1, 3] = kt * eyi * Fc * G * Pc
            F[1, 4] = -kt * Fc * S
            F[2, 0] = 3.5 * kt * eyf * Q
            F[2, 2] = c - 4.0 * kt * exi * eyf * G * Q
            F[2, 3] = -s - 4.0 * kt * eyi * eyf * G * Q
            F[2, 4] = 5.0 * kt * eyf * S
            F[3, 0] = -3.5 * kt * exf * Q
            F[3, 2] = s + 4.0 * kt * exi * exf * G * Q
            F[3, 3] = c + 4.0 * kt * eyi * exf * G * Q
            F[3, 4] = -5.0 * kt * exf * S
            F[4, 4] = 1.0
            F[5, 0] = 3.5 * kt * S
            F[5, 2] = -4.0 * kt * exi * G * S
            F[5, 3] = -4.0 * kt * eyi * G * S
            F[5, 4] = 2.0 * kt * T
            F[5, 5] = 1.0
            E = _kepler(M0 + M_dot * t, e)
            f = E + 2.0 * np.arctan2(beta * np.sin(E), 1.0 - beta * np.cos(E))
            cf, sf = np.cos(f), np.sin(f)
            kk = 1.0 + e * cf
            th = wf + f
            g = -2.0 * cf - e * ((1.0 + eta + eta2) / (1.0 + eta) + cf**2)
            P[0, 0] = eta2 / kk
            P[0, 1] = e * sf / eta
            P[0, 2] = -cf * cwf + sf * swf / eta
            P[0, 3] = -cf * swf - sf * cwf / eta
            P[0, 5] = -e * sf * cot / eta
            P[1, 1] = kk / eta
            P[1, 2] = (1.0 + 1.0 / kk) * sf * cwf - g * swf / (eta * kk)
            P[1, 3] = (1.0 + 1.0 / kk) * sf * swf + g * cwf / (eta * kk)
            P[1, 5] = e * g * cot / (eta * kk)
            P[2, 4] = eta2 * np.sin(th) / kk
            P[2, 5] = -eta2 * np.cos(th) / kk
            for r in range(3):
                for j in range(6):
                    acc = 0.0
                    for q in range(6):
                        acc += P[r, q] * F[q, j]
                    out[k, m, r, j] = acc
    return out


@njit(cache=True, error_model="numpy")
def _rowdot(X, r, Y, c):
    """Σ_l X[r, l] Y[c, l]: entry (r, c) of X Yᵀ."""
    acc = 0.0
    for l in range(X.shape[1]):
        acc += X[r, l] * Y[c, l]
    return acc


@njit(cache=True, error_model="numpy")
def process_noise(B, phi_inv, noise, q):
    """Q^pos ``(K, M, 3, 3)`` m²: B_{k,i} A_{k,i} B_{k,i}ᵀ with A_{k,i} = q Σ_{j ≤ i, noise} Φ_j⁻¹ Φ_j⁻ᵀ,
    the process noise q I₆ (m², per a·ROE component) entered at the drift epochs flagged in
    ``noise`` ``(M,)`` and carried to epoch i; ``phi_inv`` ``(K, J, 6, 6)`` Φ(t_k + τ_j, t_k)⁻¹ at the J
    flagged epochs in order, ``B`` ``(K, M, 3, 6)``. Exactly symmetric. (A is symmetric, so every
    product here is one of rows: B A = B Aᵀ.)"""
    K, M = B.shape[0], B.shape[1]
    out = np.empty((K, M, 3, 3))
    A = np.zeros((6, 6))
    BA = np.zeros((3, 6))
    for k in range(K):
        A[:, :] = 0.0
        j = 0
        for m in range(M):
            if noise[m]:
                for r in range(6):
                    for c in range(6):
                        A[r, c] += q * _rowdot(phi_inv[k, j], r, phi_inv[k, j], c)
                j += 1
            for r in range(3):
                for c in range(6):
                    BA[r, c] = _rowdot(B[k, m], r, A, c)
            for r in range(3):
                for c in range(r, 3):
                    out[k, m, r, c] = out[k, m, c, r] = _rowdot(BA, r, B[k, m], c)
    return out


@njit(cache=True, error_model="numpy")
def chief_frames(chief, tau, j2):
    """The chief after τ_i s of secular motion from its mean elements ``chief`` ``(K, 6)`` at the
    maneuvers, at the drift epochs ``tau`` ``(K, M)`` s (:meth:`tradespace.meanj2.MeanJ2Dynamics.drift_frames`):
    ECI position r ``(K, M, 3)`` m, RTN axes ``(K, M, 3, 3)`` (rows R, T, N, as
    tradespace.roe._rtn_basis), and e, E, sin E, cos E ``(K, M)`` (its Kepler solution)."""
    K, M = tau.shape[0], tau.shape[1]
    r, C = np.empty((K, M, 3)), np.empty((K, M, 3, 3))
    e_out, E_out, s_out, c_out = np.empty((K, M)), np.empty((K, M)), np.empty((K, M)), np.empty((K, M))
    oe = np.empty(6)
    rr, vv = np.empty(3), np.empty(3)
    for k in range(K):
        raan_dot, argp_dot, M_dot = _secular(chief[k, 0], chief[k, 1], chief[k, 2], j2)
        oe[0], oe[1], oe[2] = chief[k, 0], chief[k, 1], chief[k, 2]
        for m in range(M):
            t = tau[k, m]
            oe[3], oe[4], oe[5] = chief[k, 3] + raan_dot * t, chief[k, 4] + argp_dot * t, chief[k, 5] + M_dot * t
            E = _kepler(oe[5], oe[1])
            sE, cE = np.sin(E), np.cos(E)
            _to_rv_at(oe, cE, sE, rr, vv)
            rn = np.sqrt(rr[0] ** 2 + rr[1] ** 2 + rr[2] ** 2)
            h0, h1, h2 = rr[1] * vv[2] - rr[2] * vv[1], rr[2] * vv[0] - rr[0] * vv[2], rr[0] * vv[1] - rr[1] * vv[0]
            hn = np.sqrt(h0 * h0 + h1 * h1 + h2 * h2)
            R0, R1, R2 = rr[0] / rn, rr[1] / rn, rr[2] / rn
            N0, N1, N2 = h0 / hn, h1 / hn, h2 / hn
            C[k, m, 0, 0], C[k, m, 0, 1], C[k, m, 0, 2] = R0, R1, R2
            C[k, m, 1, 0], C[k, m, 1, 1], C[k, m, 1, 2] = N1 * R2 - N2 * R1, N2 * R0 - N0 * R2, N0 * R1 - N1 * R0
            C[k, m, 2, 0], C[k, m, 2, 1], C[k, m, 2, 2] = N0, N1, N2
            r[k, m, 0], r[k, m, 1], r[k, m, 2] = rr[0], rr[1], rr[2]
            e_out[k, m], E_out[k, m], s_out[k, m], c_out[k, m] = oe[1], E, sE, cE
    return r, C, e_out, E_out, s_out, c_out


def _warm_up(group: int) -> None:
    """Every loop of ``group`` (0 or 1) run once on a tiny valid input, with the argument types of
    the real calls (the values do not matter). The two groups take about the same time to compile
    (14.5 and 15.0 s on one core of the 2-core machine, each measured alone on an empty cache), so
    that :func:`load` can compile them at once in two processes."""
    chief = np.array([[7.0e6, 0.01, 0.9, 0.1, 0.2, 0.3], [7.0e6, 0.01, 0.9, 0.1, 0.2, 0.31]])
    z6, z66 = np.zeros((2, 6)), np.zeros((2, 6, 6))
    axes = plain(np.broadcast_to(np.eye(3), (2, 3, 3)))
    ctx = (chief, 7.0e6, _QNS, True, 1.0, z6, z6, z66, z66, axes)
    k, x, u = np.zeros(1, dtype=np.int64), np.zeros((1, 6)), np.zeros((1, 3))
    one = np.ones((1, 1))
    r3, j6, j3 = np.ones((1, 1, 3)), np.zeros((1, 1, 3, 6)), np.zeros((1, 1, 3, 3))
    if group == 0:  # the exact model's loops share their inlined helpers: one group, compiled once
        burn_rows(k, x, u, *ctx)
        propagate(np.zeros(6), np.zeros((2, 3)), *ctx, 10.0, True)
        jacobian_rows(k, x, u, 1.0, 1e-3, True, *ctx, 10.0, True)
        chance_gradients(r3, j6, j3, j6, np.zeros((1, 6, 6)), j3, np.ones(1), 3.0, z6[:1], x[:, :3],
                         np.zeros((1, 3, 6)), np.zeros((1, 6, 3)), z6[0], z6[0], 1e4, 1e3, 2e-3, 3e-4, 3e-4, 3e-4,
                         1e-9, 1e-300)
        maps = drift_maps(chief[:1], np.zeros(2), True)
        process_noise(maps, plain(np.broadcast_to(np.eye(6), (1, 1, 6, 6))), np.array([False, True]), 1e-6)
    else:
        tableau = (np.zeros((16, 16)), np.zeros(12), np.zeros(13), np.zeros(13), np.zeros((4, 16)))
        fly_bodies(np.array([[7.0e6, 0.0, 0.0, 0.0, 7.5e3, 0.0]]), np.array([0.0, 10.0]), True, 1e-11, np.ones(6),
                   *tableau)  # the shapes of DOP853's (tradespace.flight)
        gravity_rhs(np.r_[7.0e6, 0.0, 0.0, 0.0, 7.5e3, 0.0], True)
        rtn_offsets(np.ones((1, 2, 6)), np.zeros(1, dtype=np.int64), 1)
        drift_positions(chief[:1], np.zeros((1, 1)), np.zeros((1, 1, 3)),
                        plain(np.broadcast_to(np.eye(3), (1, 1, 3, 3))), 0.01 * one, 0.3 * one, np.sin(0.3) * one,
                        np.cos(0.3) * one, True)
        drift_jacobian(chief[:1], x, 7.0e6, 0, np.zeros((1, 1)), np.zeros((1, 1, 3)),
                       plain(np.broadcast_to(np.eye(3), (1, 1, 3, 3))), 0.01 * one, 0.3 * one, np.sin(0.3) * one,
                       np.cos(0.3) * one, True, 1.0)
        chief_frames(chief[:1], np.zeros((1, 2)), True)
        csc_from_coo(np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int64), np.ones(1), 1)
        initial_covariance(np.zeros((1, 3, 6)), np.zeros((1, 6, 3)), z6[:1], x[:, :3], z6[0], z6[0], 1e4, 1e3, 2e-3,
                           3e-4, 3e-4, 3e-4, 1e-9)
        chance_values(r3, np.zeros((1, 1, 3, 6)), np.zeros((1, 6, 6)), j3, np.ones(1), 3.0)
        ltv_chance_values(np.ones((1, 6)), np.zeros((1, 1, 3, 6)), np.zeros((1, 6, 6)), j3, np.ones(1), 3.0)

def load(helper: bool = True) -> None:
    """Every loop here compiled or loaded, so that a trade study's workers (forked after this)
    inherit them. On a machine's first use the loops are compiled (≈ 29 s of one core on the 2-core
    machine) and written to numba's on-disk cache; every later process loads them (≈ 0.8 s).

    Choice: where the cache is cold (a miss on the cheapest loop: numba keys every loop's entry by
    this file's timestamp and size, so they go stale together) and ``helper`` is true on a machine
    with more than one core, a helper process compiles the second group of loops into the cache
    while this one compiles the first, then this one reads the second from the cache. The groups
    are balanced by measured compile time, the exact model's burn, propagation and Jacobians
    together because they share their inlined helpers. Measured by ``python
    benchmarks/bench_load.py --against`` the one-process load (2-core machine): empty cache
    15.0–18.6 s against 20.5–26.5 s (per round 0.70–0.73); warm ≈ 0.1 s more (1.47–1.50 against
    1.32–1.44 s), for :func:`drift_jacobian`, which the workers used to load each on its own. The helper runs this module from the same source
    directory (so that it writes the entries this process reads); if it fails or cannot start, this
    process compiles the rest itself. Where the cache is warm no process is started."""
    top_epochs(np.zeros((1, 4)), 3)
    cold = bool(top_epochs.stats.cache_misses)
    child = _start_helper() if cold and helper and (os.cpu_count() or 1) > 1 else None
    _warm_up(0)
    if child is not None:
        try:
            child.wait(timeout=600)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()
    _warm_up(1)


def _start_helper() -> subprocess.Popen | None:
    """A process that runs ``_warm_up(1)`` from this file's package (None where it cannot start)."""
    env = dict(os.environ)
    src = str(Path(__file__).resolve().parents[1])
    env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    try:
        return subprocess.Popen([sys.executable, "-c", "from tradespace import kernels; kernels._warm_up(1)"], env=env,
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except OSError:
        return None
