"""An independent CVXPY formulation of the convex relaxation, for checks and baselines only.

Written one constraint per step, the way the public ART code does it: the tests compare
:func:`tradespace.optimize.solve_cvx` against it, and ``benchmarks/bench_optimize.py`` times it as
the baseline. Needs the ``test`` extra (cvxpy).
"""

from __future__ import annotations

import numpy as np

from tradespace.scenarios import Problem


def solve_cvx_cvxpy(problem: Problem) -> tuple[float, np.ndarray]:
    """(optimal Σ‖u_k‖ in m/s, controls (N, 3) m/s) of the convex relaxation, built and solved by CVXPY.

    States are in km inside (x = 1000·x̃): in metres the problem is poorly scaled for CVXPY's
    canonicalization and its optimum drifts by ~1e-6 relative with the solver tolerance.
    """
    import cvxpy as cp

    lin = problem.dynamics()
    n = problem.n_steps
    x = 1e3 * cp.Variable((n, 6))
    u = cp.Variable((n, 3))
    cons = [x[0] == problem.x0, x[n - 1] + lin.cim[n - 1] @ u[n - 1] == problem.xf]
    cons += [x[k + 1] == lin.stm[k] @ (x[k] + lin.cim[k] @ u[k]) for k in range(n - 1)]
    cons += [cp.norm(u[k], 2) <= problem.u_max for k in range(n)]
    prob = cp.Problem(cp.Minimize(sum(cp.norm(u[k], 2) for k in range(n))), cons)
    prob.solve(solver=cp.CLARABEL)
    return float(prob.value), np.asarray(u.value)
