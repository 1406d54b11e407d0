"""The CCSDS OMM readers (CSV, XML): record by record through ``sgp4.omm.initialize``.

* CSV: a header row (names stripped of quotes and blanks, upper-cased), one object per row; a
  record starts at its row's line (for the rare quoted field spanning lines, the row's last line).
* XML: each ``<omm>`` element is cut out and parsed on its own, so one broken element costs one
  record, not the file; a record starts at the line of its ``<omm`` start tag.

Every record needs ``_OMM_REQUIRED`` (the fields that shape the orbit, numeric where they are
numbers); identification-only fields sgp4 reads are filled in when absent (``_OMM_DEFAULTS``).
``OBJECT_NAME`` is read through :func:`tradespace.mission.tle.printable_name` (one line: an XML
``&#10;`` is a space).
"""

from __future__ import annotations

import csv
import io
import re
from xml.etree import ElementTree

from sgp4 import omm as sgp4_omm
from sgp4.api import Satrec

from tradespace.mission.records import (
    CatalogEntry,
    RecordError,
    _Reject,
    clip,
    one_line,
    sgp4_entry,
)
from tradespace.mission.tle import printable_name

OMM_CSV_KEYS = frozenset({"OBJECT_NAME", "NORAD_CAT_ID", "MEAN_MOTION"})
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

_OMM_START = re.compile(r"<omm\b")
_OMM_END = re.compile(r"</omm\s*>")
_OMM_SECTIONS = ("segment", "metadata", "data", "meanElements", "tleParameters")


def read_omm_csv(text: str) -> tuple[list[CatalogEntry], list[RecordError]]:
    """Entries and errors of an OMM CSV text (header row, one object per row)."""
    body = text.lstrip()
    offset = text[: len(text) - len(body)].count("\n")  # blank lines before the header
    reader = sgp4_omm.parse_csv(io.StringIO(body))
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
        printable_name(name) if isinstance(name, str) else ""
    )


def read_omm_xml(text: str) -> tuple[list[CatalogEntry], list[RecordError]]:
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
            entries.append(_omm_entry(_xml_fields(text[begin : end.end()], line), line))
        except _Reject as exc:
            errors.append(
                RecordError(line, str(exc), *_xml_identity(text[begin:following]), exc.kind)
            )
    return entries, errors


def _xml_fields(chunk: str, line: int) -> dict:
    """The fields of one ``<omm>`` element's text ``chunk`` (starting at file line ``line``)."""
    if "\ufffd" in chunk:
        raise _Reject("undecodable bytes (not UTF-8) in the <omm> element")
    try:
        fields = next(sgp4_omm.parse_xml(io.StringIO(chunk)), None)
    except ElementTree.ParseError as exc:
        where = f" (file line {line + exc.position[0] - 1})" if exc.position else ""
        raise _Reject(f"malformed OMM XML{where}: {one_line(exc)}") from None
    except Exception as exc:  # a missing <data>, <meanElements> or <tleParameters>
        absent = [tag for tag in _OMM_SECTIONS if not re.search(rf"<(\w+:)?{tag}\b", chunk)]
        raise _Reject(
            f"no <{absent[0]}> in the <omm> element (SGP4 needs its mean elements, mean-motion "
            "derivatives and B*)"
            if absent
            else f"malformed OMM XML: {one_line(exc)}"
        ) from None
    if fields is None:
        raise _Reject("no <segment> in the <omm> element")
    return fields


def _xml_identity(chunk: str) -> tuple[int | None, str]:
    """(NORAD id or None, name) from the raw text of a rejected <omm> element."""
    norad = re.search(r"<(?:\w+:)?NORAD_CAT_ID>\s*(\d+)\s*<", chunk)
    name = re.search(r"<(?:\w+:)?OBJECT_NAME>([^<]*)<", chunk)
    return (int(norad.group(1)) if norad else None), (printable_name(name.group(1)) if name else "")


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
            raise _Reject(f"{key} {clip(f[key])} is not a number") from None
    if not f["NORAD_CAT_ID"].isdigit():
        raise _Reject(f"NORAD_CAT_ID {clip(f['NORAD_CAT_ID'])} is not a number")
    norad = int(f["NORAD_CAT_ID"])
    if norad > _MAX_SGP4_SATNUM:  # sgp4init only takes Alpha-5 numbers; the id is kept here
        f["NORAD_CAT_ID"] = "0"
    f["EPOCH"] = _omm_epoch(f["EPOCH"])
    sat = Satrec()
    try:
        sgp4_omm.initialize(sat, f)
    except Exception as exc:  # a non-integer EPHEMERIS_TYPE, an impossible date, ...
        raise _Reject(f"sgp4 cannot initialise the OMM record: {one_line(exc)}") from None
    return sgp4_entry(sat, printable_name(f.get("OBJECT_NAME", "")), norad, line)


def _omm_epoch(epoch: str) -> str:
    """An OMM EPOCH in the form sgp4.omm expects ('%Y-%m-%dT%H:%M:%S.%f'): no 'Z', a fraction."""
    epoch = epoch.rstrip("Zz")
    if "." not in epoch:
        return epoch + ".0"
    whole, frac = epoch.split(".", 1)
    return f"{whole}.{frac[:6]}"
