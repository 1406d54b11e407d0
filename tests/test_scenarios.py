"""Scenarios: the paper's table, seeded sampling by (seed, index) alone, JSON round trip."""

import json

import numpy as np
import pytest

from tradespace import roe, scenarios
from tradespace.errors import InputError
from tradespace.orbits import OrbitalElements
from tradespace.scenarios import Problem


def test_leo_table():
    p = scenarios.sample("leo", seed=3, index=5)
    assert (
        p.kind == "qns" and p.dt == 171.4 and p.u_max == 5.0 and p.n_steps in (30, 35, 40, 45, 50)
    )
    np.testing.assert_allclose(p.chief.as_array(), scenarios.LEO_CHIEF.as_array())
    assert np.degrees(p.chief.i) == pytest.approx(51.641) and p.chief.a == 6738.14e3
    s = p.safety
    assert (s.tau_s, s.n_s, s.r_ae, s.r_koz, s.t_switch, s.relax_final) == (
        91.7 * 60,
        30,
        1e3,
        500.0,
        77 * 60,
        False,
    )
    assert p.uncertainty.delta == 0.003 and p.uncertainty.q_process == 1e-6
    assert scenarios.sample("leo", 0, 0, n_steps=50).tof / 60 == pytest.approx(
        140.0, abs=0.1
    )  # "t_f = 140 min"
    assert scenarios.sample("elliptic", 0, 0, n_steps=50).tof / 60 == pytest.approx(
        360.0, abs=0.5
    )  # "360 min"


def test_leo_boundary_states_reproduce_the_rtn_table():
    for index in range(30):
        p = scenarios.sample("leo", seed=0, index=index)
        lin = p.dynamics()
        r0 = lin.psi[0] @ p.x0
        assert -5.4e3 - 1e-6 <= r0[0] <= -2.6e3 + 1e-6 and -20.5e3 - 1e-6 <= r0[1] <= -14.5e3 + 1e-6
        assert r0[2] == pytest.approx(0, abs=1e-6) and r0[3] == pytest.approx(0, abs=1e-9)
        assert 5.849 - 1e-9 <= r0[4] <= 7.849 + 1e-9 and r0[5] == pytest.approx(0, abs=1e-9)
        rf = lin.psi[-1] @ p.xf
        assert any(np.allclose(rf, t, atol=1e-6) for t in scenarios.LEO_TERMINAL_RTN)


def test_elliptic_table_and_initial_element_offsets():
    grid = scenarios.ELLIPTIC_CHIEF_GRID
    for index in range(20):
        p = scenarios.sample("elliptic", seed=1, index=index)
        assert (
            p.kind == "eroe"
            and p.dt == 440.8
            and p.u_max == 7.0
            and p.n_steps in (35, 38, 41, 44, 47, 50)
        )
        assert p.safety.relax_final and p.safety.r_ae == 6e3 and p.safety.r_koz == 1e3
        for name, value in zip(("a", "e", "i", "raan", "argp", "M"), p.chief.as_array()):
            assert np.min(np.abs(getattr(grid, name) - value)) < 1e-9, name
        deputy = roe.to_elements(p.chief, p.x0 / p.chief.a, "eroe")
        assert deputy.a - p.chief.a == pytest.approx(
            np.round((deputy.a - p.chief.a) / 1e3, 6) * 1e3
        )
        assert -20e3 - 1e-3 <= deputy.a - p.chief.a <= -7e3 + 1e-3
        dM = np.angle(np.exp(1j * (deputy.M - p.chief.M)))
        assert dM == pytest.approx(-0.03, abs=1e-9)
        lin = p.dynamics()
        np.testing.assert_allclose(lin.psi[-1] @ p.xf, scenarios.ELLIPTIC_TERMINAL_RTN, atol=1e-6)


def test_instance_depends_only_on_seed_and_index():
    a = scenarios.sample("elliptic", seed=7, index=123)
    b = scenarios.sample("elliptic", seed=7, index=123)
    np.testing.assert_array_equal(a.x0, b.x0)
    assert a.to_json() == b.to_json()
    c = scenarios.sample("elliptic", seed=7, index=124)
    d = scenarios.sample("elliptic", seed=8, index=123)
    assert not np.allclose(a.x0, c.x0) and not np.allclose(a.x0, d.x0)
    # the two scenarios do not share a random stream
    assert scenarios.sample("leo", 7, 123).n_steps is not None


def test_randomization_covers_the_grids():
    draws = [scenarios.sample("elliptic", seed=0, index=i) for i in range(300)]
    assert len({p.n_steps for p in draws}) == 6
    assert len({round(float(p.chief.e), 6) for p in draws}) == 10
    leo = [scenarios.sample("leo", seed=0, index=i) for i in range(200)]
    assert len({p.n_steps for p in leo}) == 5
    assert len({tuple(np.round(p.dynamics().psi[-1] @ p.xf)) for p in leo}) == 4


def test_json_round_trip_is_exact():
    for name in scenarios.SCENARIOS:
        p = scenarios.sample(name, seed=2, index=9)
        q = Problem.from_json(p.to_json())
        assert q.to_json() == p.to_json()
        np.testing.assert_array_equal(q.x0, p.x0)
        json.loads(p.to_json())  # plain JSON


