"""The exact secular-J2 model's compiled loops (:mod:`tradespace.meanj2`): the burn, the step and
the propagation, their forward-difference Jacobians, the dense drift positions with their
central-difference Jacobian, and the chief's frames on the drift grid, one row or one drift epoch
at a time, from the element maps of :mod:`tradespace.orbit_loops`.

Units SI (m, s, rad, m/s); states x are a·ROE (m), controls u the chief's RTN Δv (m/s). Layout of
the per-epoch chief data (``ctx``, built by :meth:`tradespace.meanj2.MeanJ2Dynamics._ctx`):
``chief`` ``(N, 6)`` mean [a, e, i, Ω, ω, M], a (m), the ROE kind (0 qns, 1 eROE), whether burns
act on osculating states, the orientation I = ±1, ``z_c``/``d_c`` ``(N, 6)``, ``S``/``L``
``(N, 6, 6)``, ``axes`` ``(N, 3, 3)`` (rows R, T, N in ECI).

Why compiled (numba, ``cache=True``, :mod:`tradespace.jit`): the model's numpy form is a few dozen
array operations per call on arrays of 50 rows (a trajectory's burns) or 2·10⁴ elements (46
drifts × 465 epochs), each paying numpy's dispatch; here each row is straight-line scalar code
(measurements: docs/optimization.md). ``tests/test_meanj2_loops.py`` holds every loop to the numpy
maps it transcribes.
"""

from __future__ import annotations

import numpy as np

from tradespace.jit import compiled, contiguous, warms
from tradespace.orbit_loops import (
    KEPLER_TOL,
    QNS,
    TWO_PI,
    from_nonsingular,
    from_rv,
    kepler,
    nonsingular,
    roe_from_elements,
    roe_to_elements,
    secular,
    to_rv,
    to_rv_at,
    wrap_pi,
)

__all__ = [
    "burn_rows",
    "jacobian_rows",
    "propagate",
    "drift_positions",
    "drift_jacobian",
    "chief_frames",
]


@compiled
def _burn(c, x, u, a_ref, kind, osculating, I, z_c, d_c, S, L, C, out):
    """The servicer's mean elements after the Δv u (chief RTN, m/s) from state x (a·ROE, m) into out
    (tradespace.meanj2.MeanJ2Dynamics._burn, one row; z_c, d_c, S, L, C at this epoch)."""
    xs = np.empty(6)
    for j in range(6):
        xs[j] = x[j] / a_ref
    oe = np.empty(6)
    roe_to_elements(c, xs, kind, oe)
    dv = np.empty(3)
    for j in range(3):
        dv[j] = C[0, j] * u[0] + C[1, j] * u[1] + C[2, j] * u[2]
    r, v = np.empty(3), np.empty(3)
    if not osculating:
        to_rv(oe, r, v)
        for j in range(3):
            v[j] += dv[j]
        from_rv(r, v, out)
        return
    z = np.empty(6)
    nonsingular(oe, I, z)
    dz = np.empty(6)
    for j in range(6):
        dz[j] = z[j] - z_c[j]
    dz[5] = wrap_pi(dz[5])
    z_osc = np.empty(6)
    for j in range(6):
        acc = z[j] + d_c[j]
        for m in range(6):
            acc += S[j, m] * dz[m]
        z_osc[j] = acc
    osc = np.empty(6)
    from_nonsingular(z_osc, I, osc)
    to_rv(osc, r, v)
    for j in range(3):
        v[j] += dv[j]
    from_rv(r, v, osc)
    nonsingular(osc, I, dz)
    for j in range(6):
        dz[j] -= z_osc[j]
    dz[5] = wrap_pi(dz[5])
    for j in range(6):
        acc = z[j]
        for m in range(6):
            acc += L[j, m] * dz[m]
        z_osc[j] = acc
    from_nonsingular(z_osc, I, out)


