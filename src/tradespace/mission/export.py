"""Export of a trade study's trajectory for other tools: CCSDS OEM ephemerides and a maneuver plan.

One trajectory of a pareto.json (a flight time and a method) is flown through two-body + J2
(:func:`tradespace.flight.fly_controlled`, the flights' own integrator) from the osculating states
that the study's mean elements map to (:func:`tradespace.flight.osculating_start`), and written as

- ``servicer.oem`` / ``servicer.xml``: the servicer's ephemeris, CCSDS OEM 2.0 in KVN and XML (the
  ``oem`` library), one segment per coast arc (an impulse makes the velocity jump, and an OEM
  segment must be continuous); the arc's first state is after its burn, its last before the next;
- ``target.oem`` / ``target.xml``: the target's ephemeris over the same span, one segment;
- ``maneuvers.csv``: per burn its UTC epoch, Δv in the target's RTN frame and in the OEM frame
  (m/s), and its magnitude;
- ``maneuvers.opm`` / ``maneuvers_opm.xml``: the same plan as a CCSDS OPM 2.0 (the ``ccsds-ndm``
  library): the servicer's initial state and one impulsive maneuver block per burn, Δv in GCRF.

Frames and time (astropy): states are written in GCRF, km and km/s, at UTC epochs counted in SI
seconds from the study's epoch (leap seconds included). Elements from a TLE/OMM catalog are SGP4's
TEME of date: the flight runs in TEME (whose pole is the one J2 acts about) and each state is
rotated to GCRF at its epoch (astropy's TEME → GCRS; for a geocentric state GCRS and GCRF share
their axes). Typed elements (``--target``) have no frame of their own: they are taken as GCRF
mean elements, and the files say so in a COMMENT.

The sampling step is the largest one not above the requested step that divides the burn interval
Δt, so every burn epoch is a sample. The step lies in [MIN_STEP_S, MAX_STEP_S] and one ephemeris
holds at most MAX_SAMPLES states; each OEM segment declares Lagrange interpolation of degree
min(7, its states − 1), which it has the states for.

Times: every sample epoch is the study's epoch plus SI seconds in astropy's UTC (``Time +
TimeDelta``), formatted by astropy, so a sample inside a leap second is written 23:59:60.xxx. An
epoch is ``YYYY-MM-DDTHH:MM:SS[.s...][Z]``, a real UTC time (23:59:60 only at the end of a day that
has a leap second), and every epoch of an export lies in [1960-01-01, 2100-01-01): the years of
astropy's UTC (from 1960) and a bound on the extrapolation past its leap-second table (ERFA's
"dubious year", from a few years after its release: no later leap second is known, UTC − TAI is
held at its last value, and that warning is not shown). A segment cannot start or stop inside a
leap second (the ``oem`` library reads START_TIME and STOP_TIME through Python's datetime, which
has no second 60): such an epoch is refused, one line, before anything is written.

KVN text: the files' COMMENT values go through :func:`kvn_text`: transliterated to ASCII (NFKD,
accents dropped; any other character is '?'), every run of control characters a space, and cut
to NAME_CHARS characters (a name) or to the 254-character KVN line (CCSDS 502.0-B-2). OBJECT_NAME
and OBJECT_ID are the fixed SERVICER and TARGET, never a catalog's name.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import re
import unicodedata
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tradespace import roe
from tradespace.atomic import atomic_write_text
from tradespace.errors import InputError
from tradespace.flight import fly_controlled, osculating_start
from tradespace.mission.pareto import FORMAT, LABELS, VERSION
from tradespace.mission.verify import Trajectory, load, parse

METHODS = {
    "art-scp": "art_scp",
    "cvx-scp": "cvx_scp",
    "art": "art",
    "cvx": "cvx",
}  # CLI name → pareto.json key
OUTPUT_FRAME = "GCRF"
SOURCE_FRAMES = ("GCRF", "TEME")
MIN_STEP_S, MAX_STEP_S = 0.1, 3600.0  # --step bounds, s
MAX_SAMPLES = 200_000  # states of one ephemeris (the servicer's, all its segments)
FIRST_YEAR, END_YEAR = 1960, 2100  # every epoch of an export is in [FIRST_YEAR, END_YEAR)
NAME_CHARS = 100  # a name in a COMMENT is cut to this many characters
KVN_LINE = 254  # the longest KVN line (CCSDS 502.0-B-2)
MAX_DEGREE = 7  # Lagrange interpolation degree of a segment with 8 or more states

_ISO = re.compile(r"(\d{4})-(\d{2})-(\d{2})T(\d{2}):(\d{2}):(\d{2})(\.\d+)?")
_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f]+")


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


def kvn_text(text: str, limit: int = KVN_LINE - len("COMMENT ")) -> str:
    """``text`` as a KVN value: ASCII (NFKD transliteration, accents dropped, any other character
    '?'), each run of control characters one space, at most ``limit`` characters ('...' ending a
    cut one)."""
    ascii_ = "".join(
        c if c.isascii() else "?"
        for c in unicodedata.normalize("NFKD", str(text))
        if not unicodedata.combining(c)
    )
    one = " ".join(_CONTROL.sub(" ", ascii_).split())
    return one if len(one) <= limit else one[: limit - 3] + "..."


def check_step(step_s: float, what: str = "--step") -> float:
    """``step_s`` if it is a number of seconds in [MIN_STEP_S, MAX_STEP_S], else InputError."""
    ok = isinstance(step_s, (int, float)) and not isinstance(step_s, bool)
    if not (ok and MIN_STEP_S <= step_s <= MAX_STEP_S):
        raise InputError(
            f"{what} must be between {MIN_STEP_S:g} and {MAX_STEP_S:g} s, got {step_s!r}"
        )
    return float(step_s)


def _samples_per_arc(dt: float, step_s: float) -> int:
    return int(math.ceil(dt / step_s - 1e-9)) + 1


def samples_of(problem, step_s: float) -> int:
    """The servicer's states at ``step_s``: every coast arc's, each burn epoch once per arc side."""
    return max(problem.n_steps - 1, 1) * _samples_per_arc(problem.dt, step_s)


def check_samples(problem, step_s: float, what: str = "--step", max_samples: int = MAX_SAMPLES):
    """InputError (one line) if the export at ``step_s`` would hold more than ``max_samples``
    states in one ephemeris."""
    n = samples_of(problem, step_s)
    if n > max_samples:
        raise InputError(
            f"{what} {step_s:g} s gives {n} samples over the {problem.n_steps} burns; at most "
            f"{max_samples} (use a larger {what})"
        )


@dataclass(frozen=True)
class Choice:
    """The trajectory to export and what the file says of its target."""

    trajectory: Trajectory
    method: str  # pareto.json key
    tof_h: float
    target_name: str
    epoch_utc: str | None
    frame: str  # of the study's elements


def choose(path: Path | str, tof_h: float, method: str) -> Choice:
    """The ``method`` trajectory at flight time ``tof_h`` (h, to 0.01 h) of a pareto.json; InputError
    (one line) for another file version, a flight time not in it, a method that did not converge."""
    return choose_in(load(path), tof_h, method, str(path))


def choose_in(doc: dict, tof_h: float, method: str, where: str) -> Choice:
    """:func:`choose` on a pareto.json document already in memory (``where`` names it in errors)."""
    path = where
    if method not in METHODS:
        raise InputError(f"--method must be one of {', '.join(METHODS)}, got {method!r}")
    key = METHODS[method]
    _check_version(doc, path)
    trajectories = parse(
        doc, everything=True, where=where
    )  # every malformed-file error, in one line
    tofs = _flight_times(doc, path)
    j = int(np.argmin([abs(t - tof_h) for t in tofs]))
    if not abs(tofs[j] - tof_h) <= 0.005:
        raise InputError(
            f"{path}: no flight time {tof_h:g} h; it has "
            + ", ".join(f"{t:.2f}" for t in tofs)
            + " h"
        )
    r = doc["points"][j].get(key)
    if r is None or r.get("controls_mps") is None:
        raise InputError(
            f"{path}: no {LABELS[key]} trajectory at {tofs[j]:.2f} h (not run; a study without "
            "refinement has only ART and CVX)"
        )
    if key.endswith("_scp") and not r.get("converged"):
        raise InputError(
            f"{path}: {LABELS[key]} at {tofs[j]:.2f} h did not converge (status {r.get('status')}); "
            "export a converged method"
        )
    label = f"{tofs[j]:.2f} h {LABELS[key]}"
    trajectory = next(t for t in trajectories if t.label == label)
    target = doc["target"]
    frame = target.get("frame")
    if frame is None:  # version 2 always writes it: a missing one is never taken as GCRF
        raise InputError(
            f"{path}: malformed: target.frame is missing or null (a version-{VERSION} pareto.json "
            f"names the frame of its elements, one of {', '.join(SOURCE_FRAMES)})"
        )
    if frame not in SOURCE_FRAMES:
        raise InputError(
            f"{path}: unknown frame of the target's elements {frame!r} (expected one of "
            f"{', '.join(SOURCE_FRAMES)})"
        )
    name = target.get("name", "target")
    if not isinstance(name, str):
        raise InputError(f"{path}: malformed: target.name {name!r} is not a string")
    epoch = target.get("epoch_utc")
    if epoch is not None and not isinstance(epoch, str):
        raise InputError(f"{path}: malformed: target.epoch_utc {epoch!r} is not a string")
    return Choice(trajectory, key, tofs[j], name, epoch, frame)


def _check_version(doc: object, path: str) -> None:
    """InputError (one line) unless ``doc`` is a pareto.json of VERSION (an integer)."""
    if not isinstance(doc, dict) or "points" not in doc:
        return  # parse says what the file is not
    if doc.get("format") != FORMAT:
        raise InputError(
            f"{path}: not a pareto.json (format {doc.get('format')!r}, expected {FORMAT!r})"
        )
    version = doc.get("version", 1)
    if type(version) is not int:
        raise InputError(
            f"{path}: malformed: 'version' {version!r} is not a version number (export reads "
            f"version {VERSION})"
        )
    if version != VERSION:
        raise InputError(
            f"{path}: a pareto.json of version {version}; export reads version {VERSION} "
            "(rerun `tradespace pareto` with this tradespace)"
        )


def _flight_times(doc: dict, path: str) -> list[float]:
    """Every point's tof_h (h): a finite number, the flight of its n_steps burns ((n_steps − 1)·Δt),
    to 0.005 h; else the file is malformed (InputError, one line)."""
    out = []
    for j, point in enumerate(doc["points"]):
        t, n = point.get("tof_h"), point.get("n_steps")
        ok = isinstance(t, (int, float)) and not isinstance(t, bool) and math.isfinite(t)
        if not ok:
            raise InputError(f"{path}: malformed: points[{j}].tof_h {t!r} is not a finite number")
        if type(n) is not int or n < 2:
            raise InputError(f"{path}: malformed: points[{j}].n_steps {n!r} is not an integer >= 2")
        flight_h = (n - 1) * float(doc["dt_s"]) / 3600
        if not abs(t - flight_h) <= 0.005:
            raise InputError(
                f"{path}: malformed: points[{j}].tof_h {t:g} h is not the flight of its {n} burns "
                f"({flight_h:.2f} h)"
            )
        out.append(float(t))
    return out


@dataclass
class Ephemerides:
    """The flown trajectory in the output frame. Times ``t_s`` from the epoch (s); per coast arc
    k the servicer's states ``servicer[k]`` ``(S, 6)`` (m, m/s) at ``arc_t_s[k]``; the target's
    ``target`` ``(T, 6)`` at ``target_t_s``; per burn the epoch offset, Δv RTN and Δv in the output
    frame ``(N, 3)`` m/s."""

    epoch: object  # astropy Time (UTC)
    step_s: float
    arc_t_s: list[np.ndarray]
    servicer: list[np.ndarray]
    target_t_s: np.ndarray
    target: np.ndarray
    burn_t_s: np.ndarray
    dv_rtn: np.ndarray
    dv_frame: np.ndarray
    source_frame: str


def fly(choice: Choice, epoch, step_s: float) -> Ephemerides:
    """Fly the chosen trajectory from its osculating start and sample it every ≤ ``step_s`` s."""
    check_step(step_s)
    p = choice.trajectory.problem
    check_samples(p, step_s)
    u = choice.trajectory.controls
    samples = _samples_per_arc(p.dt, step_s)
    post, coasts = fly_controlled(p, u, osculating_start(p.chief, p.x0, p.kind, p.j2), samples)
    dt_arc = np.linspace(0.0, p.dt, samples)
    arc_t = [k * p.dt + dt_arc for k in range(len(coasts))]
    # burns: Δv applied to the deputy's velocity in the chief's RTN frame at the post-burn chief state
    dv_src = np.stack(
        [
            roe.rtn_to_eci(post[k, 0], post[k, 1], np.r_[0.0, 0.0, 0.0, u[k]])[1] - post[k, 1]
            for k in range(p.n_steps)
        ]
    )
    burn_t = np.arange(p.n_steps) * p.dt
    chief_t = np.concatenate([arc_t[0]] + [t[1:] for t in arc_t[1:]]) if coasts else np.zeros(1)
    chief_r = (
        np.concatenate([coasts[0][0][:, 0]] + [r[1:, 0] for r, _ in coasts[1:]])
        if coasts
        else post[:1, 0]
    )
    chief_v = (
        np.concatenate([coasts[0][1][:, 0]] + [v[1:, 0] for _, v in coasts[1:]])
        if coasts
        else post[:1, 1]
    )
    rotate = _to_output(epoch, choice.frame)
    servicer = [rotate(t, r[:, 1], v[:, 1]) for t, (r, v) in zip(arc_t, coasts)]
    target = rotate(chief_t, chief_r, chief_v)
    # a direction rotates with the frame: Δv in the output frame = v'(r, v + Δv) − v'(r, v)
    after = rotate(burn_t, post[:, 2], post[:, 3])[:, 3:]
    before = rotate(burn_t, post[:, 2], post[:, 3] - dv_src)[:, 3:]
    return Ephemerides(
        epoch,
        p.dt / (samples - 1),
        arc_t,
        servicer,
        chief_t,
        target,
        burn_t,
        np.asarray(u, float),
        after - before,
        choice.frame,
    )


def _to_output(epoch, frame: str):
    """(t_s (T,), r (T,3) m, v (T,3) m/s) in ``frame`` → states (T, 6) in GCRF (m, m/s)."""
    if frame == OUTPUT_FRAME:
        return lambda t, r, v: np.concatenate([r, v], axis=1)
    from astropy import units
    from astropy.coordinates import GCRS, TEME, CartesianDifferential, CartesianRepresentation
    from astropy.time import TimeDelta
    from astropy.utils import iers

    def rotate(t, r, v):
        when = epoch + TimeDelta(np.asarray(t, dtype=float), format="sec")
        rep = CartesianRepresentation(
            r.T * units.m, differentials=CartesianDifferential(v.T * units.m / units.s)
        )
        # offline: astropy's bundled Earth-orientation tables; beyond them (a future epoch) polar motion
        # and UT1 − UTC are extrapolated, an arcsecond-level effect, so their warnings are not shown
        with (
            iers.conf.set_temp("auto_download", False),
            iers.conf.set_temp("iers_degraded_accuracy", "warn"),
            warnings.catch_warnings(),
        ):
            warnings.simplefilter("ignore")
            g = TEME(rep, obstime=when).transform_to(GCRS(obstime=when))
        c = g.cartesian
        return np.concatenate(
            [c.xyz.to_value(units.m).T, c.differentials["s"].d_xyz.to_value(units.m / units.s).T],
            axis=1,
        )

    return rotate


# ----- files ----------------------------------------------------------------------------------------


def _oem(name: str, epoch, segments: list[tuple[np.ndarray, np.ndarray]]):
    """An OrbitEphemerisMessage of one object: segments of (t_s (S,), states (S, 6) m, m/s)."""
    from astropy.time import Time, TimeDelta
    from oem import OrbitEphemerisMessage
    from oem.components import EphemerisSegment, HeaderSection, MetaDataSection

    header = HeaderSection(
        {"CCSDS_OEM_VERS": "2.0", "CREATION_DATE": Time.now().utc.isot, "ORIGINATOR": "tradespace"}
    )
    out = []
    for t, x in segments:
        # UTC arithmetic and formatting by astropy: a sample inside a leap second is 23:59:60.xxx
        times = epoch + TimeDelta(np.asarray(t, dtype=float), format="sec")
        times.precision = 6
        when = list(times.isot)
        meta = MetaDataSection(
            {
                "OBJECT_NAME": name,
                "OBJECT_ID": name,
                "CENTER_NAME": "EARTH",
                "REF_FRAME": OUTPUT_FRAME,
                "TIME_SYSTEM": "UTC",
                "START_TIME": when[0],
                "STOP_TIME": when[-1],
                "INTERPOLATION": "LAGRANGE",
                "INTERPOLATION_DEGREE": str(min(MAX_DEGREE, len(when) - 1)),
            }
        )
        km = np.asarray(x, dtype=float) / 1e3
        out.append(EphemerisSegment(meta, (tuple(times), *km.T)))
    return OrbitEphemerisMessage(header, out)


def _write_oem(message, comments: list[str], path: Path, file_format: str) -> None:
    """Write through the library (to a buffer first: every output file is written atomically)."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        scratch = Path(tmp) / path.name
        message.save_as(str(scratch), file_format=file_format)
        text = scratch.read_text(encoding="utf-8")
    if (
        file_format == "kvn"
    ):  # COMMENT lines belong after the header keywords (CCSDS 502.0-B-2, 7.8)
        lines = text.splitlines(keepends=True)
        at = next(k for k, line in enumerate(lines) if line.startswith("ORIGINATOR"))
        text = "".join(
            lines[: at + 1] + [f"COMMENT {kvn_text(c)}\n" for c in comments] + lines[at + 1 :]
        )
    atomic_write_text(path, text)


