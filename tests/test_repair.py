"""The safety repair: it keeps the arrival at the waypoint, never adds violation, and makes the
relaxation's (unsafe) trajectories passively safe for a few per cent of Δv."""

import numpy as np
import pytest

from tradespace import scenarios
from tradespace.optimize import solve_cvx
from tradespace.optimize.model import Model
from tradespace.optimize.repair import DV_CAP, MISS_TOL, _least_fuel_step, repair, sensitivities
from tradespace.optimize.result import control_cost


def _case(kind: str, index: int, fidelity: str = "linear"):
    p = scenarios.sample(kind, seed=77, index=index)
    model = Model.build(p, fidelity)
    return p, model.lin, model, solve_cvx(p, model.lin)


def _flown(model, controls):
    """States ``(N, 6)`` and arrival ``(6,)`` of ``controls`` on the model's trajectory model (the
    one its safety model drifts on): the LTV propagation (linear), the exact secular-J2 one (mean-j2)."""
    p, lin, exact = model.problem, model.lin, model.exact
    if exact is None:
        x = lin.propagate(p.x0, controls)
        return x, x[-1] + lin.cim[-1] @ controls[-1]
    x = exact.propagate(p.x0, controls)
    return x, exact.impulse(p.n_steps - 1, x[-1], controls[-1])


def test_sensitivities_are_the_ltv_propagation():
    """x = x_free + X u and the arrival A u + free arrival: the linear maps the repair moves
    controls with are the dynamics' own (a wrong index would repair another trajectory)."""
    p, lin, _, _ = _case("elliptic", 0)
    n = p.n_steps
    X, A = sensitivities(lin, n)
    u = np.random.default_rng(0).normal(scale=0.05, size=(n, 3))
    free = lin.propagate(p.x0, np.zeros((n, 3)))
    assert np.allclose(free + X @ u.ravel(), lin.propagate(p.x0, u), rtol=0, atol=1e-6)
    arrival = lambda c: lin.propagate(p.x0, c)[-1] + lin.cim[-1] @ c[-1]  # noqa: E731
    assert np.allclose(A @ u.ravel() + arrival(np.zeros((n, 3))), arrival(u), rtol=0, atol=1e-6)


@pytest.mark.parametrize(
    "kind,fidelity", [("elliptic", "linear"), ("elliptic", "mean-j2"), ("leo", "linear")]
)
def test_repair_makes_relaxations_safe_at_the_waypoint(kind, fidelity):
    """CVX's trajectories ignore the keep-out spheres (c₁ > 0 on most): repaired, they arrive at
    the waypoint on the safety model's own flight (the LTV model exactly; the exact secular-J2
    model within MISS_TOL, where CVX's own LTV solution misses it by 0.1–1.5 km), never violate
    more, most violate nothing, and cost at most DV_CAP times as much. (Seed 77, six instances: c₁
    52 → 1 elliptic, 51 → 12 on mean-j2, 67 → 5 LEO, 3 to 5 of the 5 that violate made safe; with
    h's linearization instead of the clearance φ's, 52 → 26, 51 → 35 on LTV states and 67 → 7.)"""
    before, after = [], []
    for index in range(6):
        p, lin, model, cvx = _case(kind, index, fidelity)
        safety = model.safety
        fixed = repair(model, cvx.controls)
        states, arrival = _flown(model, fixed.controls)
        assert np.allclose(fixed.states, states, rtol=0, atol=1e-6)
        assert np.max(np.abs(arrival - p.xf)) < (1e-3 if fidelity == "linear" else MISS_TOL)  # m
        assert fixed.c1_after == safety.evaluate(fixed.states, fixed.controls).c1
        if (
            fidelity == "linear"
        ):  # on the exact model the repair starts from CVX flown there and put on the waypoint
            assert fixed.c1_before == safety.evaluate(cvx.states, cvx.controls).c1
            ev0, ev1 = (
                safety.evaluate(s, c)
                for s, c in ((cvx.states, cvx.controls), (fixed.states, fixed.controls))
            )
            assert (
                np.maximum(ev1.worst, 0).sum()
                <= np.maximum(ev0.worst, 0).sum() * (1 + 1e-9) + 1e-12
            )
        assert fixed.c1_after <= fixed.c1_before
        assert control_cost(fixed.controls) <= DV_CAP * cvx.cost * (1 + 1e-9) + (
            0 if fidelity == "linear" else 0.05
        )
        before.append(fixed.c1_before)
        after.append(fixed.c1_after)
    assert (
        sum(b > 0 for b in before) >= 5
    )  # the case has something to repair (else this tests nothing)
    assert (
        sum(after) < 0.25 * sum(before) and sum(a == 0 for a, b in zip(after, before) if b > 0) >= 3
    )


