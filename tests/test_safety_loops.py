"""The passive-safety model's compiled loops (tradespace.optimize.safety_loops) against the numpy
forms they transcribe: the drift maps and process noise against tradespace.dynamics' matrices, the
highest epochs against a full sort, Σ₀ and the gradients against tests/reference/safety.py's numpy
forms, and the LTV values' fused loop against the positions path."""

import numpy as np
import pytest
from reference.safety import (
    execution_quadratic_gradient,
    navigation_covariance,
    navigation_variance_rate,
    terms,
)
from safety_cases import elliptic_case, hand_trajectory, leo_case

from tradespace import scenarios
from tradespace.optimize import safety_loops
from tradespace.optimize.model import Model
from tradespace.optimize.uncertainty import execution_covariance


@pytest.fixture(scope="module")
def leo():
    return leo_case()


@pytest.fixture(scope="module")
def elliptic():
    return elliptic_case()


@pytest.mark.parametrize("scenario, index", [("elliptic", 3), ("leo", 0)])
def test_safety_drift_maps_are_the_numpy_formulas(scenario, index):
    """SafetyModel.build's compiled B = Ψ_pos(τ)Φ(τ)/a and Q^pos equal the numpy forms of
    dynamics.rtn_matrix, dynamics.stm and the process-noise sum to rounding (eROE and qns), and Q^pos
    is exactly symmetric."""
    from tradespace.dynamics import rtn_matrix, stm
    from tradespace.optimize.safety import SafetyModel
    from tradespace.orbits import propagate_mean
    from tradespace.roe import qns_to_eroe_matrix

    p = scenarios.sample(scenario, 500, index)
    lin = p.dynamics()
    sm = SafetyModel.build(p, lin)
    chief_k = lin.chief[sm.steps, None]
    chief_ki = propagate_mean(chief_k, sm.tau[None, :], lin.j2)
    B = (rtn_matrix(chief_ki, "qns", position_only=True) / float(lin.a)) @ stm(
        chief_k, sm.tau[None, :], "qns", lin.j2
    )
    if lin.kind == "eroe":
        B = B @ np.linalg.inv(qns_to_eroe_matrix(chief_k))
    phi_inv = np.linalg.inv(stm(chief_k, sm.tau[None, sm.noise_epochs], lin.kind, lin.j2))
    mm = np.zeros(B.shape[:2] + (6, 6))
    mm[:, sm.noise_epochs] = phi_inv @ np.swapaxes(phi_inv, -1, -2)
    q_pos = B @ (float(p.uncertainty.q_process) * np.cumsum(mm, axis=1)) @ np.swapaxes(B, -1, -2)
    assert np.abs(sm.B - B).max() <= 1e-12 * np.abs(B).max()
    assert np.abs(sm.q_pos - q_pos).max() <= 1e-12 * np.abs(q_pos).max()
    assert np.array_equal(sm.q_pos, np.swapaxes(sm.q_pos, -1, -2))
    assert (
        sm.noise_epochs.sum() == p.safety.n_s - 1
        and np.abs(sm.q_pos[:, ~np.cumsum(sm.noise_epochs).astype(bool)]).max() == 0.0
    )


def test_top_epochs_are_argmax_then_the_next_highest(rng):
    """safety_loops.top_epochs: column 0 is np.argmax (ties to the earlier epoch, NaN first), then the
    next highest values in order, as a full sort would give them."""
    h = rng.normal(size=(40, 465))
    h[3, [10, 20, 30]] = 5.0  # a tie at the top: the earlier epochs first
    h[4, 7], h[4, 9] = np.nan, np.nan
    h[5, :] = 1.0
    idx, val = safety_loops.top_epochs(h, 3)
    assert np.array_equal(idx[:, 0], np.argmax(h, axis=1))
    order = np.argsort(-np.nan_to_num(h, nan=np.inf), axis=1, kind="stable")[:, :3]
    assert np.array_equal(idx, order)
    assert np.array_equal(np.take_along_axis(h, idx, axis=1), val, equal_nan=True)
    assert list(idx[3]) == [10, 20, 30] and list(idx[5]) == [0, 1, 2]


def test_fused_ltv_values_equal_the_positions_path(leo, elliptic):
    """The LTV values' fused loop (r = B x⁺ formed per epoch, safety_loops.ltv_chance_values) gives the
    positions-then-values path's h (taken here through a zero position bias) to rounding."""
    rng = np.random.default_rng(11)
    for problem, _, m in (leo, elliptic):
        x = rng.normal(scale=2.0 * m.radius.max(), size=(problem.n_steps, 6))
        u = rng.normal(scale=0.2, size=(problem.n_steps, 3))
        zero = m.with_bias(np.zeros((m.n_constrained, m.tau.shape[0], 3)))
        np.testing.assert_allclose(m.values(x, u), zero.values(x, u), rtol=1e-12, atol=1e-12)
        shifted = m.with_bias(np.full((m.n_constrained, m.tau.shape[0], 3), 50.0))
        assert not np.allclose(
            m.values(x, u), shifted.values(x, u)
        )  # the bias path is really another path