def write(choice: Choice, eph: Ephemerides, out: Path) -> list[Path]:
    """servicer.oem/.xml, target.oem/.xml and maneuvers.csv in ``out``; returns their paths."""
    source = (
        "SGP4 mean elements in TEME of date, flown in TEME and rotated to GCRF"
        if eph.source_frame == "TEME"
        else "typed mean elements, taken as GCRF"
    )
    comments = [
        f"tradespace {LABELS[choice.method]} trajectory, flight time {choice.tof_h:.2f} h, target "
        f"{kvn_text(choice.target_name, NAME_CHARS)}",
        f"two-body + J2 flight from the osculating states of the study's mean elements ({source})",
        f"step {eph.step_s:.3f} s; servicer: one segment per coast arc between impulses",
    ]
    files = []
    for name, segments in (
        ("servicer", list(zip(eph.arc_t_s, eph.servicer))),
        ("target", [(eph.target_t_s, eph.target)]),
    ):
        message = _oem(name.upper(), eph.epoch, segments)
        for ext, fmt in (("oem", "kvn"), ("xml", "xml")):
            path = out / f"{name}.{ext}"
            _write_oem(message, comments, path, fmt)
            files.append(path)
    files.append(write_plan(eph, out / "maneuvers.csv"))
    files += write_opm(eph, out, comments)
    return files


