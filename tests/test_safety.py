"""Chance-constrained passive safety (tradespace.optimize.safety): the model's structure, the
surrogate against the paper's form, its gradients against finite differences, classification, the
dense drift grid and the exact model."""

from dataclasses import replace

import numpy as np
import pytest
from reference.safety import navigation_covariance, surrogate
from safety_cases import elliptic_case, hand_trajectory, leo_case, scaled_to

from tradespace import scenarios
from tradespace.dynamics import rtn_matrix, stm
from tradespace.optimize import solve_cvx
from tradespace.optimize.model import Model
from tradespace.optimize.safety import SafetyModel
from tradespace.optimize.uncertainty import execution_covariance
from tradespace.orbits import OrbitalElements, propagate_mean


@pytest.fixture(scope="module")
def leo():
    return leo_case()


@pytest.fixture(scope="module")
def elliptic():
    return elliptic_case()


# ----- structure ----------------------------------------------------------------------------------


def test_shapes_and_domains(leo, elliptic):
    problem, lin, m = leo
    N, K, ns = problem.n_steps, problem.n_steps, problem.safety.n_s
    assert np.array_equal(m.steps, np.arange(N))
    assert (
        m.B.shape == (K, ns, 3, 6)
        and m.q_pos.shape == (K, ns, 3, 3)
        and m.phi.shape == (K, ns, 6, 6)
    )
    assert m.phi_step.shape == (K, ns - 1, 6, 6) and m.radius.shape == (K,)
    assert m.q == pytest.approx(2.7477813854449926, rel=1e-12)
    sp = problem.safety
    assert np.array_equal(m.radius, np.where(lin.t < sp.t_switch, sp.r_ae, sp.r_koz))
    assert m.radius[0] == sp.r_ae and m.radius[-1] == sp.r_koz
    # τ_0 = 0: B is the position map of the step, Q is zero; the drift STMs compose
    np.testing.assert_allclose(m.B[:, 0], lin.psi[:, :3, :], rtol=0, atol=1e-14)
    assert np.all(m.q_pos[:, 0] == 0.0)
    np.testing.assert_allclose(m.phi_step @ m.phi[:, :-1], m.phi[:, 1:], atol=1e-10)
    x, u = hand_trajectory(N)
    ev = m.evaluate(x, u)
    assert ev.h.shape == (K, ns) and ev.worst.shape == (K,) and ev.worst_epoch.shape == (K,)
    assert ev.violated.shape == (N,) and ev.ctg.shape == (N,)
    value, grad, grad_u = m.linearize(x, u)
    assert value.shape == (K,) and grad.shape == (K, 6) and grad_u.shape == (K, 3)
    np.testing.assert_allclose(value, ev.worst, rtol=1e-12, atol=1e-12)

    problem_e, lin_e, m_e = elliptic
    Ne = problem_e.n_steps
    assert problem_e.safety.relax_final and np.array_equal(m_e.steps, np.arange(Ne - 1))
    assert m_e.B.shape == (Ne - 1, ns, 3, 6)
    x_in = np.tile([0.0, 100.0, 0, 0, 0, 0], (Ne, 1))  # inside the KOZ everywhere
    ev_e = m_e.evaluate(x_in, np.zeros((Ne, 3)))
    assert not ev_e.violated[-1] and ev_e.violated[:-1].all() and ev_e.c1 == Ne - 1
    np.testing.assert_array_equal(ev_e.ctg, np.r_[np.arange(Ne - 1, 0, -1), 0])


