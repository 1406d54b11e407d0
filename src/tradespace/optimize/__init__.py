"""Trajectory optimization: convex relaxation, chance-constrained passive safety, SCvx*.

from tradespace import scenarios, optimize
p = scenarios.sample("leo", seed=0, index=7)
m = optimize.Model.build(p)               # the problem's models (fidelity "mean-j2")
c = optimize.solve_cvx(p, m.lin)          # convex relaxation (no safety): the lower bound
s = optimize.solve_scp(m, initial=c)      # SCvx*: passively safe under the chance constraint
"""

from tradespace.optimize.cvx import solve_cvx
from tradespace.optimize.model import Model
from tradespace.optimize.result import Solution
from tradespace.optimize.scp import SCvxParams, solve_scp

__all__ = ["solve_cvx", "solve_scp", "Model", "Solution", "SCvxParams"]
