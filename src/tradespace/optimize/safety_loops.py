"""The passive-safety model's compiled loops (:mod:`tradespace.optimize.safety`): the dense drift
maps B = Ψ_pos Φ / a and their process noise Q^pos (:meth:`~tradespace.optimize.safety.SafetyModel.build`),
the chance constraint's values on the drift grid, the initial covariance Σ₀, the highest drift
epochs, and the values' gradients at a few epochs (the safety repair's and SCvx*'s linearizations),
one (maneuver, drift epoch) at a time.

Units SI: positions and a·ROE states m, Δv m/s, covariances m², the chance constraint's h
dimensionless.

Why compiled (numba, ``cache=True``, :mod:`tradespace.jit`): the numpy forms are tens of array
operations on arrays of (K, 3, 3) or (K, M, 3, 6) elements, each paying numpy's dispatch
(measurements: docs/mission.md). The numpy forms the tests hold these to are
:mod:`tradespace.dynamics`' (B) and, for the rest, tests/reference/safety.py
(``tests/test_safety_loops.py``).
"""

from __future__ import annotations

import numpy as np

from tradespace.constants import J2, MU_EARTH, R_EARTH
from tradespace.jit import compiled, contiguous, warms
from tradespace.orbit_loops import kepler, secular

__all__ = [
    "chance_values",
    "ltv_chance_values",
    "initial_covariance",
    "top_epochs",
    "chance_gradients",
    "drift_maps",
    "process_noise",
]


@compiled(inline="always")
def _chance_at(r0, r1, r2, Bk, S, Q, inv_r2, q, w):
    """h of one drift epoch from its position (r0, r1, r2) m, B ``(3, 6)``, Σ₀ ``(6, 6)``, Q^pos
    ``(3, 3)`` and 1/r_k² (``w``: a scratch ``(6,)``)."""
    for j in range(6):
        w[j] = Bk[0, j] * r0 + Bk[1, j] * r1 + Bk[2, j] * r2
    var = 0.0
    for j in range(6):
        acc = 0.0
        for l in range(6):
            acc += S[j, l] * w[l]
        var += w[j] * acc
    var += (
        r0 * (Q[0, 0] * r0 + Q[0, 1] * r1 + Q[0, 2] * r2)
        + r1 * (Q[1, 0] * r0 + Q[1, 1] * r1 + Q[1, 2] * r2)
        + r2 * (Q[2, 0] * r0 + Q[2, 1] * r1 + Q[2, 2] * r2)
    )
    var *= inv_r2 * inv_r2
    return 1.0 - inv_r2 * (r0 * r0 + r1 * r1 + r2 * r2) + 2.0 * q * np.sqrt(max(var, 0.0))


@compiled
def chance_values(r, B, sigma0, q_pos, inv_r2, q):
    """h_{k,i} ``(K, M)`` of the chance-constrained keep-out surrogate (dimensionless) from drifted
    positions r ``(K, M, 3)`` (m): 1 − |r|²/r_k² + 2q·sqrt(rᵀPΣ_rPr), with Σ_r = B Σ₀ Bᵀ + Q^pos never
    formed: rᵀΣ_r r = (Bᵀr)ᵀ Σ₀ (Bᵀr) + rᵀQ^pos r. B ``(K, M, 3, 6)`` m/m, Σ₀ ``(K, 6, 6)`` m²,
    Q^pos ``(K, M, 3, 3)`` m², inv_r2 ``(K,)`` 1/r_k² (1/m²), q the risk quantile."""
    K, M = r.shape[0], r.shape[1]
    out = np.empty((K, M))
    w = np.empty(6)
    for k in range(K):
        for m in range(M):
            out[k, m] = _chance_at(
                r[k, m, 0], r[k, m, 1], r[k, m, 2], B[k, m], sigma0[k], q_pos[k, m], inv_r2[k], q, w
            )
    return out


