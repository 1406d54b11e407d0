"""The exact model's compiled loops (tradespace.meanj2_loops) against the numpy maps they transcribe
(tradespace.orbits, tradespace.roe, tradespace.shortperiod), composed here as the reference: to
rounding, on both ROE kinds, with and without the short-period burn, across the 0/2π seams, and
with the same ValueError where a burn leaves the model's domain."""

from dataclasses import replace

import numpy as np
import pytest
from reference.meanj2 import step

from tradespace import meanj2_loops, roe, scenarios
from tradespace.meanj2 import MeanJ2Dynamics
from tradespace.orbits import (
    OrbitalElements,
    elements_to_rv,
    mean_to_eccentric,
    propagate_mean,
    rv_to_elements,
    wrap_to_pi,
)
from tradespace.shortperiod import from_nonsingular, nonsingular


def _angle_diff(dz: np.ndarray) -> np.ndarray:
    """A difference of nonsingular elements ``(..., 6)`` with its mean longitude wrapped to (−π, π]."""
    out = np.array(dz, dtype=float)
    out[..., 5] = wrap_to_pi(out[..., 5])
    return out


def _reference_burn(model: MeanJ2Dynamics, k, x, u) -> np.ndarray:
    """The burn of MeanJ2Dynamics._burn as numpy array maps (its module docstring): ``(n, 6)``."""
    oe = model.servicer(k, x)
    dv = np.einsum("...ji,...j->...i", model._axes[k], u)
    if not model._osculating:
        r, v = elements_to_rv(oe)
        return rv_to_elements(r, v + dv).as_array()
    z_c, d_c, S, L = (arr[k] for arr in model._about_chief)
    I = model._orientation
    z = nonsingular(oe, I)
    z_osc = z + d_c + np.einsum("...ij,...j->...i", S, _angle_diff(z - z_c))
    r, v = elements_to_rv(from_nonsingular(z_osc, I))
    dz = _angle_diff(nonsingular(rv_to_elements(r, v + dv), I) - z_osc)
    return from_nonsingular(z + np.einsum("...ij,...j->...i", L, dz), I).as_array()


