"""The osculating closure: re-solved on its flown offsets, a refinement meets its waypoint and keeps
its clearance in two-body + J2 flight; biases enter the model as constants."""

import numpy as np
import pytest

from tradespace import scenarios
from tradespace.flight import fly, fly_batch, osculating_start
from tradespace.optimize import solve_cvx, solve_scp
from tradespace.optimize.closure import (
    MARGIN_TOL_M,
    MISS_TOL_M,
    biases,
    model_margin,
    osculating_closure,
    osculating_closure_batch,
)
from tradespace.optimize.model import Model


@pytest.fixture(scope="module")
def refined():
    """An elliptic instance whose mean-j2 refinement misses by ~15 m in osculating flight (seed 500)."""
    p = scenarios.sample("elliptic", seed=500, index=13)
    model = Model.build(p, "mean-j2")
    lin, safety = model.lin, model.safety
    sol = solve_scp(model, initial=solve_cvx(p, lin))
    assert sol.converged
    return p, model, safety, sol


def test_closure_brings_the_flown_miss_below_a_metre_and_the_clearance_to_the_model(refined):
    p, model, safety, sol = refined
    closed = osculating_closure(model, sol)
    before, after = closed.open_flown, closed.flown
    assert before.terminal_miss_m > MISS_TOL_M  # the case needs a round (else this tests nothing)
    assert closed.rounds >= 1 and closed.solution.converged
    assert after.terminal_miss_m < 1.0
    assert after.min_drift_margin_m > 0.0 and not after.drift_enters_koz
    # the flown clearance is now the model's own (within the trigger tolerance), not ~15 m below it
    assert (
        after.min_drift_margin_m
        >= model_margin(closed.safety, closed.solution.states, closed.solution.controls)
        - MARGIN_TOL_M
    )
    assert closed.solution.violations == 0  # on the biased model it was refined on
    assert (
        abs(closed.solution.cost - sol.cost) < 0.05 * sol.cost
    )  # a correction, not another trajectory


def test_a_re_solve_continues_the_refinement_and_reaches_what_starting_over_reaches(refined):
    """The round's re-solve continues from the refinement's own SCvx* state: far fewer iterations
    than SCvx* started over on the same biased problem, the same trajectory's cost and a flown
    miss as small."""
    from tradespace.optimize.closure import resolve

    p, model, safety, sol = refined
    lin = model.lin
    start = osculating_start(p.chief, p.x0, p.kind, p.j2)
    drift, arrival = biases(model, safety, sol, fly(p, lin, sol.controls, safety, start))
    job = (model.biased(p.xf - arrival, drift), sol)
    continued = resolve(job)
    over = solve_scp(job[0], initial=sol)
    assert continued.converged and over.converged
    assert continued.iterations <= 10 and 2 * continued.iterations < over.iterations
    # within 0.3 %: SCvx* stops where a step gains < ε, so runs from different states stop a
    # little apart (here 0.2 %, the restart lower)
    assert continued.cost == pytest.approx(over.cost, rel=3e-3)
    assert fly(p, lin, continued.controls, safety, start).assess(p, safety).terminal_miss_m < 1.0


def test_a_continued_re_solve_that_fails_is_started_over(refined, monkeypatch):
    """Where continuing from the refinement's state does not converge (a trust radius shrunk to
    1e-4 with a large weight stalled Clarabel on elliptic #94 of seed 1000), the round's re-solve
    starts SCvx* over: a converged result, both runs' time counted."""
    from tradespace.optimize import closure

    p, model, safety, sol = refined
    lin = model.lin
    start = osculating_start(p.chief, p.x0, p.kind, p.j2)
    drift, arrival = biases(model, safety, sol, fly(p, lin, sol.controls, safety, start))
    job = (model.biased(p.xf - arrival, drift), sol)
    calls = []

    def stalls_when_continued(*args, resume=None, **kw):
        calls.append(resume)
        out = solve_scp(*args, resume=resume, **kw)
        if resume is not None:
            out.status, out.converged = "solver_failure", False
        return out

    monkeypatch.setattr(closure, "solve_scp", stalls_when_continued)
    got = closure.resolve(job)
    assert [c is None for c in calls] == [False, True]  # continued first, then started over
    assert got.converged and got.status == "converged"
    over = solve_scp(job[0], initial=sol)
    assert got.cost == pytest.approx(over.cost, rel=1e-12) and got.runtime_s > over.runtime_s * 0.5