@compiled
def ltv_chance_values(x_plus, B, sigma0, q_pos, inv_r2, q):
    """:func:`chance_values` of the LTV drift, r = B x⁺ formed epoch by epoch from the post-maneuver
    states x_plus ``(K, 6)`` (a·ROE, m): B is read once instead of twice (once for the positions,
    once for Bᵀr), and no ``(K, M, 3)`` positions are stored (faster than the positions' einsum and
    :func:`chance_values` together: docs/mission.md)."""
    K, M = B.shape[0], B.shape[1]
    out = np.empty((K, M))
    w = np.empty(6)
    for k in range(K):
        x = x_plus[k]
        for m in range(M):
            Bk = B[k, m]
            r0, r1, r2 = 0.0, 0.0, 0.0
            for j in range(6):
                r0 += Bk[0, j] * x[j]
                r1 += Bk[1, j] * x[j]
                r2 += Bk[2, j] * x[j]
            out[k, m] = _chance_at(r0, r1, r2, Bk, sigma0[k], q_pos[k, m], inv_r2[k], q, w)
    return out


@compiled
def initial_covariance(
    psi_pos, cim, xk, uk, s1, s2, rho1, rho2, sigma_m1, sigma_m2, sigma_p1, sigma_p2, u_eps
):
    """Σ_{k,0} = Σ_nav(x_k) + Γ_k Σ_exe(u_k) Γ_kᵀ ``(K, 6, 6)`` m² (a·ROE) of
    :meth:`tradespace.optimize.safety.SafetyModel.initial_covariance`, one step at a time: the
    navigation diag((ρ s(ρ))²) at the pre-maneuver range ρ = |Ψ_pos x_k| (m) and Gates's execution
    covariance of the burn u_k (m/s), blended toward its isotropic part below σ_m1
    (:func:`tradespace.optimize.uncertainty.execution_covariance`). psi_pos ``(K, 3, 6)``, cim ``(K, 6, 3)``
    m per m/s, xk ``(K, 6)`` m, uk ``(K, 3)`` m/s, s1, s2 ``(6,)``; the rest the
    :class:`tradespace.scenarios.Uncertainty`'s scalars. Why compiled: the numpy form is ~30 array
    operations on (K, 3, 3) arrays (docs/mission.md). Its numpy form: tests/reference/safety.py's
    navigation_covariance and :func:`tradespace.optimize.uncertainty.execution_covariance`."""
    K = xk.shape[0]
    out = np.zeros((K, 6, 6))
    span = rho1 - rho2
    e2 = max(sigma_m1, u_eps) ** 2
    exe = np.empty((3, 3))
    for k in range(K):
        rho2_sum = 0.0
        for i in range(3):
            acc = 0.0
            for j in range(6):
                acc += psi_pos[k, i, j] * xk[k, j]
            rho2_sum += acc * acc
        rho = np.sqrt(rho2_sum)
        w = min(max((rho - rho2) / span, 0.0), 1.0)
        for j in range(6):
            sd = rho * (w * s1[j] + (1.0 - w) * s2[j])
            out[k, j, j] = sd * sd
        u0, u1, u2 = uk[k, 0], uk[k, 1], uk[k, 2]
        un2 = u0 * u0 + u1 * u1 + u2 * u2
        a_m = sigma_m1 * sigma_m1 + sigma_m2 * sigma_m2 * un2
        b_p = sigma_p1 * sigma_p1 + sigma_p2 * sigma_p2 * un2
        blend = un2 / (un2 + e2)
        inv = 1.0 / np.sqrt(max(un2, u_eps * u_eps))
        h0, h1, h2 = u0 * inv, u1 * inv, u2 * inv
        iso = (1.0 - blend) * ((a_m + 2.0 * b_p) / 3.0)
        ab = blend * (a_m - b_p)
        exe[0, 0], exe[0, 1], exe[0, 2] = ab * h0 * h0, ab * h0 * h1, ab * h0 * h2
        exe[1, 0], exe[1, 1], exe[1, 2] = exe[0, 1], ab * h1 * h1, ab * h1 * h2
        exe[2, 0], exe[2, 1], exe[2, 2] = exe[0, 2], exe[1, 2], ab * h2 * h2
        diag = blend * b_p + iso
        for i in range(3):
            exe[i, i] += diag
        G = cim[k]
        for i in range(6):
            g0 = G[i, 0] * exe[0, 0] + G[i, 1] * exe[1, 0] + G[i, 2] * exe[2, 0]
            g1 = G[i, 0] * exe[0, 1] + G[i, 1] * exe[1, 1] + G[i, 2] * exe[2, 1]
            g2 = G[i, 0] * exe[0, 2] + G[i, 1] * exe[1, 2] + G[i, 2] * exe[2, 2]
            for j in range(i, 6):  # the upper triangle, mirrored: Σ₀ symmetric to the bit
                out[k, i, j] += g0 * G[j, 0] + g1 * G[j, 1] + g2 * G[j, 2]
                if j > i:
                    out[k, j, i] = out[k, i, j]
    return out


