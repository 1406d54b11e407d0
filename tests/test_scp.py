"""SCvx* on known cases, its failure modes, and the chance constraint of its solutions by Monte Carlo."""

import numpy as np
import pytest

from tradespace import scenarios
from tradespace.meanj2 import MeanJ2Dynamics
from tradespace.optimize import Solution, solve_cvx, solve_scp
from tradespace.optimize.model import Model
from tradespace.optimize.montecarlo import monte_carlo
from tradespace.optimize.result import control_cost
from tradespace.optimize.safety import SafetyModel


def _solve(scenario, index, seed=0):
    p = scenarios.sample(scenario, seed=seed, index=index)
    model = Model.build(p, "linear")
    lin, safety = model.lin, model.safety
    cvx = solve_cvx(p, lin)
    return p, model, safety, cvx, solve_scp(model, initial=cvx)


@pytest.fixture(scope="module")
def leo_case():
    return _solve("leo", 0)  # CVX violates 12 maneuvers; SCvx* converges


@pytest.fixture(scope="module")
def elliptic_case():
    return _solve("elliptic", 4)


@pytest.mark.parametrize("case", ["leo_case", "elliptic_case"])
def test_converged_solution_is_safe_feasible_and_costs_more_than_the_relaxation(case, request):
    p, model, safety, cvx, scp = request.getfixturevalue(case)
    lin = model.lin
    assert safety.evaluate(cvx.states, cvx.controls).c1 > 0, "test case must start unsafe"
    assert scp.converged and scp.status == "converged"
    assert scp.violations == 0 and safety.evaluate(scp.states, scp.controls).worst.max() <= 1e-3
    for k in range(p.n_steps - 1):  # the returned states obey the model exactly
        np.testing.assert_allclose(
            scp.states[k + 1],
            lin.stm[k] @ (scp.states[k] + lin.cim[k] @ scp.controls[k]),
            atol=1e-6,
        )
    assert np.abs(scp.states[-1] + lin.cim[-1] @ scp.controls[-1] - p.xf).max() < 1e-2  # m
    assert np.linalg.norm(scp.controls, axis=1).max() <= p.u_max + 1e-6
    assert scp.cost >= cvx.cost - 1e-6  # the relaxation is a lower bound
    assert scp.cost == pytest.approx(control_cost(scp.controls))
    assert len(scp.cost_history) == len(scp.violation_history) >= 2
    assert scp.violation_history[-1] <= 1e-3
    split = scp.runtime_split
    assert set(split) == {"setup", "solver", "model", "other"}
    assert sum(split.values()) == pytest.approx(scp.runtime_s, rel=1e-6)


def test_safe_initial_guess_converges_at_once_to_itself():
    p = scenarios.sample("leo", seed=0, index=2)  # its CVX solution happens to be safe (c1 = 0)
    cvx = solve_cvx(p)
    assert SafetyModel.build(p).evaluate(cvx.states, cvx.controls).c1 == 0
    scp = solve_scp(Model.build(p, "linear"), initial=cvx)  # safe in the model it was solved in
    assert scp.converged and scp.iterations <= 2
    assert scp.cost == pytest.approx(cvx.cost, abs=2e-3)


def test_any_initial_guess_is_accepted_even_one_that_misses_the_waypoint():
    p = scenarios.sample("leo", seed=0, index=1)
    lin = p.dynamics()
    u = np.zeros((p.n_steps, 3))
    guess = Solution("guess", "given", lin.propagate(p.x0, u), u, 0.0, 0.0)
    scp = solve_scp(
        Model.build(p, lin=lin), initial=guess
    )  # on the exact model (the default fidelity)
    assert scp.converged, scp.status
    arrival = MeanJ2Dynamics(lin).impulse(p.n_steps - 1, scp.states[-1], scp.controls[-1])
    assert np.abs(arrival - p.xf).max() < 1e-2
    assert scp.violations == 0


def test_failures_are_results_not_exceptions():
    p = scenarios.sample("leo", seed=0, index=1)
    cvx = solve_cvx(p)
    nan_guess = Solution("guess", "given", cvx.states * np.nan, cvx.controls, 0.0, 0.0)
    assert solve_scp(Model.build(p), initial=nan_guess).status == "numerical"
    # controls far above a tightened bound: the first trust region cannot reach ‖u‖ ≤ u_max
    d = p.to_dict()
    d["u_max"] = 1e-3
    tight = scenarios.Problem.from_dict(d)
    res = solve_scp(Model.build(tight), initial=cvx)
    assert res.status == "solver_failure" and not res.converged
    with pytest.raises(ValueError, match="initial guess"):
        solve_scp(
            Model.build(p),
            initial=Solution("guess", "given", cvx.states[:-1], cvx.controls[:-1], 0.0, 0.0),
        )


