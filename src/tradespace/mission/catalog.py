"""Target catalogs: TLE, 3LE and CCSDS OMM (CSV, XML) files read into mean orbital elements.

:func:`read_catalog` detects the format from the content (not the extension), parses every record
through ``sgp4`` (``Satrec.twoline2rv`` for TLE/3LE, ``sgp4.omm.parse_csv``/``parse_xml`` +
``sgp4.omm.initialize`` for OMM) and returns a :class:`Catalog`. A malformed record never stops
the file: it becomes a :class:`RecordError` and reading resumes at the next record. Only a file
that is unusable as a whole (missing, unreadable, empty, binary, of unknown format, or without a
single usable record) raises :class:`CatalogError`.

Formats (detected in this order):

* ``omm-xml``: text starting with ``<`` that contains ``<omm`` or ``ndm``. Each ``<omm>`` element
  is cut out and parsed on its own, so one broken element costs one record, not the file.
* ``omm-csv``: a header row naming OBJECT_NAME, NORAD_CAT_ID or MEAN_MOTION.
* ``tle`` / ``3le``: lines starting ``1 `` / ``2 ``. It is ``3le`` when most line-1s follow a name
  line (optionally ``0 NAME``, the Space-Track form), ``tle`` otherwise. In a ``tle`` file any
  other line is an error; in a ``3le`` file a line that is not followed by a line 1 is a dangling
  name (an error), and a pair without a name is accepted with ``name = ''``.

Line numbers (``CatalogEntry.line``, ``RecordError.line``) are 1-based file lines where the record
starts: the name line (3LE) or line 1 (TLE); the row's line (OMM CSV; for the rare quoted field
spanning lines, the row's last line); the line of the ``<omm`` start tag (OMM XML). A reason that
concerns another line of the record names it, e.g. ``line 2 (file line 17): ...``.

Checks on TLE records, beyond what ``sgp4`` checks: line lengths (69 columns after trailing
whitespace is removed), both checksums (mod 10, digits plus 1 per ``-``), equal catalog numbers on
lines 1 and 2, every numeric field numeric, inclination in [0°, 180°]. After initialisation
``Satrec.error`` must be 0 (sgp4init: e outside [0, 1), decayed, ...), e must lie in [0, 1) and
both a and the perigee radius a(1 − e) must exceed ``R_EARTH`` (else "decayed or sub-surface"). Text is decoded as UTF-8
with ``errors='replace'``; records touched by undecodable bytes are errors. CRLF, blank lines, a
BOM and trailing whitespace are accepted everywhere.

Duplicate NORAD ids: ``entries`` holds one element set per object, the one with the latest epoch
(equal epochs: the later record in the file). Each superseded record is listed in ``errors`` with
a ``duplicate NORAD id`` reason, so every record of the file is in exactly one of the two lists.

Mean elements. TLE and OMM element sets are SGP4 mean elements: Brouwer-type, with the mean
motion given in Kozai's convention. Here n is SGP4's un-Kozai'd (Brouwer) mean motion
``no_unkozai`` (the compiled ``Satrec`` does not expose it; it is recovered exactly from
``Satrec.a = (no_unkozai·tumin)^(-2/3)`` as n = xke·a^(-3/2)), then a = (μ/n²)^(1/3) with
μ = ``MU_EARTH`` (EGM2008), and e, i, Ω, ω, M = ``ecco``, ``inclo``, ``nodeo``, ``argpo``, ``mo``.
SGP4 itself uses WGS-72 (μ = 398600.8 km³/s²): this a is smaller than SGP4's own ``Satrec.a`` by
the constant factor (μ_EGM2008/μ_WGS72)^(1/3) − 1 = −3.0e-7 (measured −2.998e-7 on every object
of the shared 2022 catalog; ~2 m at 7000 km).

These elements are taken as the mean elements of the project's secular-J2 model. That is an
approximation, acceptable for ranking targets and choosing a chief, not for precise ephemerides
(for those, propagate with SGP4 and convert the osculating state). SGP4's mean elements are defined
by SGP4's own theory (Brouwer with a Kozai-convention mean motion, J3 long-period terms, drag,
lunar-solar terms in deep space) and fitted to observations, not by first-order secular-J2
averaging. Such definitions differ at order J2·(R/a)² ≈ 1e-3 relative, which is kilometres in a.
Measured on the shared 2022 catalog (810 near-Earth objects, |B*| ≤ 1e-3), against the
one-orbit time average of the osculating elements along SGP4's own trajectory (the project's
notion of "mean", cf. ``tradespace.flight.one_orbit_means``):

* a: median 1.0e-6 relative (~7 m), 90 % within 2.7e-6, worst 3.9e-4 (objects decaying under
  drag). The Kozai mean motion instead would be off by a median 3.9e-4 (~2.8 km), which is why
  ``no_unkozai`` is used.
* e, ω: SGP4 adds a J3 long-period term to the eccentricity vector, Δ(e sin ω) =
  −½ (J3/J2)(R/p) sin i ≈ +1.2e-3 (R/p) sin i, that the J2-only model lacks: the averaged e-vector sits
  a median 1.0e-3 from (ecco, argpo). So for near-circular objects (e ≲ 1e-2) e and ω are only
  meaningful to ~1e-3; with that term removed the two agree to ~3e-6.
* i: ~1e-5 deg. SGP4's secular dΩ/dt and dω/dt differ from ``orbits.secular_rates`` of these
  elements by ~3e-3 relative (SGP4's J2², J4 terms and WGS-72's J2).
* Deep space (SDP4, period ≥ 225 min): lunar-solar periodic terms move the osculating orbit much
  more; at epoch SGP4's radius leaves [a(1−e), a(1+e)] by up to 5,840 km (VELA 3, e = 0.78).

Speed: the shared 23,939-object 3LE file reads in ~1.6 s on the 2-core development machine, of
which ~1.1 s is the validation in ~23,900 ``OrbitalElements`` constructions.
"""