@compiled(inline="always")
def _above(a, b):
    """a ranks above b in np.argmax's order: NaN above every number, then the larger."""
    if np.isnan(b):
        return False
    return np.isnan(a) or a > b


@compiled
def top_epochs(h, p):
    """The ``p`` ≤ M highest drift epochs of every row of h ``(K, M)``, highest first (ties: the earlier
    epoch first; NaN above every number, as ``np.argmax``), one pass: indices ``(K, p)`` and their
    values ``(K, p)``. Column 0 is ``np.argmax(h, axis=1)``. Why: the smooth maximum's gradient needs
    the top three epochs, and ``np.argpartition`` over a copy cost more (docs/mission.md)."""
    K, M = h.shape
    idx = np.empty((K, p), dtype=np.int64)
    val = np.empty((K, p))
    for k in range(K):
        n = 0
        for m in range(M):
            v = h[k, m]
            if n == p and not _above(v, val[k, p - 1]):
                continue
            j = n if n < p else p - 1  # the slot v takes, then bubbled up past the lower ones
            while j > 0 and _above(v, val[k, j - 1]):
                if j < p:
                    idx[k, j], val[k, j] = idx[k, j - 1], val[k, j - 1]
                j -= 1
            idx[k, j], val[k, j] = m, v
            if n < p:
                n += 1
    return idx, val


@compiled(inline="always")
def _navigation_rate(psi_pos, xk, k, s1, s2, rho2, span, drho, rate):
    """The navigation range ρ = |Ψ_pos x_k| (m) of step k: its gradient in x_k into drho ``(6,)``, and
    d(ρ s(ρ))²/dρ into rate ``(6,)`` m (navigation_variance_rate, tests/reference/safety.py)."""
    p0 = p1 = p2 = 0.0
    for j in range(6):
        p0 += psi_pos[k, 0, j] * xk[k, j]
        p1 += psi_pos[k, 1, j] * xk[k, j]
        p2 += psi_pos[k, 2, j] * xk[k, j]
    rng = np.sqrt(p0 * p0 + p1 * p1 + p2 * p2)
    inv_rng = 1.0 / max(rng, 1e-300)
    for j in range(6):
        drho[j] = (psi_pos[k, 0, j] * p0 + psi_pos[k, 1, j] * p1 + psi_pos[k, 2, j] * p2) * inv_rng
    t = (rng - rho2) / span
    w = min(max(t, 0.0), 1.0)
    dw = 1.0 / span if 0.0 < t < 1.0 else 0.0
    for j in range(6):
        scale = w * s1[j] + (1.0 - w) * s2[j]
        rate[j] = 2.0 * rng * scale * (scale + rng * (dw * (s1[j] - s2[j])))


@compiled(inline="always")
def _burn_terms(u, sigma_m1, sigma_m2, sigma_p1, sigma_p2, e2, u_eps):
    """The Gates covariance's scalars of one burn u ``(3,)`` m/s: ‖u‖² and max(‖u‖², u_eps²)
    ((m/s)²), a_m and b_p ((m/s)²), and the isotropic blend's weight (execution_quadratic_gradient,
    tests/reference/safety.py)."""
    su = u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
    a_m = sigma_m1 * sigma_m1 + sigma_m2 * sigma_m2 * su
    b_p = sigma_p1 * sigma_p1 + sigma_p2 * sigma_p2 * su
    blend = su / (su + e2)
    return su, max(su, u_eps * u_eps), a_m, b_p, blend


