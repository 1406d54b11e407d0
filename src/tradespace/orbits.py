"""Orbital mechanics: Keplerian elements, anomalies, inertial states, and mean J2 secular motion.

Units are SI throughout: metres, seconds, radians. Every function is vectorized: element fields
may be scalars or arrays of one common (broadcast) shape, written ``(...)`` below.

The elements held by :class:`OrbitalElements` are *mean* elements wherever they feed the J2 STMs
(the STMs propagate mean relative elements, see ``tradespace.dynamics``). Converting them to an
inertial state with :func:`elements_to_rv` treats them as osculating; that is the first-order
approximation every linear relative-motion model makes.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from tradespace.constants import J2, MU_EARTH, R_EARTH
from tradespace.errors import InputError

TWO_PI = 2.0 * np.pi

_FIELDS = ("a", "e", "i", "raan", "argp", "M")


def wrap_to_2pi(angle):
    """Angle(s) wrapped to [0, 2π) rad."""
    return np.mod(angle, TWO_PI)


def wrap_to_pi(angle):
    """Angle(s) wrapped to (−π, π] rad."""
    out = np.mod(np.asarray(angle, dtype=float) + np.pi, TWO_PI) - np.pi
    return np.where(out == -np.pi, np.pi, out)


def _show(raw) -> str:
    """A user's value as they would write it (no numpy reprs in error messages)."""
    try:
        arr = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        return repr(raw)
    return f"{float(arr):g}" if arr.ndim == 0 else f"an array of shape {arr.shape} with such values"