from __future__ import annotations

import csv
import fnmatch
import io
import re
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import datetime, timedelta
from os import PathLike
from xml.etree import ElementTree

from sgp4 import omm
from sgp4.api import SGP4_ERRORS, Satrec

from tradespace.constants import MU_EARTH
from tradespace.errors import TradespaceError
from tradespace.orbits import OrbitalElements, physical_issues

FORMATS: tuple[str, ...] = ("tle", "3le", "omm-csv", "omm-xml")

_OMM_CSV_KEYS = frozenset({"OBJECT_NAME", "NORAD_CAT_ID", "MEAN_MOTION"})
# Fields sgp4.omm.initialize needs that shape the orbit; a record lacking one is an error.
_OMM_NUMERIC = (
    "MEAN_MOTION",
    "ECCENTRICITY",
    "INCLINATION",
    "RA_OF_ASC_NODE",
    "ARG_OF_PERICENTER",
    "MEAN_ANOMALY",
    "BSTAR",
    "MEAN_MOTION_DOT",
    "MEAN_MOTION_DDOT",
)
_OMM_REQUIRED = ("NORAD_CAT_ID", "EPOCH") + _OMM_NUMERIC
# Identification-only fields sgp4.omm.initialize reads; filled in when a file omits them.
_OMM_DEFAULTS = (
    ("CLASSIFICATION_TYPE", "U"),
    ("OBJECT_ID", ""),
    ("EPHEMERIS_TYPE", "0"),
    ("ELEMENT_SET_NO", "999"),
    ("REV_AT_EPOCH", "0"),
)
_MAX_SGP4_SATNUM = 339999  # the largest Alpha-5 catalog number sgp4init accepts

_IMPLIED_EXP = re.compile(r"[+-]?\d{1,5}[+-]\d")  # TLE ' 15609-3' = 0.15609e-3
_ALPHA5 = re.compile(r"[0-9A-HJ-NP-Z]\d{4}")
_OMM_START = re.compile(r"<omm\b")
_OMM_END = re.compile(r"</omm\s*>")
# checksum values per byte: a digit its value, '-' 1, anything else 0 (a table, so that a line's
# checksum is one C-level pass: the sum of its translated bytes)
_CHECKSUM_VALUES = bytes(
    int(chr(b)) if chr(b).isdigit() and b < 128 else 1 if chr(b) == "-" else 0 for b in range(256)
)
_J2000 = datetime(2000, 1, 1)
_JD_J2000 = 2451544.5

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


