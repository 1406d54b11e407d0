"""Trajectory optimization: convex relaxation, chance-constrained passive safety, SCvx*.

    from tradespace import scenarios, optimize
    p = scenarios.sample("leo", seed=0, index=7)
    c = optimize.solve_cvx(p)                 # convex relaxation (no safety): the lower bound
    s = optimize.solve_scp(p, initial=c)      # SCvx*: passively safe under the chance constraint
"""

from tradespace.optimize.cvx import solve_cvx
from tradespace.optimize.result import Solution
from tradespace.optimize.scp import SCvxParams, solve_scp

__all__ = ["solve_cvx", "solve_scp", "Solution", "SCvxParams"]