def _elements_close(a, b):
    """Element rows equal to rounding: a within 1e-6 m (on 10⁷ m), e, i and the angles within 1e-9."""
    d = np.asarray(a) - np.asarray(b)
    d[..., 3:] = (d[..., 3:] + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(d[..., 0]).max() < 1e-6 and np.abs(d[..., 1:]).max() < 1e-9, np.abs(d).max(axis=0)


CASES = ["leo", "elliptic", "elliptic-qns", "retrograde"]


@pytest.fixture(scope="module", params=CASES)
def case(request):
    """LEO (qns), elliptic (eROE), elliptic on qns, and a retrograde elliptic chief (the other
    orientation of the nonsingular elements)."""
    p = scenarios.sample("leo" if request.param == "leo" else "elliptic", 7, 5)
    if request.param == "elliptic-qns":
        p = replace(p, kind="qns")
    if request.param == "retrograde":
        p = replace(p, chief=p.chief.replace(i=np.pi - 0.3))
    u = np.random.default_rng(5).normal(scale=0.5, size=(p.n_steps, 3))
    return p, u


@pytest.mark.parametrize("short_period", [True, False], ids=["osculating-burn", "mean-burn"])
def test_burn_matches_the_numpy_maps(case, short_period):
    p, u = case
    model = MeanJ2Dynamics(p.dynamics(), short_period=short_period)
    x = p.dynamics().propagate(p.x0, u)
    k = np.arange(p.n_steps)
    got = model._burn(k, x, u).as_array()
    _elements_close(got, _reference_burn(model, k, x, u))
    # batched alike over leading axes
    np.testing.assert_array_equal(model._burn(k[None], x[None], u[None]).as_array()[0], got)


def test_step_and_propagation_match_the_numpy_maps(case):
    p, u = case
    lin = p.dynamics()
    model = MeanJ2Dynamics(lin)
    x = lin.propagate(p.x0, u)
    k = np.arange(lin.n_steps - 1)
    after = OrbitalElements._derived(*_reference_burn(model, k, x[:-1], u[:-1]).T)
    ref = model.a * roe.from_elements(
        lin.chief[k + 1], propagate_mean(after, lin.dt, lin.j2), p.kind
    )
    np.testing.assert_allclose(step(model, k, x[:-1], u[:-1]), ref, rtol=0, atol=1e-5)  # m
    X = model.propagate(x[0], u)
    seq = [x[0]]
    for j in k:
        seq.append(step(model, j, seq[-1], u[j]))
    np.testing.assert_allclose(
        X, np.array(seq), rtol=0, atol=1e-6
    )  # m: rounding of two formulations over 50 steps
    assert np.abs(X - lin.propagate(x[0], u)).max() > 1.0  # and it is not the LTV model


def test_drift_positions_match_the_plain_maps(case):
    """Kepler started from the chief's solution gives the positions of propagate → elements_to_rv."""
    from tradespace.optimize.model import Model

    p, u = case
    lin = p.dynamics()
    model = Model.build(p, "mean-j2", lin).safety
    x = lin.propagate(p.x0, u)
    xplus = model.post_maneuver(x, u)
    got = model.exact.drift_positions(model.steps, xplus, model.tau, frames=model.exact_frames)
    oe = model.exact.servicer(model.steps, xplus)
    chief_t = propagate_mean(lin.chief[model.steps][:, None], model.tau[None, :], lin.j2)
    r_d = elements_to_rv(propagate_mean(oe[:, None], model.tau[None, :], lin.j2))[0]
    r_c, v_c = elements_to_rv(chief_t)
    C = roe._rtn_basis(r_c, v_c)[0]
    ref = np.einsum("...ij,...j->...i", C, r_d - r_c)
    assert np.abs(got - ref).max() < 1e-5  # m, on separations of up to 300 km
    # and per-maneuver drift times (K, M) as the gradients use them
    tau_k = np.broadcast_to(model.tau[::7], (model.n_constrained, model.tau[::7].shape[0]))
    frames = model.exact.drift_frames(model.steps, tau_k)
    sub = model.exact.drift_positions(model.steps, xplus, tau_k, frames=frames)
    assert np.abs(sub - ref[:, ::7]).max() < 1e-5


@pytest.mark.parametrize(
    "e_ref,de,dM", [(0.2, 2e-3, 0.03), (0.35, -5e-3, 0.1), (1e-3, 1e-3, 1.0), (0.0, 1e-4, -2.0)]
)
def test_drift_kepler_from_a_nearby_orbit_across_the_seam(rng, e_ref, de, dM):
    """One chief/servicer pair per drift epoch, the mean anomalies on either side of 0/2π and
    several turns apart: the positions equal those of the plain Kepler solve."""
    n = 304
    M_ref = np.concatenate([rng.uniform(0, 2 * np.pi, n - 4), [0.0, 1e-9, 2 * np.pi - 1e-9, np.pi]])
    E_ref = mean_to_eccentric(M_ref, e_ref)
    e = e_ref + de
    M = M_ref + dM + 1e-3 * rng.standard_normal(n) + 2 * np.pi * rng.integers(-2, 3, n)
    oe = np.array([[8e6, e, 0.7, 0.2, 1.1, 0.0]])
    tau = np.zeros((1, n))
    frames = [np.zeros((1, n, 3)), np.broadcast_to(np.eye(3), (1, n, 3, 3)).copy()]
    kep = [np.full((1, n), e_ref), E_ref[None], np.sin(E_ref)[None], np.cos(E_ref)[None]]
    got = np.empty((n, 3))
    for j in range(n):  # one servicer anomaly per epoch: n calls of one epoch each
        oe[0, 5] = M[j]
        got[j] = meanj2_loops.drift_positions(
            oe,
            tau[:, j : j + 1],
            frames[0][:, j : j + 1],
            frames[1][:, j : j + 1],
            *(f[:, j : j + 1] for f in kep),
            True,
        )[0, 0]
    ref = elements_to_rv(OrbitalElements(8e6, e, 0.7, 0.2, 1.1, M % (2 * np.pi)))[0]
    assert np.abs(got - ref).max() < 1e-7  # m on an 8,000 km orbit: a few ulp of E


def test_a_burn_out_of_the_domain_is_a_value_error():
    """A state whose servicer eccentricity would be ≥ 1 (or < 0 for eROE) raises ValueError, which
    SCvx* catches to reject the step, as the validated numpy elements did."""
    p = scenarios.sample("elliptic", 7, 5)
    model = MeanJ2Dynamics(p.dynamics())
    x = np.zeros((1, 6))
    x[0, 2] = 2.0 * model.a  # δe_x of 2: e ≥ 1 (qns) / far outside (eROE)
    with pytest.raises(ValueError):
        model._burn(np.array([0]), x, np.zeros((1, 3)))
    with pytest.raises(ValueError):
        model.propagate(np.where(np.arange(6) == 2, 2.0 * model.a, 0.0), np.zeros((p.n_steps, 3)))
    with pytest.raises(ValueError):
        roe.to_elements(p.dynamics().chief[0], x[0] / model.a, p.kind)


@pytest.mark.parametrize("scenario", ["elliptic", "leo"])
def test_chief_frames_are_the_numpy_maps(scenario):
    """The exact model's precomputed chief frames (compiled) against the numpy maps they
    transcribe: secular propagation, Kepler's equation, elements → ECI and the RTN basis, for τ
    shared by every maneuver and for τ per maneuver."""
    from tradespace.orbits import propagate_mean

    p = scenarios.sample(scenario, 500, 3)
    lin = p.dynamics()
    model = MeanJ2Dynamics(lin)
    k = np.arange(0, p.n_steps, 7)
    rng = np.random.default_rng(1)
    for tau in (np.linspace(0.0, 2.0e4, 11), rng.uniform(0.0, 2.0e4, (len(k), 5))):
        chief_t = propagate_mean(
            lin.chief[k][:, None], tau[None, :] if tau.ndim == 1 else tau, lin.j2
        )
        E = mean_to_eccentric(chief_t.M, chief_t.e)
        r, v = elements_to_rv(chief_t)
        want = (
            r,
            roe._rtn_basis(r, v)[0],
            np.broadcast_to(chief_t.e, E.shape),
            E,
            np.sin(E),
            np.cos(E),
        )
        got = model.drift_frames(k, tau)
        assert np.abs(got[0] - want[0]).max() < 1e-7  # m, on 10⁷ m
        for g, w in zip(got[1:], want[1:]):
            assert g.shape == w.shape and np.abs(g - w).max() < 1e-13


def test_impulse_jacobians_are_the_numpy_forward_differences(case):
    """meanj2_loops.jacobian_rows: the post-maneuver state and its nine forward differences, each burn of
    the numpy maps mapped back to a·ROE (the formulation MeanJ2Dynamics.impulse had in numpy)."""
    p, u = case
    lin = p.dynamics()
    model = MeanJ2Dynamics(lin)
    x = lin.propagate(p.x0, u)
    k = np.arange(p.n_steps)
    chief = lin.chief[k]

    def state(xs, us):
        return model.a * roe.from_elements(
            chief, OrbitalElements._derived(*_reference_burn(model, k, xs, us).T), p.kind
        )

    ref = state(x, u)
    x_plus, oe_plus, d_x, d_u = model.impulse(k, x, u, jacobian=True)
    _elements_close(oe_plus.as_array(), _reference_burn(model, k, x, u))
    np.testing.assert_allclose(x_plus, ref, rtol=0, atol=1e-6)  # m
    # without the Jacobians, meanj2_loops.burn_rows' x⁺: the same state, also for one row alone
    np.testing.assert_allclose(model.impulse(k, x, u), ref, rtol=0, atol=1e-6)
    np.testing.assert_allclose(model.impulse(k[-1], x[-1], u[-1]), ref[-1], rtol=0, atol=1e-6)
    assert model.impulse(k[-1], x[-1], u[-1]).shape == (6,)
    for j in range(6):
        d = np.zeros(6)
        d[j] = 1.0  # the kernel's step, m
        np.testing.assert_allclose(d_x[..., j], state(x + d, u) - ref, rtol=0, atol=1e-5)
    for j in range(3):
        d = np.zeros(3)
        d[j] = 1e-3  # m/s
        np.testing.assert_allclose(d_u[..., j], (state(x, u + d) - ref) / 1e-3, rtol=0, atol=1e-2)
    assert np.abs(d_u).max() > 100.0  # m per m/s: the test above is not vacuous


def test_drift_jacobian_is_the_analytic_chain(case):
    """meanj2_loops.drift_jacobian (central differences) against the chain rule through the three maps:
    ∂r/∂x⁺ = C ∂r_ECI/∂oe(τ) ∂oe(τ)/∂oe⁺ ∂oe⁺/∂x⁺, with the positions those of drift_positions."""
    from tradespace.meanj2_jacobians import propagation_jacobian, roe_jacobian, rv_jacobian
    from tradespace.optimize.model import Model

    p, u = case
    lin = p.dynamics()
    model = Model.build(p, "mean-j2", lin).safety
    ex = model.exact
    x = lin.propagate(p.x0, u)
    xplus = model.post_maneuver(x, u)
    epochs = np.broadcast_to(np.array([0, 5, 17, model.tau.shape[0] - 1]), (model.n_constrained, 4))
    kk = np.arange(model.n_constrained)[:, None]
    frames = tuple(f[kk, epochs] for f in model.exact_frames)
    tau = model.tau[epochs]
    pos, J = ex.drift_positions(model.steps, xplus, tau, jacobian=True, frames=frames)
    np.testing.assert_allclose(
        pos, ex.drift_positions(model.steps, xplus, tau, frames=frames), rtol=0, atol=1e-6
    )
    oe_plus = ex.servicer(model.steps, xplus)
    d_oe = np.linalg.inv(ex.a * roe_jacobian(lin.chief[model.steps], oe_plus, p.kind))
    chain = (
        frames[1]
        @ rv_jacobian(propagate_mean(oe_plus[:, None], tau, lin.j2))[..., :3, :]
        @ propagation_jacobian(oe_plus[:, None], tau, lin.j2)
        @ d_oe[:, None]
    )
    np.testing.assert_allclose(J, chain, rtol=0, atol=1e-6 * np.abs(chain).max())