def test_biases_are_flown_minus_model_and_the_biased_gradients_match_differences(refined):
    p, model, safety, sol = refined
    path = fly(p, model.lin, sol.controls, safety)
    drift, arrival = biases(model, safety, sol, path)
    assert drift.shape == (safety.n_constrained, safety.tau.shape[0], 3) and arrival.shape == (6,)
    biased = safety.with_bias(drift)
    # with the bias, the model's drift positions are the flown ones (at the model's epochs)
    np.testing.assert_allclose(
        biased.positions(sol.states, sol.controls), path.drift_at_model_epochs(), atol=1e-6
    )
    # h_{k,i} depends on (x_k, u_k) only: a control perturbation moves it by ε ∂h/∂u_k · d_k
    epochs = biased.evaluate(sol.states, sol.controls).worst_epoch
    value, _, gu = biased.linearize(sol.states, sol.controls, epochs)
    d = np.random.default_rng(0).normal(size=sol.controls.shape)
    eps = 1e-6  # m/s (central: the Gates covariance curves on the scale of σ_m1 = 2 mm/s)
    kk = np.arange(biased.n_constrained)
    up, down = (
        biased.values(sol.states, sol.controls + s * eps * d)[kk, epochs] for s in (1.0, -1.0)
    )
    predicted = eps * np.einsum("kj,kj->k", gu, d[biased.steps])
    # Σ's dependence on u_k is part of the gradient
    np.testing.assert_allclose(0.5 * (up - down), predicted, atol=1e-4 * np.abs(predicted).max())
    assert np.all(np.isfinite(value))
    with pytest.raises(ValueError, match="position bias must have shape"):
        safety.with_bias(drift[:, :3])


def test_a_flight_that_shows_no_model_error_costs_no_round():
    p = scenarios.sample("leo", seed=500, index=0)
    model = Model.build(p, "mean-j2")
    sol = solve_scp(model, initial=solve_cvx(p, model.lin))
    closed = osculating_closure(model, sol, miss_tol_m=1e3, margin_tol_m=1e3)
    assert closed.rounds == 0 and closed.solution is sol and closed.flown == closed.open_flown


def test_flights_and_closures_batched_are_each_ones_own(refined):
    """A trade study's flights fly together (one start, mixed horizons): each path is the one its
    sequence flies alone, bit for bit (every body takes its own steps), and each closure ends where
    its own does."""
    p, model, safety, sol = refined
    lin = model.lin
    short = p.with_steps(p.n_steps - 3)
    model_s = Model.build(short, "mean-j2")
    lin_s, safety_s = model_s.lin, model_s.safety
    sol_s = solve_scp(model_s, initial=solve_cvx(short, lin_s))
    assert sol_s.converged
    start = osculating_start(p.chief, p.x0, p.kind, p.j2)
    flights = [
        (p, lin, sol.controls, safety),
        (short, lin_s, sol_s.controls, safety_s),
        (p, lin, np.zeros_like(sol.controls), safety),
    ]  # the last: a free drift
    paths = fly_batch(*[list(f) for f in zip(*flights)], start)
    for (q, lq, u, sq), batched in zip(flights, paths):
        alone = fly(q, lq, u, sq, start)
        np.testing.assert_array_equal(batched.final_rtn, alone.final_rtn)
        np.testing.assert_array_equal(batched.drift_rtn, alone.drift_rtn)  # over the whole drift
        np.testing.assert_array_equal(batched.controlled_ranges, alone.controlled_ranges)
        assert batched.controlled_ranges.shape == ((q.n_steps - 1) * 9,)
    items = [(model, sol), (model_s, sol_s)]
    both = osculating_closure_batch(items, start)
    for (m, s), c in zip(items, both):
        own = osculating_closure(m, s, start)
        assert c.rounds == own.rounds
        assert c.open_flown == own.open_flown and c.flown == own.flown
        assert c.solution.cost == own.solution.cost  # m/s
