"""Catalog reading (TLE, 3LE, OMM CSV/XML): real data, malformed records, queries, whole-file errors."""

from __future__ import annotations

from datetime import datetime, timedelta
from pathlib import Path

import numpy as np
import pytest
from sgp4.api import Satrec

from tradespace.constants import MU_EARTH
from tradespace.mission.catalog import (
    Catalog,
    CatalogEntry,
    CatalogError,
    filter_entries,
    find_object,
    read_catalog,
)
from tradespace.orbits import OrbitalElements, rv_to_elements

SHARED_CATALOG = (
    Path(__file__).resolve().parents[2] / "shared" / "data" / "catalog" / "odap_3le_2022.txt"
)


# ----- the shared real catalog (skipped cleanly when absent) ------------------------------------


@pytest.fixture(scope="module")
def shared() -> tuple[Catalog, list[str]]:
    """The shared 2022 3LE snapshot read once: (catalog, its raw lines)."""
    if not SHARED_CATALOG.is_file():
        pytest.skip(f"shared catalog not present at {SHARED_CATALOG}")
    catalog = read_catalog(SHARED_CATALOG)
    lines = SHARED_CATALOG.read_text(encoding="utf-8").split("\n")
    return catalog, lines


def _alpha5(field: str) -> int:
    """A TLE catalog number, Alpha-5 included (A = 10 ... Z = 33, skipping I and O)."""
    field = field.replace(" ", "0")  # some files pad small numbers with blanks: ' 1982'
    if field[0].isdigit():
        return int(field)
    return ("ABCDEFGHJKLMNPQRSTUVWXYZ".index(field[0]) + 10) * 10_000 + int(field[1:])


def _satrec(lines: list[str], entry: CatalogEntry) -> Satrec:
    """SGP4's own Satrec of a 3LE entry, from the file lines after its name line."""
    return Satrec.twoline2rv(lines[entry.line].rstrip(), lines[entry.line + 1].rstrip())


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
    """a from the un-Kozai'd mean motion equals the one-orbit average of SGP4's osculating a.

    Measured: median 1.0e-6 relative; the Kozai mean motion would give a median 3.9e-4 (km).
    """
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


def test_the_checksum_table_counts_digits_and_minus_signs_only():
    """catalog._checksum (one translated pass over the line) against the rule written out: the
    digits' values plus 1 per '-', mod 10, of the first 68 columns, whatever else the line holds."""
    import random

    from tradespace.mission.catalog import _checksum as checksum

    rnd = random.Random(0)
    chars = "0123456789- .+ABCxyz\u00e9\u4e2d\ufffd"
    for _ in range(5000):
        line = "".join(rnd.choice(chars) for _ in range(rnd.randint(0, 75)))
        assert checksum(line) == int(_checksum(line[:68]))


# ----- synthetic files --------------------------------------------------------------------------


def _checksum(body: str) -> str:
    return str((sum(int(c) for c in body if c.isdigit()) + body.count("-")) % 10)


