"""Verification of the linear J2 model against full nonlinear two-body + J2 integration.

Used by ``tests/test_dynamics_nonlinear.py`` and ``benchmarks/verify_nonlinear.py``; the recipe is
``roe-formulas.md`` §8.3. Units are SI throughout: m, s, rad, m/s; a·ROE in m.

The pieces:

* :func:`j2_acceleration`: point mass + J2 acceleration in ECI (vectorized over ``(..., 3)``).
* :func:`integrate_pair`: chief and deputy integrated together as one 12-state system
  (``solve_ivp``, DOP853), backwards and forwards from t = 0, with dense output.
* :func:`one_orbit_means`: centred one-period moving averages of the osculating chief elements
  and of the osculating ROE at any epochs. This is a cheap substitute for an analytic
  osculating→mean map: the J2 short-period terms are periodic in the mean anomaly and average out
  over one orbit; secular drift (linear in t) passes a centred average unchanged. ``run_case``
  uses two nested averages (a triangle window over two periods): a single one leaves a ripple of
  ~1e-3 of the separation when the separation drifts, because the relative short-period amplitude
  then grows linearly in time (see docs/verification.md).
* :func:`run_case`: one complete comparison. It measures the mean state at every epoch of the
  ``discretize`` grid, seeds the STM chain with the mean chief and mean a·ROE at t = 0, and also
  propagates the mean elements of both spacecraft exactly (nonlinearly) with the secular J2 rates.
  That third trajectory splits the STM error in two: linearization (STM vs exact secular) and
  mean J2 theory plus mean extraction (exact secular vs integration).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from tradespace import roe
from tradespace.constants import J2, MU_EARTH, R_EARTH
from tradespace.dynamics import LinearDynamics, discretize
from tradespace.orbits import (OrbitalElements, elements_to_rv, propagate_mean, rv_to_elements, secular_rates,
                               wrap_to_pi)

__all__ = [
    "j2_acceleration",
    "PairTrajectory",
    "integrate_pair",
    "one_orbit_means",
    "Case",
    "CaseResult",
    "averaging_window",
    "run_case",
    "kepler_second_order_dlambda",
    "CASES",
]


# ----- dynamics -------------------------------------------------------------------------------

def j2_acceleration(r, j2: bool = True) -> np.ndarray:
    """ECI acceleration (m/s²), ``(..., 3)``, of point-mass gravity plus (optionally) J2 at r (m).

    a = −μ r/|r|³ + (3/2) J2 μ R_E²/|r|⁵ · [x(5z²/r² − 1), y(5z²/r² − 1), z(5z²/r² − 3)].
    """
    r = np.asarray(r, dtype=float)
    r2 = np.sum(r * r, axis=-1, keepdims=True)
    rn = np.sqrt(r2)
    acc = -MU_EARTH * r / (r2 * rn)
    if j2:
        z2 = r[..., 2:3] ** 2 / r2
        k = 1.5 * J2 * MU_EARTH * R_EARTH**2 / (r2 * r2 * rn)
        fac = np.concatenate([5.0 * z2 - 1.0, 5.0 * z2 - 1.0, 5.0 * z2 - 3.0], axis=-1)
        acc = acc + k * r * fac
    return acc


def _rhs(j2: bool):
    def f(_t, y):
        s = y.reshape(2, 6)
        out = np.empty((2, 6))
        out[:, :3] = s[:, 3:]
        out[:, 3:] = j2_acceleration(s[:, :3], j2)
        return out.ravel()
    return f


@dataclass(frozen=True)
class PairTrajectory:
    """Dense nonlinear trajectory of chief and deputy on [t_min, t_max] (s from the epoch t = 0)."""

    backward: object  # OdeSolution on [t_min, 0]
    forward: object   # OdeSolution on [0, t_max]
    t_min: float
    t_max: float
    n_rhs: int        # right-hand-side evaluations used (cost)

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


def integrate_pair(r_c, v_c, r_d, v_d, t_min: float, t_max: float, j2: bool = True,
                   rtol: float = 1e-12, atol_pos: float = 1e-6, atol_vel: float = 1e-9) -> PairTrajectory:
    """Integrate chief and deputy (ECI states at t = 0, m and m/s) over [t_min ≤ 0, t_max ≥ 0] s.

    One 12-state system, so both spacecraft take the same steps and the integration error of the
    relative state stays far below that of either absolute state. DOP853 with dense output.
    """
    y0 = np.concatenate([r_c, v_c, r_d, v_d]).astype(float)
    atol = np.tile(np.r_[np.full(3, atol_pos), np.full(3, atol_vel)], 2)
    kw = dict(method="DOP853", rtol=rtol, atol=atol, dense_output=True)
    f = _rhs(j2)
    back = solve_ivp(f, (0.0, float(t_min)), y0, **kw)
    fwd = solve_ivp(f, (0.0, float(t_max)), y0, **kw)
    if not (back.success and fwd.success):
        raise RuntimeError(f"integration failed: {back.message} / {fwd.message}")
    return PairTrajectory(back.sol, fwd.sol, float(t_min), float(t_max), int(back.nfev + fwd.nfev))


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


def one_orbit_means(traj: PairTrajectory, t, window: float, kind: str = "qns",
                    samples_per_orbit: int = 400, passes: int = 1) -> tuple[OrbitalElements, np.ndarray]:
    """Mean chief elements and mean ROE (dimensionless) at epochs t ``(K,)`` s, by one-orbit averaging.

    At each epoch the osculating chief elements and the osculating ROE (``roe.from_elements`` of
    osculating chief and deputy) are sampled at ``samples_per_orbit`` points per window over
    [t − passes·window/2, t + passes·window/2] and averaged (``passes`` nested centred moving
    averages of length ``window`` s; ``passes=1`` is the plain one-period average):

    * chief a, i directly; e and ω through the e-vector (e cos ω, e sin ω), which is well behaved
      when e is small and ω swings; Ω unwrapped; the mean argument of latitude ω + M unwrapped, and
      M = mean(ω + M) − ω̄.
    * ROE componentwise, δλ unwrapped within the window (the others are smooth).

    Returns ``(chief_mean, roe_mean)``: elements with fields ``(K,)`` and an array ``(K, 6)``;
    the mean δλ is wrapped to (−π, π].
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    w = _window_weights(samples_per_orbit, passes)
    s = (np.arange(w.size) / samples_per_orbit - 0.5 * passes) * window
    r_c, v_c, r_d, v_d = traj.states(t[:, None] + s[None, :])        # (K, S, 3) each
    oc = rv_to_elements(r_c, v_c)
    od = rv_to_elements(r_d, v_d)
    x = roe.from_elements(oc, od, kind)                                # (K, S, 6)
    x[..., 1] = np.unwrap(x[..., 1], axis=-1)
    x_mean = _average(np.moveaxis(x, -1, 0), w).T                     # (K, 6)
    x_mean[:, 1] = wrap_to_pi(x_mean[:, 1])

    ex = _average(oc.e * np.cos(oc.argp), w)
    ey = _average(oc.e * np.sin(oc.argp), w)
    w_m = np.arctan2(ey, ex)
    u_m = _average(np.unwrap(oc.argp + oc.M, axis=-1), w)
    chief = OrbitalElements(_average(oc.a, w), np.hypot(ex, ey), _average(oc.i, w),
                            _average(np.unwrap(oc.raan, axis=-1), w), w_m, u_m - w_m)
    return chief, x_mean


