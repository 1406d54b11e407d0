"""The flight's compiled integrator (:mod:`tradespace.flight`): the two-body + J2 right-hand side,
DOP853 with ``solve_ivp``'s step control and dense output flown for each body alone, and the
flown deputies' positions in their chiefs' RTN frames.

Units SI: ECI states [r m, v m/s], times s, accelerations m/s², RTN positions m.

Why compiled (numba, ``cache=True``, :mod:`tradespace.jit`): scipy's stepping of one 6M-state
system, and the numpy right-hand side inside it, were most of a trade study's flights, in dispatch
(measurements: docs/mission.md). ``tests/test_flight_loops.py`` holds the integrator to
``solve_ivp`` flown alone and the right-hand side to its numpy form (tests/reference/flight.py).
"""

from __future__ import annotations

import numpy as np

from tradespace.constants import J2, MU_EARTH, R_EARTH
from tradespace.jit import compiled, warms

__all__ = ["gravity_rhs", "fly_bodies", "rtn_offsets"]


@compiled(inline="always")
def _accel(y, j2, out):
    """out = [v, a(r)] of one ECI state ``y`` ``(6,)``: the one body of :func:`gravity_rhs` and :func:`fly_bodies`."""
    x, yy, z = y[0], y[1], y[2]
    r2 = x * x + yy * yy + z * z
    rn = np.sqrt(r2)
    g = -MU_EARTH / (r2 * rn)
    ax, ay, az = g * x, g * yy, g * z
    if j2:
        z2 = z * z / r2
        k = 1.5 * J2 * MU_EARTH * R_EARTH * R_EARTH / (r2 * r2 * rn)
        f = 5.0 * z2 - 1.0
        ax += k * x * f
        ay += k * yy * f
        az += k * z * (5.0 * z2 - 3.0)
    out[0], out[1], out[2], out[3], out[4], out[5] = y[3], y[4], y[5], ax, ay, az


@compiled
def gravity_rhs(y, j2):
    """d/dt of M stacked ECI states ``y`` ``(6M,)`` = [r_1, v_1, …, r_M, v_M] (m, m/s): [v_j, a(r_j)],
    a the point-mass + (if ``j2``) J2 acceleration (m/s²)
    a = −μ r/|r|³ + (3/2) J2 μ R_E²/|r|⁵ · [x(5z²/r² − 1), y(5z²/r² − 1), z(5z²/r² − 3)]
    (its numpy form, which the tests hold this to: tests/reference/flight.py)."""
    out = np.empty_like(y)
    for o in range(0, y.shape[0] - 5, 6):
        _accel(y[o : o + 6], j2, out[o : o + 6])
    return out


@compiled(inline="always")
def _rms(v, scale):
    acc = 0.0
    for c in range(6):
        acc += (v[c] / scale[c]) ** 2
    return np.sqrt(acc / 6.0)


@compiled(inline="always")
def _stages(y, h, A, K, first, stop, j2, yy):
    """The Runge–Kutta stages K[first:stop] of a step h from y (K[s] = f(y + h Σ_j<s A[s, j] K[j]))."""
    for s in range(first, stop):
        for c in range(6):
            acc = 0.0
            for j in range(s):
                acc += A[s, j] * K[j, c]
            yy[c] = y[c] + h * acc
        _accel(yy, j2, K[s])


@compiled(inline="always")
def _initial_step(y, K, j2, rtol, atol, span, direction, scale, yy, f1, err5):
    """The first step size |h| of a body at y (K[0] = f(y)): ``solve_ivp``'s ``select_initial_step``
    for order 7 (scale, yy, f1, err5: scratch ``(6,)``)."""
    for c in range(6):
        scale[c] = atol[c] + abs(y[c]) * rtol
    d0, d1 = _rms(y, scale), _rms(K[0], scale)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, span)
    for c in range(6):
        yy[c] = y[c] + h0 * direction * K[0, c]
    _accel(yy, j2, f1)
    for c in range(6):
        err5[c] = f1[c] - K[0, c]
    d2 = _rms(err5, scale) / h0
    h1 = max(1e-6, h0 * 1e-3) if (d1 <= 1e-15 and d2 <= 1e-15) else (0.01 / max(d1, d2)) ** 0.125
    return min(100.0 * h0, h1, span)