@compiled
def burn_rows(k, x, u, chief, a_ref, kind, osculating, I, z_c, d_c, S, L, axes):
    """The servicer's mean elements ``(n, 6)`` after the Δv u ``(n, 3)`` at epochs k ``(n,)`` from
    states x ``(n, 6)``, and its state about the chief at that epoch, x⁺ = a·ROE ``(n, 6)`` m."""
    n = k.shape[0]
    out, x_plus, y = np.empty((n, 6)), np.empty((n, 6)), np.empty(6)
    for r in range(n):
        j = k[r]
        _burn(
            chief[j],
            x[r],
            u[r],
            a_ref,
            kind,
            osculating,
            I,
            z_c[j],
            d_c[j],
            S[j],
            L[j],
            axes[j],
            out[r],
        )
        roe_from_elements(chief[j], out[r], kind, y)
        for m in range(6):
            x_plus[r, m] = a_ref * y[m]
    return out, x_plus


@compiled
def _coast(oe, chief_next, a_ref, kind, dt, j2, out):
    """The state a·ROE (m) into out of the servicer oe (mean elements, left unchanged) after a
    secular coast of dt s, about the chief's elements chief_next at the end of it."""
    dO, dw, dM = secular(oe[0], oe[1], oe[2], j2)
    moved = oe.copy()
    moved[3] += dO * dt
    moved[4] += dw * dt
    moved[5] += dM * dt
    roe_from_elements(chief_next, moved, kind, out)
    for m in range(6):
        out[m] *= a_ref


@compiled
def _step(j, x, u, chief, a_ref, kind, osculating, I, z_c, d_c, S, L, axes, dt, j2, out):
    """f_j(x, u) into out: burn at t_j, secular coast of dt, state about the chief at t_{j+1}."""
    oe = np.empty(6)
    _burn(chief[j], x, u, a_ref, kind, osculating, I, z_c[j], d_c[j], S[j], L[j], axes[j], oe)
    _coast(oe, chief[j + 1], a_ref, kind, dt, j2, out)


@compiled
def jacobian_rows(
    k, x, u, dx, du, coast, chief, a_ref, kind, osculating, I, z_c, d_c, S, L, axes, dt, j2
):
    """The impulses at epochs k ``(n,)`` from states x ``(n, 6)`` m with Δv u ``(n, 3)`` m/s and their
    forward-difference Jacobians (steps dx m, du m/s; the same nine perturbed burns per row serve
    both sets): mean elements after the burn ``(n, 6)``, x⁺ = a·ROE ``(n, 6)`` m and ∂x⁺/∂(x, u)
    ``(n, 6, 9)``; with ``coast`` also the steps f_k(x, u) = the state at t_{k+1} ``(n, 6)`` and
    ∂f/∂(x, u) ``(n, 6, 9)`` (zeros where k is the grid's last epoch or without ``coast``)."""
    n = k.shape[0]
    oe_out, x_plus, f = np.empty((n, 6)), np.empty((n, 6)), np.zeros((n, 6))
    d_plus, d_f = np.empty((n, 6, 9)), np.zeros((n, 6, 9))
    xp, up, oe, y, z = np.empty(6), np.empty(3), np.empty(6), np.empty(6), np.empty(6)
    for r in range(n):
        j = k[r]
        c = chief[j]
        _burn(
            c,
            x[r],
            u[r],
            a_ref,
            kind,
            osculating,
            I,
            z_c[j],
            d_c[j],
            S[j],
            L[j],
            axes[j],
            oe_out[r],
        )
        roe_from_elements(c, oe_out[r], kind, y)
        for m in range(6):
            x_plus[r, m] = a_ref * y[m]
        coasts = coast and j + 1 < chief.shape[0]
        if coasts:
            _coast(oe_out[r], chief[j + 1], a_ref, kind, dt, j2, f[r])
        for q in range(9):  # ∂/∂x_0 … ∂/∂x_5, ∂/∂u_0 … ∂/∂u_2
            xp[:] = x[r]
            up[:] = u[r]
            h = dx if q < 6 else du
            if q < 6:
                xp[q] += h
            else:
                up[q - 6] += h
            _burn(c, xp, up, a_ref, kind, osculating, I, z_c[j], d_c[j], S[j], L[j], axes[j], oe)
            roe_from_elements(c, oe, kind, y)
            if coasts:
                _coast(oe, chief[j + 1], a_ref, kind, dt, j2, z)
            for m in range(6):
                d_plus[r, m, q] = (a_ref * y[m] - x_plus[r, m]) / h
                if coasts:
                    d_f[r, m, q] = (z[m] - f[r, m]) / h
    return oe_out, x_plus, d_plus, f, d_f


