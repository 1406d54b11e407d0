"""The TLE and 3LE reader: record by record through ``Satrec.twoline2rv``, resyncing after a bad one.

A ``tle`` file is pairs of lines ``1 ``/``2 ``; any other line is an error. A ``3le`` file puts a
name line (optionally ``0 NAME``, the Space-Track form) before each pair; a name line not followed
by a line 1 is a dangling name (an error), and a pair without a name is accepted with
``name = ''``. A record starts at its name line (3LE) or its line 1 (TLE).

Checks on each record, beyond what ``sgp4`` checks: line lengths (69 columns after trailing
whitespace is removed), both checksums (mod 10, digits plus 1 per ``-``), equal catalog numbers on
lines 1 and 2, every numeric field numeric, an epoch day of the year within the year (1 ≤ day <
366, or < 367 in a leap year: day 400, 000, or 366 of a common year is malformed, not rolled over into
another date), inclination in [0°, 180°], a positive mean motion. A reason that concerns another
line of the record names it, e.g. ``line 2 (file line 17): ...``.

Names (3LE name lines, OMM ``OBJECT_NAME``) are read through :func:`printable_name`: every run of
control characters is one space, so a name is always one line.
"""

from __future__ import annotations

import re

from sgp4.api import Satrec

from tradespace.mission.records import CatalogEntry, RecordError, _Reject, clip, sgp4_entry

_IMPLIED_EXP = re.compile(r"[+-]?\d{1,5}[+-]\d")  # TLE ' 15609-3' = 0.15609e-3
_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f]+")
_ALPHA5 = re.compile(r"[0-9A-HJ-NP-Z]\d{4}")
# checksum values per byte: a digit its value, '-' 1, anything else 0 (a table, so that a line's
# checksum is one C-level pass: the sum of its translated bytes)
_CHECKSUM_VALUES = bytes(
    int(chr(b)) if chr(b).isdigit() and b < 128 else 1 if chr(b) == "-" else 0 for b in range(256)
)

# (TLE line, slice, field name, kind) of every numeric field checked before sgp4 sees it.
_TLE_FIELDS = (
    (1, slice(18, 20), "epoch year", "digits"),
    (1, slice(20, 32), "epoch day", "float"),
    (1, slice(33, 43), "mean motion derivative", "float"),
    (1, slice(44, 52), "mean motion second derivative", "exp"),
    (1, slice(53, 61), "BSTAR", "exp"),
    (2, slice(8, 16), "inclination", "float"),
    (2, slice(17, 25), "right ascension of the node", "float"),
    (2, slice(26, 33), "eccentricity", "digits"),
    (2, slice(34, 42), "argument of perigee", "float"),
    (2, slice(43, 51), "mean anomaly", "float"),
    (2, slice(52, 63), "mean motion", "float"),
)


def printable_name(text: str) -> str:
    """A catalog name on one line: every run of control characters (C0, DEL and C1: newlines, tabs,
    carriage returns, escapes) becomes one space; leading and trailing blanks are dropped."""
    return _CONTROL.sub(" ", text).strip()


def _norad_of(line1: str) -> int | None:
    """The catalog number in TLE line 1 columns 3-7, if it is one (plain digits)."""
    field = line1[2:7].strip()
    return int(field) if field.isdigit() else None


def line1_counts(text: str) -> tuple[int, int]:
    """(named, bare): the line 1s of ``text`` after a name line, and after a line 2 or first.

    A file is ``3le`` when named > bare, ``tle`` otherwise (neither when both are 0).
    """
    named = bare = 0
    previous = None
    for line in text.split("\n"):
        line = line.rstrip()
        if not line:
            continue
        if line.startswith("1 "):
            if previous is None or previous.startswith("2 "):
                bare += 1
            else:
                named += 1
        previous = line
    return named, bare


