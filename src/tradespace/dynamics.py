"""Linear time-varying relative dynamics on a time grid: J2 STM, control input Γ, RTN map Ψ.

The discrete model every solver and the transformer's rollout share::

    x[k+1] = stm[k] @ (x[k] + cim[k] @ u[k])          x: a·ROE (m), u: impulsive Δv in RTN (m/s)
    [r_RTN (m), v_RTN (m/s)] = psi[k] @ x[k]

where a is the chief's mean semi-major axis (constant under secular J2), the impulse at step k is
applied at t_k and the interval [t_k, t_{k+1}] is then a free drift.

Matrices (all vectorized over any leading batch shape of the chief and of τ):

* STM: Koenig, Guffanti & D'Amico (2017) closed-form mean secular-J2 STM for qns ROE (arbitrary
  eccentricity). The eROE STM is the same linear dynamics seen through the exact first-order
  change of variables qns → eROE at both ends, Φ_e = M(t_f) Φ_qns M(t_i)⁻¹ (no 1/e appears); it is
  cross-checked in the tests against the Jacobian composition T_e(t_f)(I + Aτ)T_e(t_i)⁻¹ of
  :func:`stm_by_composition`. Both propagate MEAN ROE about MEAN chief elements.
* Γ: the exact first-order Gauss-equation form for arbitrary eccentricity by default, the
  near-circular form (D'Amico 2010, mean argument of latitude u = ω + M) as an option.
* Ψ: the exact first-order ROE → RTN map for arbitrary eccentricity by default, the near-circular
  form as an option.

Between steps the chief's mean Ω, ω and M advance by their J2 rates, so that per-step STMs compose:
stm over 2Δt equals the product of the two per-step STMs.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from tradespace.constants import MU_EARTH
from tradespace.errors import InputError
from tradespace.orbits import OrbitalElements, j2_kappa, propagate_mean
from tradespace.roe import Kind, check_kind, element_jacobian, qns_to_eroe_matrix


def _chief_arrays(chief: OrbitalElements, *extra):
    arrs = np.broadcast_arrays(
        *(
            np.asarray(v, dtype=float)
            for v in (chief.a, chief.e, chief.i, chief.raan, chief.argp, chief.M, *extra)
        )
    )
    return arrs


# ----- state transition ------------------------------------------------------------------------


def stm(chief: OrbitalElements, tau, kind: Kind = "qns", j2: bool = True) -> np.ndarray:
    """STM ``(..., 6, 6)`` of dimensionless (or a-scaled) mean ROE over τ seconds from the chief.

    ``chief`` are the mean elements at the start of the interval; τ broadcasts against them.
    With ``j2=False`` this is the Keplerian STM (only δλ drifts, at −(3/2) n δa).
    """
    check_kind(kind)
    a, e, i, _, w, _, tau = _chief_arrays(chief, tau)
    n = np.sqrt(MU_EARTH / a**3)
    kappa = j2_kappa(OrbitalElements(a, e, i, 0.0, 0.0, 0.0)) if j2 else np.zeros_like(a)
    eta = np.sqrt(1.0 - e**2)
    E, F, G = 1.0 + eta, 4.0 + 3.0 * eta, 1.0 / eta**2
    ci = np.cos(i)
    P, Q, S, T = 3.0 * ci**2 - 1.0, 5.0 * ci**2 - 1.0, np.sin(2.0 * i), np.sin(i) ** 2
    wdot_tau = kappa * Q * tau
    w_f = w + wdot_tau
    exi, eyi = e * np.cos(w), e * np.sin(w)
    exf, eyf = e * np.cos(w_f), e * np.sin(w_f)
    c, s = np.cos(wdot_tau), np.sin(wdot_tau)
    kt = kappa * tau

    phi = np.zeros(a.shape + (6, 6))
    phi[..., 0, 0] = 1.0
    phi[..., 1, 0] = -(1.5 * n + 3.5 * kappa * E * P) * tau
    phi[..., 1, 1] = 1.0
    phi[..., 1, 2] = kt * exi * F * G * P
    phi[..., 1, 3] = kt * eyi * F * G * P
    phi[..., 1, 4] = -kt * F * S
    phi[..., 2, 0] = 3.5 * kt * eyf * Q
    phi[..., 2, 2] = c - 4.0 * kt * exi * eyf * G * Q
    phi[..., 2, 3] = -s - 4.0 * kt * eyi * eyf * G * Q
    phi[..., 2, 4] = 5.0 * kt * eyf * S
    phi[..., 3, 0] = -3.5 * kt * exf * Q
    phi[..., 3, 2] = s + 4.0 * kt * exi * exf * G * Q
    phi[..., 3, 3] = c + 4.0 * kt * eyi * exf * G * Q
    phi[..., 3, 4] = -5.0 * kt * exf * S
    phi[..., 4, 4] = 1.0
    phi[..., 5, 0] = 3.5 * kt * S
    phi[..., 5, 2] = -4.0 * kt * exi * G * S
    phi[..., 5, 3] = -4.0 * kt * eyi * G * S
    phi[..., 5, 4] = 2.0 * kt * T
    phi[..., 5, 5] = 1.0
    if kind == "qns":
        return phi
    m_i = qns_to_eroe_matrix(OrbitalElements(a, e, i, 0.0, w, 0.0))
    m_f = qns_to_eroe_matrix(OrbitalElements(a, e, i, 0.0, w_f, 0.0))
    return m_f @ phi @ np.linalg.inv(m_i)


def secular_jacobian(chief: OrbitalElements, j2: bool = True) -> np.ndarray:
    """A ``(..., 6, 6)``: d/dt [δa/a, δM, δe, δω, δi, δΩ] = A · (same), linearized secular J2.

    Nilpotent (rates depend only on a, e, i), so exp(Aτ) = I + Aτ exactly.
    """
    a, e, i = np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in (chief.a, chief.e, chief.i))
    )
    oe = OrbitalElements(a, e, i, 0.0, 0.0, 0.0)
    n = oe.mean_motion
    kappa = j2_kappa(oe) if j2 else np.zeros_like(a)
    eta = np.sqrt(1.0 - e**2)
    G = 1.0 / eta**2
    ci, si = np.cos(i), np.sin(i)
    P, Q, S = 3.0 * ci**2 - 1.0, 5.0 * ci**2 - 1.0, np.sin(2.0 * i)
    A = np.zeros(a.shape + (6, 6))
    A[..., 1, 0] = -(1.5 * n + 3.5 * kappa * eta * P)
    A[..., 1, 2] = 3.0 * kappa * e * P / eta
    A[..., 1, 4] = -3.0 * kappa * eta * S
    A[..., 3, 0] = -3.5 * kappa * Q
    A[..., 3, 2] = 4.0 * kappa * e * G * Q
    A[..., 3, 4] = -5.0 * kappa * S
    A[..., 5, 0] = 7.0 * kappa * ci
    A[..., 5, 2] = -8.0 * kappa * e * G * ci
    A[..., 5, 4] = 2.0 * kappa * si
    return A


def stm_by_composition(
    chief: OrbitalElements, tau, kind: Kind = "qns", j2: bool = True
) -> np.ndarray:
    """Reference STM ``(..., 6, 6)`` by Jacobian composition T(t_f)·(I + Aτ)·T(t_i)⁻¹.

    An independent route to the same matrix as :func:`stm` (used to verify it). Singular at e = 0,
    where T⁻¹ does not exist; prefer :func:`stm` in all computation.
    """
    tau = np.asarray(tau, dtype=float)
    chief_f = propagate_mean(chief, tau, j2)
    A = secular_jacobian(chief, j2)
    eye = np.eye(6)
    return (
        element_jacobian(chief_f, kind)
        @ (eye + A * tau[..., None, None])
        @ np.linalg.inv(element_jacobian(chief, kind))
    )


# ----- control input ---------------------------------------------------------------------------


def control_matrix(
    chief: OrbitalElements, kind: Kind = "qns", near_circular: bool = False
) -> np.ndarray:
    """Γ ``(..., 6, 3)``, s/m: change of dimensionless ROE per RTN impulse Δv (m/s)."""
    check_kind(kind)
    a, e, i, _, w, M = _chief_arrays(chief)
    oe = OrbitalElements(a, e, i, 0.0, w, M)
    na = oe.mean_motion * a
    G = np.zeros(a.shape + (6, 3))
    if near_circular:
        u = w + M
        cu, su = np.cos(u), np.sin(u)
        G[..., 0, 1] = 2.0
        G[..., 1, 0] = -2.0
        G[..., 2, 0], G[..., 2, 1] = su, 2.0 * cu
        G[..., 3, 0], G[..., 3, 1] = -cu, 2.0 * su
        G[..., 4, 2] = cu
        G[..., 5, 2] = su
    else:
        f = oe.true_anomaly
        eta = np.sqrt(1.0 - e**2)
        cf, sf = np.cos(f), np.sin(f)
        k = 1.0 + e * cf
        th = w + f
        ct, st = np.cos(th), np.sin(th)
        ex, ey = e * np.cos(w), e * np.sin(w)
        cot = np.cos(i) / np.sin(i)
        G[..., 0, 0] = 2.0 * e * sf / eta
        G[..., 0, 1] = 2.0 * k / eta
        G[..., 1, 0] = -2.0 * eta**2 / k - eta * e * cf / (1.0 + eta)
        G[..., 1, 1] = eta * e * sf * (1.0 + k) / ((1.0 + eta) * k)
        G[..., 2, 0] = eta * st
        G[..., 2, 1] = eta * ((1.0 + k) * ct + ex) / k
        G[..., 2, 2] = eta * ey * st * cot / k
        G[..., 3, 0] = -eta * ct
        G[..., 3, 1] = eta * ((1.0 + k) * st + ey) / k
        G[..., 3, 2] = -eta * ex * st * cot / k
        G[..., 4, 2] = eta * ct / k
        G[..., 5, 2] = eta * st / k
    G = G / na[..., None, None]
    if kind == "eroe":
        G = qns_to_eroe_matrix(oe) @ G
    return G


# ----- map to RTN ------------------------------------------------------------------------------


def rtn_matrix(
    chief: OrbitalElements,
    kind: Kind = "qns",
    near_circular: bool = False,
    position_only: bool = False,
) -> np.ndarray:
    """Ψ ``(..., 6, 6)``: [r_RTN (m), v_RTN (m/s)] ≈ Ψ · ROE (dimensionless), first order.
    ``position_only``: the position rows alone ``(..., 3, 6)`` (the dense drift grids: half the work)."""
    check_kind(kind)
    a, e, i, _, w, M = _chief_arrays(chief)
    oe = OrbitalElements(a, e, i, 0.0, w, M)
    n = oe.mean_motion
    rows = 3 if position_only else 6
    P = np.zeros(a.shape + (rows, 6))
    if near_circular:
        u = w + M
        cu, su = np.cos(u), np.sin(u)
        P[..., 0, 0], P[..., 0, 2], P[..., 0, 3] = 1.0, -cu, -su
        P[..., 1, 1], P[..., 1, 2], P[..., 1, 3] = 1.0, 2.0 * su, -2.0 * cu
        P[..., 2, 4], P[..., 2, 5] = su, -cu
        if not position_only:
            P[..., 3, 2], P[..., 3, 3] = su, -cu
            P[..., 4, 0], P[..., 4, 2], P[..., 4, 3] = -1.5, 2.0 * cu, 2.0 * su
            P[..., 5, 4], P[..., 5, 5] = cu, su
    else:
        f = oe.true_anomaly
        eta = np.sqrt(1.0 - e**2)
        cf, sf = np.cos(f), np.sin(f)
        cw, sw = np.cos(w), np.sin(w)
        k = 1.0 + e * cf
        th = w + f
        ex, ey = e * cw, e * sw
        cot = np.cos(i) / np.sin(i)
        g = -2.0 * cf - e * ((1.0 + eta + eta**2) / (1.0 + eta) + cf**2)
        k2 = k**2
        eta3, eta4 = eta**3, eta**4
        P[..., 0, 0] = eta**2 / k
        P[..., 0, 1] = e * sf / eta
        P[..., 0, 2] = -cf * cw + sf * sw / eta
        P[..., 0, 3] = -cf * sw - sf * cw / eta
        P[..., 0, 5] = -e * sf * cot / eta
        P[..., 1, 1] = k / eta
        P[..., 1, 2] = (1.0 + 1.0 / k) * sf * cw - g * sw / (eta * k)
        P[..., 1, 3] = (1.0 + 1.0 / k) * sf * sw + g * cw / (eta * k)
        P[..., 1, 5] = e * g * cot / (eta * k)
        P[..., 2, 4] = eta**2 * np.sin(th) / k
        P[..., 2, 5] = -(eta**2) * np.cos(th) / k
        if not position_only:
            P[..., 3, 0] = -e * sf / (2.0 * eta)
            P[..., 3, 1] = e * k2 * cf / eta4
            P[..., 3, 2] = k2 * (sf * cw / eta3 + cf * sw / eta4)
            P[..., 3, 3] = k2 * (sf * sw / eta3 - cf * cw / eta4)
            P[..., 3, 5] = -e * k2 * cf * cot / eta4
            P[..., 4, 0] = -1.5 * k / eta
            P[..., 4, 1] = -e * k2 * sf / eta4
            P[..., 4, 2] = (e + (1.0 + k2) * cf) * cw / eta3 - (k2 + eta3) * sf * sw / eta4
            P[..., 4, 3] = (e + (1.0 + k2) * cf) * sw / eta3 + (k2 + eta3) * sf * cw / eta4
            P[..., 4, 5] = e * sf * (k2 + eta3) * cot / eta4
            P[..., 5, 4] = (np.cos(th) + ex) / eta
            P[..., 5, 5] = (np.sin(th) + ey) / eta
    scale = np.stack([a, a, a, a * n, a * n, a * n][:rows], axis=-1)
    P = scale[..., :, None] * P
    if kind == "eroe":
        P = P @ np.linalg.inv(qns_to_eroe_matrix(oe))
    return P


# ----- discretization on a time grid -----------------------------------------------------------


@dataclass(frozen=True)
class LinearDynamics:
    """The discrete LTV model on a grid of ``n_steps`` epochs t_k = k·dt.

    ``...`` below is the batch shape of the chief passed to :func:`discretize` (empty for one).

    stm:   ``(..., n_steps-1, 6, 6)``  x[k+1] = stm[k] @ (x[k] + cim[k] @ u[k]); x = a·ROE in m.
    cim:   ``(..., n_steps, 6, 3)``    m per (m/s) (i.e. s): a·Γ at t_k; u is RTN Δv in m/s.
    psi:   ``(..., n_steps, 6, 6)``    [r_RTN (m), v_RTN (m/s)] = psi[k] @ x[k]; Ψ/a at t_k.
    t:     ``(n_steps,)``              s from the chief epoch.
    chief: mean chief elements at each step, fields of shape ``(..., n_steps)``.
    """

    stm: np.ndarray
    cim: np.ndarray
    psi: np.ndarray
    t: np.ndarray
    chief: OrbitalElements
    kind: str
    dt: float
    j2: bool

    @property
    def n_steps(self) -> int:
        return int(self.t.shape[0])

    @property
    def a(self) -> np.ndarray:
        """Scale of the state: chief mean semi-major axis, m, shape ``(...)``."""
        return np.asarray(self.chief.a)[..., 0]

    def prefix(self, n_steps: int) -> LinearDynamics:
        """The model of the first ``n_steps`` epochs: the same arrays cut (a shorter flight time of
        the same chief and Δt: step k depends only on t_k, so nothing is recomputed)."""
        n = int(n_steps)
        if not 1 <= n <= self.n_steps:
            raise ValueError(f"a prefix of {n} steps does not exist in a model of {self.n_steps}")
        if n == self.n_steps:
            return self
        return replace(
            self,
            stm=self.stm[..., : n - 1, :, :],
            cim=self.cim[..., :n, :, :],
            psi=self.psi[..., :n, :, :],
            t=self.t[:n],
            chief=self.chief[..., :n],
        )

    def propagate(self, x0: np.ndarray, controls: np.ndarray | None = None) -> np.ndarray:
        """States ``(..., n_steps, 6)`` (a·ROE, m) from x0 ``(..., 6)`` under controls ``(..., n_steps, 3)``
        (RTN Δv, m/s; None: free drift); see :func:`propagate`."""
        return propagate(self.stm, self.cim, x0, controls)


def step(stm_k: np.ndarray, cim_k: np.ndarray, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """One step of the model: x_{k+1} = Φ_k (x_k + Γ_k u_k), batched over any leading shape.

    stm_k ``(..., 6, 6)``, cim_k ``(..., 6, 3)``, x ``(..., 6)`` a·ROE m, u ``(..., 3)`` RTN Δv m/s.
    """
    return np.einsum("...ij,...j->...i", stm_k, x + np.einsum("...ij,...j->...i", cim_k, u))


def propagate(
    stm: np.ndarray, cim: np.ndarray, x0: np.ndarray, controls: np.ndarray | None = None
) -> np.ndarray:
    """The states of an impulsive trajectory: x[0] = x0, x[k+1] = Φ_k (x[k] + Γ_k u[k]).

    stm ``(..., ≥ N−1, 6, 6)``, cim ``(..., N, 6, 3)``, x0 ``(..., 6)`` a·ROE m, controls ``(..., N, 3)``
    RTN Δv m/s or None (free drift); returns ``(..., N, 6)``. The one propagation of the project:
    the optimizers' outputs, the rollout (padded batches: steps past a trajectory's end have zero
    Φ and give zero states, which callers ignore) and the demos all use it.
    """
    n = cim.shape[-3]
    x0 = np.asarray(x0, dtype=float)
    u = np.zeros(x0.shape[:-1] + (n, 3)) if controls is None else np.asarray(controls, dtype=float)
    x = np.empty(u.shape[:-1] + (6,))
    x[..., 0, :] = x0
    for k in range(n - 1):
        x[..., k + 1, :] = step(stm[..., k, :, :], cim[..., k, :, :], x[..., k, :], u[..., k, :])
    return x


def stack(lins: list[LinearDynamics], n_max: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The matrices of B single-chief models of different horizons, right-padded with zeros to
    ``n_max`` (default: the longest) epochs: stm ``(B, n_max, 6, 6)``, cim ``(B, n_max, 6, 3)``."""
    n_max = max(lin.n_steps for lin in lins) if n_max is None else int(n_max)
    stm_b = np.zeros((len(lins), n_max, 6, 6))
    cim_b = np.zeros((len(lins), n_max, 6, 3))
    for b, lin in enumerate(lins):
        stm_b[b, : lin.n_steps - 1] = lin.stm
        cim_b[b, : lin.n_steps] = lin.cim
    return stm_b, cim_b


