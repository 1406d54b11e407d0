"""One-orbit means of a flown pair, and the osculating start whose means are given ones.

A cheap substitute for an analytic osculating → mean map: the J2 short-period terms are periodic in
the mean anomaly and average out over one orbit; secular drift (linear in t) passes a centred
average unchanged. ``verification.run_case`` uses two nested averages (a triangle window over two
periods): a single one leaves a ripple when the separation drifts, because the relative
short-period amplitude then grows linearly in time (docs/verification.md). Units: SI (m, s, rad);
ROE dimensionless, a·ROE in m.
"""

from __future__ import annotations

import numpy as np

from tradespace import roe
from tradespace.flight.integrate import PairTrajectory, integrate_pair
from tradespace.orbits import (
    OrbitalElements,
    elements_to_rv,
    rv_to_elements,
    secular_rates,
    wrap_to_pi,
)
from tradespace.shortperiod import (
    from_nonsingular,
    mean_to_osculating,
    nonsingular,
    sense,
)

__all__ = ["WINDOWS", "averaging_window", "one_orbit_means", "osculating_start"]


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