def read_tle(text: str, three_line: bool) -> tuple[list[CatalogEntry], list[RecordError]]:
    """Entries and errors of a TLE (``three_line`` False) or 3LE text; resyncs after bad records."""
    lines = [(k + 1, s) for k, s in enumerate(line.rstrip() for line in text.split("\n")) if s]
    entries: list[CatalogEntry] = []
    errors: list[RecordError] = []
    i, count = 0, len(lines)
    while i < count:
        start, s = lines[i]
        if s.startswith("1 "):
            name, j = "", i
        elif s.startswith("2 "):
            errors.append(RecordError(start, "line 2 without a line 1 before it"))
            i += 1
            continue
        elif three_line and i + 1 < count and lines[i + 1][1].startswith("1 "):
            name, j = printable_name(s.removeprefix("0 ")), i + 1
        else:
            what = (
                "a dangling name line (no TLE line 1 follows)" if three_line else "not a TLE line"
            )
            errors.append(RecordError(start, f"{clip(s)} is {what}"))
            i += 1
            continue
        if j + 1 >= count or not lines[j + 1][1].startswith("2 "):
            where = f" (file line {lines[j][0]})" if j != i else ""
            errors.append(
                RecordError(start, f"line 1{where} is not followed by a line 2: truncated record")
            )
            i = j + 1
            continue
        (n1, l1), (n2, l2) = lines[j], lines[j + 1]
        try:
            if "\ufffd" in name:
                raise _Reject("undecodable bytes (not UTF-8) in the name line")
            check_tle(l1, l2, n1, n2)
            try:
                sat = Satrec.twoline2rv(l1, l2)
            except Exception as exc:  # sgp4's own parser; our checks should leave nothing for it
                raise _Reject(f"sgp4 cannot parse the record: {exc}") from None
            entries.append(sgp4_entry(sat, name, sat.satnum, start))
        except _Reject as exc:
            errors.append(RecordError(start, str(exc), _norad_of(l1), name, exc.kind))
        i = j + 2
    return entries, errors


def check_tle(l1: str, l2: str, n1: int, n2: int) -> None:
    """Raise _Reject unless lines 1 and 2 (file lines n1, n2) are a well-formed TLE pair."""
    for k, line, n in ((1, l1, n1), (2, l2, n2)):
        where = f"line {k} (file line {n})"
        if "\ufffd" in line:
            raise _Reject(f"{where}: undecodable bytes (not UTF-8)")
        if len(line) != 69:
            raise _Reject(f"{where} has {len(line)} columns, not 69")
        digit = line[68]
        if not digit.isdigit():
            raise _Reject(f"{where}: checksum column {digit!r} is not a digit")
        computed = checksum(line)
        if int(digit) != computed:
            raise _Reject(
                f"line {k} checksum {digit} does not match computed {computed} (file line {n})"
            )
    if not _ALPHA5.fullmatch(l1[2:7].replace(" ", "0")):
        raise _Reject(f"line 1 (file line {n1}): catalog number {l1[2:7]!r} is not a number")
    if l1[2:7] != l2[2:7]:
        raise _Reject(
            f"catalog numbers differ: line 1 has {l1[2:7].strip()!r}, line 2 {l2[2:7].strip()!r}"
        )
    _check_fields(l1, l2, n1, n2)
    _check_epoch_day(l1, n1)
    inclination = float(l2[8:16])
    if not 0.0 <= inclination <= 180.0:
        raise _Reject(
            f"line 2 (file line {n2}): inclination {inclination:g} deg is outside [0, 180]"
        )
    if float(l2[52:63]) <= 0.0:
        raise _Reject(
            f"line 2 (file line {n2}): mean motion {l2[52:63].strip()} rev/day is not positive"
        )


def _check_fields(l1: str, l2: str, n1: int, n2: int) -> None:
    """Raise _Reject at the first numeric field of ``_TLE_FIELDS`` that is not a number."""
    for k, cols, field, kind in _TLE_FIELDS:
        value = (l1 if k == 1 else l2)[cols]
        if kind == "float":
            try:
                float(value)
                ok = True
            except ValueError:
                ok = False
        elif kind == "exp":
            ok = _IMPLIED_EXP.fullmatch(value.strip()) is not None
        else:
            ok = value.replace(" ", "0").isdigit()
        if not ok:
            raise _Reject(
                f"line {k} (file line {n1 if k == 1 else n2}): {field} {value.strip()!r} "
                f"is not a number"
            )


def _check_epoch_day(l1: str, n1: int) -> None:
    """Raise _Reject unless line 1's epoch day (columns 21-32) lies in its year (columns 19-20:
    57-99 are 1957-1999, 00-56 are 2000-2056, as sgp4 reads them): 1 ≤ day < 366 (367 in a leap
    year), its fraction of a day included."""
    yy = int(l1[18:20].replace(" ", "0"))
    year = 1900 + yy if yy >= 57 else 2000 + yy
    days = 366 if year % 4 == 0 and (year % 100 != 0 or year % 400 == 0) else 365
    day = float(l1[20:32])
    if not 1.0 <= day < days + 1:
        raise _Reject(
            f"line 1 (file line {n1}): epoch day {l1[20:32].strip()} is not a day of {year} "
            f"(1 to {days}.99...)"
        )


def checksum(line: str) -> int:
    """TLE checksum of a line's first 68 columns: digits plus 1 per '-', mod 10."""
    return sum(line[:68].encode("ascii", "replace").translate(_CHECKSUM_VALUES)) % 10
