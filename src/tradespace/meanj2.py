"""Exact secular-J2 relative motion: the model the J2 STMs linearize, with its Jacobians.

Mean elements under secular J2 move in closed form (a, e, i constant; Ω, ω, M linear in time:
:func:`tradespace.orbits.propagate_mean`). The relative state x = a·ROE (qns or eROE, m; a the
chief's mean semi-major axis) maps exactly to the servicer's mean elements and back
(:func:`tradespace.roe.to_elements`, :func:`tradespace.roe.from_elements`), so one step of the
impulsive trajectory is, with no linearization::

    x_{k+1} = f_k(x_k, u_k):  x_k → servicer mean elements → osculating ECI state, v += C_kᵀ u_k
                              → the mean change of the burn → secular propagation over Δt
                              (servicer and chief) → x_{k+1}

Choices (docs/optimization.md, docs/decisions/0001-refine-on-exact-secular-j2.md):

* **The impulse** u (m/s) is given in the CHIEF's RTN frame at t_k (C_k: its rows R, T, N in
  ECI), the frame of the LTV model's Γ and of the osculating check in :mod:`tradespace.flight`.
* **The impulse acts on the osculating state** (``short_period=True``, the default): a Δv changes
  the osculating elements, and treating mean elements as osculating at the burn misstates the
  mean Δa, hence the along-track drift (:mod:`tradespace.shortperiod`). So the burn is: mean →
  osculating (r, v), v += Cᵀu with C the OSCULATING chief's RTN axes, → osculating elements, and
  the mean after it is mean⁻ + m(osc⁺) − m(osc⁻) in nonsingular elements (m: the osculating →
  mean map). The difference form cancels the map's O(J2²) round-trip error: u = 0 leaves the
  state unchanged. Both maps are expanded to first order about the chief's state at t_k
  (precomputed per epoch, :meth:`MeanJ2Dynamics._about_chief`; ``tests/test_meanj2.py`` holds
  the expansion to the full maps). The impulse's Jacobians are forward differences (one batched
  call of nine burns): the secular ones miss the short-period terms' derivatives, enough for
  SCvx*'s trust region to collapse near convergence.
* **Drift positions** are the exact RTN position of the drifted pair (both elements → ECI →
  chief RTN), not Ψ's first-order image.

With the secular impulse (``short_period=False``) the step Jacobians are analytic, the chain rule
through the three maps (:mod:`tradespace.meanj2_jacobians`). With the short-period impulse (the
default) the whole step's Jacobians are forward differences, as the impulse's are, ten steps per
row in one compiled loop. The drift's ∂r/∂x⁺ is central differences in one compiled loop
(:func:`tradespace.meanj2_loops.drift_jacobian`), held to the analytic chain by
``tests/test_meanj2_loops.py``. Why not the chain: each of its maps is a dozen numpy operations on
small batches, and SCvx* asks for both Jacobians at every accepted step
(``benchmarks/bench_exact_model.py``, docs/decisions/0009-compiled-loops.md). Units: SI (m, s,
rad, m/s); everything is batched over leading axes.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from tradespace import meanj2_loops, roe
from tradespace.dynamics import LinearDynamics
from tradespace.jit import contiguous
from tradespace.meanj2_jacobians import propagation_jacobian, roe_jacobian, rv_jacobian
from tradespace.orbits import OrbitalElements, elements_to_rv, propagate_mean
from tradespace.shortperiod import from_nonsingular, nonsingular, periodic_terms, sense

# m/s: forward-difference step of ∂x⁺/∂u (rounding ~1e-6 m, curvature ~0.5 m/(m/s)²: < 1e-6 relative)
_DU_MPS = 1e-3
_DX_M = 1.0  # m: forward-difference step of ∂x⁺/∂x (rounding ~1e-6 m, curvature ~1/a: ~1e-6)
# m: central-difference step of the drift's ∂r/∂x⁺ (truncation ~(1 m/a)², rounding ~1e-9)
_DRIFT_DX_M = 1.0

__all__ = ["rtn_axes", "MeanJ2Dynamics", "TrajectoryJacobians"]


def rtn_axes(oe: OrbitalElements) -> np.ndarray:
    """The RTN frame of an orbit: rows R, T, N as ECI unit vectors, ``(..., 3, 3)``."""
    r, v = elements_to_rv(oe)
    return roe._rtn_basis(r, v)[0]


# ----- the model on a problem's grid -------------------------------------------------------------


@dataclass(frozen=True)
class TrajectoryJacobians:
    """One trajectory's impulses and steps with their Jacobians (:meth:`MeanJ2Dynamics.jacobians`):
    x⁺_k ``(N, 6)`` m, ∂x⁺_k/∂x_k ``(N, 6, 6)``, ∂x⁺_k/∂u_k ``(N, 6, 3)`` (m per m/s), and the steps
    f_k = x_{k+1} ``(N−1, 6)`` m with A = ∂f_k/∂x_k ``(N−1, 6, 6)`` and B = ∂f_k/∂u_k ``(N−1, 6, 3)``."""

    x_plus: np.ndarray
    d_plus_dx: np.ndarray
    d_plus_du: np.ndarray
    f: np.ndarray
    A: np.ndarray
    B: np.ndarray


@dataclass(frozen=True)
class MeanJ2Dynamics:
    """The exact secular-J2 model on the grid of ``lin`` (its chief, Δt, ROE kind and J2 flag).

    States x are a·ROE (m), controls u RTN Δv in the chief's frame (m/s), as in the LTV model;
    ``k`` always indexes the grid's epochs t_k.
    """

    lin: LinearDynamics
    # impulses on the osculating state (module docstring); False: mean as osculating
    short_period: bool = True

    @property
    def a(self) -> float:
        return float(self.lin.a)

    @property
    def _osculating(self) -> bool:
        return self.short_period and bool(self.lin.j2)

    @cached_property
    def _about_chief(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The short-period maps expanded about the chief at every epoch (trajectory-independent,
        computed once): nonsingular chief z_c ``(N, 6)``, its mean → osculating change d_c ``(N, 6)``
        and derivative S ``(N, 6, 6)``, and L = ∂(osculating → mean)/∂z at the osculating chief
        ``(N, 6, 6)``. A servicer δz from the chief maps with d_c + S δz: the expansion's error is
        ≈ (δz/a)·1e-3, < 0.1 m per m/s of Δv at the elliptic scenario's 300 km."""
        chief = self.lin.chief
        I = self._orientation
        z_c = nonsingular(chief, I)
        d_c, S = periodic_terms(chief, +1.0, I)
        _, D = periodic_terms(from_nonsingular(z_c + d_c, I), -1.0, I)
        return z_c, d_c, S, np.eye(6) + D

    @property
    def _orientation(self) -> float:
        """The orientation of the nonsingular elements, ±1: the chief's (prograde or retrograde)."""
        return float(sense(self.lin.chief[0]))

    @cached_property
    def _axes(self) -> np.ndarray:
        """The chief's RTN axes at every epoch ``(N, 3, 3)``, the osculating chief's when impulses
        act on osculating states (trajectory-independent, computed once)."""
        if not self._osculating:
            return rtn_axes(self.lin.chief)
        z_c, d_c, _, _ = self._about_chief
        return rtn_axes(from_nonsingular(z_c + d_c, self._orientation))

    def prefix(self, lin: LinearDynamics) -> MeanJ2Dynamics:
        """The model on ``lin``, a shorter horizon of this one's grid (same chief and Δt): the
        per-epoch chief maps already computed here are sliced, not recomputed."""
        out = MeanJ2Dynamics(lin, self.short_period)
        n = lin.n_steps
        names = ("_about_chief", "_axes") if self._osculating else ("_axes",)
        # computed here once (cached_property keeps it in the instance dict), then sliced
        for name in names:
            value = getattr(self, name)
            out.__dict__[name] = (
                tuple(v[:n] for v in value) if isinstance(value, tuple) else value[:n]
            )
        return out

    def _chief(self, k) -> OrbitalElements:
        return self.lin.chief[np.asarray(k)]

    def servicer(self, k, x) -> OrbitalElements:
        """Servicer mean elements at epochs ``k`` ``(...)`` from states x ``(..., 6)``."""
        return roe.to_elements(self._chief(k), np.asarray(x, dtype=float) / self.a, self.lin.kind)

    def state(self, chief: OrbitalElements, servicer: OrbitalElements) -> np.ndarray:
        """x = a·ROE ``(..., 6)`` of a servicer about a chief (both mean elements)."""
        return self.a * roe.from_elements(chief, servicer, self.lin.kind)

    @cached_property
    def _ctx(self) -> tuple:
        """The per-epoch chief data the compiled loops read (:mod:`tradespace.meanj2_loops`): chief mean
        elements ``(N, 6)``, a (m), the ROE kind (0 qns, 1 eROE), whether burns act on osculating
        states, the orientation ±1, z_c, d_c ``(N, 6)``, S, L ``(N, 6, 6)`` (zeros when not
        osculating) and the RTN axes ``(N, 3, 3)``."""
        chief = contiguous(self.lin.chief.as_array())
        n = chief.shape[0]
        if self._osculating:
            z_c, d_c, S, L = (contiguous(v) for v in self._about_chief)
        else:
            z_c, d_c, S, L = (
                np.zeros((n, 6)),
                np.zeros((n, 6)),
                np.zeros((n, 6, 6)),
                np.zeros((n, 6, 6)),
            )
        return (
            chief,
            self.a,
            0 if self.lin.kind == "qns" else 1,
            self._osculating,
            self._orientation,
            z_c,
            d_c,
            S,
            L,
            contiguous(self._axes),
        )

    def _rows(self, k, x, u) -> tuple[tuple, np.ndarray, np.ndarray, np.ndarray]:
        """k, x, u broadcast together and flattened to rows ``(n,)``, ``(n, 6)``, ``(n, 3)``, with their shape."""
        k, x, u = np.asarray(k), np.asarray(x, dtype=float), np.asarray(u, dtype=float)
        shape = np.broadcast_shapes(k.shape, x.shape[:-1], u.shape[:-1])
        kf = contiguous(np.broadcast_to(k, shape).ravel(), dtype=np.int64)
        xf = contiguous(np.broadcast_to(x, shape + (6,)).reshape(-1, 6))
        uf = contiguous(np.broadcast_to(u, shape + (3,)).reshape(-1, 3))
        return shape, kf, xf, uf

    def _burn(self, k, x, u) -> OrbitalElements:
        """The servicer's mean elements after the Δv u at epochs k (k, x ``(..., 6)``, u ``(..., 3)``
        broadcast alike): one compiled loop over the rows (:func:`tradespace.meanj2_loops.burn_rows`, the
        maps of the module docstring). ValueError if a row leaves the model's domain (e ∉ [0, 1))."""
        shape, kf, xf, uf = self._rows(k, x, u)
        plus = meanj2_loops.burn_rows(kf, xf, uf, *self._ctx)[0].reshape(shape + (6,))
        return OrbitalElements._derived(*np.moveaxis(plus, -1, 0))

    def impulse(self, k, x, u, jacobian: bool = False):
        """Post-maneuver state x⁺ = x_k after the Δv u ``(..., 3)`` at epochs k; with ``jacobian``
        also (servicer elements after the impulse, ∂x⁺/∂x ``(..., 6, 6)``, ∂x⁺/∂u ``(..., 6, 3)``)."""
        if jacobian and self._osculating:
            # With the short-period terms' derivatives: forward differences (nine perturbed burns per
            # row), burns and the maps back to a·ROE in one compiled loop (meanj2_loops.jacobian_rows).
            shape, kf, xf, uf = self._rows(k, x, u)
            oe_rows, x_plus, d_plus, _, _ = meanj2_loops.jacobian_rows(
                kf, xf, uf, _DX_M, _DU_MPS, False, *self._ctx, float(self.lin.dt), bool(self.lin.j2)
            )
            oe_plus = OrbitalElements._derived(*np.moveaxis(oe_rows.reshape(shape + (6,)), -1, 0))
            d_plus = d_plus.reshape(shape + (6, 9))
            return x_plus.reshape(shape + (6,)), oe_plus, d_plus[..., :6], d_plus[..., 6:]
        if not jacobian:  # the burn and the map back to a·ROE in one compiled loop
            shape, kf, xf, uf = self._rows(k, x, u)
            return meanj2_loops.burn_rows(kf, xf, uf, *self._ctx)[1].reshape(shape + (6,))
        chief = self._chief(k)
        oe_plus = self._burn(k, x, u)
        x_plus = self.state(chief, oe_plus)
        oe, C = self.servicer(k, x), self._axes[np.asarray(k)]
        T_plus = self.a * roe_jacobian(chief, oe_plus, self.lin.kind)  # ∂x⁺/∂oe⁺
        G_inv = np.linalg.inv(rv_jacobian(oe_plus))  # ∂oe⁺/∂(r, v)
        d_oe_dx = np.linalg.inv(self.a * roe_jacobian(chief, oe, self.lin.kind))
        d_plus_dx = T_plus @ G_inv @ rv_jacobian(oe) @ d_oe_dx
        d_plus_du = T_plus @ G_inv[..., :, 3:] @ np.swapaxes(C, -1, -2)
        return x_plus, oe_plus, d_plus_dx, d_plus_du

    def propagate(self, x0: np.ndarray, controls: np.ndarray) -> np.ndarray:
        """States ``(N, 6)`` from x0 ``(6,)`` under controls ``(N, 3)``: the recursion x[k+1] = f_k(x[k], u[k]),
        one compiled loop (:func:`tradespace.meanj2_loops.propagate`)."""
        u = contiguous(controls)
        if u.shape != (self.lin.n_steps, 3):
            raise ValueError(f"expected controls ({self.lin.n_steps}, 3), got {u.shape}")
        x0 = contiguous(x0, (6,))
        return meanj2_loops.propagate(x0, u, *self._ctx, float(self.lin.dt), bool(self.lin.j2))

    def linearize(
        self, states: np.ndarray, controls: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Step Jacobians at a reference, all steps at once: A ``(N−1, 6, 6)`` = ∂f_k/∂x_k,
        B ``(N−1, 6, 3)`` = ∂f_k/∂u_k, and f_k(x̄_k, ū_k) ``(N−1, 6)`` (the defect is
        f_k − x̄_{k+1}; zero when the reference is the propagation of its controls)."""
        J = self.jacobians(states, controls)
        return J.A, J.B, J.f

    def jacobians(self, states: np.ndarray, controls: np.ndarray) -> TrajectoryJacobians:
        """Every impulse and every step of a trajectory (states ``(N, 6)`` m, controls ``(N, 3)`` m/s)
        with their Jacobians: what SCvx* linearizes at a reference (the safety gradients' ∂x⁺_k, the
        dynamics rows' ∂f_k, the terminal ∂x⁺_{N−1}). With short-period impulses all are forward
        differences of the same nine perturbed burns per epoch, one compiled loop
        (:func:`tradespace.meanj2_loops.jacobian_rows`; module docstring); the secular model's are
        analytic. The last trajectory's are kept: SCvx* asks for them twice at each reference,
        from the safety model and from the dynamics rows."""
        # (states, controls, result); a frozen dataclass's memo
        last = self.__dict__.get("_last_jacobians")
        if (
            last is not None
            and np.array_equal(last[0], states)
            and np.array_equal(last[1], controls)
        ):
            return last[2]
        n = self.lin.n_steps
        k = np.arange(n)
        if self._osculating:
            x, u = contiguous(states, (n, 6)), contiguous(controls, (n, 3))
            _, x_plus, d_plus, f, d_f = meanj2_loops.jacobian_rows(
                k, x, u, _DX_M, _DU_MPS, True, *self._ctx, float(self.lin.dt), bool(self.lin.j2)
            )
            out = TrajectoryJacobians(
                x_plus, d_plus[..., :6], d_plus[..., 6:], f[:-1], d_f[:-1, :, :6], d_f[:-1, :, 6:]
            )
        else:
            x_plus, oe_plus, dx, du = self.impulse(k, states, controls, jacobian=True)
            chief_next = self._chief(k[1:])
            j2, dt = self.lin.j2, self.lin.dt
            oe_next = propagate_mean(oe_plus[:-1], dt, j2)
            T_next = self.a * roe_jacobian(chief_next, oe_next, self.lin.kind)
            P = propagation_jacobian(oe_plus[:-1], dt, j2)
            d_oe_plus = np.linalg.inv(
                self.a * roe_jacobian(self._chief(k[:-1]), oe_plus[:-1], self.lin.kind)
            )
            M = T_next @ P @ d_oe_plus  # ∂x_{k+1}/∂x⁺_k
            out = TrajectoryJacobians(
                x_plus, dx, du, self.state(chief_next, oe_next), M @ dx[:-1], M @ du[:-1]
            )
        self.__dict__["_last_jacobians"] = (
            np.array(states, dtype=float),
            np.array(controls, dtype=float),
            out,
        )
        return out

    def drift_frames(self, k, tau) -> tuple[np.ndarray, ...]:
        """What :meth:`drift_positions` needs of the chief at t_k + τ (epochs k ``(K,)``, τ s ``(M,)``
        or ``(K, M)``), to precompute: its ECI position ``(K, M, 3)`` (m), RTN axes ``(K, M, 3, 3)``,
        and its Kepler solution (e, E, sin E, cos E), each ``(K, M)``, from which the servicer's
        is started (:func:`tradespace.meanj2_loops.drift_positions`). One compiled loop
        (:func:`tradespace.meanj2_loops.chief_frames`; the numpy form was most of the exact model's set-up)."""
        k = np.asarray(k)
        tau = np.asarray(tau, dtype=float)
        chief = contiguous(self._chief(k).as_array(), (len(k), 6))
        return meanj2_loops.chief_frames(
            chief, contiguous(tau, (len(k), tau.shape[-1])), bool(self.lin.j2)
        )

    def drift_positions(self, k, x_plus, tau, jacobian: bool = False, frames=None):
        """Exact RTN positions ``(K, M, 3)`` (m) of drifts from post-maneuver states x_plus ``(K, 6)``
        at epochs k ``(K,)`` after τ s (``(M,)`` shared, or ``(K, M)``); with ``jacobian`` also
        ∂r/∂x⁺ ``(K, M, 3, 6)``. ``frames``: :meth:`drift_frames` of the same (k, τ), if precomputed."""
        k = np.asarray(k)
        grid = self._drift_grid(k, tau, frames)
        if jacobian:  # central differences in x⁺, one compiled loop (meanj2_loops.drift_jacobian)
            chief = contiguous(self._chief(k).as_array(), (len(k), 6))
            return meanj2_loops.drift_jacobian(
                chief,
                contiguous(x_plus, (len(k), 6)),
                self.a,
                0 if self.lin.kind == "qns" else 1,
                *grid,
                bool(self.lin.j2),
                _DRIFT_DX_M,
            )
        oe_plus = self.servicer(k, x_plus)
        return meanj2_loops.drift_positions(
            contiguous(oe_plus.as_array(), (len(k), 6)), *grid, bool(self.lin.j2)
        )

    def drift_positions_after(self, k, x, u, tau, frames=None) -> np.ndarray:
        """:meth:`drift_positions` after the impulses u ``(K, 3)`` (m/s) at epochs k ``(K,)`` from
        states x ``(K, 6)`` (m), started from the burn's mean elements (no round trip through x⁺;
        equal to it to rounding): what the safety model's values use."""
        k = np.asarray(k)
        _, kf, xf, uf = self._rows(k, x, u)
        oe_plus = meanj2_loops.burn_rows(kf, xf, uf, *self._ctx)[0]
        return meanj2_loops.drift_positions(
            oe_plus, *self._drift_grid(k, tau, frames), bool(self.lin.j2)
        )

    def _drift_grid(self, k, tau, frames) -> tuple[np.ndarray, ...]:
        """The drift loops' grid arguments: τ ``(K, M)`` s and the chief's frames at those epochs."""
        tau = np.asarray(tau, dtype=float)
        tau = tau[None, :] if tau.ndim == 1 else tau
        r_c, C, *kepler = self.drift_frames(k, tau) if frames is None else frames
        shape = r_c.shape[:2]
        return tuple(
            contiguous(v, s)
            for v, s in (
                (tau, shape),
                (r_c, shape + (3,)),
                (C, shape + (3, 3)),
                *((f, shape) for f in kepler),
            )
        )