def _tle(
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
    return l1 + _checksum(l1), l2 + _checksum(l2)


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


def _three_line(objects=OBJECTS) -> list[str]:
    out = []
    for name, kw in objects.items():
        out += [f"0 {name}", *_tle(**kw)]
    return out


def _write(tmp_path: Path, lines: list[str], name: str = "cat.txt", newline: str = "\n") -> Path:
    path = tmp_path / name
    path.write_bytes(newline.join(lines).encode("utf-8") + newline.encode())
    return path


def test_tle_helper_reproduces_a_real_record():
    # The real VANGUARD 1 lines of the shared file (checksums 0 and 3).
    assert _tle(5) == (
        "1 00005U 58002B   22022.55771106  .00000105  00000-0  15609-3 0  9990",
        "2 00005  34.2401 228.9165 1843365 100.8944 280.3452 10.84849428268693",
    )


def test_bad_records_are_skipped_with_their_line_numbers(tmp_path):
    lines: list[str] = []
    bad: dict[int, str] = {}  # expected RecordError line -> a word of its reason
    good: dict[str, int] = {}  # expected entry name -> line

    def add(name, l1=None, l2=None, expect=None):
        start = len(lines) + 1
        lines.extend(x for x in (name, l1, l2) if x is not None)
        if expect is None:
            good[name.removeprefix("0 ")] = start
        else:
            bad[start] = expect

    add("0 ALPHA", *_tle(10001))
    l1, l2 = _tle(10002)
    add("0 BAD CHECKSUM", l1, l2[:-1] + str((int(l2[-1]) + 4) % 10), expect="checksum")
    add("BETA", *_tle(10003))  # a name line without the '0 ' prefix is fine
    lines.append("")  # blank lines are ignored
    add("0 TRUNCATED", _tle(10004)[0], expect="truncated")
    add("### garbage ###", expect="dangling")
    add("0 GAMMA", *_tle(10005))
    l1, l2 = _tle(10006)
    l2 = l2[:8] + "  ab.cde" + l2[16:68]
    add("0 NON NUMERIC", l1, l2 + _checksum(l2), expect="inclination")
    add("0 JWST-LIKE", *_tle(10007, ecc="9884983", n=0.01958082, rev=27), expect="SGP4")
    add("0 DECAYED", *_tle(10008, ecc="0001000", n=18.5), expect="decayed")
    add("0 EQUATORIAL", *_tle(10015, incl=0.0050, ecc="0002000", n=1.00270000), expect="equatorial")
    l1, l2 = _tle(10009)
    add("0 SHORT LINE", l1[:50], l2, expect="columns")
    add("0 MISMATCH", _tle(10010)[0], _tle(10011)[1], expect="differ")
    add("0 DELTA", *_tle(10012))
    add(None, None, _tle(10013)[1], expect="line 2 without")  # a lone line 2
    add("0 EPSILON", *_tle(10014))
    path = _write(tmp_path, [x + "  " for x in lines], newline="\r\n")  # CRLF, trailing blanks

    catalog = read_catalog(path)
    assert catalog.format == "3le"
    assert {entry.name: entry.line for entry in catalog.entries} == good
    assert [entry.norad_id for entry in catalog.entries] == [10001, 10003, 10005, 10012, 10014]
    assert [err.line for err in catalog.errors] == sorted(bad)
    for err in catalog.errors:
        assert bad[err.line] in err.reason, err
        assert "\n" not in err.reason
    checksum_error = catalog.errors[0]
    assert checksum_error.line == 4 and "line 2 checksum" in checksum_error.reason
    # The good records are read exactly as a clean file reads them.
    clean = read_catalog(_write(tmp_path, _three_line({"X": dict(satnum=10001)}), "clean.txt"))
    np.testing.assert_array_equal(
        catalog.entries[0].elements.as_array(), clean.entries[0].elements.as_array()
    )


def test_undecodable_bytes_cost_only_their_record(tmp_path):
    text = "\n".join(_three_line()).encode()
    text = text.replace(b"0 ISS (ZARYA)", b"0 ISS \xff\xfe (ZARYA)")
    path = tmp_path / "latin.txt"
    path.write_bytes(b"\xef\xbb\xbf" + text)  # with a UTF-8 BOM
    catalog = read_catalog(path)
    assert [entry.name for entry in catalog.entries] == [
        "VANGUARD 1",
        "COSMOS 2251 DEB",
        "NAVSTAR 43",
    ]
    assert [(err.line, "undecodable" in err.reason) for err in catalog.errors] == [(4, True)]


def test_plain_tle_equals_3le(tmp_path):
    three = read_catalog(_write(tmp_path, _three_line(), "three.txt"))
    two_lines = [line for line in _three_line() if not line.startswith("0 ")]
    two = read_catalog(
        _write(tmp_path, ["", *two_lines[:2], "not a TLE line", *two_lines[2:]], "two.tle")
    )
    assert two.format == "tle"
    assert [entry.name for entry in two.entries] == [""] * 4
    assert [entry.line for entry in two.entries] == [2, 5, 7, 9]
    assert [(err.line, "not a TLE line" in err.reason) for err in two.errors] == [(4, True)]
    for a, b in zip(two.entries, three.entries, strict=True):
        assert (a.norad_id, a.epoch) == (b.norad_id, b.epoch)
        np.testing.assert_array_equal(a.elements.as_array(), b.elements.as_array())


def _omm_fields(kw: dict, name: str) -> dict[str, str]:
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


def _assert_same_as_tle(catalog: Catalog, tle: Catalog) -> None:
    assert [entry.name for entry in catalog.entries] == [entry.name for entry in tle.entries]
    for a, b in zip(catalog.entries, tle.entries, strict=True):
        assert (a.norad_id, a.epoch) == (b.norad_id, b.epoch)
        np.testing.assert_allclose(a.elements.as_array(), b.elements.as_array(), rtol=1e-9, atol=0)
        assert a.elements.a != b.elements.a  # the extra digits were read, not rounded to the TLE's


def test_omm_csv_agrees_with_tle(tmp_path):
    tle = read_catalog(_write(tmp_path, _three_line(), "three.txt"))
    rows = [_omm_fields(kw, name) for name, kw in OBJECTS.items()]
    header = list(rows[0])
    bad_e = {**rows[1], "NORAD_CAT_ID": "90001", "OBJECT_NAME": "HYPERBOLIC", "ECCENTRICITY": "1.2"}
    bad_n = {**rows[1], "NORAD_CAT_ID": "90002", "OBJECT_NAME": "JUNK", "MEAN_MOTION": "fast"}
    out = [",".join(header)]
    for row in (rows[0], bad_e, rows[1], rows[2], bad_n, rows[3]):
        out.append(",".join(f'"{row[k]}"' if "," in row[k] else row[k] for k in header))
    out.insert(4, "")  # a blank line between rows
    out.insert(0, "")  # and one before the header
    catalog = read_catalog(
        _write(tmp_path, out, "objects.dat", newline="\r\n")
    )  # content, not extension
    assert catalog.format == "omm-csv"
    _assert_same_as_tle(catalog, tle)
    assert [entry.line for entry in catalog.entries] == [3, 5, 7, 9]
    assert [err.line for err in catalog.errors] == [4, 8]
    assert "eccentricity" in catalog.errors[0].reason and "MEAN_MOTION" in catalog.errors[1].reason


def test_omm_xml_agrees_with_tle(tmp_path):
    tle = read_catalog(_write(tmp_path, _three_line(), "three.txt"))

    def omm_element(fields: dict[str, str]) -> list[str]:
        meta = ("OBJECT_NAME", "OBJECT_ID")
        mean = (
            "EPOCH",
            "MEAN_MOTION",
            "ECCENTRICITY",
            "INCLINATION",
            "RA_OF_ASC_NODE",
            "ARG_OF_PERICENTER",
            "MEAN_ANOMALY",
        )
        tle_params = (
            "EPHEMERIS_TYPE",
            "CLASSIFICATION_TYPE",
            "NORAD_CAT_ID",
            "ELEMENT_SET_NO",
            "REV_AT_EPOCH",
            "BSTAR",
            "MEAN_MOTION_DOT",
            "MEAN_MOTION_DDOT",
        )

        def tags(keys):
            return "".join(f"<{k}>{fields[k]}</{k}>" for k in keys)

        return [
            '<omm id="CCSDS_OMM_VERS" version="2.0">',
            "<header><CREATION_DATE/><ORIGINATOR/></header>",
            (
                f"<body><segment><metadata>{tags(meta)}<CENTER_NAME>EARTH</CENTER_NAME>"
                "<REF_FRAME>TEME</REF_FRAME><TIME_SYSTEM>UTC</TIME_SYSTEM>"
                "<MEAN_ELEMENT_THEORY>SGP4</MEAN_ELEMENT_THEORY></metadata>"
            ),
            f"<data><meanElements>{tags(mean)}</meanElements>",
            f"<tleParameters>{tags(tle_params)}</tleParameters></data></segment></body>",
            "</omm>",
        ]

    rows = [_omm_fields(kw, name) for name, kw in OBJECTS.items()]
    broken = omm_element({**rows[0], "NORAD_CAT_ID": "90003"})
    broken[3] = broken[3].replace("</ECCENTRICITY>", "")  # not well-formed
    no_params = omm_element({**rows[0], "NORAD_CAT_ID": "90004"})
    no_params[4] = (
        no_params[4].split("<tleParameters>")[0] + "</data></segment></body>"
    )  # well-formed, incomplete
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        (
            '<ndm xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" '
            'xsi:noNamespaceSchemaLocation="https://sanaregistry.org/r/ndmxml_unqualified/ndmxml-2.0.0-master-2.0.xsd">'
        ),
    ]
    starts = []
    for element in (
        omm_element(rows[0]),
        omm_element(rows[1]),
        broken,
        no_params,
        omm_element(rows[2]),
        omm_element(rows[3]),
    ):
        starts.append(len(out) + 1)
        out += element
    out.append("</ndm>")
    catalog = read_catalog(_write(tmp_path, out, "objects.xml"))
    assert catalog.format == "omm-xml"
    _assert_same_as_tle(catalog, tle)
    assert [entry.line for entry in catalog.entries] == [starts[0], starts[1], starts[4], starts[5]]
    assert [err.line for err in catalog.errors] == [starts[2], starts[3]]
    assert f"XML (file line {starts[2] + 3})" in catalog.errors[0].reason
    assert catalog.errors[1].reason.startswith(
        "no <tleParameters> in the <omm> element"
    )  # not "'NoneType' ..."
    assert (catalog.errors[1].norad_id, catalog.errors[1].name) == (
        None,
        rows[0]["OBJECT_NAME"],
    )  # the id was in it