@dataclass(frozen=True)
class OrbitalElements:
    """Keplerian (mean) orbital elements; scalars or arrays of one broadcast shape ``(...)``.

    a: semi-major axis, m (> 0). e: eccentricity (0 ≤ e < 1). i: inclination, rad (0 ≤ i ≤ π).
    raan: right ascension of the ascending node Ω, rad. argp: argument of periapsis ω, rad.
    M: mean anomaly, rad. The three angles are stored wrapped to [0, 2π).

    Construction validates every field and raises ``ValueError`` naming the offending field.
    """

    a: np.ndarray | float
    e: np.ndarray | float
    i: np.ndarray | float
    raan: np.ndarray | float
    argp: np.ndarray | float
    M: np.ndarray | float

    def __post_init__(self) -> None:
        values = {}
        for name in _FIELDS:
            raw = getattr(self, name)
            try:
                val = np.asarray(raw, dtype=float)
            except (TypeError, ValueError):
                raise InputError(f"orbital element {name!r} must be a number, got {raw!r}") from None
            if not np.all(np.isfinite(val)):
                raise InputError(f"orbital element {name!r} must be finite, got {_show(raw)}")
            values[name] = val
        a, e, i = values["a"], values["e"], values["i"]
        if np.any(a <= 0.0):
            raise InputError(f"orbital element 'a' (semi-major axis, m) must be > 0, got {_show(self.a)}")
        if np.any(e < 0.0) or np.any(e >= 1.0):
            raise InputError(f"orbital element 'e' (eccentricity) must satisfy 0 <= e < 1, got {_show(self.e)}")
        if np.any(i < 0.0) or np.any(i > np.pi):
            raise InputError(f"orbital element 'i' (inclination, rad) must satisfy 0 <= i <= pi, got {_show(self.i)}")
        try:
            shape = np.broadcast_shapes(*(v.shape for v in values.values()))
        except ValueError:
            raise InputError("orbital element arrays must have broadcastable shapes") from None
        for name in ("raan", "argp", "M"):
            values[name] = wrap_to_2pi(values[name])
        for name in _FIELDS:
            v = np.broadcast_to(values[name], shape).copy() if shape else float(values[name])
            object.__setattr__(self, name, v)

    # ----- construction and views -------------------------------------------------------------
    @classmethod
    def _derived(cls, a, e, i, raan, argp, M) -> "OrbitalElements":
        """Elements derived from valid ones (a secular propagation, a slice, an inertial state): the
        fields broadcast to one shape, no checks and no re-wrapping of the angles. For the hot
        loops of the exact model, where validating every intermediate set cost a fifth of SCvx*."""
        values = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (a, e, i, raan, argp, M)))
        obj = object.__new__(cls)
        for name, v in zip(_FIELDS, values):
            object.__setattr__(obj, name, v if v.ndim else float(v))
        return obj

    @classmethod
    def from_array(cls, arr) -> "OrbitalElements":
        """Elements from an array ``(..., 6)`` ordered [a (m), e, i, Ω, ω, M (rad)]."""
        arr = np.asarray(arr, dtype=float)
        if arr.shape[-1:] != (6,):
            raise ValueError(f"expected an array of shape (..., 6), got {arr.shape}")
        return cls(*np.moveaxis(arr, -1, 0))

    @classmethod
    def from_degrees(cls, a_km: float, e: float, i_deg: float, raan_deg: float, argp_deg: float,
                     M_deg: float) -> "OrbitalElements":
        """Elements from the customary input units: a in km, angles in degrees."""
        return cls(a_km * 1e3, e, np.radians(i_deg), np.radians(raan_deg), np.radians(argp_deg),
                   np.radians(M_deg))

    def as_array(self) -> np.ndarray:
        """Array ``(..., 6)`` ordered [a (m), e, i, Ω, ω, M (rad)]."""
        return np.stack([np.asarray(getattr(self, n), dtype=float) for n in _FIELDS], axis=-1)

    @property
    def shape(self) -> tuple[int, ...]:
        return np.shape(self.a)

    def __getitem__(self, index) -> "OrbitalElements":
        """Index the batch dimensions, e.g. ``lin.chief[k]`` for the chief at step k."""
        if not self.shape:
            raise TypeError("scalar OrbitalElements cannot be indexed")
        index = index if isinstance(index, tuple) else (index,)
        return OrbitalElements._derived(*(np.asarray(getattr(self, n))[index] for n in _FIELDS))

    def __len__(self) -> int:
        if not self.shape:
            raise TypeError("scalar OrbitalElements has no len()")
        return self.shape[0]

    def replace(self, **changes) -> "OrbitalElements":
        """A copy with some fields replaced (validated again)."""
        kw = {f.name: getattr(self, f.name) for f in fields(self)}
        kw.update(changes)
        return OrbitalElements(**kw)

    # ----- derived quantities -----------------------------------------------------------------
    @property
    def mean_motion(self):
        """Keplerian mean motion n = sqrt(μ/a³), rad/s."""
        return np.sqrt(MU_EARTH / np.asarray(self.a) ** 3)

    @property
    def eta(self):
        """η = sqrt(1 − e²)."""
        return np.sqrt(1.0 - np.asarray(self.e) ** 2)

    @property
    def period(self):
        """Keplerian period 2π/n, s."""
        return TWO_PI / self.mean_motion

    @property
    def true_anomaly(self):
        """True anomaly f, rad, in [0, 2π)."""
        return mean_to_true(self.M, self.e)


# ----- anomalies ------------------------------------------------------------------------------

def mean_to_eccentric(M, e, tol: float = 1e-12, max_iter: int = 50):
    """Solve Kepler's equation M = E − e sin E for E (rad); vectorized Newton iteration.

    Stops once every step is below ``tol``: Newton converges quadratically, so the step after which
    it stops leaves an error ≈ tol², i.e. rounding. (A tolerance at rounding level itself, 1e-15,
    is never met on large arrays, whose steps oscillate at a few ulp: it ran all 50 iterations.)"""
    M = wrap_to_2pi(np.asarray(M, dtype=float))
    e = np.asarray(e, dtype=float)
    sM = np.sin(M)  # start: the series E ≈ M + e sin M + e² sin M cos M (Newton then needs ~3 steps for e ≤ 0.35)
    E = np.where(e < 0.8, M + e * sM * (1.0 + e * np.cos(M)), np.pi * np.ones_like(M))
    for _ in range(max_iter):
        f = E - e * np.sin(E) - M
        dE = f / (1.0 - e * np.cos(E))
        E = E - dE
        if np.all(np.abs(dE) < tol):
            break
    return E


