"""Two-body + J2 integration of spacecraft: scipy's DOP853 on a shared-step system, and the same
method compiled per body (:mod:`tradespace.flight_loops`), which every flight of the package flies.

Units: ECI states r (m), v (m/s), times in s from the epoch t = 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from tradespace import flight_loops
from tradespace.jit import contiguous

__all__ = ["integrate_bodies", "PairTrajectory", "integrate_pair", "propagate_bodies"]

_RTOL = 1e-11  # propagate_bodies' tolerances (the evaluation's flights)
_ATOL = (1e-5, 1e-8)  # m, m/s
_ATOL_6 = np.r_[np.full(3, _ATOL[0]), np.full(3, _ATOL[1])]


def _rhs(j2: bool):
    """d/dt of the stacked state ``(6M,)`` = [r_1, v_1, …, r_M, v_M] (m, m/s): [v_j, a(r_j)], the
    compiled loop :func:`tradespace.flight_loops.gravity_rhs` (point mass + J2: a numpy right-hand
    side was most of a trade study's flights, in dispatch)."""
    j2 = bool(j2)
    return lambda _t, y: flight_loops.gravity_rhs(contiguous(y), j2)


def integrate_bodies(
    r,
    v,
    t_end: float,
    *,
    j2: bool,
    rtol: float,
    atol_pos: float,
    atol_vel: float,
    t_eval: np.ndarray | None = None,
    dense_output: bool = False,
):
    """Fly M bodies (ECI r m, v m/s at t = 0, each ``(M, 3)``) from t = 0 to ``t_end`` s (either sign).

    One 6M-state DOP853 system (absolute tolerances ``atol_pos`` m and ``atol_vel`` m/s per
    component), so every body takes the same steps. Returns scipy's ``OdeResult`` (``y``:
    ``(6M, n_t)``, bodies in order, each [r, v]); the caller checks ``success``.
    """
    from scipy.integrate import solve_ivp

    r, v = np.asarray(r, dtype=float), np.asarray(v, dtype=float)
    m = r.shape[0]
    y0 = np.concatenate([r, v], axis=1).ravel()
    atol = np.tile(np.r_[np.full(3, atol_pos), np.full(3, atol_vel)], m)
    return solve_ivp(
        _rhs(j2),
        (0.0, float(t_end)),
        y0,
        method="DOP853",
        rtol=rtol,
        atol=atol,
        t_eval=t_eval,
        dense_output=dense_output,
    )


@dataclass(frozen=True)
class PairTrajectory:
    """Dense nonlinear trajectory of chief and deputy on [t_min, t_max] (s from the epoch t = 0)."""

    backward: object  # OdeSolution on [t_min, 0]
    forward: object  # OdeSolution on [0, t_max]
    t_min: float
    t_max: float
    n_rhs: int  # right-hand-side evaluations used (cost)

    def states(self, t):
        """(r_c, v_c, r_d, v_d) at times t (any shape ``(...)``), each ``(..., 3)``, m and m/s."""
        t = np.asarray(t, dtype=float)
        flat = t.ravel()
        if flat.size and (flat.min() < self.t_min - 1e-6 or flat.max() > self.t_max + 1e-6):
            raise ValueError(f"times outside the integrated span [{self.t_min}, {self.t_max}] s")
        y = np.empty((flat.size, 12))
        neg = flat < 0.0
        if np.any(neg):
            y[neg] = self.backward(flat[neg]).T
        if np.any(~neg):
            y[~neg] = self.forward(flat[~neg]).T
        y = y.reshape(t.shape + (12,))
        return y[..., 0:3], y[..., 3:6], y[..., 6:9], y[..., 9:12]


def integrate_pair(
    r_c,
    v_c,
    r_d,
    v_d,
    t_min: float,
    t_max: float,
    j2: bool = True,
    rtol: float = 1e-12,
    atol_pos: float = 1e-6,
    atol_vel: float = 1e-9,
) -> PairTrajectory:
    """Integrate chief and deputy (ECI states at t = 0, m and m/s, each ``(3,)``) over
    [t_min ≤ 0, t_max ≥ 0] s: :func:`integrate_bodies` backwards and forwards, with dense output.
    """
    r, v = np.stack([r_c, r_d]), np.stack([v_c, v_d])
    kw = dict(j2=j2, rtol=rtol, atol_pos=atol_pos, atol_vel=atol_vel, dense_output=True)
    back = integrate_bodies(r, v, t_min, **kw)
    fwd = integrate_bodies(r, v, t_max, **kw)
    if not (back.success and fwd.success):
        raise RuntimeError(f"integration failed: {back.message} / {fwd.message}")
    return PairTrajectory(back.sol, fwd.sol, float(t_min), float(t_max), int(back.nfev + fwd.nfev))


def propagate_bodies(
    r: np.ndarray, v: np.ndarray, duration: float, n_eval: int, j2: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """Two-body (+ J2 unless ``j2`` is False) flight of M independent bodies (ECI r m, v m/s, each
    ``(M, 3)``) over ``duration`` s (either sign); returns r, v ``(n_eval, M, 3)`` at
    ``linspace(0, duration, n_eval)``.

    Each body is flown alone: :func:`tradespace.flight_loops.fly_bodies`, the compiled DOP853 with
    ``solve_ivp``'s step control (rtol 1e-11, atol 1e-5 m and 1e-8 m/s), so a body's samples do not
    depend on what else is in the batch. Why not :func:`integrate_bodies`: stepping one 6M-state
    system through scipy was most of a trade study's closure, in dispatch; the compiled flight is as
    accurate as the shared-step system (``benchmarks/bench_flights.py``), and
    ``tests/test_flight_loops.py`` holds it to ``solve_ivp`` flown alone."""
    y = _fly_samples(
        np.concatenate([np.asarray(r, dtype=float), np.asarray(v, dtype=float)], axis=1),
        duration,
        n_eval,
        j2,
    )
    return y[..., :3], y[..., 3:]


@cache
def _dop853() -> tuple[np.ndarray, ...]:
    """Hairer's DOP853 tableau and dense-output coefficients as scipy's ``solve_ivp`` uses them
    (A, B, E3, E5, D: what :func:`tradespace.flight_loops.fly_bodies` takes), read on first use:
    importing ``scipy.integrate`` is slow, and a trade study's start should not wait for it (its
    osculating start imports it on a side thread)."""
    from scipy.integrate._ivp import dop853_coefficients as c

    return tuple(
        np.ascontiguousarray(getattr(c, k), dtype=float) for k in ("A", "B", "E3", "E5", "D")
    )


def _fly_samples(y0: np.ndarray, duration: float, n_eval: int, j2: bool) -> np.ndarray:
    """:func:`propagate_bodies` on stacked states ``y0`` ``(M, 6)``: ``(n_eval, M, 6)``."""
    y, ok = flight_loops.fly_bodies(
        contiguous(y0),
        np.linspace(0.0, float(duration), int(n_eval)),
        bool(j2),
        _RTOL,
        _ATOL_6,
        *_dop853(),
    )
    if not ok.all():
        raise RuntimeError(
            f"integration failed for {int((~ok).sum())} of {len(ok)} bodies "
            "(the step size collapsed, or a state is not finite)"
        )
    return y
