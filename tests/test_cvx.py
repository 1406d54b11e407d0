"""The convex relaxation against an independent CVXPY formulation, and its basic properties."""

import numpy as np
import pytest

from tradespace import scenarios
from tradespace.optimize.cvx import solve_cvx

pytest.importorskip("cvxpy")

from tradespace.optimize.reference import solve_cvx_cvxpy  # noqa: E402


@pytest.mark.parametrize(
    "scenario,index",
    [("leo", 0), ("leo", 3), ("leo", 11), ("elliptic", 0), ("elliptic", 5), ("elliptic", 9)],
)
def test_cvx_matches_cvxpy(scenario, index):
    p = scenarios.sample(scenario, seed=0, index=index)
    sol = solve_cvx(p)
    ref, _ = solve_cvx_cvxpy(p)
    assert sol.status == "optimal"
    assert sol.cost == pytest.approx(ref, rel=1e-6)


def test_cvx_solution_is_feasible_and_consistent():
    p = scenarios.sample("elliptic", seed=0, index=2)
    lin = p.dynamics()
    sol = solve_cvx(p, lin)
    np.testing.assert_allclose(lin.propagate(p.x0, sol.controls), sol.states, atol=1e-5)
    np.testing.assert_allclose(sol.states[-1] + lin.cim[-1] @ sol.controls[-1], p.xf, atol=1e-5)
    assert np.all(np.linalg.norm(sol.controls, axis=1) <= p.u_max + 1e-7)
    assert sol.cost == pytest.approx(np.linalg.norm(sol.controls, axis=1).sum(), rel=1e-9)


def test_tight_control_bound_raises_cost_and_impossible_one_is_infeasible():
    p = scenarios.sample("leo", seed=0, index=0)
    free = solve_cvx(p)
    umax = np.linalg.norm(free.controls, axis=1).max()
    d = p.to_dict()
    d["u_max"] = 0.6 * umax
    tight = solve_cvx(scenarios.Problem.from_dict(d))
    assert tight.status == "optimal" and tight.cost >= free.cost - 1e-9
    d["u_max"] = 1e-4
    assert solve_cvx(scenarios.Problem.from_dict(d)).status == "infeasible"
