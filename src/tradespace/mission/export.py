"""Export of a trade study's trajectory for other tools: CCSDS OEM ephemerides and a maneuver plan.

One trajectory of a pareto.json (a flight time and a method) is flown through two-body + J2
(:func:`tradespace.flight.fly_controlled`, the flights' own integrator) from the osculating states
that the study's mean elements map to (:func:`tradespace.flight.osculating_start`), and written by
:func:`tradespace.mission.ccsds.write` (the servicer's and the target's OEM, the maneuver plan as
CSV and OPM) at UTC epochs (:mod:`tradespace.mission.epochs`). This module holds the request side:
which trajectory, its checks, and its flight.

Frames and time (astropy): states are written in GCRF, km and km/s, at UTC epochs counted in SI
seconds from the study's epoch (leap seconds included). Elements from a TLE/OMM catalog are SGP4's
TEME of date: the flight runs in TEME (whose pole is the one J2 acts about) and each state is
rotated to GCRF at its epoch (astropy's TEME → GCRS; for a geocentric state GCRS and GCRF share
their axes). Typed elements (``--target``) have no frame of their own: they are taken as GCRF
mean elements, and the files say so in a COMMENT.

The sampling step is the largest one not above the requested step that divides the burn interval
Δt, so every burn epoch is a sample. The step lies in [MIN_STEP_S, MAX_STEP_S] and one ephemeris
holds at most MAX_SAMPLES states.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tradespace import roe
from tradespace.errors import InputError
from tradespace.flight import fly_controlled, osculating_start
from tradespace.mission.ccsds import OUTPUT_FRAME, write
from tradespace.mission.epochs import check_span, parse_epoch, quiet_utc
from tradespace.mission.pareto import FORMAT, LABELS, VERSION
from tradespace.mission.verify import Trajectory, load, parse

METHODS = {
    "art-scp": "art_scp",
    "cvx-scp": "cvx_scp",
    "art": "art",
    "cvx": "cvx",
}  # CLI name → pareto.json key
SOURCE_FRAMES = ("GCRF", "TEME")
MIN_STEP_S, MAX_STEP_S = 0.1, 3600.0  # --step bounds, s
MAX_SAMPLES = 200_000  # states of one ephemeris (the servicer's, all its segments)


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
    if method not in METHODS:
        raise InputError(f"--method must be one of {', '.join(METHODS)}, got {method!r}")
    key = METHODS[method]
    _check_version(doc, where)
    trajectories = parse(
        doc, everything=True, where=where
    )  # every malformed-file error, in one line
    tofs = _flight_times(doc, where)
    j = int(np.argmin([abs(t - tof_h) for t in tofs]))
    if not abs(tofs[j] - tof_h) <= 0.005:
        raise InputError(
            f"{where}: no flight time {tof_h:g} h; it has "
            + ", ".join(f"{t:.2f}" for t in tofs)
            + " h"
        )
    r = doc["points"][j].get(key)
    if r is None or r.get("controls_mps") is None:
        raise InputError(
            f"{where}: no {LABELS[key]} trajectory at {tofs[j]:.2f} h (not run; a study without "
            "refinement has only ART and CVX)"
        )
    if key.endswith("_scp") and not r.get("converged"):
        raise InputError(
            f"{where}: {LABELS[key]} at {tofs[j]:.2f} h did not converge (status {r.get('status')}); "
            "export a converged method"
        )
    label = f"{tofs[j]:.2f} h {LABELS[key]}"
    trajectory = next(t for t in trajectories if t.label == label)
    target = doc["target"]
    frame = target.get("frame")
    if frame is None:  # version 2 always writes it: a missing one is never taken as GCRF
        raise InputError(
            f"{where}: malformed: target.frame is missing or null (a version-{VERSION} pareto.json "
            f"names the frame of its elements, one of {', '.join(SOURCE_FRAMES)})"
        )
    if frame not in SOURCE_FRAMES:
        raise InputError(
            f"{where}: unknown frame of the target's elements {frame!r} (expected one of "
            f"{', '.join(SOURCE_FRAMES)})"
        )
    name = target.get("name", "target")
    if not isinstance(name, str):
        raise InputError(f"{where}: malformed: target.name {name!r} is not a string")
    epoch = target.get("epoch_utc")
    if epoch is not None and not isinstance(epoch, str):
        raise InputError(f"{where}: malformed: target.epoch_utc {epoch!r} is not a string")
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
    choice = choose_in(doc, tof_h, method, where)
    if step_s is not None:
        check_samples(choice.trajectory.problem, check_step(step_s, step_name), step_name)
    text = epoch if epoch is not None else choice.epoch_utc
    if text is None:
        raise InputError(
            f"{where}: the study has no epoch (typed elements); pass --epoch YYYY-MM-DDTHH:MM:SS[.sss]Z"
        )
    t0 = parse_epoch(text, "--epoch" if epoch is not None else f"{where}: target.epoch_utc")
    check_span(choice.trajectory.problem, t0)
    return choice, t0


def export(choice: Choice, epoch, out: Path, step_s: float = 60.0) -> list[Path]:
    """The export of a :func:`prepare`d trajectory into ``out`` (which the caller holds)."""
    with quiet_utc():  # an epoch past the bundled leap-second table: UTC is extrapolated
        return write(choice, fly(choice, epoch, step_s), out)
