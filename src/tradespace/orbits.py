"""Orbital mechanics: Keplerian elements, anomalies, inertial states, and mean J2 secular motion.

Units are SI throughout: metres, seconds, radians. Every function is vectorized: element fields
may be scalars or arrays of one common (broadcast) shape, written ``(...)`` below.

The elements held by :class:`OrbitalElements` are *mean* elements wherever they feed the J2 STMs
(the STMs propagate mean relative elements, see ``tradespace.dynamics``). Converting them to an
inertial state with :func:`elements_to_rv` treats them as osculating; that is the first-order
approximation every linear relative-motion model makes.
"""

from __future__ import annotations

import math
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


MIN_PERIGEE_ALTITUDE_M = 80e3
"""Lowest perigee altitude of a target, m: an orbit whose perigee dips below about 80 km (the
mesopause, where re-entry heating begins) does not survive its next perigee pass, and a perigee
below the surface is no orbit at all. Decaying rocket bodies at 85-95 km, which catalogs list and
a debris-removal study may want, stay in."""

MAX_APOGEE_RADIUS_M = 500e6
"""Highest apogee radius of a target, m: beyond about the Moon's distance the Moon, not J2, shapes
the motion and the Earth's sphere of influence ends (≈ 925,000 km)."""

MIN_SIN_INCLINATION = np.sin(np.radians(0.01))
"""Smallest sin i supported (0.01° ≤ i ≤ 179.99°): the relative elements' δi_y = sin i · ΔΩ makes
the map between them and the servicer's elements singular at an equatorial orbit. Measured on the
representative study (N = 40, mean-j2 SCvx*, flown through two-body + J2): i = 30°, 0.057° (the
elliptic grid's bound), 0.047° and 0.01° all converge with a flown miss of 1-2.3 m; at 0.002° SCvx*
no longer converges (``python experiments/inclination_limit.py``). Below the grid's 0.057° the model
is extrapolating (it saw no such chief)."""


def physical_issues(oe: OrbitalElements) -> list[str]:
    """Why a target orbit cannot be flown by these models (empty if it can): a perigee below
    :data:`MIN_PERIGEE_ALTITUDE_M`, an apogee beyond :data:`MAX_APOGEE_RADIUS_M`, an equatorial
    inclination. The user-input rule (CLI elements, catalog records); the paper's sampled grids
    are taken as its table states them. ``oe`` is one orbit (scalar fields)."""
    a, e, i = float(oe.a), float(oe.e), float(oe.i)
    out = []
    perigee_alt = a * (1.0 - e) - R_EARTH
    if perigee_alt < MIN_PERIGEE_ALTITUDE_M:
        where = "below the Earth's surface" if perigee_alt < 0 else "inside the atmosphere"
        out.append(
            f"perigee altitude a(1-e) - R_E = {perigee_alt / 1e3:.0f} km is {where} "
            f"(at least {MIN_PERIGEE_ALTITUDE_M / 1e3:.0f} km is needed)"
        )
    if a * (1.0 + e) > MAX_APOGEE_RADIUS_M:
        out.append(
            f"apogee radius a(1+e) = {a * (1.0 + e) / 1e3:.4g} km is beyond "
            f"{MAX_APOGEE_RADIUS_M / 1e3:.0f} km, where J2 no longer shapes the motion"
        )
    if np.sin(i) < MIN_SIN_INCLINATION:
        out.append(
            f"inclination {np.degrees(i):.4g} deg is equatorial: the quasi-nonsingular relative elements "
            f"are singular there (supported: {np.degrees(np.arcsin(MIN_SIN_INCLINATION)):.2f} to "
            f"{180 - np.degrees(np.arcsin(MIN_SIN_INCLINATION)):.2f} deg)"
        )
    return out


