"""Linear dynamics: Γ and Ψ against finite differences, the J2 STM against exact secular propagation,
composition, and the public ``discretize`` API."""

import numpy as np
import pytest

from tradespace import dynamics, roe, scenarios
from tradespace.dynamics import discretize
from tradespace.orbits import OrbitalElements, elements_to_rv, propagate_mean, rv_to_elements

CHIEFS = {
    "leo": OrbitalElements(
        6738.14e3,
        5.58e-4,
        np.radians(51.641),
        np.radians(301.037),
        np.radians(26.18),
        np.radians(68.23),
    ),
    "e0.05": OrbitalElements(7.5e6, 0.05, 1.1, 0.3, 2.0, 4.0),
    "e0.2": OrbitalElements(9.5e6, 0.2, 0.629, 0.0, 4.40, 2.51),
    "e0.35": OrbitalElements(1.1e7, 0.35, 2.2, 5.0, 0.7, 1.3),
    "e0.7": OrbitalElements(2.4e7, 0.7, 0.4, 1.0, 5.5, 0.2),
}


def _rel_err(approx, exact):
    return np.linalg.norm(approx - exact) / np.linalg.norm(exact)


def _fd_control(chief, kind, h=1e-3):
    """Γ by central differences of the exact chain: Δv in RTN on the chief's velocity → ROE."""
    r, v = elements_to_rv(chief)
    C, _ = roe._rtn_basis(r, v)
    cols = []
    for j in range(3):
        dv = C[j] * h
        xp = roe.from_elements(chief, rv_to_elements(r, v + dv), kind)
        xm = roe.from_elements(chief, rv_to_elements(r, v - dv), kind)
        cols.append((xp - xm) / (2 * h))
    return np.stack(cols, axis=-1)


def _fd_rtn(chief, kind, h=1e-7):
    cols = [
        (roe.to_rtn(chief, h * np.eye(6)[j], kind) - roe.to_rtn(chief, -h * np.eye(6)[j], kind))
        / (2 * h)
        for j in range(6)
    ]
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("kind", roe.KINDS)
@pytest.mark.parametrize("e", [1e-3, 0.01, 0.1, 0.35, 0.7])
@pytest.mark.parametrize("M", [0.4, 3.0, 5.9])
def test_control_and_rtn_matrices_match_finite_differences(kind, e, M):
    chief = OrbitalElements(9.0e6, e, 1.0, 0.5, 2.2, M)
    assert _rel_err(dynamics.control_matrix(chief, kind), _fd_control(chief, kind)) < 1e-6
    assert _rel_err(dynamics.rtn_matrix(chief, kind), _fd_rtn(chief, kind)) < 1e-6


@pytest.mark.parametrize("kind", roe.KINDS)
@pytest.mark.parametrize("near_circular", [False, True])
def test_rtn_position_rows_alone_are_the_full_maps_rows(kind, near_circular):
    """The drift grids' position-only Ψ is the full Ψ's first three rows (batched, both kinds)."""
    rng = np.random.default_rng(3)
    chief = OrbitalElements(
        rng.uniform(7e6, 1e7, (4, 5)),
        rng.uniform(1e-3, 0.3, (4, 5)),
        1.0,
        0.5,
        2.2,
        rng.uniform(0, 2 * np.pi, (4, 5)),
    )
    full = dynamics.rtn_matrix(chief, kind, near_circular)
    pos = dynamics.rtn_matrix(chief, kind, near_circular, position_only=True)
    assert pos.shape == (4, 5, 3, 6)
    np.testing.assert_array_equal(pos, full[..., :3, :])


@pytest.mark.parametrize("kind", roe.KINDS)
@pytest.mark.parametrize("e", [1e-3, 1e-2])
def test_near_circular_forms_are_off_by_order_e(kind, e):
    chief = OrbitalElements(7.0e6, e, 1.0, 0.5, 2.2, 0.4)
    for exact_fd, approx in [
        (_fd_control(chief, kind), dynamics.control_matrix(chief, kind, near_circular=True)),
        (_fd_rtn(chief, kind), dynamics.rtn_matrix(chief, kind, near_circular=True)),
    ]:
        err = _rel_err(approx, exact_fd)
        assert 0.1 * e < err < 10 * e, err


@pytest.mark.parametrize("kind", roe.KINDS)
@pytest.mark.parametrize("name", ["leo", "e0.05", "e0.2", "e0.35", "e0.7"])
def test_closed_form_stm_equals_jacobian_composition(kind, name):
    chief = CHIEFS[name]
    for tau in [171.4, 3 * 3600.0, 86400.0]:
        np.testing.assert_allclose(
            dynamics.stm(chief, tau, kind),
            dynamics.stm_by_composition(chief, tau, kind),
            rtol=0,
            atol=1e-9,
        )