def test_deterministic(leo_case):
    p, model, safety, cvx, scp = leo_case
    again = solve_scp(model, initial=cvx)
    np.testing.assert_array_equal(again.controls, scp.controls)
    assert again.iterations == scp.iterations


def test_a_run_continued_on_its_own_problem_stops_within_a_few_iterations_where_it_was(
    elliptic_case,
):
    """``resume``: the multipliers, weight and trust radius of a converged run, on the same problem,
    leave nothing to do; a state of another problem's size is refused."""
    p, model, safety, cvx, scp = elliptic_case
    state = scp.scvx_state
    assert (
        state is not None and state.w > 10.0 and np.all(state.mu >= 0)
    )  # the penalty grew from w_init
    again = solve_scp(model, initial=scp, resume=state)
    assert again.converged and again.iterations <= 5 and 2 * again.iterations < scp.iterations
    assert again.cost == pytest.approx(scp.cost, abs=1e-3)
    from dataclasses import replace

    with pytest.raises(ValueError, match="multipliers"):
        solve_scp(model, initial=scp, resume=replace(state, mu=state.mu[:-1]))
    from tradespace.optimize.scp import SCvxState

    never = SCvxState.from_dict(
        replace(state, delta=np.inf).to_dict()
    )  # δ never set: null in JSON, ∞ back
    assert never.delta == np.inf and np.array_equal(never.mu, state.mu) and never.w == state.w


def test_rejections_skipped_without_a_solve_leave_the_iterates_unchanged(monkeypatch):
    """A rejected step the shrunk trust region still admits is not solved again: same iterates,
    same result as solving every iteration (elliptic seed 1000 #5: 8 of 17 iterations skipped)."""
    from tradespace.optimize import scp as scp_module

    p = scenarios.sample("elliptic", seed=1000, index=5)
    init = solve_cvx(p)
    lines: list[str] = []
    fast = solve_scp(Model.build(p, "linear"), init, log=lines.append)
    assert sum("same candidate" in line for line in lines) >= 3
    monkeypatch.setattr(scp_module, "_SAME_STEP", np.inf)  # never skip: every iteration solved
    slow = solve_scp(Model.build(p, "linear"), init)
    assert (fast.status, fast.iterations) == (slow.status, slow.iterations)
    np.testing.assert_allclose(fast.cost_history, slow.cost_history, rtol=1e-7)
    np.testing.assert_allclose(fast.controls, slow.controls, atol=1e-6 * p.u_max)


@pytest.mark.parametrize("case", ["leo_case", "elliptic_case"])
def test_chance_constraint_holds_by_monte_carlo(case, request):
    """Empirical per-(maneuver, epoch) entry rate ≤ Δ up to Monte Carlo error for SCvx*; CVX far worse.

    4,000 samples per maneuver (σ ≈ 8.6e-4 at Δ = 0.003); the bound is Δ + 4σ because the maximum
    is taken over ~1,500 (maneuver, epoch) estimates. The full-size run is benchmarks/monte_carlo_safety.py.
    """
    p, model, safety, cvx, scp = request.getfixturevalue(case)
    rng = np.random.default_rng(0)
    n = 4000
    mc_scp = monte_carlo(safety, scp.states, scp.controls, n, rng)
    mc_cvx = monte_carlo(safety, cvx.states, cvx.controls, n, rng)
    sigma = np.sqrt(safety.delta * (1 - safety.delta) / n)
    assert mc_scp.max_per_epoch <= safety.delta + 4 * sigma
    assert mc_cvx.max_per_epoch > 0.2