def test_smooth_maximum_bounds_the_worst_epoch_and_its_gradient_is_its_derivative(leo):
    """SCvx*'s safety value: ≥ the worst epoch's h (so smooth ≤ 0 keeps every epoch safe), within
    τ·ln N_s of it; where one epoch dominates, its gradient is that epoch's."""
    from tradespace.optimize.safety import SMOOTH_TAU

    problem, lin, m = leo
    x, u = hand_trajectory(problem.n_steps)
    ev = m.evaluate(x, u)
    assert np.all(ev.smooth >= ev.worst)
    assert np.all(ev.smooth - ev.worst <= SMOOTH_TAU * np.log(ev.h.shape[1]) + 1e-15)
    value, gx, gu = m.linearize_smooth(x, u, ev)
    np.testing.assert_array_equal(value, ev.smooth)
    hard_value, hard_gx, _ = m.linearize(x, u)
    assert gx.shape == hard_gx.shape and gu.shape == (m.n_constrained, 3)
    # where one epoch dominates, the smooth gradient is the worst epoch's
    top2 = np.sort(ev.h, axis=1)[:, -2:]
    clear = (top2[:, 1] - top2[:, 0]) > 20 * SMOOTH_TAU
    assert clear.any()
    np.testing.assert_allclose(gx[clear], hard_gx[clear], rtol=1e-6, atol=1e-12)


def _clearance(m, x, u, epochs):
    """φ = sqrt(r_k² h + |r|²) − |r| (m) at one epoch per constrained step, from the values and positions."""
    kk = np.arange(m.n_constrained)
    h, r = m.values(x, u)[kk, epochs], m.positions(x, u)[kk, epochs]
    dist = np.linalg.norm(r, axis=-1)
    return np.sqrt(m.radius**2 * h + dist**2) - dist


def test_clearance_is_the_constraint_in_metres_and_its_gradient_is_its_derivative(leo):
    """linearize_clearance: φ = r_k·sqrt(1 + 2q std) − |r| has h's sign at every epoch and ≈ h·r_k/2
    near the boundary; where one epoch dominates, value and gradients are that epoch's φ and its
    central differences (on the exact model too: the repair moves controls along these rows)."""
    from tradespace.optimize.safety import SMOOTH_TAU

    problem, _, m = leo
    exact = Model.build(problem, "mean-j2", oversample=1).safety
    base, u = hand_trajectory(problem.n_steps)
    for model in (m, exact):
        for target in (-0.02, 0.02):
            x = scaled_to(model, base, u, target=target, iters=40)
            ev = model.evaluate(x, u)
            phi = _clearance(model, x, u, ev.worst_epoch)
            assert np.all(np.sign(phi) == np.sign(ev.worst))
            np.testing.assert_allclose(phi, target * model.radius / 2, rtol=0.05)
            value, gx, gu = model.linearize_clearance(x, u, ev)
            top2 = np.sort(ev.h, axis=1)[:, -2:]
            clear = (top2[:, 1] - top2[:, 0]) > 20 * SMOOTH_TAU
            assert clear.sum() >= 3
            np.testing.assert_allclose(value[clear], phi[clear], rtol=1e-6)
            fds = _differences(
                model,
                x,
                u,
                ev.worst_epoch,
                value=lambda xx, uu, mm=model, ep=ev.worst_epoch: _clearance(mm, xx, uu, ep),
            )
            for grad, fd in zip((gx, gu), fds):
                scale = np.linalg.norm(fd[clear], axis=1)
                assert np.max(np.linalg.norm(fd[clear] - grad[clear], axis=1) / scale) <= 1e-4


def test_process_noise_matches_recursion(leo):
    """Precomputed Q^pos equals the explicit recursion Σ_{i+1} = Φ_step Σ_i Φ_stepᵀ + q I with Σ_0 = 0."""
    _, _, m = leo
    qp = m.q_process
    for k in (0, 13, m.n_constrained - 1):
        sig = np.zeros((6, 6))
        for i in range(m.tau.shape[0]):
            psi = m.psi_drift[k, i]  # sig is the drifted a·ROE covariance at epoch i
            np.testing.assert_allclose(m.q_pos[k, i], psi @ sig @ psi.T, rtol=1e-9, atol=1e-16)
            if i < m.tau.shape[0] - 1:
                sig = m.phi_step[k, i] @ sig @ m.phi_step[k, i].T + qp * np.eye(6)