def eccentric_to_true(E, e):
    """True anomaly f (rad, [0, 2π)) from eccentric anomaly E."""
    e = np.asarray(e, dtype=float)
    beta = e / (1.0 + np.sqrt(1.0 - e**2))
    return wrap_to_2pi(E + 2.0 * np.arctan2(beta * np.sin(E), 1.0 - beta * np.cos(E)))


def true_to_eccentric(f, e):
    """Eccentric anomaly E (rad, [0, 2π)) from true anomaly f."""
    e = np.asarray(e, dtype=float)
    beta = e / (1.0 + np.sqrt(1.0 - e**2))
    return wrap_to_2pi(f - 2.0 * np.arctan2(beta * np.sin(f), 1.0 + beta * np.cos(f)))


def eccentric_to_mean(E, e):
    """Mean anomaly M (rad, [0, 2π)) from eccentric anomaly E."""
    return wrap_to_2pi(E - e * np.sin(E))


def mean_to_true(M, e):
    """True anomaly f (rad, [0, 2π)) from mean anomaly M."""
    return eccentric_to_true(mean_to_eccentric(M, e), e)


def true_to_mean(f, e):
    """Mean anomaly M (rad, [0, 2π)) from true anomaly f."""
    return eccentric_to_mean(true_to_eccentric(f, e), e)


# ----- inertial state -------------------------------------------------------------------------

def _perifocal_to_eci(raan, argp, i):
    """Rotation matrices ``(..., 3, 3)`` from the perifocal (P, Q, W) frame to ECI."""
    cO, sO = np.cos(raan), np.sin(raan)
    cw, sw = np.cos(argp), np.sin(argp)
    ci, si = np.cos(i), np.sin(i)
    R = np.empty(np.broadcast(cO, cw, ci).shape + (3, 3))
    R[..., 0, 0] = cO * cw - sO * sw * ci
    R[..., 0, 1] = -cO * sw - sO * cw * ci
    R[..., 0, 2] = sO * si
    R[..., 1, 0] = sO * cw + cO * sw * ci
    R[..., 1, 1] = -sO * sw + cO * cw * ci
    R[..., 1, 2] = -cO * si
    R[..., 2, 0] = sw * si
    R[..., 2, 1] = cw * si
    R[..., 2, 2] = ci
    return R


def elements_to_rv(oe: OrbitalElements) -> tuple[np.ndarray, np.ndarray]:
    """ECI position (m) and velocity (m/s), each ``(..., 3)``, of (osculating) elements."""
    a, e = np.asarray(oe.a), np.asarray(oe.e)
    f = mean_to_true(oe.M, e)
    p = a * (1.0 - e**2)
    r = p / (1.0 + e * np.cos(f))
    sqrt_mu_p = np.sqrt(MU_EARTH / p)
    r_pf = np.stack([r * np.cos(f), r * np.sin(f), np.zeros_like(r)], axis=-1)
    v_pf = np.stack([-sqrt_mu_p * np.sin(f), sqrt_mu_p * (e + np.cos(f)), np.zeros_like(r)], axis=-1)
    R = _perifocal_to_eci(oe.raan, oe.argp, oe.i)
    return np.einsum("...ij,...j->...i", R, r_pf), np.einsum("...ij,...j->...i", R, v_pf)


def elements_to_r(oe: OrbitalElements) -> np.ndarray:
    """ECI position (m) ``(..., 3)`` of (osculating) elements: :func:`elements_to_rv` without the
    velocity and the rotation matrix (r along the argument of latitude u = ω + f), for the dense
    drift grids where it is the hot loop."""
    a, e = np.asarray(oe.a), np.asarray(oe.e)
    f = mean_to_true(oe.M, e)
    r = a * (1.0 - e**2) / (1.0 + e * np.cos(f))
    u = np.asarray(oe.argp) + f
    cu, su = np.cos(u), np.sin(u)
    cO, sO, ci = np.cos(oe.raan), np.sin(oe.raan), np.cos(oe.i)
    return np.stack([r * (cu * cO - su * ci * sO), r * (cu * sO + su * ci * cO), r * su * np.sin(oe.i)], axis=-1)


