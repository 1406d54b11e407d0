"""First-order short-period J2 map between one-orbit-mean and osculating orbital elements.

The package's mean elements are one-orbit means (:func:`tradespace.flight.one_orbit_means`): the
osculating elements averaged over one period. Under J2 they differ from the osculating elements
by the short-period terms (periodic in the mean anomaly, amplitude ≈ J2 (R_E/a)² ≈ 1e-3, i.e.
≈ 10 km in a on a LEO orbit); the long-period terms (periodic in ω, period of weeks) do not
average out over one orbit and are part of the mean. So the map here is Brouwer–Lyddane's
first-order short-period part only, as written in Schaub & Junkins, *Analytical Mechanics of Space
Systems*, App. F (Eqs. F.1–F.22) with every long-period term (δe₁, the 1/(1 − 5cos²i) terms and
the constant in M + ω + Ω) left out. Choices and why:

* **No long-period terms**: consistent with one-orbit means, and free of the critical-inclination
  singularity 1/(1 − 5cos²i) those terms carry.
* **First order**: the reverse map is the forward one with −J2 evaluated at the osculating
  elements; mean → osc → mean returns the input to O(J2²) ≈ 1e-6 relative (≈ 10 m in a). Users
  that need more (the osculating start of a flight) iterate on the measured mean instead.
* **Lyddane's nonsingular recovery of e and M** (from e + δe and e δM): valid at e → 0, where δe
  alone could make e negative. i and Ω are corrected additively: δi ∝ sin i keeps i in [0, π]
  (Lyddane's sin(i/2) form fails at retrograde i → π, which the elliptic scenario samples).

Measured against one-orbit means of two-body + J2 flight (``tests/test_shortperiod.py``): a, e and i
agree to J2² (≈ 5–50 m from LEO to a 7,500 km perigee, against kilometres for mean-as-osculating);
the mean longitude keeps a first-order residual ≈ 1.5 e γ₂' a sin M at i → 0 (≈ 300 m at e = 0.08 on
8,500 km; it falls with inclination and vanishes as e → 0), which this transcription of App. F's
M + ω + Ω does not capture. Through its derivative it leaves ≈ 0.3–0.5 m of mean longitude per m/s
of an impulse (:mod:`tradespace.meanj2`), against up to 2 m per m/s (and 0.7 m of a) without the map.

Units: a in m, angles in rad; every function is vectorized over the element arrays ``(...)``.
"""

from __future__ import annotations

import numpy as np

from tradespace.constants import J2, R_EARTH
from tradespace.orbits import (
    OrbitalElements,
    eccentric_to_mean,
    mean_to_true,
    true_to_eccentric,
    wrap_to_2pi,
    wrap_to_pi,
)

__all__ = [
    "QUADRATURE",
    "mean_to_osculating",
    "osculating_to_mean",
    "periodic_terms",
    "sense",
    "nonsingular",
    "from_nonsingular",
]