# ----- one complete comparison ----------------------------------------------------------------

@dataclass(frozen=True)
class Case:
    """One verification case.

    chief: osculating chief elements at t = 0. The deputy at t = 0 is given either as an RTN offset
    ``rtn`` [m, m/s] from the chief (exact, via ``roe.rtn_to_eci``) or as osculating a·ROE ``aroe``
    (m, of ``kind``) about the osculating chief (exact inverse ``roe.to_elements``).
    """

    name: str
    chief: OrbitalElements
    kind: str
    dt: float
    n_steps: int
    rtn: tuple[float, ...] | None = None
    aroe: tuple[float, ...] | None = None
    samples_per_orbit: int = 400
    passes: int = 2
    window: str = "keplerian"
    rtol: float = 1e-12

    def deputy_state(self):
        r_c, v_c = elements_to_rv(self.chief)
        if (self.rtn is None) == (self.aroe is None):
            raise ValueError("give exactly one of rtn and aroe")
        if self.rtn is not None:
            r_d, v_d = roe.rtn_to_eci(r_c, v_c, np.asarray(self.rtn, dtype=float))
        else:
            dep = roe.to_elements(self.chief, np.asarray(self.aroe, dtype=float) / self.chief.a, self.kind)
            r_d, v_d = elements_to_rv(dep)
        return r_c, v_c, r_d, v_d