@compiled
def propagate(x0, u, chief, a_ref, kind, osculating, I, z_c, d_c, S, L, axes, dt, j2):
    """States ``(N, 6)`` from x0 ``(6,)`` under controls u ``(N, 3)``: the recursion x_{k+1} = f_k(x_k, u_k)."""
    n = u.shape[0]
    X = np.empty((n, 6))
    X[0] = x0
    for j in range(n - 1):
        _step(
            j, X[j], u[j], chief, a_ref, kind, osculating, I, z_c, d_c, S, L, axes, dt, j2, X[j + 1]
        )
    return X


@compiled
def _drift_constants(oe, j2):
    """What every epoch of one drift shares: the servicer's secular rates (Ω̇, ω̇, Ṁ), b = a·η,
    cos i, sin i and Kepler's stopping gain."""
    a, e, i = oe[0], oe[1], oe[2]
    dO, dw, dMdt = secular(a, e, i, j2)
    return dO, dw, dMdt, a * np.sqrt(1.0 - e * e), np.cos(i), np.sin(i), e / (2.0 * (1.0 - e))


@compiled(inline="always")
def _kepler_start(oe, const, tau, e_r, E_r, s_r, c_r, k, m):
    """(M, the first-order start for E) of the servicer oe at drift epoch (k, m): from the chief's
    Kepler solution there, E_r + (ΔM + Δe sin E_r)/(1 − e cos E_r), off by O(ΔE²). The grids are
    indexed here, not sliced: a view per entry costs more than the arithmetic."""
    e = oe[1]
    t = tau[k, m]
    M_r = E_r[k, m] - e_r[k, m] * s_r[k, m]
    dMa = oe[5] + const[2] * t - M_r
    dMa -= TWO_PI * np.rint(dMa / TWO_PI)
    return M_r + dMa, E_r[k, m] + (dMa + (e - e_r[k, m]) * s_r[k, m]) / (1.0 - e * c_r[k, m])


@compiled(inline="always")
def _kepler_from(e, gain, Mk, E):
    """(sin E, cos E) of Kepler's equation M = E − e sin E by Newton's method from E, to rounding
    (the stopping test of tradespace.orbits.mean_to_eccentric; the last step, < 1e-7 rad, rotates
    sin E and cos E instead of new trigonometry)."""
    s, c = np.sin(E), np.cos(E)
    for _ in range(50):
        dE = (E - e * s - Mk) / (1.0 - e * c)
        E -= dE
        if abs(dE) < 1e-7 and gain * dE * dE < KEPLER_TOL:
            half = 0.5 * dE * dE
            return s * (1.0 - half) - dE * c, c * (1.0 - half) + dE * s
        s, c = np.sin(E), np.cos(E)
    return s, c


