"""Earth constants: the one consistent set used everywhere (dynamics, simulation, tests).

EGM2008 / JGM-3 values. Mixing sets (e.g. WGS84 R_E with an EGM2008 J2) shifts the J2 rates at
the 1e-7 level, which is below every tolerance in the project but would still make the STM and the
nonlinear simulator disagree for no physical reason, so there is exactly one set.
"""

MU_EARTH: float = 3.986004415e14
"""Gravitational parameter of the Earth, m^3/s^2 (EGM2008)."""

R_EARTH: float = 6378136.3
"""Equatorial reference radius of the Earth, m (EGM2008)."""

J2: float = 1.08262668355e-3
"""Second zonal harmonic, dimensionless (= -sqrt(5) * C20, EGM2008)."""