@compiled(inline="always")
def _drift_covariance(B, S0, Q, out):
    """Σ_r = B Σ₀ Bᵀ + Q^pos ``(3, 3)`` m² of one drift epoch into ``out``, from B ``(3, 6)``,
    Σ₀ ``(6, 6)`` m² and Q^pos ``(3, 3)`` m²."""
    for a in range(3):
        for b in range(3):
            acc = 0.0
            for i in range(6):
                row = 0.0
                for j in range(6):
                    row += S0[i, j] * B[b, j]
                acc += B[a, i] * row
            out[a, b] = acc + Q[a, b]


@compiled(inline="always")
def _execution_gradient(G, v, u, burn, e2, sigma_m2, sigma_p2, u_eps, half, wv, out):
    """Adds half·∂(wᵀ Σ_exe(u) w)/∂u (w = Γᵀv) into ``out`` ``(3,)``, per m/s: how Σ₀ seen along
    v = Bᵀr ``(6,)`` changes with the burn u ``(3,)`` m/s. G ``(6, 3)`` Γ_k, ``burn``
    :func:`_burn_terms`'s, wv a scratch ``(3,)`` (execution_quadratic_gradient,
    tests/reference/safety.py)."""
    su, s_safe, a_m, b_p, blend = burn
    for a in range(3):
        acc = 0.0
        for i in range(6):
            acc += G[i, a] * v[i]
        wv[a] = acc
    c = u[0] * wv[0] + u[1] * wv[1] + u[2] * wv[2]
    W = wv[0] * wv[0] + wv[1] * wv[1] + wv[2] * wv[2]
    proj = c * c / s_safe
    aligned = b_p * W + (a_m - b_p) * proj
    iso = (a_m + 2.0 * b_p) * W / 3.0
    for a in range(3):
        ua = u[a]
        da, db = 2.0 * sigma_m2 * sigma_m2 * ua, 2.0 * sigma_p2 * sigma_p2 * ua
        dblend = 2.0 * e2 * ua / (su + e2) ** 2
        dproj = 2.0 * c * wv[a] / s_safe - (
            2.0 * c * c * ua / s_safe**2 if su > u_eps * u_eps else 0.0
        )
        daligned = W * db + (da - db) * proj + (a_m - b_p) * dproj
        diso = (da + 2.0 * db) * W / 3.0
        out[a] += half * (dblend * (aligned - iso) + blend * daligned + (1.0 - blend) * diso)