def test_equivalent_to_paper_form(leo, elliptic):
    """h = 1 − x⁺ᵀSx⁺ + q sqrt(gᵀΣg), S = (ΨΦ)ᵀP(ΨΦ), g = −2Φ⁻ᵀSx⁺, Σ by the paper's recursion."""
    rng = np.random.default_rng(7)
    for problem, lin, m in (leo, elliptic):
        N = problem.n_steps
        scale = 2.0 * m.radius.max()
        x = rng.normal(scale=scale, size=(N, 6))
        u = rng.normal(scale=0.2, size=(N, 3))
        h = m.evaluate(x, u).h
        sigma0 = m.initial_covariance(x, u)
        xplus = x[m.steps] + np.einsum("kij,kj->ki", lin.cim[m.steps], u[m.steps])
        a = float(lin.a)
        tau = problem.safety.drift_times()
        for k in rng.choice(m.n_constrained, size=3, replace=False):
            chief_k = lin.chief[k]
            P6 = np.diag([1.0 / m.radius[k] ** 2] * 3 + [0.0] * 3)
            sig = sigma0[k].copy()
            for i in range(tau.shape[0]):
                phi = stm(chief_k, tau[i], lin.kind, lin.j2)
                psi = rtn_matrix(propagate_mean(chief_k, tau[i], lin.j2), lin.kind) / a
                S = (psi @ phi).T @ P6 @ (psi @ phi)
                g = -2.0 * np.linalg.inv(phi).T @ (S @ xplus[k])
                h_paper = 1.0 - xplus[k] @ S @ xplus[k] + m.q * np.sqrt(g @ sig @ g)
                assert h[k, i] == pytest.approx(h_paper, rel=1e-9, abs=1e-9)
                if i < tau.shape[0] - 1:
                    step = stm(
                        propagate_mean(chief_k, tau[i], lin.j2),
                        tau[i + 1] - tau[i],
                        lin.kind,
                        lin.j2,
                    )
                    sig = step @ sig @ step.T + m.q_process * np.eye(6)


def _differences(m, x, u, epochs, eps_x=1e-2, eps_u=1e-6, value=None):
    """Central differences of h_{k, epochs_k} (or of ``value(x, u)`` ``(K,)``) with Σ recomputed at
    every point: ``(K, 6)`` per m and ``(K, 3)`` per m/s (step k's value depends on x_k and u_k
    only, so one row perturbs every step)."""
    kk = np.arange(m.n_constrained)
    value = (lambda xx, uu: m.values(xx, uu)[kk, epochs]) if value is None else value
    out = []
    for arr, eps, n in ((x, eps_x, 6), (u, eps_u, 3)):
        d = np.empty((m.n_constrained, n))
        for j in range(n):
            hi, lo = arr.copy(), arr.copy()
            hi[:, j] += eps
            lo[:, j] -= eps
            args = ((hi, u), (lo, u)) if arr is x else ((x, hi), (x, lo))
            d[:, j] = (value(*args[0]) - value(*args[1])) / (2 * eps)
        out.append(d)
    return out