def _map(oe: OrbitalElements, sign: float, f=None) -> OrbitalElements:
    """Schaub App. F with γ₂ = sign·(J2/2)(R_E/a)², short-period terms only (module docstring);
    ``f``: the true anomaly of ``oe`` (rad) where the caller knows it."""
    a, e, i, raan, w, M = (
        np.asarray(v, dtype=float) for v in (oe.a, oe.e, oe.i, oe.raan, oe.argp, oe.M)
    )
    g2 = sign * 0.5 * J2 * (R_EARTH / a) ** 2
    eta2 = 1.0 - e**2
    eta = np.sqrt(eta2)
    g2p = g2 / eta2**2
    f = mean_to_true(M, e) if f is None else np.asarray(f, dtype=float)
    cf, sf = np.cos(f), np.sin(f)
    a_r = (1.0 + e * cf) / eta2  # a/r
    c2 = np.cos(i) ** 2
    s2 = 1.0 - c2
    P = 3.0 * c2 - 1.0
    c1, c2f, c3 = np.cos(2 * w + f), np.cos(2 * w + 2 * f), np.cos(2 * w + 3 * f)
    s1, s2f, s3 = np.sin(2 * w + f), np.sin(2 * w + 2 * f), np.sin(2 * w + 3 * f)
    center = wrap_to_pi(f - M) + e * sf  # equation of the centre + e sin f (M may be unwrapped)

    a_osc = a + a * g2 * (P * (a_r**3 - 1.0 / eta**3) + 3.0 * s2 * a_r**3 * c2f)
    poly = 3.0 * cf + 3.0 * e * cf**2 + e**2 * cf**3
    de = (
        0.5
        * eta2
        * (
            g2 / eta2**3 * (P * (e * eta + e / (1.0 + eta) + poly) + 3.0 * s2 * (e + poly) * c2f)
            - g2p * s2 * (3.0 * c1 + c3)
        )
    )
    di = 0.5 * g2p * np.cos(i) * np.sqrt(s2) * (3.0 * c2f + 3.0 * e * c1 + e * c3)
    d_raan = -0.5 * g2p * np.cos(i) * (6.0 * center - 3.0 * s2f - 3.0 * e * s1 - e * s3)
    psi = (
        M
        + w
        + raan
        + 0.25
        * g2p
        * (
            -6.0 * (1.0 - 5.0 * c2) * center
            + (3.0 - 5.0 * c2) * (3.0 * s2f + 3.0 * e * s1 + e * s3)
        )
        + d_raan
    )  # M + ω + Ω, osculating
    aer2 = (a_r * eta) ** 2
    e_dM = (
        -0.25
        * g2p
        * eta**3
        * (
            2.0 * P * (aer2 + a_r + 1.0) * sf
            + 3.0 * s2 * ((-aer2 - a_r + 1.0) * s1 + (aer2 + a_r + 1.0 / 3.0) * s3)
        )
    )

    d1 = (e + de) * np.sin(M) + e_dM * np.cos(M)
    d2 = (e + de) * np.cos(M) - e_dM * np.sin(M)
    M_osc = np.arctan2(d1, d2)
    e_osc = np.hypot(d1, d2)
    # i and Ω additively (not Lyddane's sin(i/2) recovery, which breaks down at i → π): δi ∝ sin i,
    # so i + δi stays inside [0, π] at both ends; δΩ is finite there
    raan_osc = raan + d_raan
    i_osc = np.clip(i + di, 0.0, np.pi)
    return OrbitalElements._derived(
        a_osc,
        e_osc,
        i_osc,
        wrap_to_2pi(raan_osc),
        wrap_to_2pi(psi - M_osc - raan_osc),
        wrap_to_2pi(M_osc),
    )


QUADRATURE = 12  # true-anomaly samples of the orbit average (e ≤ 0.35: exact to 1e-9 of the SP terms; 0.7: 1e-4)


def _periodic(oe: OrbitalElements, sign: float, quadrature: int, orientation=None) -> np.ndarray:
    """The map's change in nonsingular elements ``(..., 6)``, less its average over the mean anomaly
    (``quadrature`` samples; 0: not removed), so that it is purely periodic (zero mean).

    Why the average is removed: Brouwer's split of the first-order terms into short and long period
    leaves part of the 2ω-dependent terms with a non-zero orbit average (≈ J2·e·a: 130 m of e·a at
    e = 0.3), which a one-orbit mean keeps. The average is ∫ · (dM/df) df / 2π on a uniform
    true-anomaly grid, dM/df ∝ (1 + e cos f)⁻²: the terms are trigonometric in f, so this converges
    far faster than a uniform grid in M. Point and grid go through one call of the map."""
    fields = [
        np.asarray(v, dtype=float)[..., None] for v in (oe.a, oe.e, oe.i, oe.raan, oe.argp, oe.M)
    ]
    shape = np.broadcast_shapes(*(v.shape for v in fields))  # (..., 1)
    grid = shape[:-1] + (quadrature,)
    e = fields[1]
    f_grid = 2.0 * np.pi * np.arange(quadrature) / quadrature
    f = np.concatenate(
        [np.broadcast_to(mean_to_true(fields[5], e), shape), np.broadcast_to(f_grid, grid)], axis=-1
    )
    M = np.concatenate(
        [
            np.broadcast_to(fields[5], shape),
            np.broadcast_to(eccentric_to_mean(true_to_eccentric(f_grid, e), e), grid),
        ],
        axis=-1,
    )
    pts = OrbitalElements._derived(*fields[:5], M)
    I = sense(oe) if orientation is None else np.asarray(orientation, dtype=float)
    I = np.asarray(I)[..., None]
    d = nonsingular(_map(pts, sign, f), I) - nonsingular(pts, I)
    d[..., 5] = wrap_to_pi(d[..., 5])
    if not quadrature:
        return d[..., 0, :]
    w = 1.0 / (1.0 + e * np.cos(f_grid)) ** 2
    w = w / w.sum(axis=-1, keepdims=True)
    return d[..., 0, :] - np.einsum("...q,...qj->...j", w, d[..., 1:, :])


def mean_to_osculating(oe: OrbitalElements, quadrature: int = QUADRATURE) -> OrbitalElements:
    """Osculating elements ``(...)`` of one-orbit-mean elements ``(...)`` (first order in J2)."""
    I = sense(oe)
    return from_nonsingular(nonsingular(oe, I) + _periodic(oe, +1.0, quadrature, I), I)