def test_on_the_exact_model_the_repair_starts_on_the_waypoint():
    """The LTV solution flown on the exact secular-J2 model misses the waypoint by hundreds of
    metres; the repair first closes that miss (Newton steps on the exact arrival), so the
    trajectory it reports, and the refinement starts from, is the one the controls fly."""
    for index in range(3):
        p, lin, model, cvx = _case("elliptic", index, "mean-j2")
        _, miss_before = _flown(model, cvx.controls)
        assert np.max(np.abs(miss_before - p.xf)) > 50.0  # m: the mismatch the closing is for
        fixed = repair(model, cvx.controls, rounds=0, polish=0)
        states, arrival = _flown(model, fixed.controls)
        assert np.allclose(fixed.states, states, rtol=0, atol=1e-6)
        assert np.max(np.abs(arrival - p.xf)) < MISS_TOL / 10
        assert control_cost(fixed.controls) == pytest.approx(
            cvx.cost, rel=0.05
        )  # a correction, not a new plan


def test_a_safe_trajectory_is_only_made_cheaper():
    """Nothing violated: the polish may lower the Δv, never adds a violation or leaves the
    waypoint; without the polish the same controls come back, no round taken (a repair never
    re-plans a safe trajectory)."""
    for index in range(20):
        p, lin, model, cvx = _case("elliptic", index)
        fixed = repair(model, cvx.controls)
        if fixed.c1_after == 0 and fixed.rounds > 0:
            again = repair(model, fixed.controls)
            assert again.c1_before == 0 and again.c1_after == 0
            assert control_cost(again.controls) <= control_cost(fixed.controls)
            assert np.max(np.abs(_flown(model, again.controls)[1] - p.xf)) < 1e-3
            kept = repair(model, fixed.controls, polish=0)
            assert kept.rounds == 0 and np.array_equal(kept.controls, fixed.controls)
            return
    pytest.fail("no instance was repaired to c1 = 0 (the case tests nothing)")


def test_the_polish_lowers_the_dv_of_a_trajectory_that_was_safe_from_the_start():
    """A trajectory with no violation gets the least-fuel polish too, not only a repaired one: a
    safe trajectory padded with wasted Δv (a perturbation in the null space of the arrival map, so
    still on the waypoint) and still safe is made cheaper, stays safe and stays on the waypoint."""
    rng = np.random.default_rng(5)
    for index in range(20):
        p, lin, model, cvx = _case("elliptic", index)
        fixed = repair(model, cvx.controls)
        if fixed.c1_after != 0:
            continue
        _, A = sensitivities(lin, p.n_steps)
        w = rng.normal(scale=0.005, size=A.shape[1])
        w -= np.linalg.pinv(A) @ (A @ w)  # no change of the arrival
        padded = fixed.controls + w.reshape(-1, 3)
        start = repair(model, padded, polish=0)
        if start.c1_before != 0 or control_cost(padded) < control_cost(fixed.controls) + 0.1:
            continue
        polished = repair(model, padded)
        assert polished.c1_before == 0 and polished.c1_after == 0 and polished.rounds > 0
        added = control_cost(padded) - control_cost(fixed.controls)
        assert control_cost(polished.controls) < control_cost(padded) - 0.5 * added
        states, arrival = _flown(model, polished.controls)
        assert np.max(np.abs(arrival - p.xf)) < 1e-3
        return
    pytest.fail("no padded safe instance (the case tests nothing)")


