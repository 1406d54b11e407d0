"""Catalog reading as a whole (tradespace.mission.catalog): the shared real catalog's counts,
duplicates, queries, whole-file errors. The per-format readers: test_catalog_tle.py,
test_catalog_omm.py; the mean elements: test_catalog_records.py."""

from __future__ import annotations

import numpy as np
import pytest
from catalog_files import OBJECTS, shared_catalog, three_line, tle_lines, write_catalog

from tradespace.mission.catalog import (
    Catalog,
    CatalogEntry,
    CatalogError,
    filter_entries,
    find_object,
    read_catalog,
)
from tradespace.orbits import OrbitalElements

# ----- the shared real catalog (skipped cleanly when absent) ------------------------------------


@pytest.fixture(scope="module")
def shared() -> tuple[Catalog, list[str]]:
    """The shared 2022 3LE snapshot: (catalog, its raw lines); skipped cleanly when absent."""
    return shared_catalog()


def _alpha5(field: str) -> int:
    """A TLE catalog number, Alpha-5 included (A = 10 ... Z = 33, skipping I and O)."""
    field = field.replace(" ", "0")  # some files pad small numbers with blanks: ' 1982'
    if field[0].isdigit():
        return int(field)
    return ("ABCDEFGHJKLMNPQRSTUVWXYZ".index(field[0]) + 10) * 10_000 + int(field[1:])


def test_shared_catalog_counts_and_the_one_failure(shared):
    catalog, lines = shared
    assert catalog.format == "3le"
    # README: 23,939 objects, JWST (e ≈ 0.99) fails SGP4 initialisation (error 3); 23 equatorial
    # objects (GEO, i < 0.01°) are not flyable with the quasi-nonsingular ROE, nor CHANG'E 5 (apogee
    # 590,000 km, beyond the Moon).
    assert len(catalog.entries) == 23_914
    assert len(catalog.errors) == 25
    (err,) = [e for e in catalog.errors if e.kind == "malformed"]
    assert lines[err.line - 1].strip() == "0 JWST" and err.norad_id == 50463 and err.name == "JWST"
    assert "SGP4" in err.reason and "\n" not in err.reason
    flyless = [e for e in catalog.errors if e.kind == "not flyable"]
    assert len(flyless) == 24 and sum("equatorial" in e.reason for e in flyless) == 23
    assert any(e.name == "CHANG'E 5" and "apogee" in e.reason for e in flyless)
    assert all(np.sin(entry.elements.i) >= np.sin(np.radians(0.01)) for entry in catalog.entries)
    assert len({entry.norad_id for entry in catalog.entries}) == len(catalog.entries)
    # Every entry's line is its name line, and the TLE after it carries its catalog number.
    for entry in catalog.entries[::97]:
        assert lines[entry.line - 1].rstrip() == f"0 {entry.name}"
        assert _alpha5(lines[entry.line][2:7]) == entry.norad_id
    # 278 analyst objects ('TBA - TO BE ASSIGNED') carry Alpha-5 numbers: T0000 = 270000, ...
    alpha5 = [entry for entry in catalog.entries if entry.norad_id >= 100_000]
    assert len(alpha5) == 278 and all(entry.name == "TBA - TO BE ASSIGNED" for entry in alpha5)
    assert find_object(catalog, "270009").line == 71008


def test_shared_catalog_filter_matches_readme(shared):
    catalog, _ = shared
    band = filter_entries(catalog.entries, a_range_m=(6500e3, 10000e3), e_range=(1e-3, 0.3))
    assert len(band) == 15_351
    assert sum(entry.elements.e >= 0.1 for entry in band) == 358
    assert len(filter_entries(band, name_pattern="*R/B*")) == 903


def test_vanguard_1(shared):
    catalog, _ = shared
    v1 = find_object(catalog, "5")
    assert v1.name == "VANGUARD 1" and v1.line == 1
    assert v1.epoch == "2022-01-22T13:23:06.236Z"  # 22022.55771106 = 13:23:06.235584
    assert v1.elements.e == pytest.approx(0.1843365, abs=1e-12)
    assert np.degrees(v1.elements.i) == pytest.approx(34.2401, abs=1e-10)
    assert np.degrees(v1.elements.raan) == pytest.approx(228.9165, abs=1e-10)
    assert find_object(catalog, "vanguard 1") is v1
    assert find_object(catalog, "ISS (ZARYA)").norad_id == 25544


def test_duplicates_keep_the_latest_epoch(tmp_path):
    objects = {
        "OLD": dict(satnum=5, epoch="22020.00000000"),
        "NEW": dict(satnum=5, epoch="22022.50000000"),
        "OTHER": dict(satnum=11),
        "OLDER": dict(satnum=5, epoch="22019.00000000"),
    }
    catalog = read_catalog(write_catalog(tmp_path, three_line(objects)))
    assert [(entry.name, entry.line) for entry in catalog.entries] == [("NEW", 4), ("OTHER", 7)]
    assert catalog.entries[0].epoch == "2022-01-22T12:00:00.000Z"
    assert [err.line for err in catalog.errors] == [1, 10]
    assert all(
        "duplicate NORAD id 5" in err.reason and "line 4" in err.reason for err in catalog.errors
    )
    assert find_object(catalog, "5").name == "NEW"


# ----- queries ----------------------------------------------------------------------------------


