"""The TLE and 3LE reader (tradespace.mission.tle): checksums, malformed records skipped with their
line numbers, undecodable bytes, plain TLE against 3LE."""

from __future__ import annotations

import numpy as np
from catalog_files import three_line, tle_checksum, tle_lines, write_catalog

from tradespace.mission.catalog import read_catalog


def test_the_checksum_table_counts_digits_and_minus_signs_only():
    """tle.checksum (one translated pass over the line) against the rule written out: the
    digits' values plus 1 per '-', mod 10, of the first 68 columns, whatever else the line holds."""
    import random

    from tradespace.mission.tle import checksum

    rnd = random.Random(0)
    chars = "0123456789- .+ABCxyz\u00e9\u4e2d\ufffd"
    for _ in range(5000):
        line = "".join(rnd.choice(chars) for _ in range(rnd.randint(0, 75)))
        assert checksum(line) == int(tle_checksum(line[:68]))


def test_tle_helper_reproduces_a_real_record():
    # The real VANGUARD 1 lines of the shared file (checksums 0 and 3).
    assert tle_lines(5) == (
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

    add("0 ALPHA", *tle_lines(10001))
    l1, l2 = tle_lines(10002)
    add("0 BAD CHECKSUM", l1, l2[:-1] + str((int(l2[-1]) + 4) % 10), expect="checksum")
    add("BETA", *tle_lines(10003))  # a name line without the '0 ' prefix is fine
    lines.append("")  # blank lines are ignored
    add("0 TRUNCATED", tle_lines(10004)[0], expect="truncated")
    add("### garbage ###", expect="dangling")
    add("0 GAMMA", *tle_lines(10005))
    l1, l2 = tle_lines(10006)
    l2 = l2[:8] + "  ab.cde" + l2[16:68]
    add("0 NON NUMERIC", l1, l2 + tle_checksum(l2), expect="inclination")
    add("0 JWST-LIKE", *tle_lines(10007, ecc="9884983", n=0.01958082, rev=27), expect="SGP4")
    add("0 DECAYED", *tle_lines(10008, ecc="0001000", n=18.5), expect="decayed")
    add(
        "0 EQUATORIAL",
        *tle_lines(10015, incl=0.0050, ecc="0002000", n=1.00270000),
        expect="equatorial",
    )
    l1, l2 = tle_lines(10009)
    add("0 SHORT LINE", l1[:50], l2, expect="columns")
    add("0 MISMATCH", tle_lines(10010)[0], tle_lines(10011)[1], expect="differ")
    add("0 DELTA", *tle_lines(10012))
    add(None, None, tle_lines(10013)[1], expect="line 2 without")  # a lone line 2
    add("0 EPSILON", *tle_lines(10014))
    path = write_catalog(
        tmp_path, [x + "  " for x in lines], newline="\r\n"
    )  # CRLF, trailing blanks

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
    clean = read_catalog(
        write_catalog(tmp_path, three_line({"X": dict(satnum=10001)}), "clean.txt")
    )
    np.testing.assert_array_equal(
        catalog.entries[0].elements.as_array(), clean.entries[0].elements.as_array()
    )


def test_undecodable_bytes_cost_only_their_record(tmp_path):
    text = "\n".join(three_line()).encode()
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
    three = read_catalog(write_catalog(tmp_path, three_line(), "three.txt"))
    two_lines = [line for line in three_line() if not line.startswith("0 ")]
    two = read_catalog(
        write_catalog(tmp_path, ["", *two_lines[:2], "not a TLE line", *two_lines[2:]], "two.tle")
    )
    assert two.format == "tle"
    assert [entry.name for entry in two.entries] == [""] * 4
    assert [entry.line for entry in two.entries] == [2, 5, 7, 9]
    assert [(err.line, "not a TLE line" in err.reason) for err in two.errors] == [(4, True)]
    for a, b in zip(two.entries, three.entries, strict=True):
        assert (a.norad_id, a.epoch) == (b.norad_id, b.epoch)
        np.testing.assert_array_equal(a.elements.as_array(), b.elements.as_array())


def test_an_epoch_day_outside_the_year_is_a_malformed_record(tmp_path):
    """Day-of-year 400, 000 and 366 of a non-leap year do not roll over into another date: the
    record is skipped as malformed; day 366 of a leap year and day 365.99999999 are read."""
    cases = {  # name: (epoch field, accepted)
        "DAY 400": ("22400.50000000", False),
        "DAY 000": ("22000.50000000", False),
        "DAY 366 OF 2022": ("22366.50000000", False),
        "DAY 366 OF 2020": ("20366.50000000", True),
        "LAST INSTANT": ("22365.99999999", True),
        "DAY 366 OF 1996": ("96366.25000000", True),
        "DAY 366 OF 1997": ("97366.25000000", False),
    }
    lines = []
    for k, (name, (epoch, _)) in enumerate(cases.items()):
        lines += [f"0 {name}", *tle_lines(20001 + k, epoch=epoch)]
    catalog = read_catalog(write_catalog(tmp_path, lines))
    assert [entry.name for entry in catalog.entries] == [n for n, (_, ok) in cases.items() if ok]
    assert [err.name for err in catalog.errors] == [n for n, (_, ok) in cases.items() if not ok]
    for err in catalog.errors:
        assert err.kind == "malformed" and "epoch day" in err.reason, err
    by_name = {entry.name: entry for entry in catalog.entries}
    assert by_name["DAY 366 OF 2020"].epoch.startswith("2020-12-31T12:00:00")
    assert by_name["LAST INSTANT"].epoch.startswith("2022-12-31T23:59:59")


def test_control_characters_in_a_name_line_are_blanks(tmp_path):
    """A 3LE name cannot carry a control character (a carriage return, a form feed) into a file or
    a table: each run of them becomes one space."""
    lines = ["0 ISS\r(ZARYA)\x0c\x1b[2J  X", *tle_lines(25544)]
    (entry,) = read_catalog(write_catalog(tmp_path, lines)).entries
    assert entry.name == "ISS (ZARYA) [2J  X"
