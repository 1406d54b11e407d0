"""Nonlinear flight: two-body + J2 integration of spacecraft, one-orbit means, impulses flown.

The package's one home for full nonlinear propagation (the truth the linear ROE model is checked
against). Units are SI throughout: m, s, rad, m/s; ECI states r (m), v (m/s); a·ROE in m (ROE
themselves are dimensionless).

* :func:`integrate_bodies`: M independent bodies as one 6M-state system (``solve_ivp``, DOP853),
  so all take the same steps; with dense output for
* :func:`integrate_pair`: chief and deputy, backwards and forwards from t = 0, with dense output
  (:class:`PairTrajectory`); used by mean extraction and ``tradespace.verification``.
* :func:`propagate_bodies`: M bodies sampled on a uniform grid, each flown alone by the same
  method compiled (:func:`tradespace.flight_loops.fly_bodies`); every flight below flies it.
* :func:`one_orbit_means`: centred one-period moving averages of the osculating chief elements
  and of the osculating ROE at any epochs. This is a cheap substitute for an analytic
  osculating→mean map: the J2 short-period terms are periodic in the mean anomaly and average out
  over one orbit; secular drift (linear in t) passes a centred average unchanged.
  ``verification.run_case`` uses two nested averages (a triangle window over two periods): a
  single one leaves a ripple of ~1e-3 of the separation when the separation drifts, because the
  relative short-period amplitude then grows linearly in time (see docs/verification.md).
* :func:`osculating_start`: osculating chief and ROE whose one-orbit means are given ones.
* :func:`fly_controlled_batch`: the one impulse loop (burns applied in the chief's RTN frame, coasts
  flown), sampled per coast, for B sequences from one start flown as one system (a trade study's
  flight times: one chief and B deputies); :func:`fly_controlled` is its batch of one (the
  export's ephemerides).
* :func:`fly_batch` / :func:`fly`: impulse sequences flown from that start, with the free drift
  after every constrained maneuver, all drifts of a batch in one integration (:class:`FlownPath`);
  :func:`fly_impulses` summarizes one (:class:`NonlinearCheck`), the evaluation's nonlinear check.
  A batch's flights equal the ones flown alone, bit for bit (every body takes its own steps).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import cache
from typing import TYPE_CHECKING, Any

import numpy as np

from tradespace import flight_loops, roe
from tradespace.jit import contiguous
from tradespace.orbits import (
    OrbitalElements,
    elements_to_rv,
    rv_to_elements,
    secular_rates,
    wrap_to_pi,
)
from tradespace.shortperiod import from_nonsingular, mean_to_osculating, nonsingular, sense

if TYPE_CHECKING:
    from tradespace.dynamics import LinearDynamics
    from tradespace.optimize.safety import SafetyModel
    from tradespace.scenarios import Problem

__all__ = [
    "integrate_bodies",
    "PairTrajectory",
    "integrate_pair",
    "propagate_bodies",
    "WINDOWS",
    "averaging_window",
    "one_orbit_means",
    "osculating_start",
    "NonlinearCheck",
    "fly_impulses",
    "fly",
    "fly_batch",
    "fly_controlled_batch",
    "fly_controlled",
    "start_states",
    "FlownPath",
    "SEGMENT_SAMPLES",
    "FLIGHT_SAMPLES",
]

_RTOL = 1e-11  # propagate_bodies' tolerances (the evaluation's flights)
_ATOL = (1e-5, 1e-8)  # m, m/s
_ATOL_6 = np.r_[np.full(3, _ATOL[0]), np.full(3, _ATOL[1])]
SEGMENT_SAMPLES = 9  # range samples per coast arc, ends included
FLIGHT_SAMPLES = (
    4  # flown drift range samples per interval of the SafetyModel's (dense) drift epochs
)


# ----- dynamics -------------------------------------------------------------------------------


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
    system through scipy was most of a trade study's closure, in dispatch. Measured by
    ``python benchmarks/bench_flights.py``: a study's drift flight (547 bodies over 6 h at 1857
    samples) 0.32 → 0.15 s; against ``solve_ivp`` flown alone, ≤ 1e-6 m; against the same method at
    rtol 1e-14 over 6 h (e 0.001–0.3, deputies 0.1–20 km away), absolute ≤ 2.0 mm and relative to
    the chief ≤ 0.5 mm, as the shared-step system's (≤ 2.5 mm and ≤ 0.6 mm);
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
    importing ``scipy.integrate`` costs 0.6–1.2 s, which a trade study's start should not wait for
    (its osculating start imports it on a side thread)."""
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


# ----- one-orbit mean extraction --------------------------------------------------------------