@dataclass(frozen=True)
class CaseResult:
    """Everything one case measured. Arrays are over the ``n_steps`` epochs t_k = k·dt.

    x_true:    mean a·ROE from the integration (one-orbit averages), m, ``(K, 6)``.
    x_stm:     J2 STM chain from x_true[0], m. x_kep: the Keplerian (j2=False) chain, m.
    x_secular: exact nonlinear secular-J2 propagation of both mean element sets, as a·ROE, m.
    rtn_true:  osculating RTN relative state from the integration [m, m/s], ``(K, 6)``.
    rtn_psi:   lin.psi[k] @ x_stm[k] (first-order map). rtn_exact: roe.to_rtn of the STM mean ROE
               about the mean chief (exact map: no Ψ linearization).
    rtn_secular: roe.to_rtn of x_secular about the mean chief; its residual against rtn_true is
               the osculating–mean offset (plus the small mean-theory error), with no STM error.
    """

    case: Case
    lin: LinearDynamics
    t: np.ndarray
    x_true: np.ndarray
    x_stm: np.ndarray
    x_kep: np.ndarray
    x_secular: np.ndarray
    rtn_true: np.ndarray
    rtn_psi: np.ndarray
    rtn_exact: np.ndarray
    rtn_secular: np.ndarray
    window: float
    n_rhs: int
    extra: dict = field(default_factory=dict)

    @staticmethod
    def _max_abs(d):
        return np.max(np.abs(d), axis=0)

    @property
    def err_stm(self) -> np.ndarray:
        """Max over the span of |x_stm − x_true| per a·ROE component, m ``(6,)``."""
        return self._max_abs(self.x_stm - self.x_true)

    @property
    def err_stm_end(self) -> np.ndarray:
        """|x_stm − x_true| per component at the last epoch, m ``(6,)``."""
        return np.abs(self.x_stm[-1] - self.x_true[-1])

    @property
    def err_kep(self) -> np.ndarray:
        return self._max_abs(self.x_kep - self.x_true)

    @property
    def err_secular(self) -> np.ndarray:
        """Mean J2 theory + mean extraction: max |x_secular − x_true| per component, m."""
        return self._max_abs(self.x_secular - self.x_true)

    @property
    def err_linearization(self) -> np.ndarray:
        """Second-order (linearization) error of the STM: max |x_stm − x_secular|, m."""
        return self._max_abs(self.x_stm - self.x_secular)

    @property
    def err_pos_psi(self) -> float:
        """Max over the span of |r_psi − r_true|, m."""
        return float(np.max(np.linalg.norm(self.rtn_psi[:, :3] - self.rtn_true[:, :3], axis=-1)))

    @property
    def err_pos_exact(self) -> float:
        """Max over the span of |r_exactmap − r_true|, m."""
        return float(np.max(np.linalg.norm(self.rtn_exact[:, :3] - self.rtn_true[:, :3], axis=-1)))

    @property
    def err_pos_offset(self) -> float:
        """Max |r(exact map of x_secular) − r_true|, m: the osculating–mean offset alone."""
        return float(np.max(np.linalg.norm(self.rtn_secular[:, :3] - self.rtn_true[:, :3], axis=-1)))

    @property
    def err_pos_kep(self) -> float:
        """Max |r − r_true| of the Keplerian chain mapped with the same psi, m."""
        r = np.einsum("kij,kj->ki", self.lin.psi, self.x_kep)
        return float(np.max(np.linalg.norm(r[:, :3] - self.rtn_true[:, :3], axis=-1)))

    @property
    def separation(self) -> float:
        """Max |a·δα| over the span (largest mean-ROE component), m."""
        return float(np.max(np.abs(self.x_true)))

    @property
    def drift(self) -> float:
        """Max over components of |Δ(a·δα)| over the span (x_true[-1] − x_true[0]), m."""
        return float(np.max(np.abs(self.x_true[-1] - self.x_true[0])))

    def second_order_scale(self) -> float:
        """a·|δα|·|Δδα| = separation·drift/a, m: the size of the STM linearization error (§8.2)."""
        return self.separation * self.drift / float(self.lin.a)