MIN_OPM_DV_MPS = 1e-6  # burns below this (m/s) are left out of the OPM (they stay in maneuvers.csv)


def write_opm(eph: Ephemerides, out: Path, comments: list[str]) -> list[Path]:
    """The maneuver plan as a CCSDS OPM 2.0 (``ccsds-ndm``), KVN ``maneuvers.opm`` and XML
    ``maneuvers_opm.xml``: the servicer's state at the epoch before its first burn, and one impulsive
    maneuver block per burn of at least MIN_OPM_DV_MPS, Δv in GCRF (km/s), duration 0. The mass is
    not modelled: MAN_DELTA_MASS is 0 (a COMMENT says so)."""
    import ccsds_ndm.models.ndmxml2 as ndm
    from astropy.time import Time, TimeDelta
    from ccsds_ndm.ndm_io import NDMFileFormats, NdmIo

    def at(t: float) -> str:
        return (eph.epoch + TimeDelta(float(t), format="sec")).isot

    first = eph.servicer[0][0].copy()
    first[3:] -= eph.dv_frame[0]  # before burn 0
    km = first / 1e3
    pos, vel = (
        (lambda v: ndm.PositionType(value=float(v))),
        (lambda v: ndm.VelocityType(value=float(v))),
    )
    burns = [
        ndm.ManeuverParametersType(
            comment=[
                f"burn {k}: RTN (target frame) {', '.join(f'{x:.6f}' for x in eph.dv_rtn[k])} m/s"
            ],
            man_epoch_ignition=at(t),
            man_duration=ndm.DurationType(value=0.0),
            man_delta_mass=ndm.DeltamassType(value=0.0),
            man_ref_frame=OUTPUT_FRAME,
            man_dv_1=vel(eph.dv_frame[k, 0] / 1e3),
            man_dv_2=vel(eph.dv_frame[k, 1] / 1e3),
            man_dv_3=vel(eph.dv_frame[k, 2] / 1e3),
        )
        for k, t in enumerate(eph.burn_t_s)
        if np.linalg.norm(eph.dv_rtn[k]) >= MIN_OPM_DV_MPS
    ]
    message = ndm.Opm(
        header=ndm.NdmHeader(
            comment=[], creation_date=Time.now().utc.isot, originator="tradespace"
        ),
        body=ndm.OpmBody(
            segment=ndm.OpmSegment(
                metadata=ndm.OpmMetadata(
                    comment=[kvn_text(c) for c in comments]
                    + ["impulsive maneuvers; the mass is not modelled (MAN_DELTA_MASS = 0)"],
                    object_name="SERVICER",
                    object_id="SERVICER",
                    center_name="EARTH",
                    ref_frame=OUTPUT_FRAME,
                    ref_frame_epoch=None,
                    time_system="UTC",
                ),
                data=ndm.OpmData(
                    comment=[],
                    state_vector=ndm.StateVectorType(
                        comment=[],
                        epoch=at(0.0),
                        x=pos(km[0]),
                        y=pos(km[1]),
                        z=pos(km[2]),
                        x_dot=vel(km[3]),
                        y_dot=vel(km[4]),
                        z_dot=vel(km[5]),
                    ),
                    keplerian_elements=None,
                    spacecraft_parameters=None,
                    covariance_matrix=None,
                    user_defined_parameters=None,
                    maneuver_parameters=burns,
                ),
            )
        ),
    )
    io_ = NdmIo()
    files = []
    for name, fmt in (
        ("maneuvers.opm", NDMFileFormats.KVN),
        ("maneuvers_opm.xml", NDMFileFormats.XML),
    ):
        atomic_write_text(out / name, io_.to_string(message, fmt))
        files.append(out / name)
    return files


