"""The linear J2 STM chain (``discretize``) against full nonlinear two-body + J2 integration.

Recipe: roe-formulas.md §8.3, implemented in ``tradespace.verification`` on top of the nonlinear
flight of ``tradespace.flight`` (shared with ``benchmarks/verify_nonlinear.py``, which prints the
full error table; see docs/verification.md).
Chief and deputy are integrated once per case (DOP853, rtol 1e-12; converged: rtol 1e-13 moves the
mean a·ROE by < 1 µm). Mean chief elements and mean ROE come from TWO nested centred one-period
moving averages (a triangle window over two Keplerian periods, 400 samples per orbit): one
average, as in the recipe, leaves a ripple of ~1e-3 of the separation in these drifting cases
(see :func:`test_single_average_leaves_a_drift_modulated_ripple`). The mean chief at t = 0 seeds
``discretize``, the mean a·ROE at t = 0 is the initial state, and the chain x[k+1] = stm[k] @ x[k]
is compared with the mean a·ROE from the integration at every epoch.

Cases (``tradespace.verification.CASES``): "leo" is the paper's LEO chief (qns, dt = 171.4 s,
84 steps ≈ 4 h) with the deputy 4 km below and 17.5 km behind on a circular-like orbit
(RTN [-4000, -17500, 0, 0, 6.849, 0] m, m/s; it drifts to +78 km), "leo-tight" is the same at
1/100. "eX-rep" are chiefs with e = 0.05, 0.2, 0.35 (eROE, dt = 440.8 s, 98 steps ≈ 12 h) with
the paper's representative a·eROE [-15.1, -300, 53.1, -19.6, 3.05, -0.18] km (up to 641 km of
separation by the end), "eX-tight" the same at 1/50 (6–13 km).

Measured (max over the span, m; components [δa, δλ, δe_x, δe_y, δi_x, δi_y]):

=========== ===================================================== ======= ======== ======
case        J2 STM mean a·ROE error                                Ψ pos   exact    offset
=========== ===================================================== ======= ======== ======
leo         0.0257, 69.2, 0.0171, 0.0179, 0.00999, 0.399           433     84.6     47.8
leo-tight   1.67e-4, 0.00939, 9.69e-5, 1.20e-4, 6.62e-5, 0.00199    0.499   0.493    0.492
e0.05-rep   0.105, 2330, 105, 50.7, 0.022, 11.3                    33900   2620     441
e0.05-tight 3.0e-4, 0.944, 0.0468, 0.0188, 3.36e-4, 1.64e-4        15.7    9.40     8.71
e0.2-rep    0.0514, 1490, 287, 80.5, 0.0435, 2.93                  12900   1630     197
e0.2-tight  4.31e-4, 0.648, 0.135, 0.0359, 6.59e-4, 0.0148         5.79    3.58     3.94
e0.35-rep   0.0747, 1250, 284, 332, 0.0339, 5.5                    18600   1800     147
e0.35-tight 2.87e-4, 0.485, 0.128, 0.123, 6.05e-4, 0.00177         9.92    3.49     2.88
=========== ===================================================== ======= ======== ======

"Ψ pos": |lin.psi[k] @ x_stm[k] − r_true| (osculating RTN from the integration); "exact": the
exact nonlinear ROE→RTN map of x_stm instead of Ψ; "offset": the exact map of the exact-secular
mean state, i.e. the osculating−mean offset alone (4–7e-4 of the separation).

Reading: the STM error is almost entirely its second-order linearization error (it matches exact
nonlinear secular propagation of both mean element sets to ≤ 8.5e-6 of the separation), and the
δλ part of it is the Keplerian term (15/8)·n·t·(a·δa)²/a (/η⁵ for eROE) to < 1 %. Bounds below are
2.5x the measured numbers (+1 mm), or physics scalings with about 2x margin.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np
import pytest
from reference.flight import j2_acceleration

from tradespace import roe
from tradespace.constants import J2, MU_EARTH, R_EARTH
from tradespace.flight import integrate_pair, one_orbit_means
from tradespace.orbits import propagate_mean
from tradespace.verification import CASES, kepler_second_order_dlambda, run_case


class Measured(NamedTuple):
    stm: tuple  # max over the span of |x_stm − x_true| per a·ROE component, m
    pos_psi: float  # max |psi·x_stm − r_true|, m
    pos_exact: float  # max |to_rtn(x_stm) − r_true|, m
    offset: float  # max |to_rtn(x_secular) − r_true|, m (osculating−mean offset)
    sep: float  # max |a·δα| over the span, m


MEASURED = {
    "leo": Measured(
        stm=(0.0257, 69.2, 0.0171, 0.0179, 0.00999, 0.399),
        pos_psi=433,
        pos_exact=84.6,
        offset=47.8,
        sep=7.84e04,
    ),
    "leo-tight": Measured(
        stm=(0.000167, 0.00939, 9.69e-05, 0.00012, 6.62e-05, 0.00199),
        pos_psi=0.499,
        pos_exact=0.493,
        offset=0.492,
        sep=804,
    ),
    "e0.05-rep": Measured(
        stm=(0.105, 2.33e03, 105, 50.7, 0.022, 11.3),
        pos_psi=3.39e04,
        pos_exact=2.62e03,
        offset=441,
        sep=6.41e05,
    ),
    "e0.05-tight": Measured(
        stm=(0.0003, 0.944, 0.0468, 0.0188, 0.000336, 0.000164),
        pos_psi=15.7,
        pos_exact=9.4,
        offset=8.71,
        sep=1.28e04,
    ),
    "e0.2-rep": Measured(
        stm=(0.0514, 1.49e03, 287, 80.5, 0.0435, 2.93),
        pos_psi=1.29e04,
        pos_exact=1.63e03,
        offset=197,
        sep=4.15e05,
    ),
    "e0.2-tight": Measured(
        stm=(0.000431, 0.648, 0.135, 0.0359, 0.000659, 0.0148),
        pos_psi=5.79,
        pos_exact=3.58,
        offset=3.94,
        sep=8.27e03,
    ),
    "e0.35-rep": Measured(
        stm=(0.0747, 1.25e03, 284, 332, 0.0339, 5.5),
        pos_psi=1.86e04,
        pos_exact=1.8e03,
        offset=147,
        sep=3.45e05,
    ),
    "e0.35-tight": Measured(
        stm=(0.000287, 0.485, 0.128, 0.123, 0.000605, 0.00177),
        pos_psi=9.92,
        pos_exact=3.49,
        offset=2.88,
        sep=6.88e03,
    ),
}
MARGIN = 2.5
FLOOR_M = 1e-3


@pytest.fixture(scope="module")
def result():
    """run_case(CASES[name]) computed once per module and shared by every assertion."""
    cache = {}

    def get(name):
        if name not in cache:
            cache[name] = run_case(CASES[name])
        return cache[name]

    return get


# ----- the helpers themselves ----------------------------------------------------------------


def test_j2_acceleration_is_the_gradient_of_the_j2_potential():
    """a_J2 = ∇[−(μ/r) J2 (R_E/r)² P2(z/r)] by central differences (h = 1 m), to 1e-7 relative."""

    def u_j2(r):
        rn = np.linalg.norm(r, axis=-1)
        return -MU_EARTH / rn * J2 * (R_EARTH / rn) ** 2 * 0.5 * (3.0 * (r[..., 2] / rn) ** 2 - 1.0)

    r = np.array([[6.9e6, 1.2e6, 0.4e6], [-3.0e6, 5.0e6, -5.5e6], [1.0e6, -2.0e6, 1.05e7]])
    h = 1.0
    grad = np.stack([(u_j2(r + h * e) - u_j2(r - h * e)) / (2 * h) for e in np.eye(3)], axis=-1)
    a_j2 = j2_acceleration(r) - j2_acceleration(r, j2=False)
    np.testing.assert_allclose(a_j2, grad, rtol=1e-7, atol=0)
    np.testing.assert_allclose(
        j2_acceleration(r, j2=False),
        -MU_EARTH * r / np.linalg.norm(r, axis=-1, keepdims=True) ** 3,
        rtol=1e-15,
    )


def test_means_of_keplerian_motion_are_the_osculating_constants():
    """Without J2 the averages must return the (constant) elements and the exactly drifting ROE."""
    case = CASES["leo-tight"]
    r_c, v_c, r_d, v_d = case.deputy_state()
    T = float(case.chief.period)
    traj = integrate_pair(r_c, v_c, r_d, v_d, -1.1 * T, 3.2 * T, j2=False)
    t = np.array([0.0, 0.7 * T, 2.1 * T])
    chief_m, x_m = one_orbit_means(traj, t, T, "qns", 200, passes=2)
    c0 = case.chief
    d0 = roe.to_elements(c0, roe.from_rtn(c0, case.rtn, "qns"), "qns")
    expect = roe.from_elements(
        propagate_mean(c0, t, j2=False), propagate_mean(d0, t, j2=False), "qns"
    )
    np.testing.assert_allclose(c0.a * x_m, c0.a * expect, rtol=0, atol=1e-5)
    np.testing.assert_allclose(chief_m.a, c0.a, rtol=1e-11)
    np.testing.assert_allclose(chief_m.e, c0.e, rtol=1e-7)
    for name in ("i", "raan", "argp"):
        np.testing.assert_allclose(getattr(chief_m, name), getattr(c0, name), rtol=0, atol=1e-9)
    M_expect = np.mod(c0.M + c0.mean_motion * t, 2 * np.pi)
    np.testing.assert_allclose(np.angle(np.exp(1j * (chief_m.M - M_expect))), 0.0, atol=1e-9)


def test_single_average_leaves_a_drift_modulated_ripple(result):
    """One one-period average (recipe §8.3 literally) vs two nested ones, "leo-tight".

    The short-period J2 terms of the relative state have amplitudes proportional to the separation,
    which drifts secularly (δλ: −175 m → +804 m). A centred boxcar does not cancel t·cos(2u) terms:
    it leaves ≈ (dA/dt)·T/(4π). Measured peak-to-peak of the mean a·δa over the span (it is constant
    in truth): 0.107 m with one pass, 1.7e-4 m with two; δλ STM error 1.32 m vs 0.0094 m.
    """
    two = result("leo-tight")
    one = run_case(dataclasses.replace(CASES["leo-tight"], passes=1))
    assert np.ptp(one.x_true[:, 0]) > 0.05
    assert np.ptp(two.x_true[:, 0]) < 1e-3
    assert one.err_stm[1] > 50 * two.err_stm[1]


# ----- the STM against the nonlinear truth ---------------------------------------------------


@pytest.mark.parametrize("name", list(CASES))
def test_mean_roe_from_stm_chain_matches_nonlinear_j2(result, name):
    """|x_stm − x_true| per a·ROE component, max over the span, ≤ 2.5x measured + 1 mm (table above)."""
    r = result(name)
    m = MEASURED[name]
    assert r.separation == pytest.approx(m.sep, rel=0.01)
    bound = MARGIN * np.asarray(m.stm) + FLOOR_M
    assert np.all(r.err_stm <= bound), (r.err_stm, bound)
    assert np.all(r.err_stm_end <= r.err_stm + 1e-12)


@pytest.mark.parametrize("name", list(CASES))
def test_mean_j2_theory_and_extraction_error_is_tiny(result, name):
    """Exact secular propagation of both mean element sets vs the integration: ≤ 2e-5 of the separation.

    This is what is left of the STM error once linearization is removed: first-order secular J2
    theory (no J2², no long-period terms) plus the averaging error. Measured: 1.1e-6 (e0.05-tight)
    to 8.5e-6 (e0.2-rep) of max |a·δα|, i.e. 0.11 m in δλ for "leo", 2.2 mm for "leo-tight",
    3.5 m in δe_y for "e0.2-rep", 7 cm for "e0.2-tight".
    """
    r = result(name)
    assert r.err_secular.max() <= 2e-5 * r.separation + FLOOR_M, (r.err_secular, r.separation)


@pytest.mark.parametrize("name", list(CASES))
def test_stm_error_is_second_order(result, name):
    """The rest is linearization: second order in the separation, its δλ part given in closed form.

    * a·δλ: (x_secular − x_stm) at t_end = (15/8) n t (a δa)²/a (/η⁵ for eROE) within 3 %; measured
      within 0.8 % (69.1 m vs 69.0 m for "leo", 1490 vs 1480 m for "e0.2-rep", 0.594 vs 0.592 m for
      "e0.2-tight").
    * every component: ≤ 0.15·a·|δα|·|Δδα| (§8.2's estimate; measured 0.029–0.062 of it).
    """
    r = result(name)
    pred = kepler_second_order_dlambda(r)
    got = r.x_secular[-1, 1] - r.x_stm[-1, 1]
    assert got == pytest.approx(pred, rel=0.03), (got, pred)
    assert r.err_linearization.max() <= 0.15 * r.second_order_scale(), (
        r.err_linearization,
        r.second_order_scale(),
    )


@pytest.mark.parametrize("e", ["e0.05", "e0.2", "e0.35"])
def test_linearization_error_quarters_when_separation_halves(result, e):
    """1/50 of the separation gives 1/2500 of the δλ linearization error (measured 2501–2508)."""
    rep, tight = result(f"{e}-rep"), result(f"{e}-tight")
    ratio = (rep.x_secular[-1, 1] - rep.x_stm[-1, 1]) / (
        tight.x_secular[-1, 1] - tight.x_stm[-1, 1]
    )
    assert ratio == pytest.approx(2500.0, rel=0.02)


@pytest.mark.parametrize("name", list(CASES))
def test_rtn_positions_against_osculating_truth(result, name):
    """Position errors in RTN (m), ≤ 2.5x measured; the osculating−mean offset ≤ 1.5e-3 of the separation.

    Ψ is first order, so at tens to hundreds of km it adds the curvature error ~ sep²/(2a) (433 m
    at 78 km for "leo", 12.9 km at 415 km for "e0.2-rep"); the exact ROE→RTN map of the same STM
    state leaves the STM error plus the offset. The offset alone (exact map of the exact-secular
    mean state) measures 4.2e-4 to 6.9e-4 of the separation: 47.8 m for "leo", 0.49 m for
    "leo-tight", 3.9 m for "e0.2-tight".
    """
    r = result(name)
    m = MEASURED[name]
    assert r.err_pos_psi <= MARGIN * m.pos_psi + FLOOR_M
    assert r.err_pos_exact <= MARGIN * m.pos_exact + FLOOR_M
    assert r.err_pos_offset <= 1.5e-3 * r.separation


# ----- Keplerian chain for comparison --------------------------------------------------------


def test_keplerian_chain_misses_by_much_more_on_leo(result):
    """j2=False from the same mean initial state, same truth.

    "leo": Keplerian max errors (m) [0.0257, 119, 1.03, 0.089, 0.00999, 158] vs J2
    [0.0257, 69.2, 0.0171, 0.0179, 0.00999, 0.399]: 400x in δi_y (the differential nodal drift),
    60x in δe_x, 1.7x in δλ, where both share the 69 m second-order term (δa and δi_x have no J2
    drift in either). "leo-tight": every component, max 1.62 m vs 0.0094 m (170x).
    """
    leo = result("leo")
    assert leo.err_kep[5] > 100 * leo.err_stm[5]
    assert leo.err_kep[2] > 20 * leo.err_stm[2]
    assert leo.err_kep[1] > 1.5 * leo.err_stm[1]
    assert leo.err_kep.max() > 100.0
    tight = result("leo-tight")
    assert tight.err_kep.max() > 100 * tight.err_stm.max()
    assert tight.err_pos_kep > 1.5 * tight.err_pos_psi