@dataclass(frozen=True)
class CatalogEntry:
    """One object of a catalog: its identity, epoch and mean elements (SI: a m, angles rad)."""

    name: str  # object name ('' when the format has none, e.g. plain 2-line TLE)
    norad_id: int  # NORAD catalog number
    epoch: (
        str  # element-set epoch, ISO 8601 UTC to the millisecond, e.g. '2022-01-22T13:23:06.236Z'
    )
    elements: OrbitalElements  # mean elements at the epoch (see the module docstring)
    line: int  # 1-based file line where the record starts (see the module docstring)


@dataclass(frozen=True)
class RecordError:
    """A record that is not in ``Catalog.entries``: where it starts (1-based line) and why."""

    line: int
    reason: str  # one line, e.g. "line 2 checksum 7 does not match computed 3"
    norad_id: int | None = None  # when the record still says whose it is
    name: str = ""
    kind: str = "malformed"  # or "superseded" (an older element set of an object), "not flyable" (see physical_issues)


@dataclass
class Catalog:
    """The usable entries of a catalog file and one :class:`RecordError` per other record."""

    path: str
    format: str  # one of FORMATS: 'tle', '3le', 'omm-csv', 'omm-xml'
    entries: list[CatalogEntry]
    errors: list[RecordError]


class CatalogError(TradespaceError):
    """The file as a whole is unusable: missing, unreadable, unknown format, or no usable record."""


class _Reject(Exception):
    """Internal: one record is malformed or not flyable; the message is the RecordError reason."""

    def __init__(self, reason: str, kind: str = "malformed"):
        super().__init__(reason)
        self.kind = kind


def _norad_of(line1: str) -> int | None:
    """The catalog number in TLE line 1 columns 3-7, if it is one (plain digits)."""
    field = line1[2:7].strip()
    return int(field) if field.isdigit() else None


# ----- reading ----------------------------------------------------------------------------------


def read_catalog(path: str | PathLike) -> Catalog:
    """Read a TLE, 3LE, OMM CSV or OMM XML catalog file (format detected from its content)."""
    shown = str(path)
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except FileNotFoundError:
        raise CatalogError(f"catalog file {shown} does not exist") from None
    except OSError as exc:
        raise CatalogError(f"cannot read catalog file {shown}: {exc.strerror or exc}") from None
    text = raw.decode("utf-8", errors="replace")
    text = text.removeprefix("\ufeff")
    if not text.strip():
        raise CatalogError(f"catalog file {shown} is empty")
    if "\x00" in text[:4096]:
        raise CatalogError(f"catalog file {shown} is binary data (NUL bytes), not a text catalog")
    fmt = _detect(text, shown)
    if fmt == "omm-xml":
        parsed, errors = _read_omm_xml(text)
    elif fmt == "omm-csv":
        parsed, errors = _read_omm_csv(text)
    else:
        parsed, errors = _read_tle(text, three_line=fmt == "3le")
    entries, superseded = _latest_per_object(parsed)
    errors = sorted(errors + superseded, key=lambda err: err.line)
    if not entries:
        if not errors:
            raise CatalogError(f"no records in catalog file {shown} ({fmt})")
        first = errors[0]
        raise CatalogError(
            f"no usable record in catalog file {shown} ({fmt}): {len(errors)} malformed, "
            f"the first at line {first.line}: {first.reason}"
        )
    return Catalog(path=shown, format=fmt, entries=entries, errors=errors)


def _detect(text: str, shown: str) -> str:
    """The catalog format of ``text`` (one of FORMATS), or CatalogError."""
    stripped = text.lstrip()
    if stripped.startswith("<"):
        low = stripped.lower()
        if "<omm" in low or "ndm" in low:
            return "omm-xml"
        raise CatalogError(f"catalog file {shown} is XML but not an OMM/NDM document")
    first_row = stripped.split("\n", 1)[0]
    header = {field.strip().strip('"').strip().upper() for field in first_row.split(",")}
    if header & _OMM_CSV_KEYS:
        return "omm-csv"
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
    if named + bare == 0:
        raise CatalogError(
            f"catalog file {shown} has an unknown format (no TLE lines, no OMM CSV "
            f"header, not OMM XML)"
        )
    return "3le" if named > bare else "tle"


