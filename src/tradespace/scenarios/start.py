"""The servicer's initial state relative to a target (:class:`Start`): a·eROE, or mean element
offsets resolved per target with the exact eROE definition (:func:`offset_start`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tradespace import roe
from tradespace.errors import InputError
from tradespace.orbits import OrbitalElements

START_FORMS = ("elements", "eroe")


@dataclass(frozen=True)
class Start:
    """The servicer's initial state relative to a target, in the form it was given, resolved per
    target by :meth:`x0`.

    ``"elements"``: mean element differences, servicer minus target: (δa m, δe, δi, δΩ, δω, δM
    rad). The form the elliptic randomization draws (``ELLIPTIC_INITIAL_GRID``), so the same
    offsets are the same kind of approach about every target: a catalog study's default.
    ``"eroe"``: a·eROE, m, fixed numbers in the eROE coordinates of whichever target. About
    another target than the one they were chosen for they are another geometry: the paper's
    representative a·eROE on a near-circular target is a relative eccentricity of 5·10⁻³ and a
    mean-anomaly offset of up to radians, far outside the trained range (docs/mission.md).
    """

    form: str
    values: tuple[float, ...]

    def __post_init__(self):
        if self.form not in START_FORMS:
            raise InputError(f"start form must be one of {START_FORMS}, got {self.form!r}")
        v = np.asarray(self.values, dtype=float)
        if v.shape != (6,) or not np.all(np.isfinite(v)):
            raise InputError(f"a start state is 6 finite numbers, got {list(self.values)}")
        object.__setattr__(self, "values", tuple(float(x) for x in v))

    def describe(self) -> str:
        """One line for a report: the values with their units."""
        if self.form == "eroe":
            return "a·eROE " + ", ".join(f"{v / 1e3:.3f}" for v in self.values) + " km"
        return "mean elements servicer − target: " + describe_offsets(np.array(self.values))

    def x0(self, chief: OrbitalElements) -> np.ndarray:
        """The servicer's a·eROE (m) at t0 about ``chief`` (mean elements, SI), shape (6,)."""
        if self.form == "eroe":
            return np.array(self.values)
        return offset_start(chief, np.array(self.values))


def describe_offsets(offsets: np.ndarray) -> str:
    """Element offsets (δa m, δe, δi, δΩ, δω, δM rad) as one line, angles in degrees."""
    v = offsets
    return f"δa = {v[0]:.1f} m, δe = {v[1]:.4g}, " + ", ".join(
        f"{n} = {np.degrees(x):.4f}°" for n, x in zip(("δi", "δΩ", "δω", "δM"), v[2:])
    )


def offset_start(chief: OrbitalElements, offsets: np.ndarray) -> np.ndarray:
    """a·eROE (m), shape (6,), of a servicer whose mean elements are ``chief``'s plus ``offsets``
    (δa m, δe, δi, δΩ, δω, δM rad), with the exact eROE definition (as the elliptic draws)."""
    da, de, di, draan, dargp, dM = offsets
    try:
        deputy = OrbitalElements(
            chief.a + da,
            chief.e + de,
            chief.i + di,
            chief.raan + draan,
            chief.argp + dargp,
            chief.M + dM,
        )
    except ValueError as exc:
        raise InputError(
            f"the start's element offsets give the servicer invalid elements: {exc}"
        ) from None
    return chief.a * roe.from_elements(chief, deputy, "eroe")


def element_offsets(chief: OrbitalElements, x0: np.ndarray) -> np.ndarray:
    """The servicer's mean elements minus ``chief``'s for a·eROE ``x0`` (m): (δa m, δe, δi, δΩ,
    δω, δM rad; angles wrapped to (−π, π]), shape (6,); the inverse of :func:`offset_start`."""
    c = chief
    d = roe.to_elements(c, np.asarray(x0, dtype=float) / c.a, "eroe")
    off = np.array(
        [d.a - c.a, d.e - c.e, d.i - c.i, d.raan - c.raan, d.argp - c.argp, d.M - c.M], dtype=float
    )
    off[3:] = np.pi - (np.pi - off[3:]) % (2 * np.pi)
    return off