@compiled(inline="always")
def _position_at(oe, const, t, s, c, r_c, C, k, m):
    """RTN position (m) of the servicer oe (const: its :func:`_drift_constants`) t s into the drift,
    at eccentric anomaly (sin E, cos E), relative to the chief at r_c[k, m] with axes C[k, m]."""
    a, e = oe[0], oe[1]
    dO, dw, _, b, ci, si, _ = const
    xp, yp = a * (c - e), b * s
    argp, raan = oe[4] + dw * t, oe[3] + dO * t
    cw, sw, cO, sO = np.cos(argp), np.sin(argp), np.cos(raan), np.sin(raan)
    xn, yn = xp * cw - yp * sw, xp * sw + yp * cw
    d0 = xn * cO - yn * ci * sO - r_c[k, m, 0]
    d1 = xn * sO + yn * ci * cO - r_c[k, m, 1]
    d2 = yn * si - r_c[k, m, 2]
    return (
        C[k, m, 0, 0] * d0 + C[k, m, 0, 1] * d1 + C[k, m, 0, 2] * d2,
        C[k, m, 1, 0] * d0 + C[k, m, 1, 1] * d1 + C[k, m, 1, 2] * d2,
        C[k, m, 2, 0] * d0 + C[k, m, 2, 1] * d1 + C[k, m, 2, 2] * d2,
    )


@compiled(inline="always")
def _drift_position(oe, const, tau, r_c, C, e_r, E_r, s_r, c_r, k, m):
    """One entry of :func:`drift_positions`, on its own (the Jacobian's few epochs)."""
    Mk, E = _kepler_start(oe, const, tau, e_r, E_r, s_r, c_r, k, m)
    s, c = _kepler_from(oe[1], const[6], Mk, E)
    return _position_at(oe, const, tau[k, m], s, c, r_c, C, k, m)


@compiled
def drift_positions(oe_plus, tau, r_c, C, e_r, E_r, s_r, c_r, j2):
    """RTN positions ``(K, M, 3)`` (m) of the servicers oe_plus ``(K, 6)`` (mean elements taken as
    osculating) after τ ``(K, M)`` s of secular motion, relative to the chief at r_c ``(K, M, 3)`` with
    axes C ``(K, M, 3, 3)``.

    Kepler's equation is started from the chief's solution at the same epoch (e_r, E_r, sin E_r,
    cos E_r) ``(K, M)`` (:func:`_kepler_start`), off by O(ΔE²) ≲ 1e-3 rad. Each drift's epochs then
    take three Newton steps together, branch-free, sin E and cos E rotated by each step (its sine
    and cosine by series, exact to rounding below 1e-2 rad) instead of new trigonometry: loops the
    compiler vectorizes (faster than one epoch at a time: docs/optimization.md). Newton's error goes
    ε → ~ε²e/2, so three steps reach rounding from ε < 1e-2; an epoch whose steps were larger, or whose last step
    fails the stopping test of :func:`_kepler_from`, is solved again by it, from the start."""
    K, M = tau.shape
    out = np.empty((K, M, 3))
    Mk, E, s, c, big, last = (
        np.empty(M),
        np.empty(M),
        np.empty(M),
        np.empty(M),
        np.empty(M),
        np.empty(M),
    )
    for k in range(K):
        oe = oe_plus[k]
        const = _drift_constants(oe, j2)
        e, gain = oe[1], const[6]
        for m in range(M):
            Mk[m], E[m] = _kepler_start(oe, const, tau, e_r, E_r, s_r, c_r, k, m)
        for m in range(M):
            s[m], c[m] = np.sin(E[m]), np.cos(E[m])
            big[m] = 0.0
        for _ in range(3):
            for m in range(M):
                dE = (E[m] - e * s[m] - Mk[m]) / (1.0 - e * c[m])
                E[m] -= dE
                d2 = dE * dE
                sd = dE * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0))  # sin dE, error < dE⁷/5040
                cd = 1.0 - 0.5 * d2 * (
                    1.0 - d2 / 12.0 * (1.0 - d2 / 30.0)
                )  # cos dE, error < dE⁸/40320
                s[m], c[m] = s[m] * cd - c[m] * sd, c[m] * cd + s[m] * sd
                big[m] = max(big[m], abs(dE))
                last[m] = dE
        for m in range(M):
            if big[m] >= 1e-2 or not (
                abs(last[m]) < 1e-7 and gain * last[m] * last[m] < KEPLER_TOL
            ):
                start_M, start_E = _kepler_start(oe, const, tau, e_r, E_r, s_r, c_r, k, m)
                s[m], c[m] = _kepler_from(e, gain, start_M, start_E)
            out[k, m, 0], out[k, m, 1], out[k, m, 2] = _position_at(
                oe, const, tau[k, m], s[m], c[m], r_c, C, k, m
            )
    return out