@pytest.fixture
def small(tmp_path) -> Catalog:
    objects = {
        "COSMOS 2251": dict(satnum=22675),
        "COSMOS 2251 DEB": dict(satnum=33759),
        "Cosmos 2251 deb": dict(satnum=33760),
        "ISS (ZARYA)": dict(satnum=25544),
        "STARLINK-1007": dict(satnum=44713),
    }
    return read_catalog(write_catalog(tmp_path, three_line(objects)))


def test_find_object(small):
    assert find_object(small, "25544").name == "ISS (ZARYA)"
    assert find_object(small, " 44713 ").name == "STARLINK-1007"
    assert find_object(small, "cosmos 2251").norad_id == 22675  # exact beats the substrings
    assert find_object(small, "zarya").norad_id == 25544  # unique substring
    assert find_object(small, "starlink").norad_id == 44713
    with pytest.raises(CatalogError, match=r"2 objects.*COSMOS 2251 DEB \(33759\).*\(33760\)"):
        find_object(small, "COSMOS 2251 DEB")  # two exact (case-insensitive) matches
    with pytest.raises(CatalogError, match=r"'cosmos' matches 3 objects"):
        find_object(small, "cosmos")  # several substrings, no exact name
    with pytest.raises(CatalogError, match=r"no object 'HUBBLE' in .*cat\.txt"):
        find_object(small, "HUBBLE")


def test_find_object_says_why_a_skipped_object_is_missing(tmp_path):
    """'no object 5' for an object whose record was skipped sent users hunting; say where and why."""
    l1, l2 = tle_lines(5)
    lines = [
        "0 VANGUARD 1",
        l1,
        l2[:-1] + str((int(l2[-1]) + 1) % 10),
        *three_line({"ISS (ZARYA)": OBJECTS["ISS (ZARYA)"]}),
    ]
    catalog = read_catalog(write_catalog(tmp_path, lines))
    for query in ("5", "vanguard 1", "VANGUARD"):
        with pytest.raises(
            CatalogError, match=r"object '.*' in .*cat\.txt was skipped: line 1: line 2 checksum"
        ):
            find_object(catalog, query)
    with pytest.raises(CatalogError, match=r"^no object '6' in"):
        find_object(catalog, "6")


def test_find_object_digits_are_ids(small):
    """A query of digits only is a NORAD id, never a name substring ('2251' is in three names)."""
    with pytest.raises(CatalogError, match=r"no object '2251'"):
        find_object(small, "2251")


def test_ambiguity_lists_at_most_five(tmp_path):
    catalog = read_catalog(
        write_catalog(
            tmp_path, three_line({f"FENGYUN 1C DEB {k}": dict(satnum=29000 + k) for k in range(8)})
        )
    )
    with pytest.raises(CatalogError) as info:
        find_object(catalog, "fengyun")
    message = str(info.value)
    assert "8 objects" in message and "and 3 more" in message and message.count("(290") == 5
    assert "\n" not in message


def _entry(name: str, a_km: float, e: float) -> CatalogEntry:
    return CatalogEntry(
        name, 1, "2022-01-01T00:00:00.000Z", OrbitalElements.from_degrees(a_km, e, 50, 0, 0, 0), 1
    )


def test_filter_entries_bounds_are_exclusive():
    entries = [
        _entry("COSMOS 1408 DEB", 7000, 0.001),
        _entry("cosmos 2251", 7100, 0.01),
        _entry("STARLINK-1", 7200, 0.1),
        _entry("ISS DEB", 7150, 0.3),
    ]

    def names(out: list[CatalogEntry]) -> list[str]:
        return [x.name for x in out]

    assert names(filter_entries(entries, a_range_m=(7000e3, 7200e3))) == ["cosmos 2251", "ISS DEB"]
    assert names(filter_entries(entries, e_range=(0.001, 0.3))) == ["cosmos 2251", "STARLINK-1"]
    assert names(filter_entries(entries, name_pattern="COSMOS*")) == [
        "COSMOS 1408 DEB",
        "cosmos 2251",
    ]
    assert names(filter_entries(entries, name_pattern="*deb*")) == ["COSMOS 1408 DEB", "ISS DEB"]
    assert names(filter_entries(entries, (6999e3, 7160e3), (0.0, 0.5), "*DEB")) == [
        "COSMOS 1408 DEB",
        "ISS DEB",
    ]
    assert filter_entries(entries) == entries


# ----- whole-file errors ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "content, match",
    [
        (None, "does not exist"),
        (b"", "empty"),
        (b"\r\n  \n\t\n", "empty"),
        (bytes(range(256)) * 40, "binary"),
        (b"hello\nworld\n", "unknown format"),
        (b"<html><body>no</body></html>", "not an OMM"),
    ],
)
def test_unusable_files(tmp_path, content, match):
    path = tmp_path / "input.txt"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(CatalogError, match=match) as info:
        read_catalog(path)
    assert "\n" not in str(info.value) and "input.txt" in str(info.value)


def test_random_bytes_and_all_bad_records(tmp_path):
    junk = tmp_path / "junk.bin"
    junk.write_bytes(np.random.default_rng(7).integers(1, 256, 50_000, dtype=np.uint8).tobytes())
    with pytest.raises(CatalogError):
        read_catalog(junk)
    l1, l2 = tle_lines(5)
    path = write_catalog(
        tmp_path, ["0 BROKEN", l1, l2[:-1] + str((int(l2[-1]) + 1) % 10)], "bad.txt"
    )
    with pytest.raises(CatalogError, match=r"no usable record.*line 1: line 2 checksum"):
        read_catalog(path)
    with pytest.raises(CatalogError, match="cannot read"):
        read_catalog(tmp_path)  # a directory