def check_physical(oe: OrbitalElements, what: str = "target") -> OrbitalElements:
    """``oe`` if :func:`physical_issues` finds nothing, else InputError naming ``what`` and every reason."""
    found = physical_issues(oe)
    if found:
        raise InputError(f"{what}: " + "; ".join(found))
    return oe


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
        vals = [getattr(self, n) for n in _FIELDS]
        if all(isinstance(v, (float, int)) and not isinstance(v, bool) for v in vals):
            # one element set of plain numbers (a catalog's 24,000): the same checks and wrap
            # (Python's float % is numpy's mod) without numpy's ~50 µs of array set-up
            a, e, i, raan, argp, M = (float(v) for v in vals)
            if (
                all(math.isfinite(v) for v in (a, e, i, raan, argp, M))
                and a > 0.0
                and 0.0 <= e < 1.0
                and 0.0 <= i <= math.pi
            ):
                for name, v in zip(_FIELDS, (a, e, i, raan % TWO_PI, argp % TWO_PI, M % TWO_PI)):
                    object.__setattr__(self, name, v)
                return
            self._validate()
            return
        try:  # the common case, valid elements, checked with a few whole-array tests
            arr = np.stack(
                np.broadcast_arrays(*(np.asarray(getattr(self, n), dtype=float) for n in _FIELDS))
            )
        except (TypeError, ValueError):
            arr = None
        if (
            arr is not None
            and np.isfinite(arr).all()
            and (arr[0] > 0.0).all()
            and (arr[1] >= 0.0).all()
            and (arr[1] < 1.0).all()
            and (arr[2] >= 0.0).all()
            and (arr[2] <= np.pi).all()
        ):
            arr[3:] = wrap_to_2pi(arr[3:])
            for name, v in zip(_FIELDS, arr):
                object.__setattr__(self, name, v if v.ndim else float(v))
            return
        self._validate()

    def _validate(self) -> None:
        """Field by field, raising the message that names the first offending one."""
        values = {}
        for name in _FIELDS:
            raw = getattr(self, name)
            try:
                val = np.asarray(raw, dtype=float)
            except (TypeError, ValueError):
                raise InputError(
                    f"orbital element {name!r} must be a number, got {raw!r}"
                ) from None
            if not np.all(np.isfinite(val)):
                raise InputError(f"orbital element {name!r} must be finite, got {_show(raw)}")
            values[name] = val
        a, e, i = values["a"], values["e"], values["i"]
        if np.any(a <= 0.0):
            raise InputError(
                f"orbital element 'a' (semi-major axis, m) must be > 0, got {_show(self.a)}"
            )
        if np.any(e < 0.0) or np.any(e >= 1.0):
            raise InputError(
                f"orbital element 'e' (eccentricity) must satisfy 0 <= e < 1, got {_show(self.e)}"
            )
        if np.any(i < 0.0) or np.any(i > np.pi):
            raise InputError(
                f"orbital element 'i' (inclination, rad) must satisfy 0 <= i <= pi, got {_show(self.i)}"
            )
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
    def _derived(cls, a, e, i, raan, argp, M) -> OrbitalElements:
        """Elements derived from valid ones (a secular propagation, a slice, an inertial state): the
        fields broadcast to one shape, no checks and no re-wrapping of the angles. For the hot
        loops of the exact model, where validating every intermediate set cost a fifth of SCvx*."""
        values = np.broadcast_arrays(
            *(np.asarray(v, dtype=float) for v in (a, e, i, raan, argp, M))
        )
        obj = object.__new__(cls)
        for name, v in zip(_FIELDS, values):
            object.__setattr__(obj, name, v if v.ndim else float(v))
        return obj

    @classmethod
    def from_array(cls, arr) -> OrbitalElements:
        """Elements from an array ``(..., 6)`` ordered [a (m), e, i, Ω, ω, M (rad)]."""
        arr = np.asarray(arr, dtype=float)
        if arr.shape[-1:] != (6,):
            raise ValueError(f"expected an array of shape (..., 6), got {arr.shape}")
        return cls(*np.moveaxis(arr, -1, 0))

    @classmethod
    def from_degrees(
        cls, a_km: float, e: float, i_deg: float, raan_deg: float, argp_deg: float, M_deg: float
    ) -> OrbitalElements:
        """Elements from the customary input units: a in km, angles in degrees."""
        return cls(
            a_km * 1e3,
            e,
            np.radians(i_deg),
            np.radians(raan_deg),
            np.radians(argp_deg),
            np.radians(M_deg),
        )

    def as_array(self) -> np.ndarray:
        """Array ``(..., 6)`` ordered [a (m), e, i, Ω, ω, M (rad)]."""
        return np.stack([np.asarray(getattr(self, n), dtype=float) for n in _FIELDS], axis=-1)

    @property
    def shape(self) -> tuple[int, ...]:
        return np.shape(self.a)

    def __getitem__(self, index) -> OrbitalElements:
        """Index the batch dimensions, e.g. ``lin.chief[k]`` for the chief at step k."""
        if not self.shape:
            raise TypeError("scalar OrbitalElements cannot be indexed")
        index = index if isinstance(index, tuple) else (index,)
        return OrbitalElements._derived(*(np.asarray(getattr(self, n))[index] for n in _FIELDS))

    def __len__(self) -> int:
        if not self.shape:
            raise TypeError("scalar OrbitalElements has no len()")
        return self.shape[0]

    def replace(self, **changes) -> OrbitalElements:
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