@compiled
def drift_jacobian(chief, x_plus, a_ref, kind, tau, r_c, C, e_r, E_r, s_r, c_r, j2, dx):
    """:func:`drift_positions` from post-maneuver states x_plus ``(K, 6)`` (a·ROE, m, about the chief
    elements ``(K, 6)`` at the maneuvers) at P epochs each (τ and the chief's frames ``(K, P)``), with
    ∂r/∂x⁺ ``(K, P, 3, 6)`` by central differences of step dx m (truncation ~(dx/a)², rounding
    ~1e-9 m / dx: both far below the gradient's use). Returns (positions ``(K, P, 3)`` m, ∂r/∂x⁺)."""
    K, P = tau.shape
    pos, jac = np.empty((K, P, 3)), np.empty((K, P, 3, 6))
    xs, oe = np.empty(6), np.empty(6)
    for k in range(K):
        for q in range(13):  # the state itself, then +dx and −dx on each component
            for m in range(6):
                xs[m] = x_plus[k, m]
            j = (q - 1) // 2
            if q > 0:
                xs[j] += dx if q % 2 == 1 else -dx
            for m in range(6):
                xs[m] /= a_ref
            roe_to_elements(chief[k], xs, kind, oe)
            const = _drift_constants(oe, j2)
            for p in range(P):
                r0, r1, r2 = _drift_position(oe, const, tau, r_c, C, e_r, E_r, s_r, c_r, k, p)
                if q == 0:
                    pos[k, p, 0], pos[k, p, 1], pos[k, p, 2] = r0, r1, r2
                elif q % 2 == 1:
                    jac[k, p, 0, j], jac[k, p, 1, j], jac[k, p, 2, j] = r0, r1, r2
                else:
                    jac[k, p, 0, j] = (jac[k, p, 0, j] - r0) / (2.0 * dx)
                    jac[k, p, 1, j] = (jac[k, p, 1, j] - r1) / (2.0 * dx)
                    jac[k, p, 2, j] = (jac[k, p, 2, j] - r2) / (2.0 * dx)
    return pos, jac


