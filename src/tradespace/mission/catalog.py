"""Target catalogs: TLE, 3LE and CCSDS OMM (CSV, XML) files read into mean orbital elements.

:func:`read_catalog` detects the format from the content (not the extension), parses every record
through ``sgp4`` (the readers: :mod:`tradespace.mission.tle`, :mod:`tradespace.mission.omm`) and
returns a :class:`Catalog`. A malformed record never stops the file: it becomes a
:class:`RecordError` and reading resumes at the next record. Only a file that is unusable as a
whole (missing, unreadable, empty, binary, of unknown format, or without a single usable record)
raises :class:`CatalogError`.

Formats (detected in this order):

* ``omm-xml``: text starting with ``<`` that contains ``<omm`` or ``ndm``.
* ``omm-csv``: a header row naming OBJECT_NAME, NORAD_CAT_ID or MEAN_MOTION.
* ``tle`` / ``3le``: lines starting ``1 `` / ``2 ``. It is ``3le`` when most line-1s follow a name
  line, ``tle`` otherwise.

Line numbers (``CatalogEntry.line``, ``RecordError.line``) are 1-based file lines where the record
starts (per format: the readers' docstrings). Text is decoded as UTF-8 with ``errors='replace'``;
records touched by undecodable bytes are errors. CRLF, blank lines, a BOM and trailing whitespace
are accepted everywhere.

Duplicate NORAD ids: ``entries`` holds one element set per object, the one with the latest epoch
(equal epochs: the later record in the file). Each superseded record is listed in ``errors`` with
a ``duplicate NORAD id`` reason, so every record of the file is in exactly one of the two lists.

The elements are SGP4's mean elements taken as the secular-J2 model's
(:mod:`tradespace.mission.records`; how close they are: docs/mission.md, "Catalogs").
"""

from __future__ import annotations

import fnmatch
from collections.abc import Iterable
from dataclasses import dataclass
from os import PathLike

from tradespace.errors import TradespaceError
from tradespace.mission.omm import OMM_CSV_KEYS, read_omm_csv, read_omm_xml
from tradespace.mission.records import CatalogEntry, RecordError
from tradespace.mission.tle import line1_counts, read_tle

__all__ = [
    "FORMATS",
    "Catalog",
    "CatalogEntry",
    "CatalogError",
    "RecordError",
    "filter_entries",
    "find_object",
    "read_catalog",
]

FORMATS: tuple[str, ...] = ("tle", "3le", "omm-csv", "omm-xml")


@dataclass
class Catalog:
    """The usable entries of a catalog file and one :class:`RecordError` per other record."""

    path: str
    format: str  # one of FORMATS: 'tle', '3le', 'omm-csv', 'omm-xml'
    entries: list[CatalogEntry]
    errors: list[RecordError]


class CatalogError(TradespaceError):
    """The file as a whole is unusable: missing, unreadable, unknown format, or no usable record."""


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
        parsed, errors = read_omm_xml(text)
    elif fmt == "omm-csv":
        parsed, errors = read_omm_csv(text)
    else:
        parsed, errors = read_tle(text, three_line=fmt == "3le")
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
    if header & OMM_CSV_KEYS:
        return "omm-csv"
    named, bare = line1_counts(text)
    if named + bare == 0:
        raise CatalogError(
            f"catalog file {shown} has an unknown format (no TLE lines, no OMM CSV "
            f"header, not OMM XML)"
        )
    return "3le" if named > bare else "tle"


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