def discretize(
    chief: OrbitalElements,
    dt: float,
    n_steps: int,
    kind: Kind = "qns",
    j2: bool = True,
    near_circular: bool = False,
) -> LinearDynamics:
    """Discretize the relative dynamics about ``chief`` (mean elements at t = 0) on t_k = k·dt.

    dt in s (> 0), n_steps ≥ 2 epochs. A chief with fields of shape ``(B,)`` gives matrices with
    a leading ``B`` axis: many chiefs are discretized in one vectorized call.
    """
    check_kind(kind)
    dt = float(dt)
    if not np.isfinite(dt) or dt <= 0.0:
        raise InputError(f"dt must be a positive number of seconds, got {dt!r}")
    if int(n_steps) != n_steps or n_steps < 2:
        raise InputError(f"n_steps must be an integer >= 2, got {n_steps!r}")
    n_steps = int(n_steps)
    t = dt * np.arange(n_steps)
    base = OrbitalElements.from_array(chief.as_array()[..., None, :])
    chief_k = propagate_mean(base, t, j2)
    a = np.asarray(chief_k.a)[..., None, None]
    phi = stm(chief_k[..., :-1], dt, kind, j2)
    gamma = control_matrix(chief_k, kind, near_circular) * a
    psi = rtn_matrix(chief_k, kind, near_circular) / a
    return LinearDynamics(stm=phi, cim=gamma, psi=psi, t=t, chief=chief_k, kind=kind, dt=dt, j2=j2)


