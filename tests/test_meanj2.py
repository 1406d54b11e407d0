"""The exact secular-J2 relative motion (tradespace.meanj2): against an oracle that propagates both
orbits, its Jacobians against central differences, the small-separation limit (the STM and Γ),
and SCvx* on it (fidelity "mean-j2") re-propagated exactly."""

import numpy as np
import pytest
from reference.meanj2 import step

from tradespace import roe, scenarios
from tradespace.meanj2 import MeanJ2Dynamics
from tradespace.meanj2_jacobians import rv_jacobian
from tradespace.optimize import solve_cvx, solve_scp
from tradespace.optimize.model import Model
from tradespace.orbits import (
    OrbitalElements,
    elements_to_rv,
    propagate_mean,
    rv_to_elements,
    wrap_to_pi,
)
from tradespace.shortperiod import (
    from_nonsingular,
    mean_to_osculating,
    nonsingular,
    osculating_to_mean,
    sense,
)


def _oracle(p, controls, short_period: bool = True):
    """Both orbits flown one by one: servicer elements from the ROE, the impulse added to its ECI
    velocity along the chief's RTN axes (roe.rtn_to_eci), both propagated with the secular rates.
    With ``short_period`` the impulse acts on the osculating states through the full short-period
    maps (tradespace.shortperiod; the model expands them about the chief instead)."""
    lin = p.dynamics()
    a = float(lin.a)
    chief = lin.chief[0]
    I = sense(chief)
    dep = roe.to_elements(chief, p.x0 / a, p.kind)
    x = [p.x0]
    for k in range(p.n_steps - 1):
        r_c, v_c = elements_to_rv(mean_to_osculating(chief) if short_period else chief)
        osc = mean_to_osculating(dep) if short_period else dep
        r_d, v_d = elements_to_rv(osc)
        dv = roe.rtn_to_eci(r_c, v_c, np.r_[0.0, 0.0, 0.0, controls[k]])[1] - v_c
        after = rv_to_elements(r_d, v_d + dv)
        if short_period:
            d = nonsingular(osculating_to_mean(after), I) - nonsingular(osculating_to_mean(osc), I)
            d[5] = wrap_to_pi(d[5])
            after = from_nonsingular(nonsingular(dep, I) + d, I)
        dep = propagate_mean(after, p.dt)
        chief = propagate_mean(chief, p.dt)
        x.append(a * roe.from_elements(chief, dep, p.kind))
    return np.array(x)


@pytest.fixture(scope="module", params=[("leo", 2), ("elliptic", 5)], ids=["leo", "elliptic"])
def case(request):
    scenario, index = request.param
    p = scenarios.sample(scenario, 7, index)
    u = np.random.default_rng(index).normal(scale=0.4, size=(p.n_steps, 3))
    return p, MeanJ2Dynamics(p.dynamics()), u


def test_propagation_equals_flying_both_orbits(case):
    p, model, u = case
    secular = MeanJ2Dynamics(model.lin, short_period=False)
    ref = _oracle(p, u, short_period=False)
    assert np.abs(secular.propagate(p.x0, u) - ref).max() < 1e-4  # m, on states of up to 300 km
    # and it is not the linear model: the LTV chain misses by the second-order term
    assert np.abs(p.dynamics().propagate(p.x0, u) - ref).max() > 1.0
    # impulses on osculating states: the expansion about the chief stays within 1 m of the full maps
    # over 50 burns of ~0.7 m/s, while leaving the short-period terms out is off by > 5 m
    x = model.propagate(p.x0, u)
    ref_sp = _oracle(p, u)
    assert np.abs(x - ref_sp).max() < 1.0
    assert np.abs(ref - ref_sp).max() > 5.0