def _read_tle(text: str, three_line: bool) -> tuple[list[CatalogEntry], list[RecordError]]:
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
            name, j = s.removeprefix("0 ").strip(), i + 1
        else:
            what = (
                "a dangling name line (no TLE line 1 follows)" if three_line else "not a TLE line"
            )
            errors.append(RecordError(start, f"{_clip(s)} is {what}"))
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
            _check_tle(l1, l2, n1, n2)
            try:
                sat = Satrec.twoline2rv(l1, l2)
            except Exception as exc:  # sgp4's own parser; our checks should leave nothing for it
                raise _Reject(f"sgp4 cannot parse the record: {exc}") from None
            entries.append(_entry(sat, name, sat.satnum, start))
        except _Reject as exc:
            errors.append(RecordError(start, str(exc), _norad_of(l1), name, exc.kind))
        i = j + 2
    return entries, errors


def _check_tle(l1: str, l2: str, n1: int, n2: int) -> None:
    """Raise _Reject unless lines 1 and 2 are a well-formed TLE pair (lengths, checksums, fields)."""
    for k, line, n in ((1, l1, n1), (2, l2, n2)):
        where = f"line {k} (file line {n})"
        if "\ufffd" in line:
            raise _Reject(f"{where}: undecodable bytes (not UTF-8)")
        if len(line) != 69:
            raise _Reject(f"{where} has {len(line)} columns, not 69")
        digit = line[68]
        if not digit.isdigit():
            raise _Reject(f"{where}: checksum column {digit!r} is not a digit")
        computed = _checksum(line)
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
    inclination = float(l2[8:16])
    if not 0.0 <= inclination <= 180.0:
        raise _Reject(
            f"line 2 (file line {n2}): inclination {inclination:g} deg is outside [0, 180]"
        )
    if float(l2[52:63]) <= 0.0:
        raise _Reject(
            f"line 2 (file line {n2}): mean motion {l2[52:63].strip()} rev/day is not positive"
        )


def _checksum(line: str) -> int:
    """TLE checksum of a line's first 68 columns: digits plus 1 per '-', mod 10."""
    return sum(line[:68].encode("ascii", "replace").translate(_CHECKSUM_VALUES)) % 10


def _read_omm_csv(text: str) -> tuple[list[CatalogEntry], list[RecordError]]:
    """Entries and errors of an OMM CSV text (header row, one object per row)."""
    body = text.lstrip()
    offset = text[: len(text) - len(body)].count("\n")  # blank lines before the header
    reader = omm.parse_csv(io.StringIO(body))
    if reader.fieldnames:
        reader.fieldnames = [name.strip().strip('"').strip().upper() for name in reader.fieldnames]
    entries: list[CatalogEntry] = []
    errors: list[RecordError] = []
    while True:
        try:
            row = next(reader)
        except StopIteration:
            break
        except csv.Error as exc:
            errors.append(RecordError(offset + reader.line_num, f"malformed CSV row: {exc}"))
            continue
        line = offset + reader.line_num
        try:
            if None in row:
                raise _Reject(f"row has {len(row[None])} more field(s) than the header")
            if any("\ufffd" in value for value in row.values() if isinstance(value, str)):
                raise _Reject("undecodable bytes (not UTF-8) in the row")
            entries.append(_omm_entry(row, line))
        except _Reject as exc:
            errors.append(RecordError(line, str(exc), *_omm_identity(row), exc.kind))
    return entries, errors


def _omm_identity(fields: dict | None) -> tuple[int | None, str]:
    """(NORAD id or None, name) of an OMM record, as far as it can be read."""
    if not fields:
        return None, ""
    norad = str(fields.get("NORAD_CAT_ID") or "").strip()
    name = fields.get("OBJECT_NAME")
    return (int(norad) if norad.isdigit() else None), (
        name.strip() if isinstance(name, str) else ""
    )