PLAN_COLUMNS = (
    "burn",
    "epoch_utc",
    "t_s",
    "dv_r_mps",
    "dv_t_mps",
    "dv_n_mps",
    "dv_x_mps",
    "dv_y_mps",
    "dv_z_mps",
    "dv_mps",
)


def write_plan(eph: Ephemerides, path: Path) -> Path:
    """The maneuver plan: per burn its UTC epoch, time from the epoch (s), Δv in the target's RTN
    frame and in GCRF (m/s), and its magnitude (m/s); every burn of the plan, zero ones included."""
    from astropy.time import TimeDelta

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(PLAN_COLUMNS)
    for k, t in enumerate(eph.burn_t_s):
        when = (eph.epoch + TimeDelta(float(t), format="sec")).isot + "Z"
        w.writerow(
            [
                k,
                when,
                f"{t:.3f}",
                *(f"{x:.9f}" for x in eph.dv_rtn[k]),
                *(f"{x:.9f}" for x in eph.dv_frame[k]),
                f"{np.linalg.norm(eph.dv_rtn[k]):.9f}",
            ]
        )
    atomic_write_text(path, buf.getvalue())
    return path


def prepare(
    path: Path | str,
    tof_h: float,
    method: str,
    epoch: str | None = None,
    step_s: float | None = None,
    step_name: str = "--step",
) -> tuple[Choice, object]:
    """The trajectory to export and its epoch (astropy Time, UTC): every check of the request, done
    before anything is written. ``epoch``: ISO UTC, overriding (or supplying) the study's;
    ``step_s``: the step the export will use (its bounds and the number of samples checked)."""
    return prepare_in(load(path), str(path), tof_h, method, epoch, step_s, step_name)