def mean_to_eccentric(M, e, tol: float = 1e-15, max_iter: int = 50):
    """Solve Kepler's equation M = E − e sin E for E (rad); vectorized Newton iteration.

    Stops once every remaining error is below ``tol`` (rad, default: rounding): after a Newton
    step dE the error is ≈ (e sin E / 2(1 − e cos E))·dE² ≤ e·dE²/(2(1 − e)), so the test is on
    that bound (with |dE| < 1e-3, inside the quadratic regime), not on dE itself. On a
    near-circular drift grid this saves the step that only confirmed convergence (2 → 1 Newton
    steps at e = 1e-3), and unlike a test on the step it is met at rounding level (the steps of a
    large array oscillate at a few ulp, so |dE| < 1e-15 never holds: it ran all 50 iterations)."""
    M = wrap_to_2pi(np.asarray(M, dtype=float))
    e = np.asarray(e, dtype=float)
    sM = np.sin(
        M
    )  # start: the series E ≈ M + e sin M + e² sin M cos M (Newton then needs ~3 steps for e ≤ 0.35)
    E = np.where(e < 0.8, M + e * sM * (1.0 + e * np.cos(M)), np.pi * np.ones_like(M))
    gain = e / (2.0 * (1.0 - e))  # bounds the next error by gain·dE²
    for _ in range(max_iter):
        f = E - e * np.sin(E) - M
        dE = f / (1.0 - e * np.cos(E))
        E = E - dE
        big = np.max(np.abs(dE))
        if big < 1e-3 and np.all(gain * dE * dE < tol):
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


def _perifocal_axes(raan, argp, i) -> tuple[np.ndarray, np.ndarray]:
    """The perifocal P (to periapsis) and Q (90° ahead in the orbit plane) unit vectors in ECI,
    each ``(..., 3)``."""
    cO, sO = np.cos(raan), np.sin(raan)
    cw, sw = np.cos(argp), np.sin(argp)
    ci, si = np.cos(i), np.sin(i)
    P = np.stack(
        np.broadcast_arrays(cO * cw - sO * sw * ci, sO * cw + cO * sw * ci, sw * si), axis=-1
    )
    Q = np.stack(
        np.broadcast_arrays(-cO * sw - sO * cw * ci, -sO * sw + cO * cw * ci, cw * si), axis=-1
    )
    return P, Q


def elements_to_rv(oe: OrbitalElements) -> tuple[np.ndarray, np.ndarray]:
    """ECI position (m) and velocity (m/s), each ``(..., 3)``, of (osculating) elements (from the
    eccentric anomaly: r = a(cos E − e) P + aη sin E Q, v = √(μa)/r (−sin E P + η cos E Q))."""
    a, e = np.asarray(oe.a, dtype=float), np.asarray(oe.e, dtype=float)
    E = mean_to_eccentric(oe.M, e)
    cE, sE = np.cos(E), np.sin(E)
    eta = np.sqrt(1.0 - e**2)
    P, Q = _perifocal_axes(oe.raan, oe.argp, oe.i)
    r = (a * (cE - e))[..., None] * P + (a * eta * sE)[..., None] * Q
    speed = np.sqrt(MU_EARTH * a) / (a * (1.0 - e * cE))
    v = (-speed * sE)[..., None] * P + (speed * eta * cE)[..., None] * Q
    return r, v