@pytest.mark.parametrize("scenario", ["leo", "elliptic"])
def test_compiled_initial_covariance_is_the_numpy_composition(scenario, request):
    """safety_loops.initial_covariance = Σ_nav(ρ) + Γ Σ_exe(u) Γᵀ of the numpy forms, over ranges on both
    sides of ρ2 and ρ1 and burns from zero through the blend (≪ σ_m1) to 1 m/s."""
    problem, lin, m = request.getfixturevalue(scenario)
    rng = np.random.default_rng(7)
    N = problem.n_steps
    x = rng.normal(size=(N, 6)) * np.geomspace(200.0, 5e4, N)[:, None]
    u = rng.normal(size=(N, 3)) * np.geomspace(1e-7, 1.0, N)[:, None]
    u[::7] = 0.0
    xk, uk = x[m.steps], u[m.steps]
    rho = np.linalg.norm(np.einsum("kij,kj->ki", m.psi_pos, xk), axis=1)
    assert rho.min() < problem.uncertainty.rho2 and rho.max() > problem.uncertainty.rho1
    exe = execution_covariance(uk, problem.uncertainty)
    expect = navigation_covariance(rho, problem.uncertainty) + m.cim @ exe @ np.swapaxes(
        m.cim, -1, -2
    )
    got = m.initial_covariance(x, u)
    np.testing.assert_allclose(got, expect, rtol=1e-12, atol=1e-12 * np.abs(expect).max())
    assert np.array_equal(got, np.swapaxes(got, -1, -2))  # symmetric to the bit


def _numpy_gradients(m, x, u, epochs):
    """SafetyModel._gradients's h, ∂h/∂x_k, ∂h/∂u_k at ``epochs`` ``(K, P)`` in plain numpy, from the
    numpy pieces (tests/reference/safety.py: terms, navigation_variance_rate,
    execution_quadratic_gradient): the reference of the compiled loop (safety_loops.chance_gradients)."""
    sigma0 = m.initial_covariance(x, u)
    kk = np.arange(m.n_constrained)[:, None]
    Bk = m.B[kk, epochs]
    sigma_r = Bk @ sigma0[:, None] @ np.swapaxes(Bk, -1, -2) + m.q_pos[kk, epochs]
    _, _, _, (r, jx, ju) = m._gradients(
        x, u, epochs
    )  # the positions and their Jacobians (not compiled)
    xk, uk = x[m.steps], u[m.steps]
    h, r, sr, std, inv_r2 = terms(m, r, sigma_r)
    coef = np.where(
        std > 1e-300, 2.0 * m.q * inv_r2[:, None] ** 2 / np.where(std > 1e-300, std, 1.0), 0.0
    )
    dr = -2.0 * inv_r2[:, None, None] * r + coef[..., None] * sr
    gx, gu = np.einsum("kpcj,kpc->kpj", jx, dr), np.einsum("kpcj,kpc->kpj", ju, dr)
    v = np.einsum("kpcj,kpc->kpj", Bk, r)
    pos = np.einsum("kij,kj->ki", m.psi_pos, xk)
    rng = np.linalg.norm(pos, axis=-1)
    drho = np.einsum("kij,ki->kj", m.psi_pos, pos) / rng[:, None]
    nav = np.einsum("kpi,ki->kp", v * v, navigation_variance_rate(rng, m.uncertainty))
    gx = gx + (0.5 * coef * nav)[..., None] * drho[:, None]
    w = np.einsum("kia,kpi->kpa", m.cim, v)
    gu = gu + (0.5 * coef)[..., None] * execution_quadratic_gradient(uk[:, None], w, m.uncertainty)
    return h, gx, gu


@pytest.mark.parametrize("fidelity", ["linear", "mean-j2"])
def test_compiled_gradients_are_the_numpy_composition(fidelity):
    """safety_loops.chance_gradients (h and its gradients at three epochs per step, Σ₀'s dependence on
    the range and the burn included) against the same formulas in numpy, on LEO millimetre burns
    (the Gates blend) and elliptic metre-per-second ones (ranges on both sides of ρ1 and ρ2)."""
    rng = np.random.default_rng(3)
    for problem in (scenarios.sample("leo", 1000, 27), scenarios.sample("elliptic", 1000, 3)):
        m = Model.build(problem, fidelity).safety
        x, u = hand_trajectory(problem.n_steps, 10.0 if problem.scenario == "elliptic" else 1.0)
        u = u * rng.uniform(0.01, 2.0, size=(problem.n_steps, 1))
        epochs = rng.integers(0, m.tau.shape[0], size=(m.n_constrained, 3))
        got = m._gradients(x, u, epochs)[:3]
        for g, e in zip(got, _numpy_gradients(m, x, u, epochs)):
            np.testing.assert_allclose(g, e, rtol=1e-10, atol=1e-12 * np.abs(e).max())