def _chain(lin: LinearDynamics, x0):
    x = np.empty((lin.n_steps, 6))
    x[0] = x0
    for k in range(lin.n_steps - 1):
        x[k + 1] = lin.stm[k] @ x[k]
    return x


WINDOWS = ("keplerian", "anomalistic", "draconic", "osculating")


def averaging_window(chief_mean: OrbitalElements, which: str = "keplerian") -> float:
    """Averaging window, s, from (first-pass) mean chief elements.

    keplerian: 2π/n̄ (n̄ from the mean a); anomalistic: 2π/Ṁ; draconic: 2π/(Ṁ + ω̇), the period
    of the mean argument of latitude, which carries the dominant near-circular J2 terms (in 2u).
    """
    raan_dot, argp_dot, M_dot = secular_rates(chief_mean)
    values = {"keplerian": 2.0 * np.pi / chief_mean.mean_motion, "anomalistic": 2.0 * np.pi / M_dot,
              "draconic": 2.0 * np.pi / (M_dot + argp_dot)}
    if which not in values:
        raise ValueError(f"unknown window {which!r}; expected one of {', '.join(WINDOWS)}")
    return float(values[which])


def run_case(case: Case) -> CaseResult:
    """Integrate ``case`` once and compare every linear prediction with it (see :class:`CaseResult`).

    The integration spans [−(passes/2 + 0.1)·T, t_end + (passes/2 + 0.1)·T], T the osculating
    Keplerian period at t = 0. The averaging window (``case.window``) comes from a first-pass
    one-period mean of the chief at t = 0 taken with T (``"osculating"`` keeps T itself).
    """
    r_c, v_c, r_d, v_d = case.deputy_state()
    t = case.dt * np.arange(case.n_steps)
    t_end = float(t[-1])
    T0 = float(case.chief.period)
    margin = (0.5 * case.passes + 0.1) * T0
    traj = integrate_pair(r_c, v_c, r_d, v_d, -margin, t_end + margin, j2=True, rtol=case.rtol)
    if case.window == "osculating":
        window = T0
    else:
        c0, _ = one_orbit_means(traj, [0.0], T0, case.kind, case.samples_per_orbit, passes=1)
        window = averaging_window(c0[0], case.window)
    if abs(window / T0 - 1.0) > 0.1 / case.passes:
        raise RuntimeError("mean period far from the osculating one; widen the integration span")
    chief_m, x_m = one_orbit_means(traj, t, window, case.kind, case.samples_per_orbit, case.passes)
    chief0 = chief_m[0]
    lin = discretize(chief0, case.dt, case.n_steps, case.kind, j2=True)
    lin_k = discretize(chief0, case.dt, case.n_steps, case.kind, j2=False)
    a = float(lin.a)
    x_true = a * x_m
    x_true[:, 1] = a * np.unwrap(x_m[:, 1])
    x_stm = _chain(lin, x_true[0])
    x_kep = _chain(lin_k, x_true[0])
    # Exact secular propagation of both mean element sets (no linearization).
    dep0 = roe.to_elements(chief0, x_m[0], case.kind)
    xs = roe.from_elements(propagate_mean(chief0, t), propagate_mean(dep0, t), case.kind)
    x_secular = a * xs
    x_secular[:, 1] = a * np.unwrap(xs[:, 1])
    # RTN: truth (osculating), first-order psi map, exact map of the STM mean ROE.
    rc, vc, rd, vd = traj.states(t)
    rtn_true = roe.eci_to_rtn(rc, vc, rd, vd)
    rtn_psi = np.einsum("kij,kj->ki", lin.psi, x_stm)
    rtn_exact = roe.to_rtn(lin.chief, x_stm / a, case.kind)
    rtn_secular = roe.to_rtn(lin.chief, x_secular / a, case.kind)
    return CaseResult(case=case, lin=lin, t=t, x_true=x_true, x_stm=x_stm, x_kep=x_kep, x_secular=x_secular,
                      rtn_true=rtn_true, rtn_psi=rtn_psi, rtn_exact=rtn_exact, rtn_secular=rtn_secular,
                      window=window, n_rhs=traj.n_rhs,
                      extra={"chief_mean": chief_m})


