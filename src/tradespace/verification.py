"""Verification of the linear J2 model against full nonlinear two-body + J2 integration.

Used by ``tests/test_dynamics_nonlinear.py`` and ``benchmarks/verify_nonlinear.py``; the recipe is
``roe-formulas.md`` §8.3. Units are SI throughout: m, s, rad, m/s; a·ROE in m. The nonlinear side
(integration of chief and deputy, one-orbit mean extraction, averaging windows) lives in
:mod:`tradespace.flight`; this module holds the comparison and its cases:

* :func:`run_case`: one complete comparison. It measures the mean state at every epoch of the
  ``discretize`` grid, seeds the STM chain with the mean chief and mean a·ROE at t = 0, and also
  propagates the mean elements of both spacecraft exactly (nonlinearly) with the secular J2 rates.
  That third trajectory splits the STM error in two: linearization (STM vs exact secular) and
  mean J2 theory plus mean extraction (exact secular vs integration).
* :func:`kepler_second_order_dlambda`: the predicted Keplerian second-order δλ error.
* ``CASES``: the cases shared by the test and the benchmark script.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tradespace import roe, scenarios
from tradespace.dynamics import LinearDynamics, discretize
from tradespace.flight import averaging_window, integrate_pair, one_orbit_means
from tradespace.orbits import OrbitalElements, elements_to_rv, propagate_mean

__all__ = [
    "Case",
    "CaseResult",
    "run_case",
    "kepler_second_order_dlambda",
    "CASES",
]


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
            dep = roe.to_elements(
                self.chief, np.asarray(self.aroe, dtype=float) / self.chief.a, self.kind
            )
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
        return float(
            np.max(np.linalg.norm(self.rtn_secular[:, :3] - self.rtn_true[:, :3], axis=-1))
        )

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
    x_stm = lin.propagate(x_true[0])
    x_kep = lin_k.propagate(x_true[0])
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
    return CaseResult(
        case=case,
        lin=lin,
        t=t,
        x_true=x_true,
        x_stm=x_stm,
        x_kep=x_kep,
        x_secular=x_secular,
        rtn_true=rtn_true,
        rtn_psi=rtn_psi,
        rtn_exact=rtn_exact,
        rtn_secular=rtn_secular,
        window=window,
        n_rhs=traj.n_rhs,
        extra={"chief_mean": chief_m},
    )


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

_ELLIPTIC_CHIEFS = {  # perigee altitudes 747 km, 1222 km, 772 km
    "e0.05": OrbitalElements(7.5e6, 0.05, 1.1, 0.3, 2.0, 4.0),
    "e0.2": OrbitalElements(9.5e6, 0.2, 0.629, 0.0, 4.40, 2.51),
    "e0.35": OrbitalElements(1.1e7, 0.35, 2.2, 5.0, 0.7, 1.3),
}
_REPRESENTATIVE_AROE = tuple(scenarios.REPRESENTATIVE.x0)  # m, eROE
_LEO_RTN = tuple(
    scenarios.LEO_INITIAL_RTN.nominal_rtn
)  # m, m/s: 4 km below, 17.5 km behind; vT = 1.5 n·4 km

CASES: dict[str, Case] = {
    # LEO, qns, dt = 171.4 s, 84 steps = 14,398 s ≈ 4 h (2.6 orbits).
    "leo": Case("leo", scenarios.LEO_CHIEF, "qns", scenarios.LEO.dt, 85, rtn=_LEO_RTN),
    "leo-tight": Case(
        "leo-tight",
        scenarios.LEO_CHIEF,
        "qns",
        scenarios.LEO.dt,
        85,
        rtn=tuple(0.01 * np.array(_LEO_RTN)),
    ),
}
for _name, _chief in _ELLIPTIC_CHIEFS.items():
    # eROE, dt = 440.8 s, 98 steps = 43,198 s ≈ 12 h; the representative (300 km) and a 1/50 one (6 km).
    CASES[f"{_name}-rep"] = Case(
        f"{_name}-rep", _chief, "eroe", scenarios.ELLIPTIC.dt, 99, aroe=_REPRESENTATIVE_AROE
    )
    CASES[f"{_name}-tight"] = Case(
        f"{_name}-tight",
        _chief,
        "eroe",
        scenarios.ELLIPTIC.dt,
        99,
        aroe=tuple(np.array(_REPRESENTATIVE_AROE) / 50.0),
    )
