"""CVX → ART → SCvx* on a batch of problems: the one pipeline behind `pareto`, `sweep` and `evaluate`.

For every problem: its dynamics and passive-safety model, the convex relaxation (CVX), and, where
CVX solved, the ART rollout (all such problems in ONE batched rollout, RTG₀ = the CVX optimum) and
optionally SCvx* from the rollout (ART-SCP) and from the relaxation (CVX-SCP). Every returned
solution carries its c₁ in ``Solution.violations``. A problem whose dynamics cannot be built (or are
not finite: singular elements) gets an ``error`` and nothing else; it never stops the others.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tradespace.dynamics import LinearDynamics
from tradespace.optimize import solve_cvx, solve_scp
from tradespace.optimize.result import Solution
from tradespace.optimize.safety import SafetyModel
from tradespace.scenarios import Problem


@dataclass
class Outcome:
    """One problem through the pipeline. Methods not run (or not reachable: CVX failed) are None.

    art_raw_dv: the rollout's own Σ‖Δv‖ before its terminal closing, m/s; art_terminal_error: its
    terminal miss before closing, m.
    """

    problem: Problem
    lin: LinearDynamics | None = None
    safety: SafetyModel | None = None
    cvx: Solution | None = None
    art: Solution | None = None
    art_raw_dv: float | None = None
    art_terminal_error: float | None = None
    art_scp: Solution | None = None
    cvx_scp: Solution | None = None
    error: str | None = None


def _with_c1(sol: Solution, safety: SafetyModel) -> Solution:
    if sol.violations is None and sol.ok:
        sol.violations = int(safety.evaluate(sol.states, sol.controls).c1)
    return sol


def run(problems: list[Problem], ckpt, art_scp: bool = False, cvx_scp: bool = False,
        precision: str = "fp32") -> tuple[list[Outcome], float]:
    """The pipeline on ``problems`` with the checkpoint ``ckpt``; returns (outcomes in order, the
    batched rollout's wall time in s)."""
    from tradespace.model.rollout import rollout

    outcomes = [Outcome(p) for p in problems]
    for o in outcomes:
        try:
            o.lin = o.problem.dynamics()
            if not (np.all(np.isfinite(o.lin.stm)) and np.all(np.isfinite(o.lin.cim))):
                raise ValueError("non-finite relative dynamics (singular elements)")
            o.safety = SafetyModel.build(o.problem, o.lin)
        except (ValueError, np.linalg.LinAlgError) as exc:
            o.error, o.lin, o.safety = str(exc), None, None
            continue
        o.cvx = _with_c1(solve_cvx(o.problem, o.lin), o.safety)
    ok = [o for o in outcomes if o.cvx is not None and o.cvx.ok]
    if not ok:
        return outcomes, 0.0
    roll = rollout(ckpt, [o.problem for o in ok], np.array([o.cvx.cost for o in ok]), [o.lin for o in ok],
                   precision=precision)
    for b, o in enumerate(ok):
        o.art = _with_c1(roll.solution(b), o.safety)
        o.art_raw_dv, o.art_terminal_error = float(roll.dv_raw[b]), float(roll.terminal_error[b])
        if cvx_scp:
            o.cvx_scp = _refined(o, o.cvx, "cvx_scp")
        if art_scp:
            o.art_scp = _refined(o, o.art, "art_scp")
    return outcomes, roll.runtime_s


def _refined(o: Outcome, initial: Solution, method: str) -> Solution:
    sol = solve_scp(o.problem, initial=initial, lin=o.lin, model=o.safety)
    sol.method = method
    return _with_c1(sol, o.safety)