def test_gradient_matches_finite_differences(leo, elliptic):
    """∂h/∂x_k and ∂h/∂u_k at the worst epoch, Σ_{k,0}'s own dependence on the range of x_k and on
    the burn u_k included (the values recompute Σ; a gradient that froze it was off by 8–15 % at
    LEO's millimetre-per-second burns, and SCvx*'s trust region collapsed on that error)."""
    for problem, _, m in (leo, elliptic):
        sc = 10.0 if problem.scenario == "elliptic" else 1.0
        x, u = hand_trajectory(problem.n_steps, sc)
        x = scaled_to(m, x, u, target=0.05, iters=40)
        value, grad, grad_u = m.linearize(x, u)
        ev = m.evaluate(x, u)
        fd_x, fd_u = _differences(m, x, u, ev.worst_epoch)
        for g, fd in ((grad, fd_x), (grad_u, fd_u)):
            scale = np.maximum(np.linalg.norm(g, axis=1), 1e-6 * np.linalg.norm(g, axis=1).max())
            assert np.max(np.linalg.norm(fd - g, axis=1) / scale) <= 1e-5
        np.testing.assert_allclose(value, 0.05, atol=1e-6)
        # explicit epochs reproduce the default
        v2, g2, _ = m.linearize(x, u, epochs=ev.worst_epoch)
        np.testing.assert_array_equal(v2, value)
        np.testing.assert_array_equal(g2, grad)
    # millimetre burns, where the Gates blend and the range dependence weigh most, on the exact model
    problem = scenarios.sample("leo", 1000, 27)
    m = Model.build(problem, "mean-j2").safety
    x, u = hand_trajectory(problem.n_steps)
    u = 0.2 * u
    ev = m.evaluate(x, u)
    _, grad, grad_u = m.linearize(x, u)
    fd_x, fd_u = _differences(m, x, u, ev.worst_epoch, eps_u=1e-7)
    np.testing.assert_allclose(grad, fd_x, rtol=1e-5, atol=1e-6 * np.abs(fd_x).max())
    np.testing.assert_allclose(grad_u, fd_u, rtol=1e-4, atol=1e-5 * np.abs(fd_u).max())


def test_gradient_guard_at_zero_spread(leo):
    """With zero covariance the sqrt term vanishes; its gradient is dropped, not NaN."""
    _, _, m = leo
    xplus = np.tile([0.0, 800.0, 0, 0, 0, 0], (m.n_constrained, 1))
    zero = np.zeros((m.n_constrained, m.tau.shape[0], 3, 3))
    h = surrogate(m, xplus, zero)
    r = np.einsum("kicj,kj->kic", m.B, xplus)
    np.testing.assert_allclose(h, 1.0 - np.sum(r * r, -1) / m.radius[:, None] ** 2)
    origin = np.zeros((m.n_steps, 6))
    value, grad, grad_u = m.linearize(origin, np.zeros((m.n_steps, 3)))
    assert np.all(np.isfinite(value)) and np.all(np.isfinite(grad)) and np.all(np.isfinite(grad_u))


# ----- classification -----------------------------------------------------------------------------


def test_far_trajectory_is_safe_and_koz_trajectory_is_not():
    problem = scenarios.sample("leo", 0, 0)
    m = SafetyModel.build(problem)
    N = problem.n_steps
    u = np.zeros((N, 3))
    far = m.evaluate(np.tile([0.0, 20e3, 0, 0, 0, 0], (N, 1)), u)
    assert (
        far.c1 == 0 and not far.violated.any() and np.all(far.ctg == 0) and far.worst.max() < -100
    )
    near = m.evaluate(np.tile([0.0, 100.0, 0, 0, 0, 0], (N, 1)), u)
    assert near.c1 == N and near.violated.all() and np.all(near.worst > 0.9)
    np.testing.assert_array_equal(near.ctg, np.arange(N, 0, -1))


def test_smaller_risk_only_increases_h(leo):
    problem, _, m = leo
    rng = np.random.default_rng(3)
    x = rng.normal(scale=1500.0, size=(problem.n_steps, 6))
    u = rng.normal(scale=0.1, size=(problem.n_steps, 3))
    h1 = m.evaluate(x, u).h
    strict = m.with_delta(1e-5)
    assert strict.q > m.q
    h2 = strict.evaluate(x, u).h
    assert np.all(h2 >= h1) and np.any(h2 > h1)
    assert np.all(m.with_delta(0.5).evaluate(x, u).h <= h1)  # q(0.5) = 0: deterministic constraint


# ----- the covariance at a trajectory -------------------------------------------------------------


