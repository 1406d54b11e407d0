"""The compiled element maps (tradespace.orbit_loops) against the numpy forms the package keeps for
arrays (tradespace.orbits, tradespace.roe, tradespace.shortperiod), map by map, on random element
sets of both orientations, across the 0/2π seams, with the same ValueError on the invalid cases."""

import numpy as np
import pytest

from tradespace import orbit_loops as ol
from tradespace import roe
from tradespace.orbits import (
    OrbitalElements,
    elements_to_rv,
    mean_to_eccentric,
    rv_to_elements,
    secular_rates,
    wrap_to_2pi,
    wrap_to_pi,
)
from tradespace.shortperiod import from_nonsingular, nonsingular


def _random_elements(rng, n: int, i_max: float = np.pi) -> np.ndarray:
    """``n`` element rows ``(n, 6)``: a 6,800–42,000 km, e < 0.7, i in (0, i_max), angles anywhere."""
    return np.column_stack(
        [
            rng.uniform(6.8e6, 4.2e7, n),
            rng.uniform(0.0, 0.7, n),
            rng.uniform(0.01, i_max - 0.01, n),
            *(rng.uniform(0.0, 2.0 * np.pi, (3, n))),
        ]
    )


def _close(got, want, a_rtol=1e-13, atol=1e-10):
    """Element rows equal to rounding: a relative, e and i absolute, angles modulo 2π."""
    d = np.asarray(got, dtype=float) - np.asarray(want, dtype=float)
    d[..., 3:] = (d[..., 3:] + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(d[..., 0] / np.asarray(want)[..., 0]).max() < a_rtol, np.abs(d).max(axis=0)
    assert np.abs(d[..., 1:]).max() < atol, np.abs(d).max(axis=0)


def test_from_rv_is_rv_to_elements(rng):
    """The compiled burns' ECI → elements map equals orbits.rv_to_elements, its conventions (Ω = 0
    equatorial, ω = 0 circular) and its ValueError included."""
    oe = _random_elements(rng, 300)
    oe[:5, 2] = 0.0  # equatorial
    oe[5:10, 1] = 0.0  # circular
    r, v = elements_to_rv(OrbitalElements.from_array(oe))
    want = rv_to_elements(r, v).as_array()
    got, out = np.empty_like(want), np.empty(6)
    for j in range(len(oe)):
        ol.from_rv(np.ascontiguousarray(r[j]), np.ascontiguousarray(v[j]), out)
        got[j] = out
    _close(got, want)
    assert np.array_equal(got[:5, 3], want[:5, 3]) and np.array_equal(got[5:10, 4], want[5:10, 4])
    hyperbolic = np.array([0.0, 1.2e4, 0.0])
    with pytest.raises(ValueError):
        rv_to_elements(r[0], hyperbolic)
    with pytest.raises(ValueError):
        ol.from_rv(np.ascontiguousarray(r[0]), hyperbolic, out)


def test_to_rv_and_kepler_are_the_numpy_maps(rng):
    """Elements → ECI and Kepler's equation (mean anomalies across 0/2π and several turns away)."""
    oe = _random_elements(rng, 200)
    oe[:4, 5] = [0.0, 1e-12, 2 * np.pi - 1e-12, 7 * np.pi]
    r_want, v_want = elements_to_rv(
        OrbitalElements.from_array(np.column_stack([oe[:, :5], oe[:, 5] % (2 * np.pi)]))
    )
    r, v = np.empty(3), np.empty(3)
    for j in range(len(oe)):
        ol.to_rv(oe[j], r, v)
        np.testing.assert_allclose(r, r_want[j], rtol=0, atol=1e-7)  # m, on up to 7·10⁷ m
        np.testing.assert_allclose(v, v_want[j], rtol=0, atol=1e-10)  # m/s
        E = ol.kepler(oe[j, 5], oe[j, 1])
        assert abs(wrap_to_pi(E - mean_to_eccentric(oe[j, 5] % (2 * np.pi), oe[j, 1]))) < 1e-13


@pytest.mark.parametrize("j2", [True, False])
def test_secular_is_secular_rates(rng, j2):
    oe = _random_elements(rng, 50)
    want = np.stack(secular_rates(OrbitalElements.from_array(oe), j2), axis=-1)
    got = np.array([ol.secular(a, e, i, j2) for a, e, i in oe[:, :3]])
    np.testing.assert_allclose(got, want, rtol=1e-14, atol=0)


@pytest.mark.parametrize("I", [1.0, -1.0])
def test_nonsingular_elements_are_the_numpy_maps(rng, I):
    """Both orientations, each on the orbits it is regular for, and back."""
    oe = _random_elements(rng, 100, i_max=0.5 * np.pi)
    if I < 0:
        oe[:, 2] = np.pi - oe[:, 2]
    want = nonsingular(OrbitalElements.from_array(oe), I)
    z, back = np.empty(6), np.empty(6)
    for j in range(len(oe)):
        ol.nonsingular(oe[j], I, z)
        np.testing.assert_allclose(z[:5], want[j, :5], rtol=1e-14, atol=1e-14 * np.abs(want[j, 0]))
        assert abs(wrap_to_pi(z[5] - want[j, 5])) < 1e-13
        ol.from_nonsingular(z, I, back)
        _close(back[None], from_nonsingular(want[j], I).as_array()[None])
        _close(back[None], oe[j][None], atol=1e-9)


@pytest.mark.parametrize("kind", ["qns", "eroe"])
def test_roe_maps_are_the_numpy_maps(rng, kind):
    """ROE ↔ deputy elements about random chiefs, and the same ValueError out of the domain."""
    chiefs = _random_elements(rng, 60)
    chiefs[:, 1] = np.maximum(chiefs[:, 1], 1e-3)  # eROE needs e > 0
    x = rng.normal(scale=1e-4, size=(60, 6))
    code = ol.QNS if kind == "qns" else ol.EROE
    deputy, x_back = np.empty(6), np.empty(6)
    for j in range(len(chiefs)):
        chief = OrbitalElements.from_array(chiefs[j])
        want = roe.to_elements(chief, x[j], kind).as_array()
        ol.roe_to_elements(chiefs[j], x[j], code, deputy)
        _close(deputy[None], want[None])
        ol.roe_from_elements(chiefs[j], deputy, code, x_back)
        np.testing.assert_allclose(
            x_back,
            roe.from_elements(chief, OrbitalElements.from_array(deputy), kind),
            rtol=0,
            atol=1e-15,
        )
        np.testing.assert_allclose(x_back, x[j], rtol=0, atol=1e-12)
    far = np.zeros(6)
    far[2] = 2.0  # δe_x of 2: e ≥ 1 (qns) / far outside (eROE)
    with pytest.raises(ValueError):
        roe.to_elements(OrbitalElements.from_array(chiefs[0]), far, kind)
    with pytest.raises(ValueError):
        ol.roe_to_elements(chiefs[0], far, code, deputy)


def test_angle_wraps_are_the_numpy_wraps():
    x = np.array(
        [
            -7 * np.pi,
            -np.pi,
            -1e-20,
            0.0,
            1e-20,
            np.pi,
            2 * np.pi,
            2 * np.pi - 1e-15,
            9.5 * np.pi,
            1e9,
        ]
    )
    assert [ol.wrap_pi(v) for v in x] == wrap_to_pi(x).tolist()
    assert [ol.wrap_2pi(v) for v in x] == wrap_to_2pi(x).tolist()
