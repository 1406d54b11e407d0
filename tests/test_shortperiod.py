"""J2's short-period map (tradespace.shortperiod) against one-orbit averages of two-body + J2 flight."""

import numpy as np
import pytest

from tradespace import roe
from tradespace.constants import J2, R_EARTH
from tradespace.flight import averaging_window, integrate_pair, one_orbit_means
from tradespace.orbits import OrbitalElements, elements_to_rv, rv_to_elements
from tradespace.shortperiod import (
    from_nonsingular,
    mean_to_osculating,
    nonsingular,
    osculating_to_mean,
    periodic_terms,
    sense,
)

CASES = {
    "leo": OrbitalElements(6928e3, 1e-3, np.radians(97.5), 1.0, 0.5, 2.0),
    "eccentric": OrbitalElements(9500e3, 0.3, np.radians(40.0), 1.0, 1.5, 4.0),
    "near-equatorial": OrbitalElements(8500e3, 0.08, 1e-3, 2.5, 3.8, 0.3),
    "retrograde": OrbitalElements(8500e3, 0.12, np.pi - 1e-3, 0.6, 4.4, 5.7),
}


def _flown_mean(r, v, period):
    """One-orbit mean (two nested passes) of the orbit through (r, v), nonsingular elements."""
    traj = integrate_pair(r, v, r, v, -1.05 * period, 1.05 * period)
    chief, _ = one_orbit_means(traj, [0.0], period, passes=2)
    return chief[0]


def _metres(oe, dz):
    return np.abs(dz) * np.r_[1.0, np.full(5, float(oe.a))]


@pytest.mark.parametrize("name", list(CASES))
def test_the_map_gives_an_osculating_state_whose_one_orbit_mean_is_the_input(name):
    """The map's osculating state, flown, averages back to the mean to J2² (tens of metres at most)
    in a, e and i, where taking the mean as osculating is off by kilometres; the mean longitude
    keeps the map's known first-order residual (≈ 1.5 e γ₂' a, module docstring)."""
    m = CASES[name]
    period = averaging_window(m)
    I = sense(m)
    errors = {}
    for label, osc in (("identity", m), ("map", mean_to_osculating(m))):
        flown = _flown_mean(*elements_to_rv(osc), period)
        dz = nonsingular(flown, I) - nonsingular(m, I)
        dz[5] = (dz[5] + np.pi) % (2 * np.pi) - np.pi
        errors[label] = _metres(m, dz)
    assert errors["identity"].max() > 1e3
    assert errors["map"][:5].max() < 50.0
    gamma = 0.5 * J2 * (R_EARTH / m.a) ** 2 / (1 - m.e**2) ** 2
    assert errors["map"][5] < 2.0 * m.e * gamma * m.a + 20.0


@pytest.mark.parametrize("name", list(CASES))
def test_reverse_map_undoes_the_forward_one_to_second_order(name):
    m = CASES[name]
    I = sense(m)
    dz = nonsingular(osculating_to_mean(mean_to_osculating(m)), I) - nonsingular(m, I)
    dz[5] = (dz[5] + np.pi) % (2 * np.pi) - np.pi
    assert _metres(m, dz).max() < 40.0  # J2² of a ~1e-3 map


@pytest.mark.parametrize("name", list(CASES))
def test_nonsingular_elements_round_trip_in_both_orientations(name):
    m = CASES[name]
    for I in (1.0, -1.0):
        if (I > 0) != (m.i <= np.pi / 2):
            continue  # the other orientation is singular at this inclination
        back = from_nonsingular(nonsingular(m, I), I)
        np.testing.assert_allclose(elements_to_rv(back)[0], elements_to_rv(m)[0], atol=1e-6)
    circular = m.replace(e=0.0)
    np.testing.assert_allclose(
        elements_to_rv(from_nonsingular(nonsingular(circular), sense(circular)))[0],
        elements_to_rv(circular)[0],
        atol=1e-6,
    )


def test_periodic_terms_expand_to_first_order():
    """d(z + δz) = d(z) + D δz + O(δz²): the error shrinks quadratically with the offset."""
    m = CASES["eccentric"]
    I = sense(m)
    d0, D = periodic_terms(m, +1.0, I)
    step = np.array([300.0, 3e-5, -2e-5, 1e-5, 2e-5, 4e-5])
    gaps = []
    for scale in (1.0, 0.1):
        z = nonsingular(m, I) + scale * step
        d, _ = periodic_terms(from_nonsingular(z, I), +1.0, I)
        gaps.append(np.abs(d - d0 - D @ (scale * step)).max())
    assert gaps[1] < 0.03 * gaps[0]


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_an_impulse_changes_the_flown_mean_as_the_map_predicts(axis):
    """One 1 m/s burn on a LEO orbit: the flown orbit's mean changes by the map's difference
    m(osc⁺) − m(osc⁻) to a few centimetres (the mean longitude to ≈ 0.4 m), where the Keplerian
    change (mean as osculating) is off by
    ≈ 0.7 m in a along-track (≈ 7 m of along-track drift per orbit)."""
    m = CASES["leo"]
    period = averaging_window(m)
    I = sense(m)
    osc = mean_to_osculating(m)
    r, v = elements_to_rv(osc)
    # refine the start so its flown mean is the mean to < 1 mm (the map alone is ~10 m off in a)
    for _ in range(2):
        dz = nonsingular(m, I) - nonsingular(_flown_mean(r, v, period), I)
        osc = from_nonsingular(nonsingular(osc, I) + dz, I)
        r, v = elements_to_rv(osc)
    burn = roe._rtn_basis(r, v)[0][axis] * 1.0
    after = rv_to_elements(r, v + burn)
    flown = nonsingular(_flown_mean(r, v + burn, period), I) - nonsingular(m, I)
    mapped = nonsingular(osculating_to_mean(after), I) - nonsingular(osculating_to_mean(osc), I)
    keplerian = nonsingular(after, I) - nonsingular(osc, I)
    err = _metres(m, flown - mapped)
    assert err[:5].max() < 0.1  # m
    assert err[5] < 0.6  # m: the mean longitude's first-order residual (module docstring)
    if axis == 1:
        assert abs(flown[0] - keplerian[0]) > 0.3  # m of a: what the short-period terms are worth