@compiled(inline="always")
def _accepted_step(
    y,
    t,
    h_abs,
    min_step,
    direction,
    t_end,
    j2,
    rtol,
    atol,
    A,
    B,
    E3,
    E5,
    K,
    y_new,
    yy,
    scale,
    err5,
    err3,
):
    """One accepted DOP853 step from (t, y), K[0] = f(y), tried at |h| = h_abs and shrunk until its
    error norm is below 1: (failed, t_new, h, the next |h|), y_new and K[:13] filled. ``failed``:
    the step size fell below ``min_step`` (or is NaN: a non-finite state never takes a step)."""
    t_new, h = t, 0.0
    rejected = False
    while True:
        if not h_abs >= min_step:  # also NaN: a non-finite state never takes a step
            return True, t_new, h, h_abs
        t_new = t + h_abs * direction
        if direction * (t_new - t_end) > 0.0:
            t_new = t_end
        h = t_new - t
        h_abs = abs(h)
        _stages(y, h, A, K, 1, 12, j2, yy)
        for c in range(6):
            acc = 0.0
            for j in range(12):
                acc += B[j] * K[j, c]
            y_new[c] = y[c] + h * acc
        _accel(y_new, j2, K[12])
        for c in range(6):
            scale[c] = atol[c] + max(abs(y[c]), abs(y_new[c])) * rtol
            a5, a3 = 0.0, 0.0
            for j in range(13):
                a5 += E5[j] * K[j, c]
                a3 += E3[j] * K[j, c]
            err5[c], err3[c] = a5 / scale[c], a3 / scale[c]
        n5, n3 = 0.0, 0.0
        for c in range(6):
            n5 += err5[c] * err5[c]
            n3 += err3[c] * err3[c]
        err = 0.0 if (n5 == 0.0 and n3 == 0.0) else h_abs * n5 / np.sqrt((n5 + 0.01 * n3) * 6.0)
        if err < 1.0:
            factor = 10.0 if err == 0.0 else min(10.0, 0.9 * err**-0.125)
            if rejected:
                factor = min(1.0, factor)
            h_abs *= factor
            return False, t_new, h, h_abs
        h_abs *= max(0.2, 0.9 * err**-0.125) if np.isfinite(err) else 0.2
        rejected = True


@compiled(inline="always")
def _dense_samples(out, b, nxt, t_out, t, t_new, h, direction, y, y_new, A, D, K, j2, yy, F):
    """The samples of body b in (t, t_new] from the step's 7th-order dense output (its last three
    stages K[13:16] evaluated here; F: scratch ``(7, 6)``); returns the next sample's index."""
    _stages(y, h, A, K, 13, 16, j2, yy)
    for c in range(6):
        dy = y_new[c] - y[c]
        F[0, c] = dy
        F[1, c] = h * K[0, c] - dy
        F[2, c] = 2.0 * dy - h * (K[12, c] + K[0, c])
        for i in range(4):
            acc = 0.0
            for j in range(16):
                acc += D[i, j] * K[j, c]
            F[3 + i, c] = h * acc
    T = t_out.shape[0]
    while nxt < T and direction * (t_out[nxt] - t_new) <= 0.0:
        if t_out[nxt] == t_new:
            for c in range(6):
                out[nxt, b, c] = y_new[c]
        else:
            x = (t_out[nxt] - t) / h
            for c in range(6):
                acc = 0.0
                for i in range(6, -1, -1):
                    acc += F[i, c]
                    acc *= x if (6 - i) % 2 == 0 else 1.0 - x
                out[nxt, b, c] = y[c] + acc
        nxt += 1
    return nxt


