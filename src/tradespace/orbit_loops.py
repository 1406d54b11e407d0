"""The element maps of :mod:`tradespace.orbits`, :mod:`tradespace.roe` and
:mod:`tradespace.shortperiod`, compiled for one element set: the building blocks of the exact
model's loops (:mod:`tradespace.meanj2_loops`) and the safety model's (:mod:`tradespace.optimize.safety_loops`).

Kepler's equation by Newton's method to rounding, the elements ↔ ECI maps, the ROE ↔ deputy
elements maps (qns and eROE), the nonsingular elements and the secular J2 rates. Elements are
[a, e, i, Ω, ω, M] (m, rad), ECI states r (m) and v (m/s), ROE dimensionless; outputs are written
into the arrays given (no allocation per call).

Why compiled (numba, ``cache=True``, :mod:`tradespace.jit`): the loops that call these run them
once per row or drift epoch, where the numpy forms' array dispatch would cost more than the
arithmetic. The numpy forms stay the package's own for arrays (the flight, the mean extraction,
the LTV model); each map here names its numpy form, and ``tests/test_orbit_loops.py`` holds them
equal (to rounding) with the same ``ValueError`` on the invalid cases.
"""

from __future__ import annotations

import numpy as np

from tradespace.constants import J2, MU_EARTH, R_EARTH
from tradespace.jit import compiled

__all__ = [
    "QNS",
    "EROE",
    "KEPLER_TOL",
    "TWO_PI",
    "wrap_2pi",
    "wrap_pi",
    "kepler",
    "secular",
    "to_rv",
    "to_rv_at",
    "from_rv",
    "nonsingular",
    "from_nonsingular",
    "roe_to_elements",
    "roe_from_elements",
]

TWO_PI = 2.0 * np.pi
QNS, EROE = 0, 1  # the ROE kind as the loops take it
KEPLER_TOL = 1e-15  # the stopping test of tradespace.orbits.mean_to_eccentric


@compiled
def wrap_2pi(x):
    """[0, 2π) (tradespace.orbits.wrap_to_2pi)."""
    y = x % TWO_PI
    return y if y >= 0.0 else y + TWO_PI


@compiled
def wrap_pi(x):
    """(−π, π], as tradespace.orbits.wrap_to_pi."""
    y = (x + np.pi) % TWO_PI - np.pi
    return np.pi if y == -np.pi else y


@compiled
def kepler(M, e):
    """E from M = E − e sin E (M wrapped to [0, 2π)); the series start and stopping test of
    tradespace.orbits.mean_to_eccentric."""
    M = wrap_2pi(M)
    E = M + e * np.sin(M) * (1.0 + e * np.cos(M)) if e < 0.8 else np.pi
    gain = e / (2.0 * (1.0 - e))
    for _ in range(50):
        dE = (E - e * np.sin(E) - M) / (1.0 - e * np.cos(E))
        E -= dE
        if abs(dE) < 1e-3 and gain * dE * dE < KEPLER_TOL:
            break
    return E


@compiled
def secular(a, e, i, j2):
    """(Ω̇, ω̇, Ṁ) rad/s of mean elements (tradespace.orbits.secular_rates)."""
    n = np.sqrt(MU_EARTH / a**3)
    if not j2:
        return 0.0, 0.0, n
    p = a * (1.0 - e * e)
    kappa = 0.75 * n * J2 * (R_EARTH / p) ** 2
    ci = np.cos(i)
    return (
        -2.0 * kappa * ci,
        kappa * (5.0 * ci * ci - 1.0),
        n + kappa * np.sqrt(1.0 - e * e) * (3.0 * ci * ci - 1.0),
    )


@compiled
def to_rv(oe, r, v):
    """ECI r (m), v (m/s) of elements oe [a, e, i, Ω, ω, M] into r, v (tradespace.orbits.elements_to_rv)."""
    E = kepler(oe[5], oe[1])
    to_rv_at(oe, np.cos(E), np.sin(E), r, v)


@compiled
def to_rv_at(oe, cE, sE, r, v):
    """:func:`to_rv` with the eccentric anomaly's cosine and sine given."""
    a, e, i, raan, argp = oe[0], oe[1], oe[2], oe[3], oe[4]
    eta = np.sqrt(1.0 - e * e)
    cO, sO, cw, sw, ci, si = (
        np.cos(raan),
        np.sin(raan),
        np.cos(argp),
        np.sin(argp),
        np.cos(i),
        np.sin(i),
    )
    P0, P1, P2 = cO * cw - sO * sw * ci, sO * cw + cO * sw * ci, sw * si
    Q0, Q1, Q2 = -cO * sw - sO * cw * ci, -sO * sw + cO * cw * ci, cw * si
    xp, yp = a * (cE - e), a * eta * sE
    r[0], r[1], r[2] = xp * P0 + yp * Q0, xp * P1 + yp * Q1, xp * P2 + yp * Q2
    speed = np.sqrt(MU_EARTH * a) / (a * (1.0 - e * cE))
    vp, vq = -speed * sE, speed * eta * cE
    v[0], v[1], v[2] = vp * P0 + vq * Q0, vp * P1 + vq * Q1, vp * P2 + vq * Q2


