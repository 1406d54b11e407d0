"""The convex relaxation: minimum-fuel rendezvous without passive safety.

    min Σ‖u_k‖₂  s.t.  x_{k+1} = Φ_k (x_k + Γ_k u_k),  x_1 = x_i,  x_N + Γ_N u_N = x_f,  ‖u_k‖₂ ≤ u_max

As an SOCP with epigraph variables t_k ≥ ‖u_k‖ and the linear bound t_k ≤ u_max (equivalent, and
it removes N cones). Its optimum is the lower bound the paper uses to initialize the RTG.
"""

from __future__ import annotations

import time

import numpy as np

from tradespace.dynamics import LinearDynamics
from tradespace.optimize import conic
from tradespace.optimize.result import Solution, control_cost
from tradespace.scenarios import Problem


def solve_cvx(problem: Problem, lin: LinearDynamics | None = None) -> Solution:
    """Solve the convex relaxation of ``problem`` (Clarabel, conic data assembled directly).

    ``lin`` may be passed to reuse a discretization. ``violations`` is left None here; the
    safety model evaluates it (``tradespace.optimize.safety``).
    """
    t_start = time.perf_counter()
    lin = problem.dynamics() if lin is None else lin
    layout = conic.Layout(problem.n_steps)
    q = np.zeros(layout.size)
    q[layout.t_index()] = 1.0
    zero = conic.Block.stack(
        [
            conic.dynamics_block(layout, problem.x0, lin.stm, lin.stm @ lin.cim[:-1]),
            conic.terminal_block(layout, problem.xf, lin.cim[-1]),
        ]
    )
    res = conic.solve(
        layout.size,
        q,
        zero,
        conic.control_bound_block(layout, problem.u_max),
        conic.epigraph_block(layout),
        problem.n_steps,
    )
    x, u, _, _ = layout.split(res.z)
    elapsed = time.perf_counter() - t_start
    return Solution(
        method="cvx",
        status=res.status,
        states=x.copy(),
        controls=u.copy(),
        cost=control_cost(u) if res.status.startswith("optimal") else float("nan"),
        runtime_s=elapsed,
        iterations=res.iterations,
        runtime_split={"setup": elapsed - res.solve_time_s, "solver": res.solve_time_s},
    )