def kepler_second_order_dlambda(result: CaseResult) -> float:
    """Predicted linearization error of a·δλ at the last epoch, m (exact secular minus STM).

    The mean-motion difference is n[(1 + δa/a)^(−3/2) − 1] = n[−(3/2)δa/a + (15/8)(δa/a)² − …];
    the STM keeps the first term, so a·δλ misses (15/8) n t (a δa)²/a, signed, for qns ROE. For the
    eROE, a·δa_e = η² a·δa and δλ_e carries δM/η, so the same term is divided by η⁵.
    """
    chief0 = result.lin.chief[0]
    a = float(result.lin.a)
    t = float(result.t[-1])
    x0 = float(result.x_true[0, 0])
    val = 15.0 / 8.0 * float(chief0.mean_motion) * t * x0**2 / a
    if result.case.kind == "eroe":
        val /= float(chief0.eta) ** 5
    return val


# ----- the cases shared by the test and the benchmark script ----------------------------------

_LEO_CHIEF = OrbitalElements(6738.14e3, 5.58e-4, np.radians(51.641), np.radians(301.037), np.radians(26.18),
                             np.radians(68.23))
_ELLIPTIC_CHIEFS = {  # perigee altitudes 747 km, 1222 km, 772 km
    "e0.05": OrbitalElements(7.5e6, 0.05, 1.1, 0.3, 2.0, 4.0),
    "e0.2": OrbitalElements(9.5e6, 0.2, 0.629, 0.0, 4.40, 2.51),
    "e0.35": OrbitalElements(1.1e7, 0.35, 2.2, 5.0, 0.7, 1.3),
}
_REPRESENTATIVE_AROE = (-15.1e3, -300.0e3, 53.1e3, -19.6e3, 3.05e3, -0.18e3)  # m, eROE
_LEO_RTN = (-4000.0, -17500.0, 0.0, 0.0, 6.849, 0.0)  # m, m/s: 4 km below, 17.5 km behind; vT = 1.5 n·4 km

CASES: dict[str, Case] = {
    # LEO, qns, dt = 171.4 s, 84 steps = 14,398 s ≈ 4 h (2.6 orbits).
    "leo": Case("leo", _LEO_CHIEF, "qns", 171.4, 85, rtn=_LEO_RTN),
    "leo-tight": Case("leo-tight", _LEO_CHIEF, "qns", 171.4, 85, rtn=tuple(0.01 * np.array(_LEO_RTN))),
}
for _name, _chief in _ELLIPTIC_CHIEFS.items():
    # eROE, dt = 440.8 s, 98 steps = 43,198 s ≈ 12 h; the representative (300 km) and a 1/50 one (6 km).
    CASES[f"{_name}-rep"] = Case(f"{_name}-rep", _chief, "eroe", 440.8, 99, aroe=_REPRESENTATIVE_AROE)
    CASES[f"{_name}-tight"] = Case(f"{_name}-tight", _chief, "eroe", 440.8, 99,
                                   aroe=tuple(np.array(_REPRESENTATIVE_AROE) / 50.0))