def test_duplicates_keep_the_latest_epoch(tmp_path):
    objects = {
        "OLD": dict(satnum=5, epoch="22020.00000000"),
        "NEW": dict(satnum=5, epoch="22022.50000000"),
        "OTHER": dict(satnum=11),
        "OLDER": dict(satnum=5, epoch="22019.00000000"),
    }
    catalog = read_catalog(_write(tmp_path, _three_line(objects)))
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
    return read_catalog(_write(tmp_path, _three_line(objects)))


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
    l1, l2 = _tle(5)
    lines = [
        "0 VANGUARD 1",
        l1,
        l2[:-1] + str((int(l2[-1]) + 1) % 10),
        *_three_line({"ISS (ZARYA)": OBJECTS["ISS (ZARYA)"]}),
    ]
    catalog = read_catalog(_write(tmp_path, lines))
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
        _write(
            tmp_path, _three_line({f"FENGYUN 1C DEB {k}": dict(satnum=29000 + k) for k in range(8)})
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
    l1, l2 = _tle(5)
    path = _write(tmp_path, ["0 BROKEN", l1, l2[:-1] + str((int(l2[-1]) + 1) % 10)], "bad.txt")
    with pytest.raises(CatalogError, match=r"no usable record.*line 1: line 2 checksum"):
        read_catalog(path)
    with pytest.raises(CatalogError, match="cannot read"):
        read_catalog(tmp_path)  # a directory