def _read_omm_xml(text: str) -> tuple[list[CatalogEntry], list[RecordError]]:
    """Entries and errors of an OMM XML text: each ``<omm>`` element is parsed on its own."""
    entries: list[CatalogEntry] = []
    errors: list[RecordError] = []
    starts = [m.start() for m in _OMM_START.finditer(text)]
    line, counted = 1, 0
    for k, begin in enumerate(starts):
        line += text.count("\n", counted, begin)
        counted = begin
        end = _OMM_END.search(text, begin)
        following = starts[k + 1] if k + 1 < len(starts) else len(text)
        try:
            if end is None or end.start() > following:
                raise _Reject(
                    "unterminated <omm> element (no </omm> before the next <omm> or the end)"
                )
            chunk = text[begin : end.end()]
            if "\ufffd" in chunk:
                raise _Reject("undecodable bytes (not UTF-8) in the <omm> element")
            try:
                fields = next(omm.parse_xml(io.StringIO(chunk)), None)
            except ElementTree.ParseError as exc:
                where = f" (file line {line + exc.position[0] - 1})" if exc.position else ""
                raise _Reject(f"malformed OMM XML{where}: {_one_line(exc)}") from None
            except Exception as exc:  # a missing <data>, <meanElements> or <tleParameters>
                absent = [tag for tag in _OMM_SECTIONS if not re.search(rf"<(\w+:)?{tag}\b", chunk)]
                raise _Reject(
                    f"no <{absent[0]}> in the <omm> element (SGP4 needs its mean elements, mean-motion "
                    "derivatives and B*)"
                    if absent
                    else f"malformed OMM XML: {_one_line(exc)}"
                ) from None
            if fields is None:
                raise _Reject("no <segment> in the <omm> element")
            entries.append(_omm_entry(fields, line))
        except _Reject as exc:
            errors.append(
                RecordError(line, str(exc), *_xml_identity(text[begin:following]), exc.kind)
            )
    return entries, errors


_OMM_SECTIONS = ("segment", "metadata", "data", "meanElements", "tleParameters")


def _xml_identity(chunk: str) -> tuple[int | None, str]:
    """(NORAD id or None, name) from the raw text of a rejected <omm> element."""
    norad = re.search(r"<(?:\w+:)?NORAD_CAT_ID>\s*(\d+)\s*<", chunk)
    name = re.search(r"<(?:\w+:)?OBJECT_NAME>([^<]*)<", chunk)
    return (int(norad.group(1)) if norad else None), (name.group(1).strip() if name else "")


def _omm_entry(fields: dict, line: int) -> CatalogEntry:
    """CatalogEntry of one OMM record (CSV row or XML fields) via sgp4.omm.initialize."""
    f = {
        key: value.strip()
        for key, value in fields.items()
        if isinstance(key, str) and isinstance(value, str)
    }
    missing = [key for key in _OMM_REQUIRED if not f.get(key)]
    if missing:
        raise _Reject(f"missing OMM field(s): {', '.join(missing)}")
    for key, default in _OMM_DEFAULTS:
        if not f.get(key):
            f[key] = default
    for key in _OMM_NUMERIC:
        try:
            float(f[key])
        except ValueError:
            raise _Reject(f"{key} {_clip(f[key])} is not a number") from None
    if not f["NORAD_CAT_ID"].isdigit():
        raise _Reject(f"NORAD_CAT_ID {_clip(f['NORAD_CAT_ID'])} is not a number")
    norad = int(f["NORAD_CAT_ID"])
    if norad > _MAX_SGP4_SATNUM:  # sgp4init only takes Alpha-5 numbers; the id is kept here
        f["NORAD_CAT_ID"] = "0"
    f["EPOCH"] = _omm_epoch(f["EPOCH"])
    sat = Satrec()
    try:
        omm.initialize(sat, f)
    except Exception as exc:  # a non-integer EPHEMERIS_TYPE, an impossible date, ...
        raise _Reject(f"sgp4 cannot initialise the OMM record: {_one_line(exc)}") from None
    return _entry(sat, f.get("OBJECT_NAME", ""), norad, line)


def _omm_epoch(epoch: str) -> str:
    """An OMM EPOCH in the form sgp4.omm expects ('%Y-%m-%dT%H:%M:%S.%f'): no 'Z', a fraction."""
    epoch = epoch.rstrip("Zz")
    if "." not in epoch:
        return epoch + ".0"
    whole, frac = epoch.split(".", 1)
    return f"{whole}.{frac[:6]}"


def _entry(sat: Satrec, name: str, norad: int, line: int) -> CatalogEntry:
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
        raise _Reject(_one_line(exc)) from None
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


