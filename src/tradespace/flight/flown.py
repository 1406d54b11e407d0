"""Impulse sequences flown through two-body + J2 from an osculating start, with their drifts.

The one impulse loop (:func:`fly_controlled_batch`: burns applied to the deputy's velocity in the
chief's RTN frame, coasts flown by :func:`tradespace.flight.integrate.propagate_bodies`), and the
free drift after every constrained maneuver (:func:`fly_batch`, :class:`FlownPath`), summarized
against the safety geometry (:class:`NonlinearCheck`, the evaluation's nonlinear check). A batch's
flights equal the ones flown alone, bit for bit (every body takes its own steps). Units: SI (m, s,
m/s); a·ROE in m, ROE dimensionless.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from tradespace import flight_loops, roe
from tradespace.flight.integrate import _fly_samples, propagate_bodies
from tradespace.flight.means import osculating_start
from tradespace.orbits import OrbitalElements, elements_to_rv

if TYPE_CHECKING:
    from tradespace.dynamics import LinearDynamics
    from tradespace.optimize.safety import SafetyModel
    from tradespace.scenarios import Problem

__all__ = [
    "NonlinearCheck",
    "FlownPath",
    "fly_impulses",
    "fly",
    "fly_batch",
    "fly_controlled_batch",
    "fly_controlled",
    "start_states",
    "SEGMENT_SAMPLES",
    "FLIGHT_SAMPLES",
]

SEGMENT_SAMPLES = 9  # range samples per coast arc, ends included
# flown drift range samples per interval of the SafetyModel's (dense) drift epochs
FLIGHT_SAMPLES = 4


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

    def assess(self, problem: Problem, safety: SafetyModel) -> NonlinearCheck:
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
    return fly(problem, lin, controls, safety, start).assess(problem, safety)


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
    flight times of a trade study share their chief and x0, so one start serves them all).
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
    # maneuver epochs some drift starts from: the chief once each
    k_all = np.unique(np.concatenate(steps))
    owner = np.concatenate([np.full(len(ks), b) for b, ks in enumerate(steps)])
    k_d = np.concatenate(steps)
    # the chief's states at every maneuver epoch
    longest = int(np.argmax([p.n_steps for p in problems]))
    y = _fly_samples(
        np.concatenate(
            [post[longest, k_all, :2].reshape(-1, 6), post[owner, k_d, 2:].reshape(-1, 6)]
        ),
        tau_s,
        n_eval,
        problems[0].j2,
    )
    # each drift in its chief's RTN frame
    drift = flight_loops.rtn_offsets(y, np.searchsorted(k_all, k_d), len(k_all))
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