def test_navigation_uses_pre_maneuver_range(leo):
    problem, lin, m = leo
    N = problem.n_steps
    x = np.tile([0.0, 5e3, 0, 0, 0, 0], (N, 1))
    u = np.zeros((N, 3))
    u[:, 1] = 2.0  # big along-track burns: x⁺ differs a lot from x
    cov = m.initial_covariance(x, u)
    rho = np.linalg.norm(np.einsum("kij,kj->ki", lin.psi[:, :3], x), axis=1)
    exe = execution_covariance(u, problem.uncertainty)
    expect = navigation_covariance(rho, problem.uncertainty) + lin.cim @ exe @ np.swapaxes(
        lin.cim, -1, -2
    )
    np.testing.assert_allclose(cov, expect, rtol=1e-12)


# ----- the dense drift grid and the exact model ---------------------------------------------------


def test_dense_grid_contains_the_papers_epochs_and_catches_what_falls_between():
    """The paper's N_s epochs are every oversample-th dense one; a trajectory whose drift is safe at
    those 30 instants but not in between is violated on the dense grid (the safety promise is about
    the whole drift)."""
    problem = scenarios.sample("elliptic", 20261215, 2)
    lin = problem.dynamics()
    from tradespace.optimize import solve_scp

    paper_model = Model.build(problem, "linear", lin, oversample=1)
    paper = paper_model.safety
    dense = SafetyModel.build(problem, lin)
    np.testing.assert_allclose(dense.tau[:: dense.oversample], paper.tau)
    np.testing.assert_allclose(dense.B[:, :: dense.oversample], paper.B, atol=1e-12)
    np.testing.assert_allclose(
        dense.q_pos[:, :: dense.oversample], paper.q_pos, rtol=1e-9, atol=1e-12
    )
    sol = solve_scp(paper_model, solve_cvx(problem, lin))  # safe at the 30 epochs only
    assert sol.converged and paper.evaluate(sol.states, sol.controls).c1 == 0
    assert dense.evaluate(sol.states, sol.controls).c1 > 0


@pytest.mark.parametrize("fidelity", ["linear", "mean-j2"])
def test_shorter_horizon_model_is_a_slice_of_the_longest(fidelity):
    from tradespace.mission import pareto

    problems = pareto.representative(count=3).problems()
    longest = Model.build(problems[-1], fidelity)
    for p in problems[:-1]:
        lin = p.dynamics()
        c = solve_cvx(p, lin)
        fresh = Model.build(p, fidelity, lin).safety.evaluate(c.states, c.controls)
        model = longest.prefix(p).safety
        if (
            fidelity == "mean-j2"
        ):  # the per-epoch chief maps are the longest's, sliced, not computed again
            assert (
                model.exact.__dict__["_about_chief"][0].base
                is longest.exact.__dict__["_about_chief"][0]
            )
        sliced = model.evaluate(c.states, c.controls)
        np.testing.assert_array_equal(fresh.h, sliced.h)


def test_a_trajectory_the_exact_model_cannot_represent_is_not_a_crash():
    """Near-circular chief, eROE: a large δe makes the servicer's eccentricity negative; c1 is then
    unknown (None) and SCvx* on the exact model reports it instead of raising."""
    from tradespace.optimize import solve_scp
    from tradespace.optimize.result import MethodResult, Solution

    p = scenarios.elliptic_problem(0, 1, chief=OrbitalElements(8.0e6, 1.2e-3, 0.9, 0.3, 1.0, 2.0))
    lin = p.dynamics()
    model = Model.build(p, "mean-j2", lin)
    safety = model.safety
    x = np.tile(p.x0, (p.n_steps, 1))
    x[:, 2] = -2.0 * 1.2e-3 * 8.0e6  # a·δe_x: e_d cos ω_d below zero
    u = np.zeros((p.n_steps, 3))
    sol = Solution("guess", "optimal", x, u, 0.0, 0.0)
    assert MethodResult.of(sol, safety).c1 is None
    # SCvx* shoots from the problem's x0 (the guess's states are not used): from a start the model
    # cannot represent it stops at once with "numerical"
    bad = replace(p, x0=x[0])
    assert (
        solve_scp(Model(bad, lin, "mean-j2", model.oversample, model.exact, safety), sol).status
        == "numerical"
    )