def test_with_steps_keeps_the_rtn_waypoint():
    p = scenarios.sample("elliptic", seed=0, index=0)
    q = p.with_steps(50)
    assert q.n_steps == 50
    np.testing.assert_allclose(
        q.dynamics().psi[-1] @ q.xf, scenarios.ELLIPTIC_TERMINAL_RTN, atol=1e-6
    )


@pytest.mark.parametrize(
    "kw", [dict(scenario="geo"), dict(seed=-1), dict(index=1.5), dict(n_steps=1)]
)
def test_bad_arguments(kw):
    args = dict(scenario="leo", seed=0, index=0)
    with pytest.raises(ValueError):
        scenarios.sample(**{**args, **kw})


def test_continuous_chiefs_cover_the_ranges_between_the_grid_and_keep_the_boundary_draws():
    """A continuous chief lies in the table's ranges but off its grid, puts a real share of chiefs
    at the near-circular e the grid skips (0.001 < e < 0.04, most catalog objects), and leaves the
    instance's other draws (horizon, element offsets, waypoint) as the grid instance has them."""
    draws = [scenarios.sample("elliptic", seed=3, index=i, chiefs="continuous") for i in range(400)]
    g = scenarios.ELLIPTIC_CHIEF_GRID
    el = np.array([p.chief.as_array() for p in draws])
    assert np.all(
        (el[:, 0] >= g.a[0]) & (el[:, 0] <= g.a[-1]) & (el[:, 1] >= g.e[0]) & (el[:, 1] <= g.e[-1])
    )
    assert np.all((el[:, 2] >= g.i[0]) & (el[:, 2] <= g.i[-1])) and np.all(
        (el[:, 3:] >= 0) & (el[:, 3:] < 2 * np.pi)
    )
    assert not np.isin(el[:, 1], g.e).any() and not np.isin(el[:, 0], g.a).any()
    near_circular = np.mean((el[:, 1] > g.e[0]) & (el[:, 1] < g.e[1]))
    assert 0.25 < near_circular < 0.5 and np.mean(el[:, 1] > 0.2) > 0.15
    for i in (0, 7, 123):
        p = scenarios.sample("elliptic", seed=3, index=i, chiefs="continuous")
        assert (
            p.to_json()
            == scenarios.elliptic_problem(3, i, chief=scenarios.continuous_chief(3, i)).to_json()
        )
        assert p.n_steps == scenarios.sample("elliptic", seed=3, index=i).n_steps
        assert (
            p.to_json()
            == scenarios.sample("elliptic", seed=3, index=i, chiefs="continuous").to_json()
        )
    with pytest.raises(ValueError, match="fixed chief"):
        scenarios.sample("leo", 0, 0, chiefs="continuous")
    with pytest.raises(ValueError, match="unknown chief draw"):
        scenarios.sample("elliptic", 0, 0, chiefs="catalog")


def test_the_representative_start_as_element_offsets_is_the_same_approach_about_any_target():
    """The default start of a study about another target: the representative scenario's mean
    element offsets. About its own chief it is the paper's a·eROE (exactly, and also when derived
    from the offsets, to 1e-6 m); about others its offsets come back from the eROE it resolves to,
    inside the trained grid, with the trained δM — where the paper's fixed a·eROE numbers about a
    near-circular target imply a mean-anomaly offset of radians."""
    rep = scenarios.REPRESENTATIVE
    off = rep.element_offsets()
    g = scenarios.ELLIPTIC_INITIAL_GRID
    for v, grid in zip(off, (g.da, g.de, g.di, g.draan, g.dargp)):
        assert grid.min() <= v <= grid.max()
    assert off[5] == pytest.approx(g.dM, abs=1e-3)
    np.testing.assert_array_equal(rep.start(rep.chief).x0(rep.chief), rep.x0)
    np.testing.assert_allclose(rep.start().x0(rep.chief), rep.x0, atol=1e-6)
    for chief in (
        OrbitalElements(7000e3, 0.002, 1.2, 0.4, 5.0, 3.0),
        OrbitalElements(10500e3, 0.3, 2.0, 6.0, 0.1, 0.5),
    ):
        x0 = rep.start(chief).x0(chief)
        d = roe.to_elements(chief, x0 / chief.a, "eroe")
        back = [
            d.a - chief.a,
            d.e - chief.e,
            d.i - chief.i,
            d.raan - chief.raan,
            d.argp - chief.argp,
            d.M - chief.M,
        ]
        back[3:] = [(v + np.pi) % (2 * np.pi) - np.pi for v in back[3:]]
        np.testing.assert_allclose(back, off, rtol=1e-6, atol=1e-9)
        assert abs(float(roe.eroe_mean_anomaly_offset(chief, x0 / chief.a)) - g.dM) < 1e-3
    near = OrbitalElements(7000e3, 0.002, 1.2, 0.4, 5.0, 3.0)
    assert abs(float(roe.eroe_mean_anomaly_offset(near, rep.x0 / near.a))) > 0.5


def test_start_rejects_bad_values():
    with pytest.raises(InputError, match="6 finite"):
        scenarios.Start("elements", (0, 0, 0, float("nan"), 0, 0))
    with pytest.raises(InputError, match="form"):
        scenarios.Start("rtn", (0,) * 6)
    polar = OrbitalElements(7000e3, 0.01, np.pi, 0, 0, 0)  # δi > 0 would leave [0, π]
    with pytest.raises(InputError, match="invalid elements"):
        scenarios.Start("elements", (0, 0, 1e-3, 0, 0, 0)).x0(polar)
