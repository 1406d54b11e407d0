"""The numpy form of the flight's compiled right-hand side (:func:`tradespace.flight_loops.gravity_rhs`).
Units SI: ECI positions m, accelerations m/s²."""

from __future__ import annotations

import numpy as np

from tradespace.constants import J2, MU_EARTH, R_EARTH


def j2_acceleration(r, j2: bool = True) -> np.ndarray:
    """ECI acceleration (m/s²), ``(..., 3)``, of point-mass gravity plus (optionally) J2 at r (m).

    a = −μ r/|r|³ + (3/2) J2 μ R_E²/|r|⁵ · [x(5z²/r² − 1), y(5z²/r² − 1), z(5z²/r² − 3)].
    """
    r = np.asarray(r, dtype=float)
    r2 = np.sum(r * r, axis=-1, keepdims=True)
    rn = np.sqrt(r2)
    acc = -MU_EARTH * r / (r2 * rn)
    if j2:
        z2 = r[..., 2:3] ** 2 / r2
        k = 1.5 * J2 * MU_EARTH * R_EARTH**2 / (r2 * r2 * rn)
        fac = np.concatenate([5.0 * z2 - 1.0, 5.0 * z2 - 1.0, 5.0 * z2 - 3.0], axis=-1)
        acc = acc + k * r * fac
    return acc