@pytest.mark.parametrize("kind", roe.KINDS)
@pytest.mark.parametrize("name", ["leo", "e0.2", "e0.7"])
def test_stm_composes_when_chief_advances(kind, name):
    chief = CHIEFS[name]
    dt = 440.8
    one = dynamics.stm(chief, dt, kind)
    two = dynamics.stm(propagate_mean(chief, dt), dt, kind)
    np.testing.assert_allclose(two @ one, dynamics.stm(chief, 2 * dt, kind), rtol=0, atol=1e-12)
    lin = discretize(chief, dt=dt, n_steps=30, kind=kind)
    chain = np.eye(6)
    for k in range(lin.n_steps - 1):
        chain = lin.stm[k] @ chain
    np.testing.assert_allclose(chain, dynamics.stm(chief, 29 * dt, kind), rtol=0, atol=1e-10)


def _secular_truth_and_stm(chief, x0_m, tau, kind, j2=True):
    """Exact secular-J2 propagation of both spacecraft vs the STM, a·ROE in metres."""
    a = chief.a
    deputy = roe.to_elements(chief, x0_m / a, kind)
    truth = a * roe.from_elements(propagate_mean(chief, tau), propagate_mean(deputy, tau), kind)
    return truth, dynamics.stm(chief, tau, kind, j2=j2) @ x0_m


FORMATION_100M = np.array([30.0, -80.0, 60.0, -40.0, 70.0, -50.0])  # a·ROE, m: a ~100 m formation


@pytest.mark.parametrize(
    "kind,name",
    [("qns", "leo"), ("qns", "e0.05"), ("eroe", "e0.2"), ("eroe", "e0.35"), ("eroe", "e0.7")],
)
def test_stm_against_exact_secular_j2_propagation(kind, name):
    chief = CHIEFS[name]
    day = 86400.0
    truth, lin = _secular_truth_and_stm(chief, FORMATION_100M, day, kind)
    change = np.linalg.norm(truth - FORMATION_100M)
    err = np.linalg.norm(lin - truth)
    assert err <= 1e-4 * change, (err, change)
    # A Keplerian-only STM on the same case misses by much more.
    _, kep = _secular_truth_and_stm(chief, FORMATION_100M, day, kind, j2=False)
    assert np.linalg.norm(kep - truth) > 30 * err
    # Second order: halving the separation quarters the error.
    truth_h, lin_h = _secular_truth_and_stm(chief, FORMATION_100M / 2, day, kind)
    ratio = err / np.linalg.norm(lin_h - truth_h)
    assert 3.6 < ratio < 4.4, ratio


def test_discretize_public_api_shapes_and_meaning():
    chief = CHIEFS["leo"]
    lin = discretize(chief, dt=171.4, n_steps=50, kind="qns", j2=True)
    assert lin.stm.shape == (49, 6, 6)
    assert lin.cim.shape == (50, 6, 3)
    assert lin.psi.shape == (50, 6, 6)
    np.testing.assert_allclose(lin.t, 171.4 * np.arange(50))
    assert lin.chief.shape == (50,)
    k = 17
    ck = lin.chief[k]
    np.testing.assert_allclose(
        ck.as_array(), propagate_mean(chief, lin.t[k]).as_array(), rtol=1e-13
    )
    # x = a·ROE in metres; cim and psi carry the a-scaling.
    np.testing.assert_allclose(lin.cim[k], chief.a * dynamics.control_matrix(ck, "qns"), rtol=1e-13)
    np.testing.assert_allclose(lin.psi[k], dynamics.rtn_matrix(ck, "qns") / chief.a, rtol=1e-13)
    # A 1 m/s along-track burn raises δa by ~2/n in a·δa: the classic Hohmann sensitivity.
    assert (lin.cim[0] @ np.array([0.0, 1.0, 0.0]))[0] == pytest.approx(
        2 / chief.mean_motion, rel=2e-3
    )