def test_the_pipeline_delivers_the_repaired_rollout():
    """pipeline.run's ART is the closed rollout after the repair (on the pipeline's safety model),
    never more violated, at the waypoint; with ``Stages(repair=False)`` it is the closed rollout
    itself. The closed rollout's Δv is recorded either way; the repair's time is added to ART's."""
    from tradespace.mission import pipeline
    from tradespace.model.checkpoint import load
    from tradespace.optimize.repair import repaired_solution

    problems = [scenarios.sample("elliptic", seed=77, index=i) for i in range(4)]
    ckpt = load("models/elliptic")
    plain = pipeline.run(problems, ckpt, pipeline.Stages(repair=False, fidelity="linear")).outcomes
    fixed = pipeline.run(problems, ckpt, pipeline.Stages(fidelity="linear")).outcomes
    for a, b in zip(plain, fixed):
        assert (
            a.art.cost == a.art_closed_dv == b.art_closed_dv
        )  # the same closed rollout under both
        assert b.art.cost == pytest.approx(control_cost(b.art.controls), rel=1e-12)
        assert b.result("art").c1 <= a.result("art").c1
        again = repaired_solution(a.model, a.art)
        assert np.array_equal(again.controls, b.art.controls) and again.runtime_s > a.art.runtime_s
        arrival = b.art.states[-1] + b.model.lin.cim[-1] @ b.art.controls[-1]
        assert np.max(np.abs(arrival - b.problem.xf)) < 1e-3
    assert sum(b.result("art").c1 for b in fixed) < sum(a.result("art").c1 for a in plain)


def test_the_polish_step_is_the_least_fuel_socp():
    """The polish's SOCP (built as arrays for Clarabel) against the same problem stated in CVXPY:
    min Σ‖u_j‖ at the waypoint, linear rows held, inside the box trust region."""
    cp = pytest.importorskip("cvxpy")
    p, lin, _, cvx = _case("elliptic", 1)
    n = p.n_steps
    _, A = sensitivities(lin, n)
    v = cvx.controls.ravel() + np.random.default_rng(2).normal(
        scale=0.02, size=3 * n
    )  # burns at every epoch: not least fuel
    b = A @ v
    C = np.random.default_rng(3).normal(size=(5, 3 * n))
    d = C @ v + 0.01
    radius = 0.3 * np.abs(v).max()
    got = _least_fuel_step(A, b, C, d, v, radius)
    u = cp.Variable(3 * n)
    prob = cp.Problem(
        cp.Minimize(cp.sum(cp.norm(cp.reshape(u, (n, 3), order="C"), axis=1))),
        [A @ u == b, C @ u <= d, cp.abs(u - v) <= radius],
    )
    prob.solve(solver=cp.CLARABEL)
    assert got is not None
    fuel = lambda w: np.linalg.norm(w.reshape(n, 3), axis=1).sum()  # noqa: E731
    assert fuel(got) == pytest.approx(prob.value, rel=1e-6)
    assert fuel(got) < fuel(v)
    assert (
        np.max(np.abs(A @ got - b)) < 1e-6
        and np.all(C @ got <= d + 1e-7)
        and np.all(np.abs(got - v) <= radius + 1e-7)
    )


def test_the_polish_lowers_the_fuel_and_keeps_the_trajectory_safe():
    """With the least-fuel polish, each repaired trajectory that reached c₁ = 0 costs no more
    than without it, is still violation-free at the waypoint, and together they cost less."""
    saved = 0.0
    for index in range(6):
        p, lin, model, cvx = _case("leo", index)
        plain, polished = (repair(model, cvx.controls, polish=k) for k in (0, 4))
        if plain.c1_after != 0:
            continue
        assert polished.c1_after == 0
        arrival = polished.states[-1] + lin.cim[-1] @ polished.controls[-1]
        assert np.max(np.abs(arrival - p.xf)) < 1e-3
        assert control_cost(polished.controls) <= control_cost(plain.controls) * (1 + 1e-12)
        saved += control_cost(plain.controls) - control_cost(polished.controls)
    assert saved > 0.0


def test_a_linearization_outside_the_exact_model_ends_the_repair_instead_of_raising():
    """Elliptic test scenario 862 (seed 1000, a near-circular chief, e = 0.001): the repaired
    trajectory's mean-j2 Jacobian, by central differences, crosses the servicer's e = 0 and raised
    out of the whole evaluation. The repair now stops there and ART-SCP runs from what it reached."""
    from tradespace.evaluation.sources import ScenarioSource
    from tradespace.mission import pipeline
    from tradespace.model.checkpoint import load

    problem = ScenarioSource("elliptic", 1000).problem(862)
    (out,) = pipeline.run(
        [problem], load("models/elliptic"), pipeline.Stages(art_scp=True)
    ).outcomes
    assert out.error is None and out.art is not None and out.art_scp is not None
    states, arrival = _flown(out.model, out.art.controls)
    assert np.allclose(out.art.states, states, rtol=0, atol=1e-6)
    assert np.max(np.abs(arrival - problem.xf)) < MISS_TOL