def rv_to_elements(r, v) -> OrbitalElements:
    """Osculating Keplerian elements of ECI position r (m) and velocity v (m/s), each ``(..., 3)``.

    Singular cases follow the usual conventions: an equatorial orbit has Ω = 0 and a circular
    orbit has ω = 0 (the angle then sits in M). Hyperbolic or degenerate states raise ValueError.
    """
    r = np.asarray(r, dtype=float)
    v = np.asarray(v, dtype=float)
    rn = np.linalg.norm(r, axis=-1)
    h = np.cross(r, v)
    hn = np.linalg.norm(h, axis=-1)
    energy = 0.5 * np.sum(v * v, axis=-1) - MU_EARTH / rn
    if np.any(energy >= 0.0) or np.any(hn <= 0.0):
        raise ValueError("state is not a bound, non-degenerate orbit (energy >= 0 or zero angular momentum)")
    a = -MU_EARTH / (2.0 * energy)
    e_vec = np.cross(v, h) / MU_EARTH - r / rn[..., None]
    e = np.linalg.norm(e_vec, axis=-1)
    i = np.arccos(np.clip(h[..., 2] / hn, -1.0, 1.0))
    node = np.stack([-h[..., 1], h[..., 0], np.zeros_like(hn)], axis=-1)  # z × h
    node_n = np.linalg.norm(node, axis=-1)
    equatorial = node_n < 1e-12 * hn
    raan = np.where(equatorial, 0.0, np.arctan2(node[..., 1], node[..., 0]))
    # In-plane basis: P along the node line, Q = W × P.
    w_hat = h / hn[..., None]
    p_hat = np.stack([np.cos(raan), np.sin(raan), np.zeros_like(raan)], axis=-1)
    q_hat = np.cross(w_hat, p_hat)
    argp = np.arctan2(np.sum(e_vec * q_hat, -1), np.sum(e_vec * p_hat, -1))
    circular = e < 1e-14
    argp = np.where(circular, 0.0, argp)
    # True argument of latitude θ = ω + f, then f, then M.
    theta = np.arctan2(np.sum(r * q_hat, -1), np.sum(r * p_hat, -1))
    f = theta - argp
    M = true_to_mean(wrap_to_2pi(f), e)
    return OrbitalElements._derived(a, e, i, wrap_to_2pi(raan), wrap_to_2pi(argp), M)


# ----- mean J2 secular motion -----------------------------------------------------------------

def j2_kappa(oe: OrbitalElements):
    """κ = (3/4) n J2 (R_E/p)², rad/s: the common factor of the secular J2 rates."""
    a, e = np.asarray(oe.a), np.asarray(oe.e)
    p = a * (1.0 - e**2)
    return 0.75 * np.sqrt(MU_EARTH / a**3) * J2 * (R_EARTH / p) ** 2


def secular_rates(oe: OrbitalElements, j2: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean secular rates (dΩ/dt, dω/dt, dM/dt), rad/s; a, e, i have no secular J2 rate."""
    n = oe.mean_motion
    if not j2:
        z = np.zeros_like(n)
        return z, z, n
    kappa = j2_kappa(oe)
    ci = np.cos(oe.i)
    raan_dot = -2.0 * kappa * ci
    argp_dot = kappa * (5.0 * ci**2 - 1.0)
    M_dot = n + kappa * oe.eta * (3.0 * ci**2 - 1.0)
    return raan_dot, argp_dot, M_dot


def propagate_mean(oe: OrbitalElements, dt, j2: bool = True) -> OrbitalElements:
    """Mean elements after dt seconds (scalar or array broadcast against the elements).

    Exact secular propagation: a, e, i constant; Ω, ω, M advance linearly at their rates.
    """
    raan_dot, argp_dot, M_dot = secular_rates(oe, j2)
    dt = np.asarray(dt, dtype=float)
    return OrbitalElements._derived(oe.a, oe.e, oe.i, oe.raan + raan_dot * dt, oe.argp + argp_dot * dt,
                                    oe.M + M_dot * dt)
