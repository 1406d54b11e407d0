"""Reading a saved file for `tradespace verify`: a ``pareto.json`` or a ``solve --json`` trajectory.

Strict: every number a finite JSON number, every horizon an integer 2..:data:`MAX_STEPS`, a study of
this tradespace's format and version only (:func:`check_format`). Each trajectory's problem is rebuilt
from its scenario's table and the file's target, x0, waypoint and horizon; a solve file that states
other values than its scenario's is refused. Anything else is refused in one line
(:class:`InputError`). What is checked, and why: :mod:`tradespace.mission.verify`.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from tradespace.errors import InputError
from tradespace.mission.pareto import FORMAT, LABELS, VERSION, TradeSpec
from tradespace.orbits import OrbitalElements
from tradespace.scenarios import ELLIPTIC, Problem, Uncertainty
from tradespace.scenarios.tables import SPECS

REFINED = ("art_scp", "cvx_scp")  # a study's trajectories that claim passive safety
UNREFINED = ("art", "cvx")
SOLVE_METHODS = ("cvx", "scp", "art", "art-scp")  # the `method` a solve file names (a label only)

MIN_PERIGEE_M = 3.0e6
"""The lowest perigee radius, m, of a target verify flies (the scenarios' tables go down to
4,225 km; near the Earth's centre the flight cannot be integrated)."""

MAX_STEPS = 500
"""The longest horizon N a file may state (`solve --steps`' bound)."""

TOF_TOLERANCE_H = 1e-6
"""How far, h, a point's ``tof_h`` may differ from the flight time (N − 1)·Δt of its ``n_steps``."""


@dataclass(frozen=True)
class Trajectory:
    """One saved trajectory: a label (flight time and method), its problem, controls ``(N, 3)``
    m/s, whether it claims to pass (:attr:`refined`: a study's refinement or a solve file's
    trajectory; a study's ART and CVX make no claim), its stored Δv (m/s, None if the file has
    none), its source ("study" or "solve") and the Δv its point's ``best_refined`` states for it."""

    label: str
    problem: Problem
    controls: np.ndarray
    refined: bool = True
    stored_dv: float | None = None
    source: str = "study"
    best_dv: float | None = None  # the Δv its point's best_refined states for it, m/s


def load(path: Path | str) -> object:
    """The JSON document in ``path``; InputError (one line) if it is missing or unreadable."""
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise InputError(f"{path}: not readable JSON ({exc})") from None


def read(path: Path | str, everything: bool = False) -> list[Trajectory]:
    """The trajectories of a pareto.json (``everything``: ART and CVX too) or a trajectory JSON;
    InputError (one line) if the file is neither, is malformed, is another format or version of
    pareto.json (:func:`check_format`), or is unreadable."""
    doc = load(path)
    if isinstance(doc, dict) and "points" in doc:
        check_format(doc, str(path))
    return parse(doc, everything, str(path))


def check_format(doc: dict, where: str = "the study") -> None:
    """InputError (one line) unless ``doc`` is a pareto.json of this tradespace's format and version
    (the integer :data:`tradespace.mission.pareto.VERSION`, not a string or a bool)."""
    fmt, version = doc.get("format"), doc.get("version")
    if fmt != FORMAT or type(version) is not int or version != VERSION:
        raise InputError(
            f"{where}: malformed or another version: format {fmt!r} version {version!r}; verify "
            f"reads format {FORMAT!r} version "
            f"{VERSION} (rerun `tradespace pareto` with this tradespace)"
        )


def parse(doc: object, everything: bool = False, where: str = "the study") -> list[Trajectory]:
    """:func:`read` of a loaded document, less the format check (:func:`check_format`, which the
    caller makes); ``where`` names it in the one-line errors."""
    try:
        with np.errstate(all="ignore"):  # absurd elements are refused in one line, not warned about
            return _parse(doc, everything)
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
        if isinstance(exc, InputError):
            raise InputError(f"{where}: {exc}") from None
        raise InputError(f"{where}: malformed ({type(exc).__name__}: {exc})") from None


def _parse(doc: object, everything: bool) -> list[Trajectory]:
    if isinstance(doc, dict) and "points" in doc:
        return _study(doc, REFINED + UNREFINED if everything else REFINED)
    if isinstance(doc, dict) and "problem" in doc and "controls" in doc:
        return [_solved(doc)]
    raise InputError(
        "neither a pareto.json (no 'points') nor a trajectory JSON ('problem' and 'controls')"
    )


# ----- strict reading: every number a JSON number, every horizon an integer ------------------------


def _is_number(v) -> bool:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return False
    try:
        return math.isfinite(float(v))
    except OverflowError:  # an integer beyond any float
        return False


def _number(v, what: str) -> float:
    if not _is_number(v):
        raise InputError(f"{what} must be a finite number, got {_show(v)}")
    return float(v)


def _vector(v, n: int, what: str) -> np.ndarray:
    if not (isinstance(v, list) and len(v) == n and all(_is_number(x) for x in v)):
        raise InputError(f"{what} must be {n} finite numbers, got {_show(v)}")
    return np.array(v, dtype=float)


def _obj(v, what: str) -> dict:
    if not isinstance(v, dict):
        raise InputError(f"{what} must be an object, got {_show(v)}")
    return v


def _steps(v, what: str) -> int:
    """A horizon N: a JSON integer 2..MAX_STEPS (not 35.0, "35" or true)."""
    if isinstance(v, bool) or not isinstance(v, int) or not 2 <= v <= MAX_STEPS:
        raise InputError(f"{what} must be an integer horizon 2..{MAX_STEPS}, got {_show(v)}")
    return v


def _controls(raw, n: int, what: str) -> np.ndarray:
    if not (
        isinstance(raw, list)
        and len(raw) == n
        and all(
            isinstance(row, list) and len(row) == 3 and all(_is_number(x) for x in row)
            for row in raw
        )
    ):
        shape = np.shape(raw) if isinstance(raw, list) else type(raw).__name__
        raise InputError(
            f"{what} must be {n} RTN Δv triples of finite numbers (m/s, one per step), got "
            f"{_show(shape)}"
        )
    return np.array(raw, dtype=float)


def _perigee(chief: OrbitalElements, what: str) -> OrbitalElements:
    rp = float(chief.a) * (1.0 - float(chief.e))
    if rp < MIN_PERIGEE_M:
        raise InputError(
            f"{what}: perigee radius {rp / 1e3:.0f} km is below the {MIN_PERIGEE_M / 1e3:.0f} km "
            "verify flies"
        )
    return chief


def _show(v) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


# ----- the two kinds of file -------------------------------------------------------------------------


def _study(doc: dict, methods: tuple[str, ...]) -> list[Trajectory]:
    t = _obj(doc.get("target"), "target")
    keys = ("a_km", "e", "i_deg", "raan_deg", "argp_deg", "M_deg")
    chief = _perigee(
        OrbitalElements.from_degrees(*(_number(t.get(k), f"target.{k}") for k in keys)), "target"
    )
    dt = _number(doc.get("dt_s"), "dt_s")
    if abs(dt - float(ELLIPTIC.dt)) > 1e-9:
        raise InputError(f"dt_s {dt:g} is not the elliptic scenario's {ELLIPTIC.dt} s")
    x0 = _vector(doc.get("initial_roe_m"), 6, "initial_roe_m")
    xf = _vector(doc.get("final_rtn"), 6, "final_rtn")
    lo, hi = _vector(doc.get("tof_range_h"), 2, "tof_range_h")
    points = doc.get("points")
    if not isinstance(points, list) or not points:
        raise InputError(f"points must be a non-empty list, got {_show(points)}")
    spec = TradeSpec(chief, x0, xf, lo * 3600, hi * 3600, len(points))
    out = []
    for j, point in enumerate(points):
        where = f"point {j + 1}"
        point = _obj(point, where)
        n = _steps(point.get("n_steps"), f"{where}: n_steps")
        problem = spec.problem(n, j)
        tof_h = problem.tof / 3600  # as the study writes it
        stored = _number(point.get("tof_h"), f"{where}: tof_h")
        if abs(stored - tof_h) > TOF_TOLERANCE_H:
            raise InputError(
                f"{where}: tof_h {stored:g} h is not the flight time of its n_steps {n} "
                f"({tof_h:.6g} h)"
            )
        found: dict[str, Trajectory] = {}
        for m in LABELS:  # every method the file holds is read, the requested ones returned
            r = point.get(m)
            if r is None:
                continue
            label = f"{tof_h:.2f} h {LABELS[m]}"
            r = _obj(r, f"{where}: {m}")
            dv = None if r.get("dv") is None else _number(r["dv"], f"{label}: dv")
            if r.get("controls_mps") is None:
                if dv is not None:
                    raise InputError(f"{label}: a dv of {dv:g} m/s but no controls_mps to fly")
                continue
            controls = _controls(r["controls_mps"], n, f"{label}: controls_mps")
            found[m] = Trajectory(label, problem, controls, m in REFINED, dv)
        best = _best_dv(point.get("best_refined"), found, f"{tof_h:.2f} h")
        if best is not None:
            found[best[0]] = replace(found[best[0]], best_dv=best[1])
        out += [found[m] for m in methods if m in found]
    if not out:
        raise InputError(
            "no trajectory of "
            + ", ".join(LABELS[m] for m in methods)
            + " to fly"
            + ("" if UNREFINED[0] in methods else " (a study without refinement: add --all)")
        )
    return out


def _best_dv(best, found: dict[str, Trajectory], where: str) -> tuple[str, float] | None:
    """A point's ``best_refined``: (the refined method it names, its Δv, m/s), or None; InputError
    if it names no refined trajectory of the point (its Δv is checked against the controls)."""
    if best is None:
        return None
    best = _obj(best, f"{where}: best_refined")
    m = best.get("method")
    if m not in REFINED or m not in found:
        raise InputError(
            f"{where}: best_refined names {_show(m)}, which is not a refined trajectory of this "
            "flight time"
        )
    return m, _number(best.get("dv"), f"{where}: best_refined.dv")


def _solved(doc: dict) -> Trajectory:
    """A `solve --json` trajectory, on its scenario's table: a problem that states another Δt,
    ROE set, u_max, safety geometry, uncertainty model or force model is refused."""
    p = _obj(doc["problem"], "problem")
    name = p.get("scenario")
    if name not in SPECS:
        raise InputError(f"problem.scenario {_show(name)} is not one of {', '.join(SPECS)}")
    table = SPECS[name]
    n = _steps(p.get("n_steps"), "problem.n_steps")
    if "n_steps" in doc and doc["n_steps"] != n:
        raise InputError(f"n_steps {_show(doc['n_steps'])} is not the problem's {n}")
    if "scenario" in doc and doc["scenario"] != name:
        raise InputError(f"scenario {_show(doc['scenario'])} is not the problem's {name!r}")

    def differs(what: str, have, want) -> InputError:
        return InputError(
            f"problem.{what} {_show(have)} is not the {name} scenario's {_show(want)}: verify "
            "checks with the scenario's parameters only"
        )

    dt = _number(p.get("dt"), "problem.dt")
    if abs(dt - table.dt) > 1e-9:
        raise differs("dt", dt, table.dt)
    if p.get("kind") != table.kind:
        raise differs("kind", p.get("kind"), table.kind)
    u_max = _number(p.get("u_max"), "problem.u_max")
    if u_max != table.u_max:
        raise differs("u_max", u_max, table.u_max)
    want = asdict(table.safety)
    have = _obj(p.get("safety"), "problem.safety")
    bad = [k for k in sorted(set(want) | set(have)) if have.get(k) != want.get(k)]
    if bad:
        k = bad[0]
        raise differs(f"safety.{k}", have.get(k), want.get(k))
    want = {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(Uncertainty()).items()}
    have = _obj(p.get("uncertainty", want), "problem.uncertainty")
    bad = [k for k in sorted(set(want) | set(have)) if have.get(k) != want.get(k)]
    if bad:
        k = bad[0]
        raise differs(f"uncertainty.{k}", have.get(k), want.get(k))
    if p.get("j2", True) is not True:
        raise differs("j2", p.get("j2"), True)
    c = _obj(p.get("chief"), "problem.chief")
    chief = _perigee(
        OrbitalElements(
            *(_number(c.get(k), f"problem.chief.{k}") for k in ("a", "e", "i", "raan", "argp", "M"))
        ),
        "problem.chief",
    )
    problem = Problem(
        scenario=name,
        seed=int(_number(p.get("seed", 0), "problem.seed")),
        index=int(_number(p.get("index", 0), "problem.index")),
        chief=chief,
        kind=table.kind,
        dt=table.dt,
        n_steps=n,
        x0=_vector(p.get("x0"), 6, "problem.x0"),
        xf=_vector(p.get("xf"), 6, "problem.xf"),
        u_max=table.u_max,
        safety=table.safety,
        uncertainty=Uncertainty(),
        j2=True,
    )
    method = doc.get("method")
    cost = doc.get("cost")
    return Trajectory(
        method if method in SOLVE_METHODS else "trajectory",
        problem,
        _controls(doc["controls"], n, "controls"),
        True,  # a solve file's trajectory is checked whatever its method
        None if cost is None else _number(cost, "cost"),
        source="solve",
    )
