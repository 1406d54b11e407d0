"""Chance-constrained passive safety: the paper's Gaussian surrogate and its linearization.

After maneuver k the servicer may lose control and drift. The drift starts from the post-maneuver
state x⁺_k = x_k + Γ_k u_k (a·ROE, m) and is checked at the drift epochs t_k + τ_i,
τ_i = linspace(0, τ^s, M) (τ_0 = 0 is the post-maneuver state itself; M = (N_s − 1)·oversample + 1
dense epochs, the paper's N_s among them, see ``DRIFT_OVERSAMPLE``). At each epoch the drifted
RTN position r_{k,i} = B_{k,i} x⁺_k must lie outside the active sphere (radius r_k: the approach
ellipsoid r_ae while t_k < t_switch, the keep-out zone r_koz afterwards; P_k = I₃/r_k²) with
probability at least 1 − Δ.

Surrogate (paper, Eq. con_ps_det), written in position space::

    h_{k,i} = 1 − rᵀ P r + 2 q sqrt(rᵀ P Σ_r P r) ≤ 0,     q = Φ_N⁻¹(1 − Δ)
    r       = B_{k,i} x⁺_k,       B_{k,i} = Ψ_pos(t_k + τ_i)/a · Φ(t_k + τ_i, t_k)        (3×6, m per m)
    Σ_r     = B_{k,i} Σ_{k,0} B_{k,i}ᵀ + Q^pos_{k,i}                                      (3×3, m²)

This equals the paper's 1 − x⁺ᵀ S x⁺ + q sqrt(gᵀ Σ_{k,i} g), S = (ΨΦ)ᵀ P (ΨΦ), g = −2 Φ⁻ᵀ S x⁺,
Σ_{k,i} the drifted a·ROE covariance (g is the gradient of 1 − yᵀΨᵀPΨy at the drifted mean
y = Φ x⁺, so gᵀΣg = 4 rᵀPΨΣΨᵀPr); the test suite checks the identity on a random case.
The surrogate linearizes the (concave) function 1 − yᵀΨᵀPΨy about the drifted mean; the linear
function bounds it from above, so h ≤ 0 implies Pr(inside the sphere at epoch i) ≤ Δ exactly for a
Gaussian drifted state (the linearized unsafe half-space contains the sphere).

Uncertainty model: :mod:`tradespace.optimize.uncertainty` (navigation and Gates execution
covariances, the risk quantile). Here they are composed and propagated:

* Σ_{k,0} = Σ_nav(x_k) + Γ_k Σ_exe(u_k) Γ_kᵀ; Σ_{k,i+1} = Φ_step Σ_{k,i} Φ_stepᵀ + q_process I₆,
  Φ_step the STM from t_k + τ_i to t_k + τ_{i+1} (no process noise at τ_0). The process-noise part
  does not depend on the trajectory and is precomputed, already mapped to position.

The arithmetic per (k, i) runs in compiled loops (:mod:`tradespace.optimize.safety_loops`); the
Monte Carlo checks of the surrogate are :mod:`tradespace.optimize.montecarlo`'s.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from tradespace.dynamics import LinearDynamics, rtn_matrix, stm
from tradespace.errors import InputError
from tradespace.jit import contiguous
from tradespace.optimize import safety_loops
from tradespace.optimize.uncertainty import loop_parameters, risk_quantile
from tradespace.orbits import propagate_mean
from tradespace.roe import qns_to_eroe_matrix

__all__ = ["SafetyModel", "SafetyEvaluation"]

SMOOTH_TAU = 3e-4  # temperature of the smooth maximum over drift epochs (h is dimensionless: 1 − |r|²/r_k² + ...)
SMOOTH_EPOCHS = 3  # highest epochs whose weighted gradients make the smooth maximum's gradient
DRIFT_OVERSAMPLE = 16
"""Dense drift epochs per interval of the paper's N_s grid: passive safety is checked on
(N_s − 1)·16 + 1 = 465 epochs (46 s apart on the elliptic 6 h drift, 12 s in LEO), and the worst
of them is the one SCvx* linearizes (why 16: docs/decisions/0002-dense-drift-grid.md)."""
VIOLATION_TOL = 1e-3
"""h above which a step counts as violated (c_1, CTG): SCvx*'s ε. h is dimensionless; 1e-3 is
about 0.05 % of r², i.e. a quarter of a metre on the 500 m keep-out sphere, so a trajectory that
SCvx* calls feasible is not counted as violating by rounding."""
_SQRT_EPS = 1e-300  # guard of sqrt(rᵀPΣPr) in the gradient


# ----- results ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class SafetyEvaluation:
    """The surrogate at one trajectory (Σ evaluated at that trajectory).

    h:           ``(K, N_s)`` h_{k,i} (≤ 0 is safe), dimensionless.
    worst:       ``(K,)`` max_i h_{k,i}.
    worst_epoch: ``(K,)`` int, argmax_i h_{k,i} (index into the drift epochs).
    smooth:      ``(K,)`` the smooth maximum τ log Σ_i exp(h_{k,i}/τ), τ = SMOOTH_TAU: ≥ worst and
                 within τ·ln N_s of it; what SCvx* penalizes and linearizes (:meth:`SafetyModel.linearize_smooth`).
                 Computed on first use (a fifth of an LTV evaluation's time, which the safety repair's
                 line searches do not need).
    violated:    ``(N,)`` bool per maneuver step, worst > tol; False at unconstrained steps.
    c1:          number of violated steps.
    ctg:         ``(N,)`` int, constraint-violation-to-go c_k = #{violated j ≥ k}.
    steps:       ``(K,)`` int, the constrained maneuver indices the rows of h refer to.
    sigma0:      ``(K, 6, 6)`` Σ_{k,0} at this trajectory, m² (:meth:`SafetyModel.initial_covariance`):
                 the linearizations at the same trajectory reuse it.
    """

    h: np.ndarray
    worst: np.ndarray
    worst_epoch: np.ndarray
    violated: np.ndarray
    c1: int
    ctg: np.ndarray
    steps: np.ndarray
    sigma0: np.ndarray

    @cached_property
    def smooth(self) -> np.ndarray:
        spread = np.exp((self.h - self.worst[:, None]) / SMOOTH_TAU).sum(axis=1)
        return self.worst + SMOOTH_TAU * np.log(spread)


# ----- the model -------------------------------------------------------------------------------


@dataclass(frozen=True)
class SafetyModel:
    """Trajectory-independent part of the passive-safety chance constraints of one problem.

    K constrained maneuvers, N_s drift epochs. Arrays (a·ROE in m, positions in m, times in s):

    The drift epochs are dense: M = (N_s − 1)·oversample + 1 times τ_i over [0, τ^s], of which
    every ``oversample``-th is one of the paper's N_s (``noise_epochs`` marks where the paper's
    process noise enters: at its epochs 1..N_s−1). Positions come from the LTV model (``exact``
    None: r = B x⁺) or from the exact secular-J2 drift (``exact``: a
    :class:`tradespace.meanj2.MeanJ2Dynamics`); the covariance always propagates with the LTV
    matrices (Φ at zero separation: the exact model's Jacobian differs from it by O(δ/a), a few
    per cent of the 3σ term at 300 km, and keeping Φ keeps Σ's propagation precomputed).

    steps:     ``(K,)`` int, constrained maneuver indices (0..N−1, or 0..N−2 with relax_final).
    n_steps:   N, the horizon of the problem.
    t:         ``(K,)`` maneuver epochs t_k, s.
    tau:       ``(M,)`` drift times τ_i, s (dense; below, N_s stands for M).
    radius:    ``(K,)`` active sphere radius, m (r_ae if t_k < t_switch else r_koz); P = I/r².
    q:         risk quantile q(Δ); delta: Δ.
    cim:       ``(K, 6, 3)`` Γ_k (a-scaled, m per m/s) at the constrained steps.
    psi_pos:   ``(K, 3, 6)`` position rows of Ψ(t_k)/a (range of the pre-maneuver state).
    phi:       ``(K, N_s, 6, 6)`` Φ(t_k + τ_i, t_k).
    chief_drift: mean chief elements at t_k + τ_i, fields ``(K, N_s)``; kind, j2: the ROE set and J2 flag.
    psi_drift: ``(K, N_s, 3, 6)`` Ψ_pos(t_k + τ_i)/a.
    B:         ``(K, N_s, 3, 6)`` psi_drift @ phi: x⁺_k → drifted RTN position, m per m.
    q_pos:     ``(K, N_s, 3, 3)`` accumulated process noise mapped to position, m² (zero at τ_0).
    q_process: process-noise variance added per drift step, m² (Q = q_process I₆).
    uncertainty: the :class:`tradespace.scenarios.Uncertainty` used.
    position_bias: ``(K, N_s, 3)`` m added to every drifted position, or None: the flown-minus-model
               offsets of the osculating closure (:mod:`tradespace.optimize.closure`), constant in
               the trajectory (so the position Jacobians are unchanged).
    """

    steps: np.ndarray
    n_steps: int
    t: np.ndarray
    tau: np.ndarray
    radius: np.ndarray
    q: float
    delta: float
    cim: np.ndarray
    psi_pos: np.ndarray
    chief_drift: object
    B: np.ndarray
    q_pos: np.ndarray
    q_process: float
    uncertainty: object
    noise_epochs: np.ndarray
    oversample: int = 1
    exact: object | None = None
    exact_frames: tuple | None = None  # the chief's drift positions and axes (exact), precomputed
    kind: str = "qns"
    j2: bool = True
    position_bias: np.ndarray | None = None

    @property
    def fidelity(self) -> str:
        return "linear" if self.exact is None else "mean-j2"

    @cached_property
    def phi(self) -> np.ndarray:
        """``(K, N_s, 6, 6)`` Φ(t_k + τ_i, t_k) (computed on use: the constraints need only B)."""
        return stm(self.chief_drift[:, :1], self.tau[None, :], self.kind, self.j2)

    @cached_property
    def psi_drift(self) -> np.ndarray:
        """``(K, N_s, 3, 6)`` Ψ_pos(t_k + τ_i)/a (computed on use: the Monte Carlo's position map)."""
        a = float(self.chief_drift.a[0, 0])
        return rtn_matrix(self.chief_drift, self.kind, position_only=True) / a

    @cached_property
    def phi_step(self) -> np.ndarray:
        """``(K, M−1, 6, 6)`` Φ(t_k + τ_{i+1}, t_k + τ_i), for the Monte Carlo's sequential drift (computed on use)."""
        if self.tau.shape[0] < 2:
            return np.zeros((self.n_constrained, 0, 6, 6))
        return stm(self.chief_drift[:, :-1], np.diff(self.tau)[None, :], self.kind, self.j2)

    # ----- construction ------------------------------------------------------------------------
    @classmethod
    def build(
        cls,
        problem,
        lin: LinearDynamics | None = None,
        delta: float | None = None,
        exact=None,
        oversample: int = DRIFT_OVERSAMPLE,
    ) -> SafetyModel:
        """Precompute the model for ``problem`` (a :class:`tradespace.scenarios.Problem`); a caller
        normally gets it as :attr:`tradespace.optimize.model.Model.safety`, which picks ``exact``.

        ``lin`` defaults to ``problem.dynamics()`` (one chief, no batch axis). ``delta`` overrides
        the problem's risk level Δ. ``exact``: the drift positions' model, a
        :class:`tradespace.meanj2.MeanJ2Dynamics` of ``lin`` (None: the LTV model's B x⁺).
        ``oversample``: dense drift epochs per interval of the paper's grid (1: the paper's N_s only).
        """
        if int(oversample) != oversample or oversample < 1:
            raise InputError(f"oversample must be an integer >= 1, got {oversample!r}")
        lin = problem.dynamics() if lin is None else lin
        if lin.stm.ndim != 3:
            raise ValueError("SafetyModel needs the dynamics of one chief (no batch axis)")
        sp, unc = problem.safety, problem.uncertainty
        n = lin.n_steps
        steps = np.arange(n - 1 if sp.relax_final else n)
        if sp.drift_times().shape[0] < 1:
            raise ValueError("passive safety needs at least one drift epoch (n_s >= 1)")
        m = int(oversample)
        dense = max(1, (sp.n_s - 1) * m + 1)
        tau = np.linspace(0.0, sp.tau_s, dense) if sp.n_s > 1 else sp.drift_times()
        noise = (np.arange(dense) % m == 0) & (np.arange(dense) > 0)
        t = lin.t[steps]
        kind, j2 = lin.kind, lin.j2

        chief_k = lin.chief[steps, None]  # fields (K, 1)
        chief_ki = propagate_mean(chief_k, tau[None, :], j2)  # fields (K, M)
        # B = Ψ_pos(τ) Φ(τ) / a (a compiled loop over the K × M epochs: the numpy form of
        # rtn_matrix and stm on them was most of this build). For eROE, Φ_e = T(τ) Φ_qns T(t_k)⁻¹
        # and Ψ_e = Ψ_qns T(τ)⁻¹ (T: the qns → eROE matrix), so the dense T(τ) and its inverse
        # cancel and only T(t_k)⁻¹ is formed.
        B = safety_loops.drift_maps(contiguous(chief_k.as_array()[:, 0]), contiguous(tau), bool(j2))
        if kind == "eroe":
            B = B @ np.linalg.inv(qns_to_eroe_matrix(chief_k))
        # Process noise q I₆ enters at the paper's drift epochs 1..N_s−1 (noise): Q_{k,i} =
        # q Σ_{j ≤ i, noise} Φ(τ_i, τ_j) Φ(τ_i, τ_j)ᵀ with Φ(τ_i, τ_j) = Φ_i Φ_j⁻¹,
        # i.e. q Φ_i [Σ_j Φ_j⁻¹ Φ_j⁻ᵀ] Φ_iᵀ (and B_i = Ψ_i Φ_i absorbs the outer Φ_i).
        qp = float(unc.q_process)
        phi_inv = np.linalg.inv(stm(chief_k, tau[None, noise], kind, j2))
        flags = contiguous(noise, dtype=bool)
        q_pos = safety_loops.process_noise(contiguous(B), contiguous(phi_inv), flags, qp)

        radius = np.where(t < sp.t_switch, sp.r_ae, sp.r_koz).astype(float)
        d = unc.delta if delta is None else delta
        return cls(
            steps=steps,
            n_steps=n,
            t=t,
            tau=tau,
            radius=radius,
            q=risk_quantile(d),
            delta=float(d),
            cim=lin.cim[steps],
            psi_pos=lin.psi[steps, :3, :],
            chief_drift=chief_ki,
            B=B,
            q_pos=q_pos,
            q_process=qp,
            uncertainty=unc,
            noise_epochs=noise,
            oversample=m,
            exact=exact,
            exact_frames=None if exact is None else exact.drift_frames(steps, tau),
            kind=kind,
            j2=j2,
        )

    def with_delta(self, delta: float) -> SafetyModel:
        """The same model at another risk level Δ."""
        return replace(self, delta=float(delta), q=risk_quantile(delta))

    def prefix(self, problem, lin: LinearDynamics, exact=None) -> SafetyModel:
        """The model of ``problem``, a shorter horizon of this one's (same chief, Δt, ROE set, safety
        and uncertainty: every flight time of a trade study), by slicing instead of rebuilding: the
        drift after maneuver k depends only on t_k. ``lin``: the problem's own dynamics; ``exact``:
        its exact dynamics (the prefix of this model's; None on the LTV model)."""
        n = lin.n_steps
        K = n - 1 if problem.safety.relax_final else n
        if n > self.n_steps or K > self.n_constrained:
            raise ValueError(f"a horizon of {n} steps is not a prefix of {self.n_steps}")
        cut = slice(0, K)
        frames = None if self.exact_frames is None else tuple(f[cut] for f in self.exact_frames)
        return replace(
            self,
            steps=self.steps[cut],
            n_steps=n,
            t=self.t[cut],
            radius=self.radius[cut],
            cim=lin.cim[self.steps[cut]],
            psi_pos=lin.psi[self.steps[cut], :3, :],
            chief_drift=self.chief_drift[cut],
            B=self.B[cut],
            q_pos=self.q_pos[cut],
            exact=exact,
            exact_frames=frames,
            position_bias=None if self.position_bias is None else self.position_bias[cut],
        )

    @property
    def n_constrained(self) -> int:
        """K."""
        return int(self.steps.shape[0])

    # ----- trajectory-dependent pieces -----------------------------------------------------------
    def at_constrained_steps(self, states, controls) -> tuple[np.ndarray, np.ndarray]:
        """(x_k, u_k) at the constrained steps ``(K, 6)``, ``(K, 3)`` of a trajectory ``(N, 6)``,
        ``(N, 3)``; ValueError if its shape is not the problem's."""
        x = np.asarray(states, dtype=float)
        u = np.asarray(controls, dtype=float)
        if x.shape != (self.n_steps, 6) or u.shape != (self.n_steps, 3):
            raise ValueError(
                f"expected states ({self.n_steps}, 6) and controls ({self.n_steps}, 3), "
                f"got {x.shape} and {u.shape}"
            )
        return x[self.steps], u[self.steps]

    def post_maneuver(self, states, controls) -> np.ndarray:
        """x⁺_k, m (a·ROE), shape ``(K, 6)``: x_k + Γ_k u_k (linear), or the exact impulse (mean-j2).

        ``states``: ``(N, 6)`` a·ROE, m; ``controls``: ``(N, 3)`` RTN Δv, m/s.
        """
        xk, uk = self.at_constrained_steps(states, controls)
        if self.exact is None:
            return xk + np.einsum("kij,kj->ki", self.cim, uk)
        return self.exact.impulse(self.steps, xk, uk)

    def positions(self, states, controls) -> np.ndarray:
        """Drifted RTN positions r_{k,i} ``(K, M, 3)``, m, of the drift after every constrained maneuver."""
        if self.exact is None:
            r = np.einsum("kicj,kj->kic", self.B, self.post_maneuver(states, controls))
        else:
            xk, uk = self.at_constrained_steps(states, controls)
            r = self.exact.drift_positions_after(
                self.steps, xk, uk, self.tau, frames=self.exact_frames
            )
        return r if self.position_bias is None else r + self.position_bias

    def with_bias(self, position_bias: np.ndarray | None) -> SafetyModel:
        """The same model with ``position_bias`` ``(K, N_s, 3)`` m added to its drift positions."""
        shape = (self.n_constrained, self.tau.shape[0], 3)
        if position_bias is not None and np.shape(position_bias) != shape:
            raise ValueError(
                f"position bias must have shape {shape}, got {np.shape(position_bias)}"
            )
        bias = None if position_bias is None else np.asarray(position_bias, dtype=float)
        return replace(self, position_bias=bias)

    def initial_covariance(self, states, controls) -> np.ndarray:
        """Σ_{k,0} = Σ_nav(x_k) + Γ_k Σ_exe(u_k) Γ_kᵀ, m² (a·ROE), shape ``(K, 6, 6)``.

        ``states``: ``(N, 6)`` a·ROE, m; ``controls``: ``(N, 3)`` RTN Δv, m/s. The range is that of
        the pre-maneuver state x_k. Σ_nav = diag(:func:`navigation_std`²) and :func:`execution_covariance`
        composed, in one compiled loop (:func:`tradespace.optimize.safety_loops.initial_covariance`,
        held to their numpy forms by tests/test_safety_loops.py).
        """
        xk, uk = self.at_constrained_steps(states, controls)
        return safety_loops.initial_covariance(
            *(contiguous(a) for a in (self.psi_pos, self.cim, xk, uk)),
            *loop_parameters(self.uncertainty),
        )

    def values(self, states, controls, sigma0: np.ndarray | None = None) -> np.ndarray:
        """h_{k,i} ``(K, N_s)`` at a trajectory (Σ recomputed at it, or ``sigma0`` ``(K, 6, 6)`` m² given:
        :meth:`initial_covariance` at the same trajectory), without forming Σ_r:
        rᵀPΣ_rPr = (Bᵀr)ᵀ Σ_{k,0} (Bᵀr)/r_k⁴ + rᵀ Q^pos r/r_k⁴ (one compiled loop over the epochs,
        :func:`tradespace.optimize.safety_loops.chance_values`; on the LTV drift without a position bias
        :func:`tradespace.optimize.safety_loops.ltv_chance_values`, which forms r = B x⁺ in the same loop)."""
        if sigma0 is None:
            sigma0 = self.initial_covariance(states, controls)
        sigma0, B, q_pos = (contiguous(v) for v in (sigma0, self.B, self.q_pos))
        inv_r2 = contiguous(1.0 / self.radius**2)
        if self.exact is None and self.position_bias is None:
            xplus = contiguous(self.post_maneuver(states, controls))
            return safety_loops.ltv_chance_values(xplus, B, sigma0, q_pos, inv_r2, float(self.q))
        r = contiguous(self.positions(states, controls))
        return safety_loops.chance_values(r, B, sigma0, q_pos, inv_r2, float(self.q))

    def evaluate(self, states, controls, tol: float = VIOLATION_TOL) -> SafetyEvaluation:
        """The surrogate at a trajectory, with Σ recomputed at it.

        ``states``: ``(N, 6)`` a·ROE, m; ``controls``: ``(N, 3)`` RTN Δv, m/s. A step is violated
        where max_i h_{k,i} > ``tol`` (default VIOLATION_TOL, the SCvx* feasibility tolerance).
        """
        sigma0 = self.initial_covariance(states, controls)
        h = self.values(states, controls, sigma0)
        worst_epoch = np.argmax(h, axis=1)
        worst = np.take_along_axis(h, worst_epoch[:, None], axis=1)[:, 0]
        violated = np.zeros(self.n_steps, dtype=bool)
        violated[self.steps] = worst > tol
        ctg = np.cumsum(violated[::-1])[::-1].astype(int)
        return SafetyEvaluation(
            h=h,
            worst=worst,
            worst_epoch=worst_epoch,
            violated=violated,
            c1=int(violated.sum()),
            ctg=ctg,
            steps=self.steps,
            sigma0=sigma0,
        )

    def linearize_smooth(
        self, states, controls, ev: SafetyEvaluation | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`linearize` of the smooth maximum over the drift epochs (``SafetyEvaluation.smooth``):
        value ``(K,)``, and the softmax-weighted gradients ``(K, 6)``, ``(K, 3)`` of the
        ``SMOOTH_EPOCHS`` highest epochs (the others weigh < e^(−Δh/τ)). Still one conic constraint
        per maneuver. Why: the worst of 465 dense epochs switches between neighbours as the
        trajectory moves, and the hard maximum's kinks made SCvx*'s trust region collapse near
        convergence (docs/decisions/0002-dense-drift-grid.md)."""
        ev = self.evaluate(states, controls) if ev is None else ev
        top, w = self._smooth_epochs(ev)
        _, gx, gu, _ = self._gradients(states, controls, top, ev.sigma0)
        return ev.smooth, np.einsum("kp,kpj->kj", w, gx), np.einsum("kp,kpj->kj", w, gu)

    def _smooth_epochs(self, ev: SafetyEvaluation) -> tuple[np.ndarray, np.ndarray]:
        """The ``SMOOTH_EPOCHS`` highest epochs per step ``(K, P)`` (highest first) and their
        softmax weights ``(K, P)``: where the smooth maximum's gradient comes from."""
        p = min(SMOOTH_EPOCHS, ev.h.shape[1])
        top, val = safety_loops.top_epochs(contiguous(ev.h), p)
        w = np.exp((val - ev.worst[:, None]) / SMOOTH_TAU)
        return top, w / w.sum(axis=1, keepdims=True)

    def linearize_clearance(
        self, states, controls, ev: SafetyEvaluation | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The same constraint in metres, linearized: φ = r_k·sqrt(1 + 2q·std) − |r| (the 3σ-inflated
        sphere's radius minus the drift's distance; φ ≤ 0 exactly where h ≤ 0, and φ ≈ h·r_k/2 near
        the boundary), softmax-weighted over the epochs of :meth:`linearize_smooth`: value ``(K,)`` m,
        gradients ``(K, 6)`` (m per m), ``(K, 3)`` (m per m/s).

        Why: where a drift passes close to the target's centre, h's gradient is useless. Its
        −|r|²/r_k² part vanishes at r = 0, and its 3σ part (a cone in r) points outward, so −∇h
        points the drift INTO the centre. φ's −|r| part has a unit gradient, so it points outward
        (docs/optimization.md, docs/decisions/0005-safety-repair-of-art.md).
        Written with s = |r|²: φ = sqrt(r_k² h + s) − sqrt(s), so
        ∇φ = r_k²/(2S)·∇h + (1/(2S) − 1/(2|r|))·∇s, where S = sqrt(r_k² h + s) and ∇s = 2 Jᵀ r."""
        ev = self.evaluate(states, controls) if ev is None else ev
        top, w = self._smooth_epochs(ev)
        h, gx, gu, (r, jx, ju) = self._gradients(states, controls, top, ev.sigma0)
        r2 = (self.radius**2)[:, None]
        s = np.sum(r * r, axis=-1)
        dist = np.sqrt(np.maximum(s, 1e-12))  # m; guarded only where the drift hits the centre
        big = np.sqrt(np.maximum(r2 * h + s, 1e-12))  # r_k·sqrt(1 + 2q std) > 0, m
        a, b = r2 / (2.0 * big), 1.0 / (2.0 * big) - 1.0 / (2.0 * dist)
        px = a[..., None] * gx + (2.0 * b)[..., None] * np.einsum("kpcj,kpc->kpj", jx, r)
        pu = a[..., None] * gu + (2.0 * b)[..., None] * np.einsum("kpcj,kpc->kpj", ju, r)
        value = np.einsum("kp,kp->k", w, big - dist)
        return value, np.einsum("kp,kpj->kj", w, px), np.einsum("kp,kpj->kj", w, pu)

    def linearize(self, states, controls, epochs=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Value and gradients of h at one epoch per constrained step, for the SCP subproblem.

        ``states``: ``(N, 6)`` a·ROE, m; ``controls``: ``(N, 3)`` RTN Δv, m/s; ``epochs``: optional
        ``(K,)`` drift-epoch indices, default the worst epoch i*_k at this trajectory (the same as
        :meth:`evaluate`'s ``worst_epoch``).

        Returns value ``(K,)`` = h_{k,i*} (dimensionless), grad_x ``(K, 6)`` (per m) = ∂h/∂x_k and
        grad_u ``(K, 3)`` (per m/s) = ∂h/∂u_k, Σ's own dependence on x_k and u_k included:
        ∂h/∂r = −2 P r + 2 q P Σ_r P r / sqrt(rᵀPΣ_rPr) (the second term dropped where the square
        root is 0), chained through r = B (x_k + Γ_k u_k) (linear) or the exact impulse and drift.
        """
        if epochs is None:
            epochs = self.evaluate(states, controls).worst_epoch
        value, gx, gu, _ = self._gradients(states, controls, np.asarray(epochs, dtype=int)[:, None])
        return value[:, 0], gx[:, 0], gu[:, 0]

    def _gradients(
        self, states, controls, epochs, sigma0: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple]:
        """:meth:`linearize` at P epochs per constrained step, ``epochs`` ``(K, P)``: values ``(K, P)``,
        grad_x ``(K, P, 6)``, grad_u ``(K, P, 3)`` (one impulse Jacobian and one drift call for all P),
        and the drifted positions with their Jacobians (r ``(K, P, 3)`` m, ∂r/∂x_k ``(K, P, 3, 6)``,
        ∂r/∂u_k ``(K, P, 3, 3)``) for :meth:`linearize_clearance`."""
        sigma0 = self.initial_covariance(states, controls) if sigma0 is None else sigma0
        kk = np.arange(self.n_constrained)[:, None]
        Bk = self.B[kk, epochs]  # (K, P, 3, 6)
        xk, uk = self.at_constrained_steps(states, controls)
        if self.exact is None:
            r = np.einsum("kpcj,kj->kpc", Bk, xk + np.einsum("kij,kj->ki", self.cim, uk))
            jx, ju = Bk, Bk @ self.cim[:, None]  # (K, P, 3, 6), (K, P, 3, 3)
        else:
            # the dynamics rows' Jacobians at this reference (computed once), and the chief's
            # frames at these grid epochs
            J = self.exact.jacobians(states, controls)
            st = self.steps
            xplus, dplus_dx, dplus_du = J.x_plus[st], J.d_plus_dx[st], J.d_plus_du[st]
            frames = tuple(f[kk, epochs] for f in self.exact_frames)
            r, jp = self.exact.drift_positions(
                self.steps, xplus, self.tau[epochs], jacobian=True, frames=frames
            )
            jx, ju = jp @ dplus_dx[:, None], jp @ dplus_du[:, None]
        if self.position_bias is not None:
            r = r + self.position_bias[kk, epochs]
        # ∂h/∂r = −2Pr + 2qPΣ_rPr/std chained through r's Jacobians, plus Σ_{k,0}'s own dependence on
        # the trajectory: ∂h/∂Σ₀ = q/(r_k⁴ std) v vᵀ with v = Bᵀr, through the range of x_k
        # (navigation_variance_rate) and the burn u_k (execution_quadratic_gradient): one compiled
        # loop (tests/test_safety_loops.py holds it to those numpy forms, tests/reference/safety.py).
        fixed = (r, jx, ju, Bk, sigma0, self.q_pos[kk, epochs], 1.0 / self.radius**2)
        h, gx, gu = safety_loops.chance_gradients(
            *(contiguous(a) for a in fixed),
            float(self.q),
            *(contiguous(a) for a in (xk, uk, self.psi_pos, self.cim)),
            *loop_parameters(self.uncertainty),
            _SQRT_EPS,
        )
        return h, gx, gu, (r, jx, ju)