@compiled
def chance_gradients(
    r,
    jx,
    ju,
    Bk,
    sigma0,
    q_k,
    inv_r2,
    q,
    xk,
    uk,
    psi_pos,
    cim,
    s1,
    s2,
    rho1,
    rho2,
    sigma_m1,
    sigma_m2,
    sigma_p1,
    sigma_p2,
    u_eps,
    sqrt_eps,
):
    """h and its gradients at P drift epochs per constrained step, Σ₀'s own dependence on the
    trajectory included (what :meth:`tradespace.optimize.safety.SafetyModel._gradients` returns; its
    numpy form, term by term: tests/test_safety_loops.py's ``_numpy_gradients``): values ``(K, P)``,
    ∂h/∂x_k ``(K, P, 6)`` per m, ∂h/∂u_k ``(K, P, 3)`` per m/s. r ``(K, P, 3)`` m the drifted
    positions, jx ``(K, P, 3, 6)`` and ju ``(K, P, 3, 3)`` their Jacobians in x_k and u_k (linear: B
    and BΓ; mean-j2: the exact drift's), Bk ``(K, P, 3, 6)`` and q_k ``(K, P, 3, 3)`` m² the LTV maps
    and process noise of the covariance at those epochs, Σ₀ ``(K, 6, 6)`` m², inv_r2 ``(K,)`` 1/m²,
    xk ``(K, 6)`` m, uk ``(K, 3)`` m/s, psi_pos ``(K, 3, 6)``, cim ``(K, 6, 3)``; s1 … sigma_p2 the
    :class:`tradespace.scenarios.Uncertainty`'s. Why compiled: ~60 numpy operations on
    (K, 3, 3)-sized arrays (docs/mission.md)."""
    K, P = r.shape[0], r.shape[1]
    h = np.empty((K, P))
    gx = np.zeros((K, P, 6))
    gu = np.zeros((K, P, 3))
    span = rho1 - rho2
    e2 = max(sigma_m1, u_eps) ** 2
    sr, dr, wv, S3 = np.empty(3), np.empty(3), np.empty(3), np.empty((3, 3))
    v, rate, drho = np.empty(6), np.empty(6), np.empty(6)
    for k in range(K):
        _navigation_rate(psi_pos, xk, k, s1, s2, rho2, span, drho, rate)
        burn = _burn_terms(uk[k], sigma_m1, sigma_m2, sigma_p1, sigma_p2, e2, u_eps)
        ir2 = inv_r2[k]
        for pp in range(P):
            B = Bk[k, pp]
            # Σ_r = B Σ₀ Bᵀ + Q, then h and ∂h/∂r (terms, tests/reference/safety.py)
            _drift_covariance(B, sigma0[k], q_k[k, pp], S3)
            x0, x1, x2 = r[k, pp, 0], r[k, pp, 1], r[k, pp, 2]
            for a in range(3):
                sr[a] = S3[a, 0] * x0 + S3[a, 1] * x1 + S3[a, 2] * x2
            quad = ir2 * (x0 * x0 + x1 * x1 + x2 * x2)
            var = ir2 * ir2 * (x0 * sr[0] + x1 * sr[1] + x2 * sr[2])
            std = np.sqrt(max(var, 0.0))
            h[k, pp] = 1.0 - quad + 2.0 * q * std
            coef = 2.0 * q * ir2 * ir2 / std if std > sqrt_eps else 0.0
            dr[0] = -2.0 * ir2 * x0 + coef * sr[0]
            dr[1] = -2.0 * ir2 * x1 + coef * sr[1]
            dr[2] = -2.0 * ir2 * x2 + coef * sr[2]
            for j in range(6):
                gx[k, pp, j] = (
                    jx[k, pp, 0, j] * dr[0] + jx[k, pp, 1, j] * dr[1] + jx[k, pp, 2, j] * dr[2]
                )
                v[j] = B[0, j] * x0 + B[1, j] * x1 + B[2, j] * x2
            for j in range(3):
                gu[k, pp, j] = (
                    ju[k, pp, 0, j] * dr[0] + ju[k, pp, 1, j] * dr[1] + ju[k, pp, 2, j] * dr[2]
                )
            # Σ₀'s own dependence: through the navigation range of x_k, and the burn u_k
            half = 0.5 * coef
            nav = 0.0
            for j in range(6):
                nav += v[j] * v[j] * rate[j]
            for j in range(6):
                gx[k, pp, j] += half * nav * drho[j]
            G, u = cim[k], uk[k]
            _execution_gradient(G, v, u, burn, e2, sigma_m2, sigma_p2, u_eps, half, wv, gu[k, pp])
    return h, gx, gu


