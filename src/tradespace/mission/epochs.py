"""UTC epochs of an export: parsing, ERFA's warnings, and the span an export's epochs may cover.

Every sample epoch is the study's epoch plus SI seconds in astropy's UTC (``Time + TimeDelta``),
formatted by astropy, so a sample inside a leap second is written 23:59:60.xxx. An epoch is
``YYYY-MM-DDTHH:MM:SS[.s...][Z]``, a real UTC time (23:59:60 only at the end of a day that has a
leap second), and every epoch of an export lies in [1960-01-01, 2100-01-01): the years of astropy's
UTC (from 1960) and a bound on the extrapolation past its leap-second table (ERFA's "dubious year",
from a few years after its release: no later leap second is known, UTC − TAI is held at its last
value, and that warning is not shown). A segment cannot start or stop inside a leap second (the
``oem`` library reads START_TIME and STOP_TIME through Python's datetime, which has no second 60):
such an epoch is refused, one line, before anything is written.
"""

from __future__ import annotations

import contextlib
import re
import warnings

import numpy as np

from tradespace.errors import InputError

FIRST_YEAR, END_YEAR = 1960, 2100  # every epoch of an export is in [FIRST_YEAR, END_YEAR)

_ISO = re.compile(r"(\d{4})-(\d{2})-(\d{2})T(\d{2}):(\d{2}):(\d{2})(\.\d+)?")


@contextlib.contextmanager
def quiet_utc():
    """UTC past the leap-second table without ERFA's warnings ('dubious year'; 'time is after end
    of day' is checked by :func:`parse_epoch` itself): future UTC is extrapolated with no new leap
    second, which is all that is known; the years are bounded by FIRST_YEAR and END_YEAR."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*dubious year.*")
        warnings.filterwarnings("ignore", message=".*after end of day.*")
        yield


def parse_epoch(text: str, what: str = "--epoch"):
    """An ISO 8601 UTC epoch ('2022-01-22T13:23:06.236Z') as an astropy Time; InputError (one line)
    for another form, a time that does not exist (month 13, 23:59:60 on a day without a leap second,
    second 61) or a year outside [FIRST_YEAR, END_YEAR)."""
    from astropy.time import Time

    raw = str(text).strip()
    body = raw[:-1] if raw[-1:] in ("Z", "z") else raw
    m = _ISO.fullmatch(body)
    if m is None:
        raise InputError(
            f"{what}: not an ISO 8601 UTC epoch (like 2022-01-22T13:23:06.236Z): {text!r}"
        )
    fields = tuple(int(x) for x in m.groups()[:6])
    if not FIRST_YEAR <= fields[0] < END_YEAR:
        raise InputError(
            f"{what}: {raw!r} is outside the years {FIRST_YEAR}-{END_YEAR - 1} that export's UTC "
            f"covers (astropy's UTC begins in {FIRST_YEAR}; leap seconds past the table are unknown)"
        )
    with quiet_utc():
        try:
            t = Time(body, format="isot", scale="utc")
            got = t.ymdhms
            t.isot  # noqa: B018 - computed here, without the warning, and kept in astropy's cache
        except ValueError:
            t = got = None
    if got is None or tuple(int(x) for x in got)[:6] != fields:
        if got is not None and fields[3:6] == (23, 59, 60):
            raise InputError(
                f"{what}: {raw!r}: {body[:10]} has no leap second (23:59:60 exists only at the end "
                "of a day with one)"
            )
        raise InputError(f"{what}: {raw!r} is not a valid UTC time")
    return t


def check_span(problem, epoch) -> None:
    """InputError (one line) if the export's last epoch is at or past END_YEAR, or if a segment
    boundary (the epoch, a burn, the arrival) falls inside a leap second."""
    from astropy.time import TimeDelta

    with quiet_utc():
        bounds = epoch + TimeDelta(np.arange(problem.n_steps) * problem.dt, format="sec")
        bounds.precision = 6
        stamps = list(bounds.isot)
    if int(stamps[-1][:4]) >= END_YEAR:
        raise InputError(
            f"--epoch: the flight ends at {stamps[-1]}, past the years {FIRST_YEAR}-{END_YEAR - 1} "
            "that export's UTC covers"
        )
    for k, stamp in enumerate(stamps):
        if stamp[17:19] == "60":
            where = "the epoch" if k == 0 else f"burn {k}"
            raise InputError(
                f"--epoch: {where} falls at {stamp}, inside a leap second, where an OEM segment "
                "cannot start or stop for the oem library (no second 60 in Python's datetime); "
                "move --epoch by a second"
            )
