"""The CCSDS files of an export, written from its flown ephemerides (``mission.export``).

- ``servicer.oem`` / ``servicer.xml``: the servicer's ephemeris, CCSDS OEM 2.0 in KVN and XML (the
  ``oem`` library), one segment per coast arc (an impulse makes the velocity jump, and an OEM
  segment must be continuous); the arc's first state is after its burn, its last before the next;
- ``target.oem`` / ``target.xml``: the target's ephemeris over the same span, one segment;
- ``maneuvers.csv``: per burn its UTC epoch, Δv in the target's RTN frame and in the OEM frame
  (m/s), and its magnitude;
- ``maneuvers.opm`` / ``maneuvers_opm.xml``: the same plan as a CCSDS OPM 2.0 (the ``ccsds-ndm``
  library): the servicer's initial state and one impulsive maneuver block per burn, Δv in GCRF.

States are written in GCRF, km and km/s, at UTC epochs (:mod:`tradespace.mission.epochs`). Each OEM
segment declares Lagrange interpolation of degree min(7, its states − 1), which it has the states
for.

KVN text: the files' COMMENT values go through :func:`kvn_text`: transliterated to ASCII (NFKD,
accents dropped; any other character is '?'), every run of control characters a space, and cut
to NAME_CHARS characters (a name) or to the 254-character KVN line (CCSDS 502.0-B-2). OBJECT_NAME
and OBJECT_ID are the fixed SERVICER and TARGET, never a catalog's name.
"""

from __future__ import annotations

import csv
import io
import re
import unicodedata
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tradespace.atomic import atomic_write_text
from tradespace.mission.pareto import LABELS

if TYPE_CHECKING:
    from tradespace.mission.export import Choice, Ephemerides

OUTPUT_FRAME = "GCRF"
NAME_CHARS = 100  # a name in a COMMENT is cut to this many characters
KVN_LINE = 254  # the longest KVN line (CCSDS 502.0-B-2)
MAX_DEGREE = 7  # Lagrange interpolation degree of a segment with 8 or more states

_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f]+")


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