@compiled
def fly_bodies(y0, t_out, j2, rtol, atol, A, B, E3, E5, D):
    """Two-body (+ J2) flight of M independent bodies from their ECI states ``y0`` ``(M, 6)``
    [r m, v m/s] at t = 0, sampled at ``t_out`` ``(T,)`` s (monotone from 0, either sign):
    returns ``(T, M, 6)`` and, per body, whether it reached the end (False: the step size
    collapsed, or the state is not finite; its samples past that point are NaN).

    Each body is its own DOP853 problem (Hairer's 8(5,3) pair with its 7th-order dense output,
    the coefficients ``A``, ``B``, ``E3``, ``E5``, ``D`` of scipy's ``dop853_coefficients``; the
    nodes C are not needed, the right-hand side does not depend on time), with ``solve_ivp``'s
    step control: the initial step of ``select_initial_step``, the error norm of the 5th- and
    3rd-order estimates (RMS over the body's 6 components, scale ``atol + rtol·max(|y|, |y_new|)``,
    ``atol`` ``(6,)``), safety 0.9, step factors 0.2 … 10, exponent −1/8. So a body's flight is
    the one ``solve_ivp(method="DOP853")`` gives it flown alone, whatever else is in the batch."""
    M, T = y0.shape[0], t_out.shape[0]
    out = np.full((T, M, 6), np.nan)
    ok = np.zeros(M, dtype=np.bool_)
    t_end = t_out[T - 1]
    direction = 1.0 if t_end >= 0.0 else -1.0
    K = np.empty((16, 6))
    y, y_new, yy, f1, scale = np.empty(6), np.empty(6), np.empty(6), np.empty(6), np.empty(6)
    err5, err3, F = np.empty(6), np.empty(6), np.empty((7, 6))
    for b in range(M):
        for c in range(6):
            y[c] = y0[b, c]
            out[0, b, c] = y[c]
        nxt = 1
        t = 0.0
        _accel(y, j2, K[0])
        span = abs(t_end)
        if span == 0.0:
            for i in range(1, T):
                out[i, b] = y
            ok[b] = True
            continue
        h_abs = _initial_step(y, K, j2, rtol, atol, span, direction, scale, yy, f1, err5)
        failed = False
        while nxt < T:
            min_step = 10.0 * abs(np.nextafter(t, direction * np.inf) - t)
            if h_abs < min_step:
                h_abs = min_step
            failed, t_new, h, h_abs = _accepted_step(
                y,
                t,
                h_abs,
                min_step,
                direction,
                t_end,
                j2,
                rtol,
                atol,
                A,
                B,
                E3,
                E5,
                K,
                y_new,
                yy,
                scale,
                err5,
                err3,
            )
            if failed:
                break
            if direction * (t_out[nxt] - t_new) <= 0.0:  # samples in (t, t_new]: the dense output
                nxt = _dense_samples(
                    out, b, nxt, t_out, t, t_new, h, direction, y, y_new, A, D, K, j2, yy, F
                )
            t = t_new
            for c in range(6):
                y[c] = y_new[c]
                K[0, c] = K[12, c]
        ok[b] = not failed
    return out, ok


@compiled
def rtn_offsets(y, chief_of, n_chiefs):
    """Positions of deputies in their chiefs' RTN frames (rows R, T, N as tradespace.roe._rtn_basis),
    ``(T, K, 3)`` m, from flown ECI states ``y`` ``(T, n_chiefs + K, 6)`` (:func:`fly_bodies`'
    samples: the chiefs first, then the deputies); ``chief_of`` ``(K,)``: each deputy's chief."""
    T, K = y.shape[0], chief_of.shape[0]
    out = np.empty((T, K, 3))
    C = np.empty((n_chiefs, 3, 3))
    for t in range(T):
        for c in range(n_chiefs):
            rx, ry, rz, vx, vy, vz = (
                y[t, c, 0],
                y[t, c, 1],
                y[t, c, 2],
                y[t, c, 3],
                y[t, c, 4],
                y[t, c, 5],
            )
            rn = np.sqrt(rx * rx + ry * ry + rz * rz)
            hx, hy, hz = ry * vz - rz * vy, rz * vx - rx * vz, rx * vy - ry * vx
            hn = np.sqrt(hx * hx + hy * hy + hz * hz)
            R0, R1, R2, N0, N1, N2 = rx / rn, ry / rn, rz / rn, hx / hn, hy / hn, hz / hn
            C[c, 0, 0], C[c, 0, 1], C[c, 0, 2] = R0, R1, R2
            C[c, 1, 0], C[c, 1, 1], C[c, 1, 2] = (
                N1 * R2 - N2 * R1,
                N2 * R0 - N0 * R2,
                N0 * R1 - N1 * R0,
            )
            C[c, 2, 0], C[c, 2, 1], C[c, 2, 2] = N0, N1, N2
        for d in range(K):
            c = chief_of[d]
            dx, dy, dz = (
                y[t, n_chiefs + d, 0] - y[t, c, 0],
                y[t, n_chiefs + d, 1] - y[t, c, 1],
                y[t, n_chiefs + d, 2] - y[t, c, 2],
            )
            for i in range(3):
                out[t, d, i] = C[c, i, 0] * dx + C[c, i, 1] * dy + C[c, i, 2] * dz
    return out


@warms(1, fly_bodies, gravity_rhs, rtn_offsets)
def _warm_flight() -> None:
    """The flight, with arrays of the shapes of DOP853's tableau (tradespace.flight.integrate._dop853)."""
    tableau = (np.zeros((16, 16)), np.zeros(12), np.zeros(13), np.zeros(13), np.zeros((4, 16)))
    fly_bodies(
        np.array([[7.0e6, 0.0, 0.0, 0.0, 7.5e3, 0.0]]),
        np.array([0.0, 10.0]),
        True,
        1e-11,
        np.ones(6),
        *tableau,
    )
    gravity_rhs(np.r_[7.0e6, 0.0, 0.0, 0.0, 7.5e3, 0.0], True)
    rtn_offsets(np.ones((1, 2, 6)), np.zeros(1, dtype=np.int64), 1)
