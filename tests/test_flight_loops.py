"""The flight's compiled loops (tradespace.flight_loops) against scipy's DOP853 flown alone, the
numpy acceleration (tests/reference/flight.py) and the numpy RTN positions (tradespace.roe)."""

import numpy as np
import pytest
from reference.flight import j2_acceleration

from tradespace import roe
from tradespace.flight_loops import fly_bodies, gravity_rhs, rtn_offsets
from tradespace.orbits import OrbitalElements, elements_to_rv


@pytest.mark.parametrize("j2", [True, False])
def test_gravity_rhs_is_the_numpy_acceleration(rng, j2):
    """The flight's compiled right-hand side: velocities copied, accelerations those of
    j2_acceleration to rounding, body by body (a wrong index or J2 factor shows here)."""
    r = rng.normal(size=(7, 3)) * 8.0e6
    v = rng.normal(size=(7, 3)) * 7.0e3
    out = gravity_rhs(np.concatenate([r, v], axis=1).ravel(), j2).reshape(7, 6)
    assert np.array_equal(out[:, :3], v)
    acc = j2_acceleration(r, j2)
    assert np.allclose(out[:, 3:], acc, rtol=1e-14, atol=0.0)
    if j2:  # and J2 is in it: the point mass alone differs by ~1e-3 relative
        assert not np.allclose(out[:, 3:], j2_acceleration(r, False), rtol=1e-6, atol=0.0)


def _orbits(rng, m):
    """``m`` ECI states ``(m, 6)`` on random orbits (a 7000–10000 km, e < 0.3)."""
    ys = []
    for _ in range(m):
        oe = OrbitalElements(
            a=7.0e6 + 3.0e6 * rng.random(),
            e=0.3 * rng.random(),
            i=3.0 * rng.random(),
            raan=6.0 * rng.random(),
            argp=6.0 * rng.random(),
            M=6.0 * rng.random(),
        )
        ys.append(np.concatenate(elements_to_rv(oe)))
    return np.array(ys)


@pytest.mark.parametrize("t_end", [21600.0, -5000.0])
def test_compiled_flight_is_scipys_dop853_of_each_body_alone(rng, t_end):
    """fly_bodies is solve_ivp's DOP853 (same tableau, step control and dense output) run on each
    body alone: the same samples to 1e-4 m over 6 h (measured 1.2e-5 m: the sums' order differs),
    either direction; a body's samples do not depend on the others in the batch, bit for bit."""
    from scipy.integrate import solve_ivp

    from tradespace.flight.integrate import _ATOL_6, _RTOL, _dop853

    y0 = _orbits(rng, 4)
    t = np.linspace(0.0, t_end, 301)
    out, ok = fly_bodies(y0, t, True, _RTOL, _ATOL_6, *_dop853())
    assert ok.all() and out.shape == (301, 4, 6)
    for b in range(4):
        ref = solve_ivp(
            lambda _t, y: gravity_rhs(y, True),
            (0.0, t_end),
            y0[b],
            method="DOP853",
            rtol=_RTOL,
            atol=_ATOL_6,
            t_eval=t,
        )
        np.testing.assert_allclose(out[:, b, :3], ref.y.T[:, :3], rtol=0, atol=1e-4)  # m
        np.testing.assert_allclose(out[:, b, 3:], ref.y.T[:, 3:], rtol=0, atol=1e-7)  # m/s
        alone, _ = fly_bodies(y0[b : b + 1], t, True, _RTOL, _ATOL_6, *_dop853())
        np.testing.assert_array_equal(alone[:, 0], out[:, b])
    np.testing.assert_array_equal(out[0], y0)


def test_rtn_offsets_are_the_numpy_rtn_positions(rng):
    """Each deputy in its own chief's RTN frame, as roe.eci_to_rtn gives it."""
    chiefs, deputies = _orbits(rng, 2), _orbits(rng, 3)
    y = np.stack(
        [np.concatenate([chiefs, deputies]), np.concatenate([chiefs, deputies]) * 1.001]
    )  # (T=2, 5, 6)
    chief_of = np.array([1, 0, 1])
    got = rtn_offsets(y, chief_of, 2)
    for t in range(2):
        for d, c in enumerate(chief_of):
            want = roe.eci_to_rtn(y[t, c, :3], y[t, c, 3:], y[t, 2 + d, :3], y[t, 2 + d, 3:])[:3]
            np.testing.assert_allclose(got[t, d], want, rtol=1e-12, atol=1e-6)


def test_a_flight_from_a_non_finite_state_fails_at_once():
    """A NaN start (or one inside the Earth, whose acceleration blows up) ends as a failed body and
    propagate_bodies' RuntimeError, not an endless loop of ever smaller steps; the other bodies fly."""
    from tradespace.flight.integrate import _ATOL_6, _RTOL, _dop853, propagate_bodies

    good = np.array([7.0e6, 0.0, 0.0, 0.0, 7.5e3, 0.0])
    y0 = np.array([good, [np.nan, 0.0, 0.0, 0.0, 7.5e3, 0.0], [0.0, 0.0, 0.0, 0.0, 7.5e3, 0.0]])
    out, ok = fly_bodies(y0, np.linspace(0.0, 600.0, 5), True, _RTOL, _ATOL_6, *_dop853())
    assert ok.tolist() == [True, False, False] and np.isfinite(out[:, 0]).all()
    with pytest.raises(RuntimeError, match="2 of 3 bodies"):
        propagate_bodies(y0[:, :3], y0[:, 3:], 600.0, 5)