@compiled
def from_rv(r, v, out):
    """Osculating elements of (r, v) into out: the per-row form of
    :func:`tradespace.orbits.rv_to_elements`, its formula and conventions, ValueError included. Both
    are kept, not one made of the other: the numpy form serves arrays (the flight's mean
    extraction), this one the compiled burns, and each keeps its own outputs to the bit;
    ``tests/test_orbit_loops.py`` holds them equal to rounding."""
    rx, ry, rz, vx, vy, vz = r[0], r[1], r[2], v[0], v[1], v[2]
    rn = np.sqrt(rx * rx + ry * ry + rz * rz)
    hx, hy, hz = ry * vz - rz * vy, rz * vx - rx * vz, rx * vy - ry * vx
    node_n = np.hypot(hx, hy)
    hn = np.sqrt(node_n * node_n + hz * hz)
    energy = 0.5 * (vx * vx + vy * vy + vz * vz) - MU_EARTH / rn
    if energy >= 0.0 or hn <= 0.0:
        raise ValueError(
            "state is not a bound, non-degenerate orbit (energy >= 0 or zero angular momentum)"
        )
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
    f = wrap_2pi(theta - argp)
    beta = e / (
        1.0 + np.sqrt(1.0 - e * e)
    )  # true → eccentric → mean, as tradespace.orbits.true_to_mean
    E = wrap_2pi(f - 2.0 * np.arctan2(beta * np.sin(f), 1.0 + beta * np.cos(f)))
    out[0], out[1], out[2] = a, e, i
    out[3], out[4], out[5] = wrap_2pi(raan), wrap_2pi(argp), wrap_2pi(E - e * np.sin(E))


@compiled
def nonsingular(oe, I, z):
    """Nonsingular elements of oe with orientation I = ±1 into z (tradespace.shortperiod.nonsingular)."""
    zeta = oe[4] + I * oe[3]
    t = np.tan(0.5 * (oe[2] if I > 0 else np.pi - oe[2]))
    z[0], z[1], z[2] = oe[0], oe[1] * np.cos(zeta), oe[1] * np.sin(zeta)
    z[3], z[4], z[5] = t * np.cos(oe[3]), t * np.sin(oe[3]), zeta + oe[5]


@compiled
def from_nonsingular(z, I, oe):
    """Inverse of nonsingular into oe, angles in [0, 2π) (tradespace.shortperiod.from_nonsingular)."""
    raan = np.arctan2(z[4], z[3])
    half = np.arctan(np.hypot(z[3], z[4]))
    zeta = np.arctan2(z[2], z[1])
    oe[0], oe[1] = z[0], np.hypot(z[1], z[2])
    oe[2] = 2.0 * half if I > 0 else np.pi - 2.0 * half
    oe[3], oe[4], oe[5] = wrap_2pi(raan), wrap_2pi(zeta - I * raan), wrap_2pi(z[5] - zeta)


@compiled
def roe_to_elements(c, x, kind, oe):
    """Deputy elements from chief c and dimensionless ROE x into oe (tradespace.roe.to_elements),
    validated as tradespace.orbits.OrbitalElements would (ValueError outside 0 ≤ e < 1, 0 ≤ i ≤ π, a > 0)."""
    a, e, i, O, w, M = c[0], c[1], c[2], c[3], c[4], c[5]
    si, ci = np.sin(i), np.cos(i)
    if abs(si) < 1e-300:
        raise ValueError("ROE inverse is singular for an exactly equatorial chief (sin i = 0)")
    if kind == QNS:
        a_d, i_d, dO = a * (1.0 + x[0]), i + x[4], x[5] / si
        exd, eyd = e * np.cos(w) + x[2], e * np.sin(w) + x[3]
        e_d = np.hypot(exd, eyd)
        w_d = np.arctan2(eyd, exd) if e_d > 0.0 else 0.0
        M_d = M + w + x[1] - dO * ci - w_d
    else:
        if e <= 0.0:
            raise ValueError(
                "eROE inverse is singular for a circular chief (e = 0); use kind='qns'"
            )
        eta2 = 1.0 - e * e
        eta = np.sqrt(eta2)
        a_d, i_d, dO = a * (1.0 + x[0] / eta2), i + x[4] / eta2, x[5] / (eta2 * si)
        cw, sw = np.cos(w), np.sin(w)
        dM = eta * (sw * x[2] - cw * x[3]) / e
        e_d = e + cw * x[2] + sw * x[3]
        w_d = w + (x[1] - dM / eta) / eta2 - dO * ci
        M_d = M + dM
    if not (
        np.isfinite(a_d)
        and np.isfinite(e_d)
        and np.isfinite(i_d)
        and np.isfinite(w_d)
        and np.isfinite(M_d)
    ):
        raise ValueError("servicer elements are not finite")
    if a_d <= 0.0 or e_d < 0.0 or e_d >= 1.0 or i_d < 0.0 or i_d > np.pi:
        raise ValueError("servicer elements outside 0 <= e < 1, 0 <= i <= pi, a > 0")
    oe[0], oe[1], oe[2] = a_d, e_d, i_d
    oe[3], oe[4], oe[5] = wrap_2pi(O + dO), wrap_2pi(w_d), wrap_2pi(M_d)


@compiled
def roe_from_elements(c, d, kind, x):
    """Dimensionless ROE of deputy d about chief c into x (tradespace.roe.from_elements)."""
    a, e, i, w = c[0], c[1], c[2], c[4]
    dM, dw, dO = wrap_pi(d[5] - c[5]), wrap_pi(d[4] - c[4]), wrap_pi(d[3] - c[3])
    ci, si = np.cos(i), np.sin(i)
    if kind == QNS:
        x[0] = (d[0] - a) / a
        x[1] = wrap_pi(dM + dw + dO * ci)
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