@compiled
def drift_maps(chief, tau, j2):
    """B ``(K, M, 3, 6)`` = Ψ_pos(t_k + τ_i) Φ(t_k + τ_i, t_k) / a of the qns ROE (1/1 per a·ROE m:
    drifted RTN position per a·ROE): the position rows of :func:`tradespace.dynamics.rtn_matrix` at
    the chief's mean elements after τ_i s times the J2 STM :func:`tradespace.dynamics.stm` over τ_i,
    from the chief's mean elements ``chief`` ``(K, 6)`` at the maneuvers and the drift epochs
    ``tau`` ``(M,)`` s. The same sums as those two (eccentric chief, not the near-circular form)."""
    K, M = chief.shape[0], tau.shape[0]
    out = np.empty((K, M, 3, 6))
    P = np.zeros((3, 6))
    F = np.zeros((6, 6))
    for k in range(K):
        a, e, inc, w, M0 = chief[k, 0], chief[k, 1], chief[k, 2], chief[k, 4], chief[k, 5]
        _, _, M_dot = secular(a, e, inc, j2)
        n = np.sqrt(MU_EARTH / a**3)
        p = a * (1.0 - e * e)
        kappa = 0.75 * n * J2 * (R_EARTH / p) ** 2 if j2 else 0.0
        eta = np.sqrt(1.0 - e * e)
        Ec, Fc, G = 1.0 + eta, 4.0 + 3.0 * eta, 1.0 / eta**2
        ci, si = np.cos(inc), np.sin(inc)
        Pc, Q, S, T = 3.0 * ci**2 - 1.0, 5.0 * ci**2 - 1.0, np.sin(2.0 * inc), si**2
        exi, eyi = e * np.cos(w), e * np.sin(w)
        cot = ci / si
        beta = e / (1.0 + eta)
        eta2 = eta * eta
        for m in range(M):
            t = tau[m]
            wdt = kappa * Q * t
            wf = w + wdt
            cwf, swf = np.cos(wf), np.sin(wf)
            exf, eyf = e * cwf, e * swf
            c, s = np.cos(wdt), np.sin(wdt)
            kt = kappa * t
            F[0, 0] = 1.0
            F[1, 0] = -(1.5 * n + 3.5 * kappa * Ec * Pc) * t
            F[1, 1] = 1.0
            F[1, 2] = kt * exi * Fc * G * Pc
            F[1, 3] = kt * eyi * Fc * G * Pc
            F[1, 4] = -kt * Fc * S
            F[2, 0] = 3.5 * kt * eyf * Q
            F[2, 2] = c - 4.0 * kt * exi * eyf * G * Q
            F[2, 3] = -s - 4.0 * kt * eyi * eyf * G * Q
            F[2, 4] = 5.0 * kt * eyf * S
            F[3, 0] = -3.5 * kt * exf * Q
            F[3, 2] = s + 4.0 * kt * exi * exf * G * Q
            F[3, 3] = c + 4.0 * kt * eyi * exf * G * Q
            F[3, 4] = -5.0 * kt * exf * S
            F[4, 4] = 1.0
            F[5, 0] = 3.5 * kt * S
            F[5, 2] = -4.0 * kt * exi * G * S
            F[5, 3] = -4.0 * kt * eyi * G * S
            F[5, 4] = 2.0 * kt * T
            F[5, 5] = 1.0
            E = kepler(M0 + M_dot * t, e)
            f = E + 2.0 * np.arctan2(beta * np.sin(E), 1.0 - beta * np.cos(E))
            cf, sf = np.cos(f), np.sin(f)
            kk = 1.0 + e * cf
            th = wf + f
            g = -2.0 * cf - e * ((1.0 + eta + eta2) / (1.0 + eta) + cf**2)
            P[0, 0] = eta2 / kk
            P[0, 1] = e * sf / eta
            P[0, 2] = -cf * cwf + sf * swf / eta
            P[0, 3] = -cf * swf - sf * cwf / eta
            P[0, 5] = -e * sf * cot / eta
            P[1, 1] = kk / eta
            P[1, 2] = (1.0 + 1.0 / kk) * sf * cwf - g * swf / (eta * kk)
            P[1, 3] = (1.0 + 1.0 / kk) * sf * swf + g * cwf / (eta * kk)
            P[1, 5] = e * g * cot / (eta * kk)
            P[2, 4] = eta2 * np.sin(th) / kk
            P[2, 5] = -eta2 * np.cos(th) / kk
            for r in range(3):
                for j in range(6):
                    acc = 0.0
                    for q in range(6):
                        acc += P[r, q] * F[q, j]
                    out[k, m, r, j] = acc
    return out