def coast_arcs(
    lin: LinearDynamics, states: np.ndarray, controls: np.ndarray, samples: int = 8
) -> np.ndarray:
    """RTN positions (m) along an impulsive trajectory, ``samples`` points per coast arc, for plots.

    states (N, 6) a·ROE m, controls (N, 3) m/s on ``lin`` (one chief). Between impulses the
    post-impulse state x_k + Γ_k u_k drifts with the STM from t_k; returns ((N−1)·samples + 1, 3):
    each arc from t_k (post-impulse) to just before t_{k+1}, then the final post-impulse point.
    """
    n = lin.n_steps
    tau = lin.dt * np.arange(samples) / samples  # (S,)
    post = states + np.einsum("kij,kj->ki", lin.cim, controls)  # (N, 6)
    chief_k = lin.chief[:-1, None]  # fields (N−1, 1)
    phi = stm(chief_k, tau[None, :], lin.kind, lin.j2)  # (N−1, S, 6, 6)
    x = np.einsum("ksij,kj->ksi", phi, post[:-1])
    a = float(lin.a)
    psi = (
        rtn_matrix(propagate_mean(chief_k, tau[None, :], lin.j2), lin.kind, position_only=True) / a
    )
    r = np.einsum("ksij,ksj->ksi", psi, x).reshape(-1, 3)
    r_end = lin.psi[n - 1, :3] @ post[-1]
    return np.concatenate([r, r_end[None]], axis=0)