def _latest_per_object(parsed: list[CatalogEntry]) -> tuple[list[CatalogEntry], list[RecordError]]:
    """One entry per NORAD id (latest epoch, ties: the later record), in file order; the rest as errors."""
    best: dict[int, int] = {}
    superseded: list[RecordError] = []
    for k, entry in enumerate(parsed):
        j = best.get(entry.norad_id)
        if j is None:
            best[entry.norad_id] = k
            continue
        kept, dropped = (k, j) if entry.epoch >= parsed[j].epoch else (j, k)
        superseded.append(
            RecordError(
                parsed[dropped].line,
                f"duplicate NORAD id {entry.norad_id}: superseded "
                f"by the element set at line {parsed[kept].line} (epoch {parsed[kept].epoch})",
                entry.norad_id,
                parsed[dropped].name,
                "superseded",
            )
        )
        best[entry.norad_id] = kept
    return [parsed[k] for k in sorted(best.values())], superseded


def _clip(text: str, width: int = 40) -> str:
    """repr of a (possibly long) text, shortened to about ``width`` characters."""
    return repr(text if len(text) <= width else text[:width] + "...")


def _one_line(exc: BaseException) -> str:
    """An exception's message on one line."""
    return " ".join(str(exc).split()) or type(exc).__name__


# ----- queries ----------------------------------------------------------------------------------


def find_object(catalog: Catalog, query: str) -> CatalogEntry:
    """The entry named by ``query``: a NORAD id (all digits), else a case-insensitive name.

    A name matches exactly first, else as a unique substring. No match, or several, raise
    CatalogError (several: up to 5 candidates with their NORAD ids).
    """
    q = query.strip()
    if not q:
        raise CatalogError(f"empty object query for {catalog.path}")
    if q.isdigit():
        norad = int(q)
        for entry in catalog.entries:
            if entry.norad_id == norad:
                return entry
        raise CatalogError(
            _not_found(catalog, q, [e for e in catalog.errors if e.norad_id == norad])
        )
    key = q.casefold()
    matches = [entry for entry in catalog.entries if entry.name.casefold() == key]
    if not matches:
        matches = [entry for entry in catalog.entries if key in entry.name.casefold()]
    if len(matches) == 1:
        return matches[0]
    if not matches:
        raise CatalogError(
            _not_found(
                catalog,
                q,
                [e for e in catalog.errors if e.name.casefold() == key]
                or [e for e in catalog.errors if e.name and key in e.name.casefold()],
            )
        )
    shown = ", ".join(f"{entry.name} ({entry.norad_id})" for entry in matches[:5])
    more = f" and {len(matches) - 5} more" if len(matches) > 5 else ""
    raise CatalogError(
        f"{q!r} matches {len(matches)} objects in {catalog.path}: {shown}{more}; give the NORAD id"
    )


def _not_found(catalog: Catalog, query: str, skipped: list[RecordError]) -> str:
    """Why ``query`` names no usable entry: its records were skipped (where and why), or it is absent."""
    if not skipped:
        return f"no object {query!r} in {catalog.path}"
    shown = "; ".join(f"line {e.line}: {e.reason}" for e in skipped[:3])
    more = f" (and {len(skipped) - 3} more records)" if len(skipped) > 3 else ""
    return f"object {query!r} in {catalog.path} was skipped: {shown}{more}"


def filter_entries(
    entries: Iterable[CatalogEntry],
    a_range_m: tuple[float, float] | None = None,
    e_range: tuple[float, float] | None = None,
    name_pattern: str | None = None,
) -> list[CatalogEntry]:
    """Entries with lo < a < hi (m), lo < e < hi (both bounds exclusive) and a name matching
    ``name_pattern`` (case-insensitive fnmatch glob, e.g. 'COSMOS*', '*DEB*'); None: no condition.
    """
    a_lo, a_hi = a_range_m if a_range_m is not None else (-float("inf"), float("inf"))
    e_lo, e_hi = e_range if e_range is not None else (-float("inf"), float("inf"))
    pattern = name_pattern.casefold() if name_pattern is not None else None
    return [
        entry
        for entry in entries
        if a_lo < entry.elements.a < a_hi
        and e_lo < entry.elements.e < e_hi
        and (pattern is None or fnmatch.fnmatchcase(entry.name.casefold(), pattern))
    ]