@compiled
def _rowdot(X, r, Y, c):
    """Σ_l X[r, l] Y[c, l]: entry (r, c) of X Yᵀ."""
    acc = 0.0
    for l in range(X.shape[1]):
        acc += X[r, l] * Y[c, l]
    return acc


@compiled
def process_noise(B, phi_inv, noise, q):
    """Q^pos ``(K, M, 3, 3)`` m²: B_{k,i} A_{k,i} B_{k,i}ᵀ with A_{k,i} = q Σ_{j ≤ i, noise} Φ_j⁻¹ Φ_j⁻ᵀ,
    the process noise q I₆ (m², per a·ROE component) entered at the drift epochs flagged in
    ``noise`` ``(M,)`` and carried to epoch i; ``phi_inv`` ``(K, J, 6, 6)`` Φ(t_k + τ_j, t_k)⁻¹ at the J
    flagged epochs in order, ``B`` ``(K, M, 3, 6)``. Exactly symmetric. (A is symmetric, so every
    product here is one of rows: B A = B Aᵀ.)"""
    K, M = B.shape[0], B.shape[1]
    out = np.empty((K, M, 3, 3))
    A = np.zeros((6, 6))
    BA = np.zeros((3, 6))
    for k in range(K):
        A[:, :] = 0.0
        j = 0
        for m in range(M):
            if noise[m]:
                for r in range(6):
                    for c in range(6):
                        A[r, c] += q * _rowdot(phi_inv[k, j], r, phi_inv[k, j], c)
                j += 1
            for r in range(3):
                for c in range(6):
                    BA[r, c] = _rowdot(B[k, m], r, A, c)
            for r in range(3):
                for c in range(r, 3):
                    out[k, m, r, c] = out[k, m, c, r] = _rowdot(BA, r, B[k, m], c)
    return out


_WARM_UNCERTAINTY = (1e4, 1e3, 2e-3, 3e-4, 3e-4, 3e-4, 1e-9)
"""ρ1, ρ2 (m), σ_m1, σ_m2, σ_p1, σ_p2 and u_eps of the warm-ups' uncertainty."""


@warms(0, top_epochs, chance_gradients, drift_maps, process_noise)
def _warm_gradients_and_maps() -> None:
    """The highest epochs, the gradients, and the drift maps with their process noise."""
    top_epochs(np.zeros((1, 4)), 3)
    z6, r3, z3 = np.zeros((1, 6)), np.ones((1, 1, 3)), np.zeros((1, 3))
    j6, j3, s0 = np.zeros((1, 1, 3, 6)), np.zeros((1, 1, 3, 3)), np.zeros((1, 6, 6))
    p36, c63, unc = np.zeros((1, 3, 6)), np.zeros((1, 6, 3)), _WARM_UNCERTAINTY
    chance_gradients(
        r3, j6, j3, j6, s0, j3, np.ones(1), 3.0, z6, z3, p36, c63, z6[0], z6[0], *unc, 1e-300
    )
    maps = drift_maps(np.array([[7.0e6, 0.01, 0.9, 0.1, 0.2, 0.3]]), np.zeros(2), True)
    process_noise(
        maps, contiguous(np.broadcast_to(np.eye(6), (1, 1, 6, 6))), np.array([False, True]), 1e-6
    )


@warms(1, initial_covariance, chance_values, ltv_chance_values)
def _warm_values() -> None:
    """Σ₀ and the values."""
    z6, j3, s0 = np.zeros((1, 6)), np.zeros((1, 1, 3, 3)), np.zeros((1, 6, 6))
    b36 = np.zeros((1, 1, 3, 6))
    p36, c63, z3 = np.zeros((1, 3, 6)), np.zeros((1, 6, 3)), np.zeros((1, 3))
    initial_covariance(p36, c63, z6, z3, z6[0], z6[0], *_WARM_UNCERTAINTY)
    chance_values(np.ones((1, 1, 3)), b36, s0, j3, np.ones(1), 3.0)
    ltv_chance_values(np.ones((1, 6)), b36, s0, j3, np.ones(1), 3.0)