def rv_to_elements(r, v) -> OrbitalElements:
    """Osculating Keplerian elements of ECI position r (m) and velocity v (m/s), each ``(..., 3)``.

    Singular cases follow the usual conventions: an equatorial orbit has Ω = 0 and a circular
    orbit has ω = 0 (the angle then sits in M). Hyperbolic or degenerate states raise ValueError.
    (Vector algebra by components: np.cross on small batches costs more than the arithmetic.)

    One formula, two forms: this one for arrays, and its per-row compiled transcription
    :func:`tradespace.orbit_loops.from_rv` inside the exact model's burns. Neither calls the other,
    so that each keeps its outputs to the bit; ``tests/test_orbit_loops.py`` holds them equal.
    """
    r = np.asarray(r, dtype=float)
    v = np.asarray(v, dtype=float)
    rx, ry, rz = r[..., 0], r[..., 1], r[..., 2]
    vx, vy, vz = v[..., 0], v[..., 1], v[..., 2]
    rn = np.sqrt(rx * rx + ry * ry + rz * rz)
    hx, hy, hz = ry * vz - rz * vy, rz * vx - rx * vz, rx * vy - ry * vx  # h = r × v
    node_n = np.hypot(hx, hy)  # |z × h|
    hn = np.sqrt(node_n * node_n + hz * hz)
    energy = 0.5 * (vx * vx + vy * vy + vz * vz) - MU_EARTH / rn
    if np.any(energy >= 0.0) or np.any(hn <= 0.0):
        raise ValueError(
            "state is not a bound, non-degenerate orbit (energy >= 0 or zero angular momentum)"
        )
    a = -MU_EARTH / (2.0 * energy)
    # e = v × h / μ − r / |r|
    ex = (vy * hz - vz * hy) / MU_EARTH - rx / rn
    ey = (vz * hx - vx * hz) / MU_EARTH - ry / rn
    ez = (vx * hy - vy * hx) / MU_EARTH - rz / rn
    e = np.sqrt(ex * ex + ey * ey + ez * ez)
    i = np.arccos(np.clip(hz / hn, -1.0, 1.0))
    equatorial = node_n < 1e-12 * hn
    raan = np.where(equatorial, 0.0, np.arctan2(hx, -hy))  # the node line z × h = (−h_y, h_x, 0)
    # In-plane basis: P along the node line, Q = W × P (W = h/|h|).
    cO, sO = np.cos(raan), np.sin(raan)
    wx, wy, wz = hx / hn, hy / hn, hz / hn
    qx, qy, qz = -wz * sO, wz * cO, wx * sO - wy * cO
    argp = np.arctan2(ex * qx + ey * qy + ez * qz, ex * cO + ey * sO)
    circular = e < 1e-14
    argp = np.where(circular, 0.0, argp)
    # True argument of latitude θ = ω + f, then f, then M.
    theta = np.arctan2(rx * qx + ry * qy + rz * qz, rx * cO + ry * sO)
    f = theta - argp
    M = true_to_mean(wrap_to_2pi(f), e)
    return OrbitalElements._derived(a, e, i, wrap_to_2pi(raan), wrap_to_2pi(argp), M)


# ----- mean J2 secular motion -----------------------------------------------------------------


def j2_kappa(oe: OrbitalElements):
    """κ = (3/4) n J2 (R_E/p)², rad/s: the common factor of the secular J2 rates."""
    a, e = np.asarray(oe.a), np.asarray(oe.e)
    p = a * (1.0 - e**2)
    return 0.75 * np.sqrt(MU_EARTH / a**3) * J2 * (R_EARTH / p) ** 2


def secular_rates(
    oe: OrbitalElements, j2: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
    return OrbitalElements._derived(
        oe.a, oe.e, oe.i, oe.raan + raan_dot * dt, oe.argp + argp_dot * dt, oe.M + M_dot * dt
    )