def _window_weights(samples_per_orbit: int, passes: int) -> np.ndarray:
    """Quadrature weights of ``passes`` nested one-period moving averages on a uniform grid.

    One pass: the trapezoid rule on N+1 points spanning one window (endpoints halved), i.e. the
    rectangle rule on one full period, exact for every harmonic below N/2 of a signal with that
    period. ``passes`` passes: the discrete convolution of that boxcar with itself (a triangle for
    two), spanning ``passes`` windows on passes·N + 1 points. Its transfer function has a zero of
    order ``passes`` at every harmonic, so it also annihilates harmonics whose amplitude drifts
    linearly in time (two passes) and is far less sensitive to a window slightly off the period.
    """
    n = int(samples_per_orbit)
    box = np.ones(n + 1)
    box[0] = box[-1] = 0.5
    box /= box.sum()
    w = np.ones(1)
    for _ in range(int(passes)):
        w = np.convolve(w, box)
    return w


def _average(values, weights):
    """Weighted average along the last axis."""
    return np.tensordot(values, weights, axes=([-1], [0]))


def one_orbit_means(
    traj: PairTrajectory,
    t,
    window: float,
    kind: str = "qns",
    samples_per_orbit: int = 400,
    passes: int = 1,
) -> tuple[OrbitalElements, np.ndarray]:
    """Mean chief elements and mean ROE (dimensionless) at epochs t ``(K,)`` s, by one-orbit averaging.

    At each epoch the osculating elements of chief and deputy are sampled at ``samples_per_orbit``
    points per window over [t − passes·window/2, t + passes·window/2] and averaged (``passes``
    nested centred moving averages of length ``window`` s; ``passes=1`` is the plain one-period
    average), each body on its own, in nonsingular (equinoctial) elements of the chief's
    orientation (:func:`tradespace.shortperiod.nonsingular`: regular at e → 0 and i → 0 or π; the
    mean longitude unwrapped). The mean ROE are then the ROE of the two mean element sets, the
    definition the secular model and the STMs use. (Averaging the osculating ROE instead differs by
    products of short-period terms: measured 3 m per m/s of along-track Δv at 290 km on an e = 0.08
    chief.)

    Returns ``(chief_mean, roe_mean)``: elements with fields ``(K,)`` and an array ``(K, 6)``;
    the mean δλ is wrapped to (−π, π].
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    w = _window_weights(samples_per_orbit, passes)
    s = (np.arange(w.size) / samples_per_orbit - 0.5 * passes) * window
    r_c, v_c, r_d, v_d = traj.states(t[:, None] + s[None, :])  # (K, S, 3) each
    oc = rv_to_elements(r_c, v_c)
    orientation = float(sense(oc[0, 0]))

    def mean(osc: OrbitalElements) -> OrbitalElements:
        z = nonsingular(osc, orientation)
        z[..., 5] = np.unwrap(z[..., 5], axis=-1)
        return from_nonsingular(np.moveaxis(_average(np.moveaxis(z, -1, 0), w), 0, -1), orientation)

    chief = mean(oc)
    x_mean = roe.from_elements(chief, mean(rv_to_elements(r_d, v_d)), kind)
    x_mean[:, 1] = wrap_to_pi(x_mean[:, 1])
    return chief, x_mean


WINDOWS = ("keplerian", "anomalistic", "draconic", "osculating")


def averaging_window(chief_mean: OrbitalElements, which: str = "keplerian") -> float:
    """Averaging window, s, from (first-pass) mean chief elements.

    keplerian: 2π/n̄ (n̄ from the mean a); anomalistic: 2π/Ṁ; draconic: 2π/(Ṁ + ω̇), the period
    of the mean argument of latitude, which carries the dominant near-circular J2 terms (in 2u).
    """
    raan_dot, argp_dot, M_dot = secular_rates(chief_mean)
    values = {
        "keplerian": 2.0 * np.pi / chief_mean.mean_motion,
        "anomalistic": 2.0 * np.pi / M_dot,
        "draconic": 2.0 * np.pi / (M_dot + argp_dot),
    }
    if which not in values:
        raise ValueError(f"unknown window {which!r}; expected one of {', '.join(WINDOWS)}")
    return float(values[which])


# ----- impulses flown from mean initial conditions --------------------------------------------


def osculating_start(
    chief: OrbitalElements, x0: np.ndarray, kind: str, j2: bool = True, iterations: int = 2
) -> tuple[OrbitalElements, np.ndarray]:
    """Osculating chief elements and ROE (dimensionless ``(6,)``) at t_0 whose one-orbit means are
    ``chief`` and ``x0`` (a·ROE, m ``(6,)``).

    Started from the analytic short-period map (:mod:`tradespace.shortperiod`, ≈ 10 m off in a on
    LEO), then a fixed-point iteration on the measured mean: each step one integration over
    ±1.05 orbit and :func:`one_orbit_means` with two nested passes. One pass is not enough: when
    the separation drifts, the relative short-period amplitude grows linearly in time and a single
    centred average keeps ≈ 1/(4π) of its growth per orbit (measured: 2–13 m of mean δa on LEO
    starts 16–20 km apart, ≈ 50 m of terminal miss after one orbit)."""
    target = np.asarray(x0, dtype=float) / float(chief.a)
    if not j2:
        return chief, target.copy()  # Keplerian: mean = osculating
    c_osc = mean_to_osculating(chief)
    x_osc = roe.from_elements(c_osc, mean_to_osculating(roe.to_elements(chief, target, kind)), kind)
    period = averaging_window(chief, "keplerian")
    # the chief is corrected in nonsingular (equinoctial) elements: with e, ω, i and Ω separately, a
    # near-circular or near-equatorial chief's correction can push e or i out of range
    I = sense(chief)
    goal = nonsingular(chief, I)
    for _ in range(iterations):
        r_c, v_c = elements_to_rv(c_osc)
        r_d, v_d = elements_to_rv(roe.to_elements(c_osc, x_osc, kind))
        traj = integrate_pair(r_c, v_c, r_d, v_d, -1.05 * period, 1.05 * period)
        c_mean, x_mean = one_orbit_means(traj, [0.0], period, kind, passes=2)
        dc = goal - nonsingular(c_mean[0], I)
        dc[5] = wrap_to_pi(dc[5])
        dx = target - x_mean[0]
        dx[1] = wrap_to_pi(dx[1])
        c_osc, x_osc = from_nonsingular(nonsingular(c_osc, I) + dc, I), x_osc + dx
    return c_osc, x_osc


@dataclass(frozen=True)
class NonlinearCheck:
    """An impulse sequence flown through two-body + J2 (the problem's force model), started from
    the osculating states whose one-orbit means are the problem's chief and x0 (:func:`osculating_start`).

    terminal_miss_m / terminal_velocity_miss_mps: |flown − waypoint| after the last impulse, RTN
    position (m) and velocity (m/s), waypoint Ψ_N x_f; initial_separation_m: |r_RTN(t_0)|, m;
    min_controlled_range_m: closest approach along the controlled coasts, m; min_drift_margin_m:
    min over constrained maneuvers k and drift samples of (range − active radius r_k), m;
    koz_margin_m: min over all drifts of (range − keep-out radius), m (negative: entered); flags:
    whether the controlled path / any drift enters the keep-out sphere, a drift the active sphere.
    """

    terminal_miss_m: float
    terminal_velocity_miss_mps: float
    initial_separation_m: float
    min_controlled_range_m: float
    controlled_enters_koz: bool
    min_drift_range_m: float
    min_drift_margin_m: float
    drift_enters_active: bool
    drift_enters_koz: bool
    koz_margin_m: float

    @property
    def relative_miss(self) -> float:
        """terminal_miss_m / initial_separation_m (dimensionless)."""
        return self.terminal_miss_m / self.initial_separation_m

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "relative_miss": self.relative_miss}


@dataclass(frozen=True)
class FlownPath:
    """An impulse sequence flown through two-body + J2 (:func:`fly`): what the check
    (:meth:`check`) and the osculating closure (:mod:`tradespace.optimize.closure`) read.

    final_rtn / target_rtn: ``(6,)`` RTN state after the last impulse and the waypoint Ψ_N x_f
    (m, m/s); drift_rtn: ``(n_eval, K, 3)`` RTN positions (m) of the drift after every constrained
    maneuver at linspace(0, τ^s, n_eval), n_eval = FLIGHT_SAMPLES·(M − 1) + 1, so every
    FLIGHT_SAMPLES-th sample is one of the safety model's M drift epochs; controlled_ranges: the
    range (m) sampled along the controlled coasts; initial_separation_m: |r_RTN(t_0)|. Frames: the
    osculating chief's RTN axes (ranges do not depend on them)."""

    final_rtn: np.ndarray
    target_rtn: np.ndarray
    drift_rtn: np.ndarray
    controlled_ranges: np.ndarray
    initial_separation_m: float

    def drift_at_model_epochs(self) -> np.ndarray:
        """``(K, M, 3)`` the flown drift positions at the safety model's drift epochs, m."""
        return np.swapaxes(self.drift_rtn[::FLIGHT_SAMPLES], 0, 1)

    def check(self, problem: Problem, safety: SafetyModel) -> NonlinearCheck:
        """The summary of this flight against the problem's safety geometry."""
        drift = np.linalg.norm(self.drift_rtn, axis=-1)  # (n_eval, K)
        ctrl = self.controlled_ranges if self.controlled_ranges.size else np.array([np.inf])
        koz = problem.safety.r_koz
        margin = drift - safety.radius[None, :]
        return NonlinearCheck(
            terminal_miss_m=float(np.linalg.norm(self.final_rtn[:3] - self.target_rtn[:3])),
            terminal_velocity_miss_mps=float(
                np.linalg.norm(self.final_rtn[3:] - self.target_rtn[3:])
            ),
            initial_separation_m=self.initial_separation_m,
            min_controlled_range_m=float(ctrl.min()),
            controlled_enters_koz=bool(ctrl.min() < koz),
            min_drift_range_m=float(drift.min()),
            min_drift_margin_m=float(margin.min()),
            drift_enters_active=bool(margin.min() < 0),
            drift_enters_koz=bool(drift.min() < koz),
            koz_margin_m=float(drift.min() - koz),
        )


def fly_impulses(
    problem: Problem,
    lin: LinearDynamics,
    controls: np.ndarray,
    safety: SafetyModel,
    start: tuple[OrbitalElements, np.ndarray] | None = None,
) -> NonlinearCheck:
    """:func:`fly` summarized (:meth:`FlownPath.check`)."""
    return fly(problem, lin, controls, safety, start).check(problem, safety)


def start_states(
    problem: Problem, start: tuple[OrbitalElements, np.ndarray]
) -> tuple[np.ndarray, ...]:
    """(r_c, v_c, r_d, v_d) ECI (m, m/s) at t_0 of an :func:`osculating_start`, in the frame of the
    chief's elements."""
    chief, x_osc = start
    r_c, v_c = elements_to_rv(chief)
    r_d, v_d = elements_to_rv(roe.to_elements(chief, x_osc, problem.kind))
    return r_c, v_c, r_d, v_d


def fly_controlled(
    problem: Problem,
    controls: np.ndarray,
    start: tuple[OrbitalElements, np.ndarray],
    samples_per_coast: int,
) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
    """The controlled path: ``controls`` ``(N, 3)`` (RTN Δv, m/s) applied at t_k = k·Δt to the
    deputy's velocity in the chief's RTN frame, both bodies flown through two-body + J2 between
    burns. Returns the post-burn states ``(N, 4, 3)`` (r_c, v_c, r_d, v_d at each t_k, m and m/s)
    and, per coast k (t_k to t_{k+1}), r and v ``(samples, 2, 3)`` (chief, deputy) at
    ``linspace(0, Δt, samples_per_coast)`` after t_k (the first: post-burn k, the last: before burn
    k + 1). :func:`fly_controlled_batch` of one sequence."""
    post, coasts = fly_controlled_batch([problem], [controls], start, samples_per_coast)
    return post[0], coasts


def fly_controlled_batch(
    problems: list[Problem],
    controls: list[np.ndarray],
    start: tuple[OrbitalElements, np.ndarray],
    samples_per_coast: int,
) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
    """The one impulse loop, for B impulse sequences from one start (a trade study's flight times:
    one chief, x0 and Δt; horizons N_b may differ): one chief and B deputies flown as one system,
    each deputy's burns ``controls[b]`` ``(N_b, 3)`` (RTN Δv, m/s) applied at t_k = k·Δt in the
    chief's RTN frame. Returns the post-burn states ``(B, max N_b, 4, 3)`` (r_c, v_c, r_d, v_d;
    NaN past a sequence's last burn) and, per coast k, r and v ``(samples, 1 + B, 3)`` (the chief,
    then the deputies; a deputy past its last burn coasts on, unused). The flights' check, the
    closure and the export's ephemerides all fly this loop."""
    p0 = problems[0]
    if any((p.dt, p.kind, p.j2) != (p0.dt, p0.kind, p0.j2) for p in problems):
        raise ValueError("a batch of flights must share Δt, the ROE kind and the force model")
    r_c, v_c, r_1, v_1 = start_states(p0, start)
    n = np.array([p.n_steps for p in problems])
    B, n_max = len(problems), int(n.max())
    r_d, v_d = np.tile(r_1, (B, 1)), np.tile(v_1, (B, 1))
    post = np.full((B, n_max, 4, 3), np.nan)
    coasts = []
    for k in range(n_max):
        burning = np.flatnonzero(k < n)
        u = np.array([controls[b][k] for b in burning])
        v_d[burning] += (
            roe.rtn_to_eci(r_c, v_c, np.concatenate([np.zeros_like(u), u], axis=1))[1] - v_c
        )
        post[burning, k] = np.stack(
            np.broadcast_arrays(r_c, v_c, r_d[burning], v_d[burning]), axis=1
        )
        if k == n_max - 1:
            break
        r, v = propagate_bodies(
            np.vstack([r_c, r_d]), np.vstack([v_c, v_d]), p0.dt, samples_per_coast, p0.j2
        )
        coasts.append((r, v))
        r_c, v_c, r_d, v_d = r[-1, 0], v[-1, 0], r[-1, 1:], v[-1, 1:]
    return post, coasts


def fly(
    problem: Problem,
    lin: LinearDynamics,
    controls: np.ndarray,
    safety: SafetyModel,
    start: tuple[OrbitalElements, np.ndarray] | None = None,
) -> FlownPath:
    """Fly ``controls`` ``(N, 3)`` (RTN Δv, m/s, applied at t_k in the chief's RTN frame) from x0
    (mean a·ROE about the mean chief, see :func:`osculating_start`) and drift after every constrained
    maneuver over τ^s (``safety``: the problem's SafetyModel; ``lin``: its linear dynamics, for the
    waypoint Ψ_N x_f). ``start``: the problem's :func:`osculating_start`, if already computed (the
    flight times of a trade study share their chief and x0, so one start serves them all; ~0.5 s).
    :func:`fly_batch` of one."""
    if start is None:
        start = osculating_start(problem.chief, problem.x0, problem.kind, problem.j2)
    return fly_batch([problem], [lin], [controls], [safety], start)[0]


def fly_batch(
    problems: list[Problem],
    lins: list[LinearDynamics],
    controls: list[np.ndarray],
    safeties: list[SafetyModel],
    start: tuple[OrbitalElements, np.ndarray],
) -> list[FlownPath]:
    """:func:`fly` for B impulse sequences from one osculating ``start`` (a trade study's flight
    times and methods: one chief, x0 and Δt), flown together: the controlled paths coast by coast
    (:func:`fly_controlled_batch`), then every drift of every sequence in one compiled call
    (:func:`propagate_bodies`), with the chief once per maneuver epoch. Every body is flown alone,
    so each sequence's flight is the one :func:`fly` gives it, bit for bit (docs/mission.md for
    the study's closure time)."""
    post, coasts = fly_controlled_batch(problems, controls, start, SEGMENT_SAMPLES)
    sep0 = float(np.linalg.norm(roe.eci_to_rtn(*start_states(problems[0], start))[:3]))
    taus = {(float(s.tau[-1]), len(s.tau)) for s in safeties}
    if len(taus) != 1:
        raise ValueError("a batch of flights must share the drift grid (τ^s and its epochs)")
    ((tau_s, m),) = taus
    n_eval = FLIGHT_SAMPLES * (m - 1) + 1
    steps = [s.steps for s in safeties]
    k_all = np.unique(
        np.concatenate(steps)
    )  # maneuver epochs some drift starts from: the chief once each
    owner = np.concatenate([np.full(len(ks), b) for b, ks in enumerate(steps)])
    k_d = np.concatenate(steps)
    longest = int(
        np.argmax([p.n_steps for p in problems])
    )  # the chief's states at every maneuver epoch
    y = _fly_samples(
        np.concatenate(
            [post[longest, k_all, :2].reshape(-1, 6), post[owner, k_d, 2:].reshape(-1, 6)]
        ),
        tau_s,
        n_eval,
        problems[0].j2,
    )
    drift = flight_loops.rtn_offsets(
        y, np.searchsorted(k_all, k_d), len(k_all)
    )  # each drift in its chief's RTN frame
    # ranges along the coasts (a rotation keeps lengths: no frame needed), (coasts, samples, B)
    ranges = (
        np.linalg.norm(np.stack([rr[:, 1:] - rr[:, :1] for rr, _ in coasts]), axis=-1)
        if coasts
        else np.zeros((0, SEGMENT_SAMPLES, len(problems)))
    )
    out, first = [], 0
    for b, (p, lin) in enumerate(zip(problems, lins)):
        n, K = p.n_steps, len(steps[b])
        out.append(
            FlownPath(
                final_rtn=roe.eci_to_rtn(*post[b, n - 1]),
                target_rtn=lin.psi[-1] @ p.xf,
                drift_rtn=drift[:, first : first + K],
                controlled_ranges=ranges[: n - 1, :, b].ravel(),
                initial_separation_m=sep0,
            )
        )
        first += K
    return out
