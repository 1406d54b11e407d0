"""Catalog files for the catalog tests: TLE lines with valid checksums, 3LE and OMM records of a few
real objects, and the shared real snapshot (read once per session, or the test skipped)."""

from __future__ import annotations

import functools
from datetime import datetime, timedelta
from pathlib import Path

import pytest

from tradespace.mission.catalog import Catalog, read_catalog

SHARED_CATALOG = (
    Path(__file__).resolve().parents[2] / "shared" / "data" / "catalog" / "odap_3le_2022.txt"
)


@functools.cache
def _read_shared() -> tuple[Catalog, list[str]]:
    catalog = read_catalog(SHARED_CATALOG)
    lines = SHARED_CATALOG.read_text(encoding="utf-8").split("\n")
    return catalog, lines


def shared_catalog() -> tuple[Catalog, list[str]]:
    """The shared 2022 3LE snapshot read once: (catalog, its raw lines); skips when absent."""
    if not SHARED_CATALOG.is_file():
        pytest.skip(f"shared catalog not present at {SHARED_CATALOG}")
    return _read_shared()


def tle_checksum(body: str) -> str:
    """The TLE checksum of ``body`` written out: digits plus 1 per '-', mod 10, as one character."""
    return str((sum(int(c) for c in body if c.isdigit()) + body.count("-")) % 10)


def tle_lines(
    satnum: int,
    epoch: str = "22022.55771106",
    incl: float = 34.2401,
    raan: float = 228.9165,
    ecc: str = "1843365",
    argp: float = 100.8944,
    M: float = 280.3452,
    n: float = 10.84849428,
    rev: int = 26869,
) -> tuple[str, str]:
    """Lines 1 and 2 of a TLE with valid checksums (defaults: VANGUARD 1's elements)."""
    l1 = f"1 {satnum:05d}U 58002B   {epoch}  .00000105  00000-0  15609-3 0  999"
    l2 = f"2 {satnum:05d} {incl:8.4f} {raan:8.4f} {ecc} {argp:8.4f} {M:8.4f} {n:11.8f}{rev:5d}"
    return l1 + tle_checksum(l1), l2 + tle_checksum(l2)


OBJECTS = {  # name: TLE keyword arguments; distinct orbits (LEO, MEO-ish, elliptic)
    "VANGUARD 1": dict(satnum=5),
    "ISS (ZARYA)": dict(
        satnum=25544,
        epoch="22022.91869596",
        incl=51.6445,
        raan=297.2574,
        ecc="0006723",
        argp=54.2853,
        M=72.1520,
        n=15.49597823,
        rev=32123,
    ),
    "COSMOS 2251 DEB": dict(
        satnum=33759,
        epoch="22021.18470081",
        incl=74.0361,
        raan=171.3617,
        ecc="0057519",
        argp=204.8791,
        M=154.9698,
        n=14.38458430,
        rev=65071,
    ),
    "NAVSTAR 43": dict(
        satnum=24876,
        epoch="22022.02093391",
        incl=55.5085,
        raan=171.6633,
        ecc="0048802",
        argp=51.9787,
        M=308.5168,
        n=2.00563276,
        rev=17981,
    ),
}


def three_line(objects=OBJECTS) -> list[str]:
    """The 3LE lines of ``objects`` (name: ``tle_lines`` keyword arguments), in order."""
    out = []
    for name, kw in objects.items():
        out += [f"0 {name}", *tle_lines(**kw)]
    return out


def write_catalog(
    tmp_path: Path, lines: list[str], name: str = "cat.txt", newline: str = "\n"
) -> Path:
    """``lines`` written to ``tmp_path/name`` as UTF-8, each ended by ``newline``."""
    path = tmp_path / name
    path.write_bytes(newline.join(lines).encode("utf-8") + newline.encode())
    return path


def omm_fields(kw: dict, name: str) -> dict[str, str]:
    """CCSDS OMM field values of a TLE's keyword arguments (see OBJECTS), as sgp4.omm reads them."""
    defaults = dict(
        epoch="22022.55771106",
        incl=34.2401,
        raan=228.9165,
        ecc="1843365",
        argp=100.8944,
        M=280.3452,
        n=10.84849428,
        rev=26869,
    )
    kw = {**defaults, **kw}
    yy, day = int(kw["epoch"][:2]), float(kw["epoch"][2:])
    epoch = datetime(2000 + yy, 1, 1) + timedelta(days=day - 1)
    return {
        "OBJECT_NAME": name,
        "OBJECT_ID": "1958-002B",
        "EPOCH": epoch.strftime("%Y-%m-%dT%H:%M:%S.%f"),
        # 3 more digits than the TLE: a rounding it cannot show (3.3e-10 relative in a at most)
        "MEAN_MOTION": f"{kw['n'] + 1e-9:.11f}",
        "ECCENTRICITY": "." + kw["ecc"],
        "INCLINATION": f"{kw['incl']:.4f}",
        "RA_OF_ASC_NODE": f"{kw['raan']:.4f}",
        "ARG_OF_PERICENTER": f"{kw['argp']:.4f}",
        "MEAN_ANOMALY": f"{kw['M']:.4f}",
        "EPHEMERIS_TYPE": "0",
        "CLASSIFICATION_TYPE": "U",
        "NORAD_CAT_ID": str(kw["satnum"]),
        "ELEMENT_SET_NO": "999",
        "REV_AT_EPOCH": str(kw["rev"]),
        "BSTAR": ".15609E-3",
        "MEAN_MOTION_DOT": ".00000105",
        "MEAN_MOTION_DDOT": "0",
    }