@pytest.mark.parametrize("short_period", [False, True], ids=["secular", "short-period"])
def test_step_jacobians_match_central_differences(case, short_period):
    """Analytic (secular impulse) or analytic ∂/∂x with differenced ∂/∂u (short-period impulse: its
    ∂/∂x leaves out the short-period terms' derivatives, < 1e-3 of Φ)."""
    p, model, u = case
    model = MeanJ2Dynamics(model.lin, short_period=short_period)
    x = model.propagate(p.x0, u)
    A, B, f = model.linearize(x, u)
    np.testing.assert_allclose(f, x[1:], atol=1e-4)  # no defect at a propagated reference
    for k in (0, p.n_steps // 2, p.n_steps - 2):
        fd_a = np.empty((6, 6))
        for j in range(6):
            d = np.zeros(6)
            d[j] = 1e-2  # m
            fd_a[:, j] = (step(model, k, x[k] + d, u[k]) - step(model, k, x[k] - d, u[k])) / 2e-2
        fd_b = np.empty((6, 3))
        for j in range(3):
            d = np.zeros(3)
            d[j] = 1e-4  # m/s
            fd_b[:, j] = (step(model, k, x[k], u[k] + d) - step(model, k, x[k], u[k] - d)) / 2e-4
        np.testing.assert_allclose(A[k], fd_a, atol=2e-5 if short_period else 1e-5)
        np.testing.assert_allclose(B[k], fd_b, rtol=1e-6, atol=3e-3 if short_period else 1e-3)


def test_drift_position_jacobian_matches_central_differences(case):
    p, model, u = case
    x = model.propagate(p.x0, u)
    k = np.arange(4)
    xp = model.impulse(k, x[:4], u[:4])
    tau = np.linspace(0.0, p.safety.tau_s, 7)
    pos, J = model.drift_positions(k, xp, tau, jacobian=True)
    fd = np.empty_like(J)
    for j in range(6):
        d = np.zeros(6)
        d[j] = 1e-2
        fd[..., j] = (
            model.drift_positions(k, xp + d, tau) - model.drift_positions(k, xp - d, tau)
        ) / 2e-2
    np.testing.assert_allclose(J, fd, atol=2e-5)  # the positions carry ~1e-7 m of rounding
    # at τ = 0 the position is the exact RTN image of the post-maneuver state
    np.testing.assert_allclose(
        pos[:, 0], roe.to_rtn(model.lin.chief[k], xp / model.a, p.kind)[:, :3], atol=1e-6
    )


def test_rv_jacobian_matches_central_differences():
    oe = OrbitalElements(9.5e6, 0.195, 0.629, 0.3, 4.40, 2.51)
    J = rv_jacobian(oe)
    steps = np.array([1.0, 1e-7, 1e-7, 1e-7, 1e-7, 1e-7])
    base = oe.as_array()
    for j in range(6):
        hi, lo = base.copy(), base.copy()
        hi[j] += steps[j]
        lo[j] -= steps[j]
        fd = np.concatenate(
            np.subtract(elements_to_rv(OrbitalElements(*hi)), elements_to_rv(OrbitalElements(*lo)))
        )
        np.testing.assert_allclose(
            J[:, j], fd / (2 * steps[j]), rtol=1e-6, atol=1e-6 * np.abs(J[:, j]).max()
        )


@pytest.mark.parametrize("scenario, index", [("leo", 1), ("elliptic", 2)])
def test_small_separation_limit_is_the_linear_model(scenario, index):
    """Jacobians → Φ and ΦΓ as the separation → 0, the gap shrinking linearly with it (secular
    impulses: the LTV model's Γ treats mean elements as osculating too; with short-period impulses
    ∂x⁺/∂u differs from Γ by the short-period terms, ≈ 1e-3 relative, at any separation)."""
    p = scenarios.sample(scenario, 3, index)
    lin = p.dynamics()
    sp = MeanJ2Dynamics(lin)
    x = sp.propagate(p.x0 * 1e-3, np.zeros((p.n_steps, 3)))
    _, B, _ = sp.linearize(x, np.zeros((p.n_steps, 3)))
    assert 1e-4 < np.abs(B - lin.stm @ lin.cim[:-1]).max() / np.abs(B).max() < 1e-2
    model = MeanJ2Dynamics(lin, short_period=False)
    gaps = []
    for scale in (1e-1, 1e-2, 1e-3):
        x0 = p.x0 * scale
        u = np.zeros((p.n_steps, 3))
        x = model.propagate(x0, u)
        A, B, _ = model.linearize(x, u)
        gaps.append(
            (np.abs(A - lin.stm).max(), np.abs(B - lin.stm @ lin.cim[:-1]).max() / np.abs(B).max())
        )
    (a1, b1), (a2, b2), (a3, b3) = gaps
    assert a3 < 1e-5 and b3 < 1e-4
    assert a2 < 0.2 * a1 and a3 < 0.2 * a2 and b2 < 0.2 * b1  # first order in the separation


@pytest.mark.parametrize("scenario, index", [("leo", 0), ("elliptic", 4)])
def test_scp_on_the_exact_model_meets_the_waypoint_and_stays_safe(scenario, index):
    """SCvx* with fidelity mean-j2: its controls, re-propagated exactly (the model's step one epoch
    at a time, not the Newton sweeps SCvx* uses), reach the waypoint to < 1 m and no drift enters
    the safety domain on a grid 4× finer than it used; with the full short-period maps at every
    burn (the oracle) they still reach it to < 3 m."""
    p = scenarios.sample(scenario, 20261215, index)
    lin = p.dynamics()
    sol = solve_scp(Model.build(p, "mean-j2", lin), solve_cvx(p, lin))
    assert sol.converged and sol.violations == 0
    model = MeanJ2Dynamics(lin)
    x = [p.x0]
    for k in range(p.n_steps - 1):
        x.append(step(model, k, x[-1], sol.controls[k]))
    x = np.array(x)
    arrival = model.impulse(p.n_steps - 1, x[-1], sol.controls[-1])
    assert np.linalg.norm((lin.psi[-1] @ (arrival - p.xf))[:3]) < 1.0  # m
    x_full = _oracle(p, sol.controls)
    arrival_full = model.impulse(p.n_steps - 1, x_full[-1], sol.controls[-1])
    assert np.linalg.norm((lin.psi[-1] @ (arrival_full - p.xf))[:3]) < 3.0  # m
    fine = Model.build(p, "mean-j2", lin, oversample=64).safety
    clearance = np.linalg.norm(fine.positions(x, sol.controls), axis=-1) - fine.radius[:, None]
    assert clearance.min() > 0.0
    # the same problem refined on the linear model misses the waypoint in the exact dynamics
    lin_sol = solve_scp(Model.build(p, "linear", lin), solve_cvx(p, lin))
    x_lin = _oracle(p, lin_sol.controls)
    miss = np.linalg.norm(
        (lin.psi[-1] @ (model.impulse(p.n_steps - 1, x_lin[-1], lin_sol.controls[-1]) - p.xf))[:3]
    )
    assert miss > 10.0


def test_trajectory_jacobians_are_the_impulses_and_steps_and_are_kept_for_one_reference(case):
    """MeanJ2Dynamics.jacobians: its impulse rows are impulse(..., jacobian=True)'s, its steps
    linearize's; asked again for an equal trajectory it returns what it computed, for another
    trajectory it computes anew."""
    p, model, u = case
    model = MeanJ2Dynamics(model.lin)  # a fresh memo
    x = model.propagate(p.x0, u)
    J = model.jacobians(x, u)
    k = np.arange(p.n_steps)
    x_plus, _, d_x, d_u = model.impulse(k, x, u, jacobian=True)
    np.testing.assert_allclose(J.x_plus, x_plus, rtol=0, atol=1e-9)
    np.testing.assert_allclose(J.d_plus_dx, d_x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(J.d_plus_du, d_u, rtol=0, atol=1e-6)
    np.testing.assert_allclose(
        J.f, x[1:], rtol=0, atol=1e-4
    )  # m: the steps of a propagated reference
    assert model.jacobians(x.copy(), u.copy()) is J
    u2 = u.copy()
    u2[3] += 0.1
    J2 = model.jacobians(model.propagate(p.x0, u2), u2)
    assert J2 is not J and np.abs(J2.d_plus_du[3] - J.d_plus_du[3]).max() > 0.0
