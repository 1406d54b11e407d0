import numpy as np
import pytest

from tradespace import orbits
from tradespace.constants import J2, MU_EARTH, R_EARTH
from tradespace.orbits import OrbitalElements


def test_validation_names_the_field():
    good = dict(a=7e6, e=0.01, i=1.0, raan=0.0, argp=0.0, M=0.0)
    for field, bad in [
        ("a", -1.0),
        ("a", 0.0),
        ("e", 1.0),
        ("e", -0.1),
        ("i", -0.1),
        ("i", 3.2),
        ("M", np.nan),
        ("raan", np.inf),
        ("a", "seven"),
    ]:
        with pytest.raises(ValueError, match=f"'{field}'"):
            OrbitalElements(**{**good, field: bad})


def test_one_set_of_plain_numbers_is_the_array_path(rng):
    """A single element set of Python or numpy scalars (a catalog's case, checked without numpy
    arrays) gives the same fields, bit for bit, as the same values passed as 0-d arrays, and the
    same errors (a bool is not taken for a number: it goes the array way, as before)."""
    for _ in range(200):
        vals = [
            7e6 * rng.uniform(0.9, 2.0),
            rng.uniform(0.0, 0.9),
            rng.uniform(0.0, np.pi),
            *(rng.normal() * 10.0 ** rng.integers(-18, 3) for _ in range(3)),
        ]
        plain = OrbitalElements(*(float(v) for v in vals))
        arrays = OrbitalElements(*(np.array(v) for v in vals))
        assert plain.as_array().tolist() == arrays.as_array().tolist()
        assert all(type(getattr(plain, f)) is float for f in ("a", "e", "i", "raan", "argp", "M"))
    assert (
        OrbitalElements(7e6, 0, 1, -0.0, 2 * np.pi, -1e-300).as_array().tolist()
        == OrbitalElements(*np.array([7e6, 0, 1, -0.0, 2 * np.pi, -1e-300])[:, None])
        .as_array()[0]
        .tolist()
    )
    good = (7e6, 0.01, 1.0, 0.0, 0.0, 0.0)
    for k, bad in [(0, -1), (1, 1), (1, True), (2, np.float64(3.2)), (5, float("nan"))]:
        args = list(good)
        args[k] = bad
        with pytest.raises(ValueError) as plain_error:
            OrbitalElements(*args)
        with pytest.raises(ValueError) as array_error:
            OrbitalElements(*(np.array(v) for v in args))
        assert str(plain_error.value) == str(array_error.value)


def test_angles_wrapped_and_arrays_broadcast():
    oe = OrbitalElements(7e6, [0.0, 0.1], 1.0, -0.5, 7.0, 2 * np.pi)
    assert oe.shape == (2,)
    assert np.all((oe.raan >= 0) & (oe.raan < 2 * np.pi))
    np.testing.assert_allclose(oe.argp, 7.0 - 2 * np.pi)
    np.testing.assert_allclose(oe.M, 0.0)
    np.testing.assert_array_equal(oe[1].as_array(), oe.as_array()[1])


@pytest.mark.parametrize("e", [0.0, 1e-4, 0.1, 0.5, 0.9])
def test_anomaly_round_trips(e):
    M = np.linspace(0, 2 * np.pi, 97, endpoint=False)
    E = orbits.mean_to_eccentric(M, e)
    np.testing.assert_allclose(E - e * np.sin(E), M, atol=1e-13)
    f = orbits.eccentric_to_true(E, e)
    np.testing.assert_allclose(orbits.true_to_eccentric(f, e), np.mod(E, 2 * np.pi), atol=1e-12)
    d = orbits.wrap_to_pi(orbits.true_to_mean(orbits.mean_to_true(M, e), e) - M)
    np.testing.assert_allclose(d, 0.0, atol=1e-12)
    # true anomaly from its geometric definition
    r = 1 - e * np.cos(E)
    np.testing.assert_allclose(np.cos(f), (np.cos(E) - e) / r, atol=1e-12)


def test_rv_round_trip_and_energy(rng):
    n = 200
    oe = OrbitalElements(
        rng.uniform(6.6e6, 4e7, n),
        rng.uniform(1e-4, 0.8, n),
        rng.uniform(0.01, np.pi - 0.01, n),
        rng.uniform(0, 2 * np.pi, n),
        rng.uniform(0, 2 * np.pi, n),
        rng.uniform(0, 2 * np.pi, n),
    )
    r, v = orbits.elements_to_rv(oe)
    # vis-viva and angular momentum
    np.testing.assert_allclose(
        np.sum(v * v, -1) / 2 - MU_EARTH / np.linalg.norm(r, axis=-1),
        -MU_EARTH / (2 * oe.a),
        rtol=1e-12,
    )
    h = np.linalg.norm(np.cross(r, v), axis=-1)
    np.testing.assert_allclose(h, np.sqrt(MU_EARTH * oe.a * (1 - oe.e**2)), rtol=1e-12)
    back = orbits.rv_to_elements(r, v)
    np.testing.assert_allclose(back.a, oe.a, rtol=1e-11)
    np.testing.assert_allclose(back.e, oe.e, atol=1e-12)
    np.testing.assert_allclose(back.i, oe.i, atol=1e-12)
    for name in ("raan", "argp", "M"):
        np.testing.assert_allclose(
            orbits.wrap_to_pi(getattr(back, name) - getattr(oe, name)), 0, atol=1e-8
        )


def test_secular_rates_sun_synchronous():
    # A 700 km sun-synchronous orbit precesses at 360 deg / year.
    a = R_EARTH + 700e3
    n = np.sqrt(MU_EARTH / a**3)
    ci = -2 * np.pi / (365.2422 * 86400) / (1.5 * n * J2 * (R_EARTH / a) ** 2)
    oe = OrbitalElements(a, 0.0, np.arccos(ci), 0, 0, 0)
    raan_dot, argp_dot, M_dot = orbits.secular_rates(oe)
    np.testing.assert_allclose(raan_dot, 2 * np.pi / (365.2422 * 86400), rtol=1e-12)
    assert np.degrees(oe.i) == pytest.approx(98.19, abs=0.02)
    # critical inclination freezes the argument of perigee
    crit = OrbitalElements(a, 0.1, np.arccos(np.sqrt(1 / 5)), 0, 0, 0)
    assert abs(orbits.secular_rates(crit)[1]) < 1e-20


def test_propagate_mean_is_linear_in_time(leo_chief):
    one = orbits.propagate_mean(leo_chief, 1000.0)
    two = orbits.propagate_mean(one, 1000.0)
    direct = orbits.propagate_mean(leo_chief, 2000.0)
    np.testing.assert_allclose(orbits.wrap_to_pi(two.as_array() - direct.as_array()), 0, atol=1e-12)
    kep = orbits.propagate_mean(leo_chief, 1000.0, j2=False)
    assert kep.raan == leo_chief.raan and kep.argp == leo_chief.argp
