"""CVX → ART → SCvx* on a batch of problems: the one pipeline behind `solve`, `pareto`, `sweep` and `evaluate`.

For every problem: its dynamics and passive-safety model, the convex relaxation (CVX), and, where
CVX solved and a checkpoint is given, the ART rollout (all such problems in ONE batched rollout,
RTG₀ = the CVX optimum; each closed trajectory then safety-repaired) and optionally SCvx* from the rollout (ART-SCP) and from the relaxation
(CVX-SCP). Every solution that ran also comes as a :class:`MethodResult` record (c₁ filled in)
in ``Outcome.results``: the form every report is built from. A problem whose dynamics cannot be
built (or are not finite: singular elements) gets an ``error`` and nothing else; it never stops
the others.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from tradespace.dynamics import LinearDynamics
from tradespace.optimize import solve_cvx, solve_scp
from tradespace.optimize.repair import repaired_solution
from tradespace.optimize.result import MethodResult, Solution
from tradespace.optimize.safety import SafetyModel
from tradespace.scenarios import Problem

METHODS = ("cvx", "art", "art_scp", "cvx_scp")
DEFAULT_FIDELITY = "mean-j2"  # what every command a user runs refines on (the dataset keeps "linear")


@dataclass
class Outcome:
    """One problem through the pipeline. Methods not run (or not reachable: CVX failed) are None.

    results: the record of each method that ran, keyed by name (``METHODS``); art_raw_dv: the
    rollout's own Σ‖Δv‖ before its terminal closing, m/s; art_terminal_error: its terminal miss
    before closing, m; art_closed_dv: its Σ‖Δv‖ after the closing and before the safety repair, m/s.
    """

    problem: Problem
    lin: LinearDynamics | None = None
    safety: SafetyModel | None = None
    cvx: Solution | None = None
    art: Solution | None = None
    art_raw_dv: float | None = None
    art_closed_dv: float | None = None
    art_terminal_error: float | None = None
    art_closed: Solution | None = None  # the closed rollout before its safety repair: ART-SCP's second start
    art_scp: Solution | None = None
    cvx_scp: Solution | None = None
    error: str | None = None
    results: dict[str, MethodResult] = field(default_factory=dict)

    def result(self, method: str) -> MethodResult | None:
        """The record of ``method`` ("cvx", "art", "art_scp", "cvx_scp"), None if it did not run."""
        return self.results.get(method)

    def record(self, method: str, sol: Solution, trajectory: bool, safety: SafetyModel | None = None,
               count: bool = True) -> None:
        """Keep ``sol`` as ``method``'s solution and its record (c₁ on ``safety``, default this
        outcome's model; the osculating closure passes the biased model it refined on; none
        without ``count``)."""
        setattr(self, method, sol)
        self.results[method] = MethodResult.of(sol, self.safety if safety is None else safety, trajectory, count)

    def adopt_art(self, closed: Solution, repaired: Solution, trajectory: bool) -> float:
        """Keep ``repaired`` (the safety repair of the closed rollout ``closed``) as ART's answer and
        ``closed`` as ART-SCP's second start; returns the repair's wall time in s (part of ART's)."""
        self.art_closed = closed
        self.record("art", repaired, trajectory)
        return repaired.runtime_s - closed.runtime_s


def run(problems: list[Problem], ckpt=None, art_scp: bool = False, cvx_scp: bool = False,
        precision: str = "fp32", trajectories: bool = True,
        fidelity: str = DEFAULT_FIDELITY, cvx_c1: bool = True, repair_art: bool = True) -> tuple[list[Outcome], float]:
    """The pipeline on ``problems``; returns (outcomes in order, the wall time of ART in s: the batched
    rollout and its safety repairs).

    ``ckpt``: a loaded :class:`tradespace.model.checkpoint.Checkpoint`, or None for no ART (then
    ``art_scp`` has nothing to refine). ``trajectories``: keep states and controls in the records
    (a catalog sweep drops them: it reports costs only). ``fidelity``: the model SCvx* refines on
    and c₁ is counted on (``mean-j2``, the exact secular-J2 drift and dynamics, or ``linear``, the
    paper's LTV model); CVX and the ART rollout always use the LTV model they were built on.
    ``cvx_c1``: count the relaxation's c₁ too (a catalog sweep reports ART's only). Problems that
    share a chief (the flight times of one target) share one discretization and one safety model,
    cut to each horizon. ``repair_art``: ART's answer is its closed rollout after the safety repair
    (:mod:`tradespace.optimize.repair`, on the same safety model: the rollout's terminal closing
    breaks most of its passive safety, the repair restores it at the waypoint); ART-SCP starts
    from that, and once more from the closed rollout where that does not converge (:func:`refine`).
    False: the closed rollout as it is (ablations), ART-SCP from it alone.
    """
    outcomes = relax(problems, trajectories, fidelity, cvx_c1)
    batch_s = 0.0 if ckpt is None else add_art(outcomes, ckpt, precision, trajectories, repair_art)
    ok = [o for o in outcomes if o.cvx is not None and o.cvx.ok]
    for o in ok:
        if cvx_scp:
            o.record("cvx_scp", refine(o.problem, o.lin, o.safety, o.cvx, "cvx_scp"), trajectories)
        if art_scp and o.art is not None:
            o.record("art_scp", refine(o.problem, o.lin, o.safety, o.art, "art_scp", o.art_closed), trajectories)
    return outcomes, batch_s


def relax(problems: list[Problem], trajectories: bool = True, fidelity: str = DEFAULT_FIDELITY,
          cvx_c1: bool = True) -> list[Outcome]:
    """:func:`run`'s first stage: each problem's dynamics, safety model and convex relaxation (the
    outcomes in order; a problem whose dynamics cannot be built gets its ``error``). A caller may
    start CVX-SCP from here while :func:`add_art` runs (`pareto` does, on its workers)."""
    outcomes = [Outcome(p) for p in problems]
    dynamics, models = _per_chief(problems, fidelity)
    for o in outcomes:
        try:
            o.lin = dynamics(o.problem)
            if not (np.all(np.isfinite(o.lin.stm)) and np.all(np.isfinite(o.lin.cim))):
                raise ValueError("non-finite relative dynamics (singular elements)")
            o.safety = models(o.problem, o.lin)
        except (ValueError, np.linalg.LinAlgError) as exc:
            o.error, o.lin, o.safety = str(exc), None, None
            continue
        o.record("cvx", solve_cvx(o.problem, o.lin), trajectories, count=cvx_c1)
    return outcomes


def add_art(outcomes: list[Outcome], ckpt, precision: str = "fp32", trajectories: bool = True,
            repair_art: bool = True) -> float:
    """:func:`run`'s second stage, on :func:`relax`'s outcomes: :func:`roll_out`, then each closed
    rollout safety-repaired (``repair_art``) and recorded as "art". Returns the wall time of ART in
    s: the rollout and its repairs."""
    ok = [o for o in outcomes if o.cvx is not None and o.cvx.ok]
    closed, batch_s = roll_out(ok, ckpt, precision)
    for o, sol in zip(ok, closed):
        if repair_art:  # ART's answer is the repaired trajectory; its time includes the repair
            batch_s += o.adopt_art(sol, repaired_solution(o.problem, o.lin, o.safety, sol), trajectories)
        else:
            o.record("art", sol, trajectories)
    return batch_s


def roll_out(outcomes: list[Outcome], ckpt, precision: str = "fp32") -> tuple[list[Solution], float]:
    """One batched ART rollout over ``outcomes`` (each with a solved CVX: RTG₀ = its optimum):
    their closed rollouts, in order, and the rollout's wall time in s. Fills each outcome's
    ``art_raw_dv``, ``art_terminal_error`` and ``art_closed_dv``; the caller repairs and records
    (:func:`add_art` here; `pareto` repairs on its workers)."""
    if not outcomes:
        return [], 0.0
    from tradespace.model.rollout import rollout

    roll = rollout(ckpt, [o.problem for o in outcomes], np.array([o.cvx.cost for o in outcomes]),
                   [o.lin for o in outcomes], precision=precision)
    closed = []
    for b, o in enumerate(outcomes):
        sol = roll.solution(b)
        o.art_raw_dv, o.art_terminal_error = float(roll.dv_raw[b]), float(roll.terminal_error[b])
        o.art_closed_dv = sol.cost
        closed.append(sol)
    return closed, roll.runtime_s


def _per_chief(problems: list[Problem], fidelity: str):
    """Two functions, problem → its LinearDynamics and (problem, lin) → its SafetyModel, that
    build one of each per chief (the longest horizon's) and cut it to the shorter horizons: the
    flight times of one target share everything but N, and step k depends only on t_k."""
    longest: dict[tuple, Problem] = {}
    for p in problems:
        key = _chief_key(p)
        if key not in longest or p.n_steps > longest[key].n_steps:
            longest[key] = p
    lins: dict[tuple, LinearDynamics] = {}
    built: dict[tuple, SafetyModel] = {}

    def dynamics(p: Problem) -> LinearDynamics:
        key = _chief_key(p)
        if key not in lins:
            lins[key] = longest[key].dynamics()
        return lins[key].prefix(p.n_steps)

    def model(p: Problem, lin: LinearDynamics) -> SafetyModel:
        key = _chief_key(p)
        if key not in built:
            built[key] = SafetyModel.build(longest[key], dynamics(longest[key]), fidelity=fidelity)
        return built[key] if built[key].n_steps == p.n_steps else built[key].prefix(p, lin)

    return dynamics, model


def _chief_key(p: Problem) -> tuple:
    return (tuple(p.chief.as_array().round(12)), p.dt, p.kind, p.j2, p.safety, p.uncertainty)


def refine(problem: Problem, lin: LinearDynamics, safety: SafetyModel, initial: Solution, method: str,
           second: Solution | None = None) -> Solution:
    """SCvx* from ``initial`` on ``safety``'s model, the solution named ``method`` ("art_scp", "cvx_scp");
    where it does not converge and a ``second`` start is given, SCvx* once more from that one. The
    second run's solution is returned if it converged (``restarted`` set), else the first's; either
    way with the iterations and the wall time of both runs, so a restart costs what it costs.

    Why ART-SCP restarts from the closed rollout (before its safety repair): SCvx* stops where its
    linearization cannot make progress, and which starts that happens from is close to chance. On
    the validation scenarios (seed 4242, 300 each, docs/model.md) no scenario where ART-SCP failed
    from the repaired rollout failed from the closed rollout too in elliptic and debris (9 and 1
    failures), and 2 of 4 in LEO. The relaxation has one solution, so CVX-SCP has no second start."""
    sol = solve_scp(problem, initial=initial, lin=lin, safety=safety)
    if not sol.converged and second is not None:
        again = solve_scp(problem, initial=second, lin=lin, safety=safety)
        total = {"iterations": sol.iterations + again.iterations, "runtime_s": sol.runtime_s + again.runtime_s}
        sol = replace(again, restarted=True, **total) if again.converged else replace(sol, **total)
    sol.method = method
    return sol