def osculating_to_mean(oe: OrbitalElements, quadrature: int = QUADRATURE) -> OrbitalElements:
    """One-orbit-mean elements ``(...)`` of osculating elements ``(...)`` (first order in J2)."""
    I = sense(oe)
    return from_nonsingular(nonsingular(oe, I) + _periodic(oe, -1.0, quadrature, I), I)


_FD_STEP = np.array(
    [1.0, 1e-7, 1e-7, 1e-7, 1e-7, 1e-7]
)  # m, –, –, rad, rad, rad: steps of periodic_terms' D


def periodic_terms(
    oe: OrbitalElements, sign: float = +1.0, orientation=None, quadrature: int = QUADRATURE
) -> tuple[np.ndarray, np.ndarray]:
    """The map's periodic change d ``(..., 6)`` (:func:`nonsingular` elements of ``orientation``,
    default :func:`sense` of ``oe``; sign +1: mean → osculating, −1: osculating → mean) at ``oe``
    ``(...)`` and its derivative D = ∂d/∂z ``(..., 6, 6)`` by central differences (steps 1 m and
    1e-7; d is ≈ 1e-3 of the elements, so rounding stays < 1e-9 of D), in one call of the map:
    the first-order expansion d(z + δz) ≈ d + D δz that :class:`tradespace.meanj2.MeanJ2Dynamics`
    uses about the chief."""
    I = sense(oe) if orientation is None else np.asarray(orientation, dtype=float)
    z = nonsingular(oe, I)
    pts = z[..., None, :] + np.concatenate(
        [np.zeros((1, 6)), np.diag(_FD_STEP), -np.diag(_FD_STEP)]
    )
    I13 = np.asarray(I)[..., None]
    d = _periodic(from_nonsingular(pts, I13), sign, quadrature, I13)
    D = (d[..., 1:7, :] - d[..., 7:, :]) / (2.0 * _FD_STEP[:, None])
    return d[..., 0, :], np.swapaxes(D, -1, -2)


def sense(oe: OrbitalElements) -> np.ndarray:
    """+1 for prograde (i ≤ π/2), −1 for retrograde elements ``(...)``: the orientation of
    :func:`nonsingular` that is regular for them."""
    return np.where(np.asarray(oe.i, dtype=float) <= 0.5 * np.pi, 1.0, -1.0)


def nonsingular(oe: OrbitalElements, orientation=None) -> np.ndarray:
    """Equinoctial elements (a, e cos ζ, e sin ζ, t cos Ω, t sin Ω, ζ + M) ``(..., 6)`` (m, –, –, –, –,
    rad), ζ = ω + I Ω, t = tan(i/2)^I, I = ``orientation`` (+1 prograde, −1 retrograde; default
    :func:`sense` of ``oe``): regular at e → 0 and at i → 0 (I = +1) or i → π (I = −1), so nearby
    element sets differ by small vectors that can be added (only the last entry is an angle). Sets
    to be compared must share one orientation (a chief's)."""
    a, e, i, raan, w, M = (
        np.asarray(v, dtype=float) for v in (oe.a, oe.e, oe.i, oe.raan, oe.argp, oe.M)
    )
    I = sense(oe) if orientation is None else np.asarray(orientation, dtype=float)
    zeta = w + I * raan
    t = np.tan(0.5 * np.where(I > 0, i, np.pi - i))
    return np.stack(
        np.broadcast_arrays(
            a, e * np.cos(zeta), e * np.sin(zeta), t * np.cos(raan), t * np.sin(raan), zeta + M
        ),
        axis=-1,
    )


def from_nonsingular(z: np.ndarray, orientation) -> OrbitalElements:
    """Inverse of :func:`nonsingular` ``(..., 6)`` → elements ``(...)`` (its orientation, ±1, must be
    given), angles wrapped to [0, 2π)."""
    z = np.asarray(z, dtype=float)
    I = np.asarray(orientation, dtype=float)
    raan = np.arctan2(z[..., 4], z[..., 3])
    half = np.arctan(np.hypot(z[..., 3], z[..., 4]))
    zeta = np.arctan2(z[..., 2], z[..., 1])
    return OrbitalElements._derived(
        z[..., 0],
        np.hypot(z[..., 1], z[..., 2]),
        np.where(I > 0, 2.0 * half, np.pi - 2.0 * half),
        wrap_to_2pi(raan),
        wrap_to_2pi(zeta - I * raan),
        wrap_to_2pi(z[..., 5] - zeta),
    )