def prepare_in(
    doc: dict,
    where: str,
    tof_h: float,
    method: str,
    epoch: str | None = None,
    step_s: float | None = None,
    step_name: str = "--step",
) -> tuple[Choice, object]:
    """:func:`prepare` on a pareto.json document already in memory (``where`` names it in errors)."""
    path = where
    choice = choose_in(doc, tof_h, method, where)
    if step_s is not None:
        check_samples(choice.trajectory.problem, check_step(step_s, step_name), step_name)
    text = epoch if epoch is not None else choice.epoch_utc
    if text is None:
        raise InputError(
            f"{path}: the study has no epoch (typed elements); pass --epoch YYYY-MM-DDTHH:MM:SS[.sss]Z"
        )
    t0 = parse_epoch(text, "--epoch" if epoch is not None else f"{path}: target.epoch_utc")
    _check_span(choice.trajectory.problem, t0)
    return choice, t0


def _check_span(problem, epoch) -> None:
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


def export(choice: Choice, epoch, out: Path, step_s: float = 60.0) -> list[Path]:
    """The export of a :func:`prepare`d trajectory into ``out`` (which the caller holds)."""
    with quiet_utc():  # an epoch past the bundled leap-second table: UTC is extrapolated
        return write(choice, fly(choice, epoch, step_s), out)