@compiled
def chief_frames(chief, tau, j2):
    """The chief after τ_i s of secular motion from its mean elements ``chief`` ``(K, 6)`` at the
    maneuvers, at the drift epochs ``tau`` ``(K, M)`` s (:meth:`tradespace.meanj2.MeanJ2Dynamics.drift_frames`):
    ECI position r ``(K, M, 3)`` m, RTN axes ``(K, M, 3, 3)`` (rows R, T, N, as
    tradespace.roe._rtn_basis), and e, E, sin E, cos E ``(K, M)`` (its Kepler solution)."""
    K, M = tau.shape[0], tau.shape[1]
    r, C = np.empty((K, M, 3)), np.empty((K, M, 3, 3))
    e_out, E_out, s_out, c_out = (
        np.empty((K, M)),
        np.empty((K, M)),
        np.empty((K, M)),
        np.empty((K, M)),
    )
    oe = np.empty(6)
    rr, vv = np.empty(3), np.empty(3)
    for k in range(K):
        raan_dot, argp_dot, M_dot = secular(chief[k, 0], chief[k, 1], chief[k, 2], j2)
        oe[0], oe[1], oe[2] = chief[k, 0], chief[k, 1], chief[k, 2]
        for m in range(M):
            t = tau[k, m]
            oe[3], oe[4], oe[5] = (
                chief[k, 3] + raan_dot * t,
                chief[k, 4] + argp_dot * t,
                chief[k, 5] + M_dot * t,
            )
            E = kepler(oe[5], oe[1])
            sE, cE = np.sin(E), np.cos(E)
            to_rv_at(oe, cE, sE, rr, vv)
            rn = np.sqrt(rr[0] ** 2 + rr[1] ** 2 + rr[2] ** 2)
            h0, h1, h2 = (
                rr[1] * vv[2] - rr[2] * vv[1],
                rr[2] * vv[0] - rr[0] * vv[2],
                rr[0] * vv[1] - rr[1] * vv[0],
            )
            hn = np.sqrt(h0 * h0 + h1 * h1 + h2 * h2)
            R0, R1, R2 = rr[0] / rn, rr[1] / rn, rr[2] / rn
            N0, N1, N2 = h0 / hn, h1 / hn, h2 / hn
            C[k, m, 0, 0], C[k, m, 0, 1], C[k, m, 0, 2] = R0, R1, R2
            C[k, m, 1, 0], C[k, m, 1, 1], C[k, m, 1, 2] = (
                N1 * R2 - N2 * R1,
                N2 * R0 - N0 * R2,
                N0 * R1 - N1 * R0,
            )
            C[k, m, 2, 0], C[k, m, 2, 1], C[k, m, 2, 2] = N0, N1, N2
            r[k, m, 0], r[k, m, 1], r[k, m, 2] = rr[0], rr[1], rr[2]
            e_out[k, m], E_out[k, m], s_out[k, m], c_out[k, m] = oe[1], E, sE, cE
    return r, C, e_out, E_out, s_out, c_out


def _tiny_chief() -> tuple[np.ndarray, np.ndarray]:
    """Two epochs of chief elements ``(2, 6)`` and the ``(1, 6)`` state of one row, for the warm-ups."""
    return np.array(
        [[7.0e6, 0.01, 0.9, 0.1, 0.2, 0.3], [7.0e6, 0.01, 0.9, 0.1, 0.2, 0.31]]
    ), np.zeros((1, 6))


@warms(0, burn_rows, propagate, jacobian_rows)
def _warm_steps() -> None:
    """The burns, steps and their Jacobians: one group, compiled once (they share their inlined helpers)."""
    chief, x = _tiny_chief()
    z6, z66 = np.zeros((2, 6)), np.zeros((2, 6, 6))
    ctx = (
        chief,
        7.0e6,
        QNS,
        True,
        1.0,
        z6,
        z6,
        z66,
        z66,
        contiguous(np.broadcast_to(np.eye(3), (2, 3, 3))),
    )
    k, u = np.zeros(1, dtype=np.int64), np.zeros((1, 3))
    burn_rows(k, x, u, *ctx)
    propagate(np.zeros(6), np.zeros((2, 3)), *ctx, 10.0, True)
    jacobian_rows(k, x, u, 1.0, 1e-3, True, *ctx, 10.0, True)


@warms(1, drift_positions, drift_jacobian, chief_frames)
def _warm_drifts() -> None:
    """The dense drift positions, their Jacobian and the chief's frames."""
    chief, x = _tiny_chief()
    one = np.ones((1, 1))
    kepler_grid = (0.01 * one, 0.3 * one, np.sin(0.3) * one, np.cos(0.3) * one)
    axes = contiguous(np.broadcast_to(np.eye(3), (1, 1, 3, 3)))
    drift_positions(chief[:1], np.zeros((1, 1)), np.zeros((1, 1, 3)), axes, *kepler_grid, True)
    drift_jacobian(
        chief[:1], x, 7.0e6, 0, np.zeros((1, 1)), np.zeros((1, 1, 3)), axes, *kepler_grid, True, 1.0
    )
    chief_frames(chief[:1], np.zeros((1, 2)), True)