def test_discretize_batched_equals_one_at_a_time():
    batch = OrbitalElements.from_array(np.stack([c.as_array() for c in CHIEFS.values()]))
    for kind in roe.KINDS:
        lin = discretize(batch, dt=440.8, n_steps=12, kind=kind)
        assert (
            lin.stm.shape == (5, 11, 6, 6)
            and lin.cim.shape == (5, 12, 6, 3)
            and lin.chief.shape == (5, 12)
        )
        for j, chief in enumerate(CHIEFS.values()):
            one = discretize(chief, dt=440.8, n_steps=12, kind=kind)
            np.testing.assert_allclose(lin.stm[j], one.stm, rtol=1e-12, atol=1e-9)
            np.testing.assert_allclose(lin.cim[j], one.cim, rtol=1e-12, atol=1e-9)
            np.testing.assert_allclose(lin.psi[j], one.psi, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize(
    "bad",
    [
        dict(dt=0.0),
        dict(dt=-1.0),
        dict(dt=np.nan),
        dict(n_steps=1),
        dict(n_steps=2.5),
        dict(kind="xyz"),
    ],
)
def test_discretize_rejects_bad_arguments(bad):
    args = dict(dt=171.4, n_steps=10, kind="qns")
    with pytest.raises(ValueError):
        discretize(CHIEFS["leo"], **{**args, **bad})


def test_coast_arcs_join_the_impulse_epochs():
    """Dense plotting arcs start at each post-impulse state and end at the next pre-impulse one."""
    from tradespace import scenarios
    from tradespace.dynamics import coast_arcs

    p = scenarios.sample("elliptic", 3, 1, n_steps=12)
    lin = p.dynamics()
    rng = np.random.default_rng(0)
    u = rng.normal(scale=0.3, size=(12, 3))
    x = np.empty((12, 6))
    x[0] = p.x0
    for k in range(11):
        x[k + 1] = lin.stm[k] @ (x[k] + lin.cim[k] @ u[k])
    s = 6
    r = coast_arcs(lin, x, u, samples=s)
    assert r.shape == (11 * s + 1, 3)
    post = x + np.einsum("kij,kj->ki", lin.cim, u)
    for k in range(11):
        np.testing.assert_allclose(r[k * s], lin.psi[k, :3] @ post[k], rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(r[-1], lin.psi[-1, :3] @ post[-1], rtol=1e-9, atol=1e-6)
    # the arc's last sample, one sub-step before t_{k+1}, is close to the pre-impulse state there
    gap = np.linalg.norm(r[s - 1] - lin.psi[1, :3] @ x[1])
    step = np.linalg.norm(r[s - 1] - r[s - 2])
    assert gap < 2 * step


def test_propagate_is_the_model_for_one_and_for_a_padded_batch():
    """lin.propagate follows x[k+1] = Φ_k (x[k] + Γ_k u[k]) written out per step; the padded
    batch of two horizons (dynamics.stack) gives each trajectory's states, zeros past its end."""
    from tradespace import scenarios
    from tradespace.dynamics import propagate, stack

    rng = np.random.default_rng(3)
    problems = [scenarios.sample("elliptic", 5, j, n_steps=n) for j, n in ((0, 9), (1, 14))]
    lins = [p.dynamics() for p in problems]
    us = [rng.normal(scale=0.2, size=(p.n_steps, 3)) for p in problems]
    for p, lin, u in zip(problems, lins, us):
        x = lin.propagate(p.x0, u)
        assert x.shape == (p.n_steps, 6)
        np.testing.assert_array_equal(x[0], p.x0)
        for k in range(p.n_steps - 1):
            np.testing.assert_allclose(
                x[k + 1], lin.stm[k] @ (x[k] + lin.cim[k] @ u[k]), rtol=1e-12, atol=1e-6
            )
        drift = lin.propagate(p.x0)  # no controls: free drift
        np.testing.assert_allclose(
            drift[-1], np.linalg.multi_dot(lin.stm[::-1]) @ p.x0, rtol=1e-9, atol=1e-3
        )
    stm_b, cim_b = stack(lins)
    assert stm_b.shape == (2, 14, 6, 6) and cim_b.shape == (2, 14, 6, 3)
    u_b = np.zeros((2, 14, 3))
    u_b[0, :9], u_b[1] = us
    x_b = propagate(stm_b, cim_b, np.stack([p.x0 for p in problems]), u_b)
    np.testing.assert_array_equal(x_b[0, :9], lins[0].propagate(problems[0].x0, us[0]))
    np.testing.assert_array_equal(x_b[1], lins[1].propagate(problems[1].x0, us[1]))
    assert np.all(x_b[0, 9:] == 0.0)


def test_a_prefix_of_the_model_is_the_model_of_the_shorter_horizon():
    """pipeline.run discretizes one flight time per target and cuts the others from it."""
    p = scenarios.sample("elliptic", 1000, 0)
    full = p.dynamics()
    short = p.with_steps(p.n_steps - 7).dynamics()
    cut = full.prefix(short.n_steps)
    for name in ("stm", "cim", "psi", "t"):
        np.testing.assert_array_equal(getattr(cut, name), getattr(short, name))
    np.testing.assert_array_equal(cut.chief.as_array(), short.chief.as_array())
    assert full.prefix(full.n_steps) is full
    with pytest.raises(ValueError):
        full.prefix(full.n_steps + 1)
