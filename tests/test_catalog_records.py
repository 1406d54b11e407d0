"""The mean elements of a catalog entry (tradespace.mission.records) against SGP4's own trajectory,
on the shared real catalog (skipped cleanly when absent)."""

from __future__ import annotations

import numpy as np
import pytest
from catalog_files import shared_catalog
from sgp4.api import Satrec

from tradespace.constants import MU_EARTH
from tradespace.mission.catalog import Catalog, CatalogEntry
from tradespace.orbits import rv_to_elements


@pytest.fixture(scope="module")
def shared() -> tuple[Catalog, list[str]]:
    """The shared 2022 3LE snapshot: (catalog, its raw lines); skipped cleanly when absent."""
    return shared_catalog()


def _satrec(lines: list[str], entry: CatalogEntry) -> Satrec:
    """SGP4's own Satrec of a 3LE entry, from the file lines after its name line."""
    return Satrec.twoline2rv(lines[entry.line].rstrip(), lines[entry.line + 1].rstrip())


def test_semi_major_axis_consistent_with_sgp4_radius(shared):
    """At epoch SGP4's radius lies in [a(1−e) − 30 km, a(1+e) + 30 km] for every near-Earth object."""
    catalog, lines = shared
    near = 0
    for entry in catalog.entries:
        sat = _satrec(lines, entry)
        if sat.method != "n":  # SDP4's lunar-solar periodics move HEO orbits by up to ~6000 km
            continue
        err, r, _ = sat.sgp4(sat.jdsatepoch, sat.jdsatepochF)
        assert err == 0
        radius = np.linalg.norm(r) * 1e3
        a, e = entry.elements.a, entry.elements.e
        assert a * (1 - e) - 30e3 < radius < a * (1 + e) + 30e3, entry.name
        near += 1
    assert near > 19_000


def test_mean_a_is_the_one_orbit_average_of_sgp4(shared):
    """a from the un-Kozai'd mean motion equals the one-orbit average of SGP4's osculating a, and
    the Kozai mean motion's does not (the figures: docs/mission.md, "Catalogs")."""
    catalog, lines = shared
    ours, kozai = [], []
    for entry in catalog.entries[::100]:
        sat = _satrec(lines, entry)
        if sat.method != "n" or abs(sat.bstar) > 1e-3:
            continue
        period_min = 2 * np.pi / (sat.xke * sat.a**-1.5)
        t = np.arange(180) * period_min / 180
        err, r, v = sat.sgp4_array(np.full(t.shape, sat.jdsatepoch), sat.jdsatepochF + t / 1440)
        assert not err.any()
        a_mean = np.mean(rv_to_elements(r * 1e3, v * 1e3).a)
        ours.append(a_mean / entry.elements.a - 1)
        kozai.append(a_mean / (MU_EARTH / (sat.no_kozai / 60) ** 2) ** (1 / 3) - 1)
    assert len(ours) > 100
    assert np.median(np.abs(ours)) < 1e-5
    assert np.median(np.abs(kozai)) > 1e-4
