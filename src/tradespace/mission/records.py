"""Catalog records: :class:`CatalogEntry`, :class:`RecordError`, and the mean elements of an
initialised SGP4 ``Satrec`` (:func:`sgp4_entry`), shared by the TLE and OMM readers.

Mean elements. TLE and OMM element sets are SGP4 mean elements: Brouwer-type, with the mean
motion given in Kozai's convention. Here n is SGP4's un-Kozai'd (Brouwer) mean motion
``no_unkozai`` (the compiled ``Satrec`` does not expose it; it is recovered exactly from
``Satrec.a = (no_unkozai·tumin)^(-2/3)`` as n = xke·a^(-3/2)), then a = (μ/n²)^(1/3) with
μ = ``MU_EARTH`` (EGM2008), and e, i, Ω, ω, M = ``ecco``, ``inclo``, ``nodeo``, ``argpo``, ``mo``.
SGP4 itself uses WGS-72 (μ = 398600.8 km³/s²): this a is smaller than SGP4's own ``Satrec.a`` by
the constant factor (μ_EGM2008/μ_WGS72)^(1/3) − 1 = −3.0e-7.

These elements are taken as the mean elements of the project's secular-J2 model: an
approximation, good for ranking targets and choosing a chief, not for precise ephemerides (for
those, propagate with SGP4 and convert the osculating state). How far they are from the one-orbit
average of SGP4's own trajectory: docs/mission.md ("Catalogs").

After initialisation ``Satrec.error`` must be 0 (sgp4init: e outside [0, 1), decayed, ...), e must
lie in [0, 1), and the orbit must be one these models can fly (``orbits.physical_issues``: else
"not flyable").
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timedelta

from sgp4.api import SGP4_ERRORS, Satrec

from tradespace.constants import MU_EARTH
from tradespace.orbits import OrbitalElements, physical_issues

_J2000 = datetime(2000, 1, 1)
_JD_J2000 = 2451544.5


@dataclass(frozen=True)
class CatalogEntry:
    """One object of a catalog: its identity, epoch and mean elements (SI: a m, angles rad)."""

    name: str  # object name ('' when the format has none, e.g. plain 2-line TLE)
    norad_id: int  # NORAD catalog number
    epoch: (
        str  # element-set epoch, ISO 8601 UTC to the millisecond, e.g. '2022-01-22T13:23:06.236Z'
    )
    elements: OrbitalElements  # mean elements at the epoch (see the module docstring)
    line: int  # 1-based file line where the record starts (see tradespace.mission.catalog)


@dataclass(frozen=True)
class RecordError:
    """A record that is not in ``Catalog.entries``: where it starts (1-based line) and why."""

    line: int
    reason: str  # one line, e.g. "line 2 checksum 7 does not match computed 3"
    norad_id: int | None = None  # when the record still says whose it is
    name: str = ""
    kind: str = "malformed"  # or "superseded" (an older element set of an object), "not flyable" (see physical_issues)


class _Reject(Exception):
    """Internal to the readers: one record is malformed or not flyable; the message is the RecordError
    reason."""

    def __init__(self, reason: str, kind: str = "malformed"):
        super().__init__(reason)
        self.kind = kind


def sgp4_entry(sat: Satrec, name: str, norad: int, line: int) -> CatalogEntry:
    """CatalogEntry of an initialised Satrec (mean elements as in the module docstring)."""
    if sat.error:
        why = SGP4_ERRORS.get(sat.error, "unknown error")
        raise _Reject(f"SGP4 initialisation failed (error {sat.error}: {why}; e = {sat.ecco:g})")
    e = sat.ecco
    if not 0.0 <= e < 1.0:
        raise _Reject(f"eccentricity {e:g} is outside [0, 1)")
    n = sat.xke * sat.a**-1.5 / 60.0  # Brouwer mean motion no_unkozai, rad/s
    a = (MU_EARTH / n**2) ** (1.0 / 3.0)
    try:
        elements = OrbitalElements(a, e, sat.inclo, sat.nodeo, sat.argpo, sat.mo)
        epoch = _iso_epoch(sat.jdsatepoch, sat.jdsatepochF)
    except (ValueError, OverflowError) as exc:
        raise _Reject(one_line(exc)) from None
    issues = physical_issues(
        elements
    )  # decayed, sub-surface, equatorial: not a target these models can fly
    if issues:
        raise _Reject("not flyable: " + "; ".join(issues), kind="not flyable")
    return CatalogEntry(name=name, norad_id=int(norad), epoch=epoch, elements=elements, line=line)


def _iso_epoch(jd: float, fraction: float) -> str:
    """ISO 8601 UTC string, to the millisecond, of the two-part Julian date jd + fraction."""
    t = _J2000 + timedelta(days=(jd - _JD_J2000) + fraction, microseconds=500)
    return f"{t:%Y-%m-%dT%H:%M:%S}.{t.microsecond // 1000:03d}Z"


def clip(text: str, width: int = 40) -> str:
    """repr of a (possibly long) text, shortened to about ``width`` characters."""
    return repr(text if len(text) <= width else text[:width] + "...")


def one_line(exc: BaseException) -> str:
    """An exception's message on one line."""
    return " ".join(str(exc).split()) or type(exc).__name__