def test_chance_constraint_holds_when_the_sources_are_sampled():
    """The uncertainty sources of the paper's table (navigation, Gates execution, process noise)
    sampled and flown through the exact secular-J2 impulse and drift of a mean-j2 solution: the
    per-(maneuver, epoch) entry rates stay within Δ + 4σ; the covariance model the surrogate uses
    (Σ_nav + Γ Σ_exe Γᵀ, LTV propagation) predicts them: the rates match the Σ-sampled ones."""
    from tradespace.optimize.montecarlo import monte_carlo_sources

    p = scenarios.sample("elliptic", 0, 4)
    model = Model.build(p, "mean-j2")
    lin, safety = model.lin, model.safety
    sol = solve_scp(model, solve_cvx(p, lin))
    assert sol.converged
    n = 4000
    src = monte_carlo_sources(safety, sol.states, sol.controls, n, np.random.default_rng(1))
    cov = monte_carlo(safety, sol.states, sol.controls, n, np.random.default_rng(1))
    sigma = np.sqrt(safety.delta * (1 - safety.delta) / n)
    assert src.per_epoch.shape == (safety.n_constrained, safety.tau.shape[0])
    assert src.max_per_epoch <= safety.delta + 4 * sigma
    both = np.sqrt(src.stderr**2 + cov.stderr**2) + 1.0 / n
    assert np.all(np.abs(src.per_epoch - cov.per_epoch) <= 5 * both)
    # and a CVX trajectory, sampled the same way, is unsafe
    cvx = solve_cvx(p, lin)
    assert (
        monte_carlo_sources(
            safety, cvx.states, cvx.controls, 500, np.random.default_rng(2)
        ).max_per_epoch
        > 0.2
    )


def test_the_exact_models_candidate_correction_cancels_the_second_order_miss():
    """A long step of the exact model (single shooting) misses the waypoint by its second-order
    term; the correction with the reference's sensitivity removes most of that miss by moving the
    controls much less than the step did, and leaves idle epochs nearly idle."""
    from tradespace.optimize.subproblem import Subproblem

    p = scenarios.sample("elliptic", seed=1000, index=1)
    model = Model.build(p, "mean-j2")
    lin, safety, motion = model.lin, model.safety, model.motion
    cvx = solve_cvx(p, lin)
    u_ref = cvx.controls
    x_ref = motion.propagate(u_ref)
    sub = Subproblem(
        p,
        motion,
        safety,
        np.maximum(np.abs(x_ref).max(axis=0), 1.0),
        float(np.abs(u_ref).max()),
        1.0,
    )
    sub._exact_zero_rows(x_ref, u_ref)  # the reference's rows and sensitivity
    # a step that the affine model says keeps the arrival: along the sensitivity's null space
    S = motion.terminal_sensitivity(x_ref, u_ref)
    rng = np.random.default_rng(3)
    step = rng.normal(size=S.shape[1]) * np.repeat(np.linalg.norm(u_ref, axis=1) > 1e-3, 3)
    step -= np.linalg.pinv(S) @ (S @ step)
    u = u_ref + 0.3 * np.abs(u_ref).max() * step.reshape(u_ref.shape) / np.abs(step).max()
    x = motion.propagate(u)
    miss = np.abs(motion.arrival(x, u) - p.xf).max()
    x_c, u_c = sub.corrected(x, u, np.zeros(6))  # a subproblem that kept no terminal slack
    miss_c = np.abs(motion.arrival(x_c, u_c) - p.xf).max()
    assert miss > 1.0 and miss_c < 0.05 * miss  # m: the second-order miss, mostly removed
    assert np.abs(u_c - u).max() < 0.1 * np.abs(u - u_ref).max()  # a correction, not another step
    idle = np.linalg.norm(u_ref, axis=1) <= 1e-3
    assert (
        idle.any()
        and np.linalg.norm(u_c - u, axis=1)[idle].max() < 1e-3 * np.linalg.norm(u_ref, axis=1).sum()
    )
    np.testing.assert_array_equal(x_c, motion.propagate(u_c))  # still single shooting


def test_millimetre_burns_converge_where_a_frozen_covariance_stalled():
    """LEO seed 1000 #27: near convergence its burns are 1–2 mm/s, where the Gates covariance
    changes fastest with the burn. With Σ frozen in the gradient the linearization was 8–15 % off
    there, steps were rejected down to r_min and the run hit the iteration limit (50) at
    χ ≈ 1.4e-3; with Σ's sensitivity included it converges on both models."""
    p = scenarios.sample("leo", seed=1000, index=27)
    init = solve_cvx(p)
    runs = {f: solve_scp(Model.build(p, f), init) for f in ("linear", "mean-j2")}
    for sol in runs.values():
        assert sol.converged and sol.iterations < 40 and sol.violations == 0
    assert runs["mean-j2"].cost == pytest.approx(runs["linear"].cost, rel=5e-3)
