"""`tradespace verify FILE`: fly saved trajectories through two-body + J2, independently of how
they were made.

A file is either a trade study's ``pareto.json`` (its refined trajectories, ART-SCP and CVX-SCP,
at every flight time: the ones it reports as passively safe; with ``everything`` also the ART
rollouts and the relaxations, which make no such claim) or one trajectory as ``tradespace solve
--json`` prints it (its ``problem`` and
``controls``). Each trajectory's controls are flown from the osculating states whose one-orbit
means are the problem's chief and x0 (:func:`tradespace.flight.fly_batch`, the flight `pareto` and
`evaluate` report), with the free drift after every constrained maneuver; the states in the file
are not used. A trajectory is **safe** when no drift enters its active sphere (the approach
ellipsoid, then the keep-out zone) and no controlled coast enters the keep-out zone.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tradespace.errors import InputError
from tradespace.flight import NonlinearCheck, fly_batch, osculating_start
from tradespace.mission.pareto import LABELS, TradeSpec
from tradespace.optimize.safety import SafetyModel
from tradespace.orbits import OrbitalElements
from tradespace.scenarios import ELLIPTIC, Problem

REFINED = ("art_scp", "cvx_scp")  # a study's trajectories that claim passive safety
UNREFINED = ("art", "cvx")


@dataclass(frozen=True)
class Trajectory:
    """One saved trajectory: a label (flight time and method), its problem, controls ``(N, 3)``
    m/s, and whether it claims passive safety (a refinement; ART and CVX make no such claim)."""

    label: str
    problem: Problem
    controls: np.ndarray
    refined: bool = True


@dataclass(frozen=True)
class Verified:
    """A trajectory and its flight."""

    trajectory: Trajectory
    flown: NonlinearCheck

    @property
    def safe(self) -> bool:
        f = self.flown
        return not (f.drift_enters_active or f.drift_enters_koz or f.controlled_enters_koz)

    def to_dict(self) -> dict:
        return {
            "label": self.trajectory.label,
            "n_steps": self.trajectory.problem.n_steps,
            "safe": self.safe,
            **self.flown.to_dict(),
        }


def load(path: Path | str) -> object:
    """The JSON document in ``path``; InputError (one line) if it is missing or unreadable."""
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: not readable JSON ({exc})") from None


def read(path: Path | str, everything: bool = False) -> list[Trajectory]:
    """The trajectories of a pareto.json (``everything``: ART and CVX too) or a trajectory JSON;
    InputError (one line) if the file is neither, or is unreadable."""
    return parse(load(path), everything, str(path))


def parse(doc: object, everything: bool = False, where: str = "the study") -> list[Trajectory]:
    """:func:`read` of a loaded document; ``where`` names it in the one-line errors."""
    path = where
    try:
        if isinstance(doc, dict) and "points" in doc:
            return _study(doc, REFINED + UNREFINED if everything else REFINED)
        if isinstance(doc, dict) and "problem" in doc and "controls" in doc:
            problem = Problem.from_dict(doc["problem"])
            method = str(doc.get("method", "trajectory"))
            return [
                Trajectory(
                    method,
                    problem,
                    _controls(doc["controls"], problem),
                    method not in ("cvx", "art"),
                )
            ]
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, InputError):
            raise InputError(f"{path}: {exc}") from None
        raise InputError(f"{path}: malformed ({type(exc).__name__}: {exc})") from None
    raise InputError(
        f"{path}: neither a pareto.json (no 'points') nor a trajectory JSON ('problem' and 'controls')"
    )


def _study(doc: dict, methods: tuple[str, ...]) -> list[Trajectory]:
    t = doc["target"]
    if abs(float(doc["dt_s"]) - float(ELLIPTIC.dt)) > 1e-9:
        raise InputError(f"dt_s {doc['dt_s']} is not the elliptic scenario's {ELLIPTIC.dt} s")
    chief = OrbitalElements.from_degrees(
        t["a_km"], t["e"], t["i_deg"], t["raan_deg"], t["argp_deg"], t["M_deg"]
    )
    lo, hi = doc["tof_range_h"]
    spec = TradeSpec(
        chief,
        np.asarray(doc["initial_roe_m"], dtype=float),
        np.asarray(doc["final_rtn"], dtype=float),
        lo * 3600,
        hi * 3600,
        max(len(doc["points"]), 1),
        name=t.get("name", "target"),
    )
    out = []
    for j, point in enumerate(doc["points"]):
        problem = spec.problem(int(point["n_steps"]), j)
        for m in methods:
            r = point.get(m)
            if r and r.get("controls_mps") is not None and r.get("dv") is not None:
                out.append(
                    Trajectory(
                        f"{point['tof_h']:.2f} h {LABELS[m]}",
                        problem,
                        _controls(r["controls_mps"], problem),
                        m in REFINED,
                    )
                )
    if not out:
        raise InputError(
            "no trajectory of "
            + ", ".join(LABELS[m] for m in methods)
            + " to fly"
            + ("" if UNREFINED[0] in methods else " (a study without refinement: add --all)")
        )
    return out


def _controls(raw, problem: Problem) -> np.ndarray:
    u = np.asarray(raw, dtype=float)
    if u.shape != (problem.n_steps, 3) or not np.all(np.isfinite(u)):
        raise InputError(
            f"controls must be {problem.n_steps} finite RTN Δv triples, got shape {u.shape}"
        )
    return u


def verify(trajectories: list[Trajectory]) -> list[Verified]:
    """Fly every trajectory, those that share a chief, x0 and Δt (a study's) from one osculating
    start and as one system (:func:`tradespace.flight.fly_batch`); results in the given order."""
    groups: dict[bytes, list[int]] = {}
    for j, tr in enumerate(trajectories):
        p = tr.problem
        key = (
            p.chief.as_array().tobytes()
            + np.asarray(p.x0, dtype=float).tobytes()
            + np.float64(p.dt).tobytes()
            + p.kind.encode()
            + bytes([p.j2])
        )
        groups.setdefault(key, []).append(j)
    out: list[Verified | None] = [None] * len(trajectories)
    for members in groups.values():
        probs = [trajectories[j].problem for j in members]
        p = probs[0]
        start = osculating_start(p.chief, p.x0, p.kind, p.j2)
        lins = [q.dynamics() for q in probs]
        safeties = [
            SafetyModel.build(q, lin) for q, lin in zip(probs, lins)
        ]  # the drift grid and the spheres
        paths = fly_batch(probs, lins, [trajectories[j].controls for j in members], safeties, start)
        for j, q, safety, path in zip(members, probs, safeties, paths):
            out[j] = Verified(trajectories[j], path.assess(q, safety))
    return out
