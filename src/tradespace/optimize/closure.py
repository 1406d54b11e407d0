"""The osculating closure: SCvx* corrected by its own two-body + J2 flight where that flight
shows the model's residual error.

The refinement model (fidelity ``mean-j2``: exact secular J2, first-order short-period map at the
burns) still differs from the real dynamics by J2's higher-order terms. Flown through two-body + J2,
its solutions miss the waypoint by metres to tens of metres on eccentric chiefs, and a drift's
closest approach moves by as much: enough, where the chance constraint's 3σ term leaves only a few
metres of mean clearance, to enter the keep-out zone (measured, docs/optimization.md).

The closure flies the converged solution, takes the flown-minus-model offsets as constant biases
of the model and solves again from it:

* every drift position r_{k,i} gets b_{k,i} = flown − model (RTN, m; ``SafetyModel.position_bias``),
  so the chance constraint holds about the flown mean drift;
* the arrival gets b_T = Ψ_N⁻¹(flown − waypoint) − (model arrival − x_f) (a·ROE, m), applied as
  the shifted target x_f − b_T, so the flown miss goes to the model's own.

The biases are model errors: they change slowly with the controls, so the fixed point is reached
in a round or two (each round: one flight, ~0.5 s, and SCvx* continued from where the
refinement's own run stopped: ``resolve_one``). A round runs only
when the last flight shows the error (a terminal miss above ``miss_tol_m`` or a drift closer to its
sphere than the model says by more than ``margin_tol_m``); a flight that shows none ends it, so
on most problems the closure costs the one flight the osculating check makes anyway. A round is
kept only if its own flight shows less error (the larger of miss/miss_tol_m and margin loss/
margin_tol_m): a re-solve can land on another local optimum, whose error the biases (measured
on the old trajectory) do not describe (seen: a 19 m miss became 64 m), and a re-solve that does
not converge is discarded; either ends the closure with the last kept solution.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from tradespace.dynamics import LinearDynamics
from tradespace.flight import FlownPath, NonlinearCheck, fly_batch, osculating_start
from tradespace.optimize.result import Solution
from tradespace.optimize.safety import SafetyModel
from tradespace.optimize.scp import solve_scp
from tradespace.scenarios import Problem

MISS_TOL_M = 5.0  # m: a flown terminal miss above this starts a round
MARGIN_TOL_M = 5.0  # m: a flown drift margin this much below the model's (mean) margin starts one (≈ 20 % of a typical 3σ term)
ROUNDS = 2  # rounds at most (measured: one brings the miss below a metre)


@dataclass
class Closed:
    """A refinement after the closure: the solution, the model it was last refined on (the
    biased SafetyModel; c₁ is counted on it), its flight (:class:`NonlinearCheck`), the number
    of closure rounds that ran (0: the first flight showed no model error worth a round) and the
    flight before them."""

    solution: Solution
    safety: SafetyModel
    flown: NonlinearCheck
    rounds: int
    open_flown: NonlinearCheck  # the flight of the solution as given, before any round


def model_margin(safety: SafetyModel, states: np.ndarray, controls: np.ndarray) -> float:
    """Smallest mean clearance of the model's drifts to their active spheres, m (no 3σ term)."""
    r = safety.positions(states, controls)
    return float((np.linalg.norm(r, axis=-1) - safety.radius[:, None]).min())


def biases(problem: Problem, lin: LinearDynamics, safety: SafetyModel, sol: Solution,
           path: FlownPath) -> tuple[np.ndarray, np.ndarray]:
    """(drift position bias ``(K, M, 3)`` m, arrival bias ``(6,)`` a·ROE m) of ``sol`` from its
    flight ``path``: flown minus the model without bias (so repeated rounds do not accumulate)."""
    plain = safety.with_bias(None)
    drift = path.drift_at_model_epochs() - plain.positions(sol.states, sol.controls)
    exact = safety.exact
    n = problem.n_steps
    if exact is None:
        arrival = sol.states[-1] + lin.cim[-1] @ sol.controls[-1]
    else:
        arrival = exact.impulse(n - 1, sol.states[-1], sol.controls[-1])
    flown_roe = np.linalg.solve(lin.psi[-1], path.final_rtn - path.target_rtn)  # flown miss as a·ROE
    return drift, flown_roe - (arrival - problem.xf)


def close(problem: Problem, lin: LinearDynamics, safety: SafetyModel, sol: Solution, start=None,
          rounds: int = ROUNDS, miss_tol_m: float = MISS_TOL_M, margin_tol_m: float = MARGIN_TOL_M) -> Closed:
    """Fly ``sol`` (a refinement of ``problem`` on ``safety``) and, while the flight shows the
    model's error and rounds are left, re-solve on the model biased by it (module docstring).
    ``start``: the problem's ``flight.osculating_start`` if already computed. A round whose SCvx*
    does not converge is discarded: the last converged solution stands. :func:`close_batch` of one."""
    if start is None:
        start = osculating_start(problem.chief, problem.x0, problem.kind, problem.j2)
    return close_batch([(problem, lin, safety, sol)], start, rounds=rounds, miss_tol_m=miss_tol_m,
                       margin_tol_m=margin_tol_m)[0]


Resolve = Callable[[list[tuple[Problem, LinearDynamics, SafetyModel, Solution]]], list[Solution]]


def resolve_one(job: tuple[Problem, LinearDynamics, SafetyModel, Solution]) -> Solution:
    """One re-solve of a round: SCvx* of (target problem, lin, biased model, warm start), continued
    from where the warm start's own SCvx* stopped (its multipliers, weight, trust radius and
    scaling: ``Solution.scvx_state``; None: started over). The biases move the optimum by
    metres, so SCvx* started over (w = 10, r = 0.5) would spend 16–29 iterations walking back;
    continued it takes 3–7 (the representative study's six CVX-SCP refinements, each re-solved on
    its own flight's biases: 0.18–0.44 s against 0.68–1.63 s, flown terminal miss ≤ 0.01 m against
    ≤ 0.21 m, the same Δv within 0.007 m/s; docs/mission.md).

    Where the continued run does not converge, SCvx* is started over on the same problem (the
    paper's w and r) and the two runtimes add up. The state where a run stopped can be a poor
    start for the biased problem: a trust radius shrunk to 1e-4 with a weight of 1e3, where the
    biases move the optimum by tens of metres. Clarabel then stalled on the first subproblem
    ("insufficient progress") on elliptic scenario 94 of seed 1000, and its flown drift entered
    the keep-out zone by 33 m; started over, it converges in 19 iterations."""
    target, lin, biased, sol = job
    out = solve_scp(target, initial=sol, lin=lin, safety=biased, resume=sol.scvx_state)
    if out.converged or sol.scvx_state is None:
        return out
    again = solve_scp(target, initial=sol, lin=lin, safety=biased)
    again.runtime_s += out.runtime_s
    return again


def _resolve_here(jobs) -> list[Solution]:
    """A round's re-solves one after another, in this process."""
    return [resolve_one(job) for job in jobs]


@dataclass
class _Item:
    """Where one refinement's closure stands: its solution and the model it was refined on, the
    rounds done, its last flight and that flight's error (in tolerance units), the runtime so far."""

    solution: Solution
    model: SafetyModel
    rounds: int
    path: FlownPath
    flown: NonlinearCheck
    error: float
    runtime_s: float


def close_batch(items: list[tuple[Problem, LinearDynamics, SafetyModel, Solution]], start, rounds: int = ROUNDS,
                miss_tol_m: float = MISS_TOL_M, margin_tol_m: float = MARGIN_TOL_M,
                resolve: Resolve = _resolve_here) -> list[Closed]:
    """:func:`close` of several refinements that share one osculating ``start`` (a trade study's
    flight times and methods), their flights flown together in each round (:func:`tradespace.flight.fly_batch`).
    ``items``: (problem, lin, safety, converged solution) each. ``resolve``: runs a round's re-solves,
    (target problem, lin, biased model, warm start) → solution each, in order (default here, one
    after another; a trade study passes its process pool). Each item's rounds are exactly
    :func:`close`'s; the results do not depend on what is batched with it."""

    def error(flight: NonlinearCheck, model: SafetyModel, s: Solution) -> float:
        """The flight's model error in units of the tolerances (≤ 1: nothing to close)."""
        loss = model_margin(model, s.states, s.controls) - flight.min_drift_margin_m
        return max(flight.terminal_miss_m / miss_tol_m, loss / margin_tol_m)

    def flights(which: list[int], solutions: list[Solution]) -> list[FlownPath]:
        return fly_batch([items[j][0] for j in which], [items[j][1] for j in which], [s.controls for s in solutions],
                         [items[j][2] for j in which], start) if which else []

    state = []
    for (problem, lin, safety, sol), path in zip(items, flights(list(range(len(items))), [it[3] for it in items])):
        flown = path.check(problem, safety)
        state.append(_Item(sol, safety, 0, path, flown, error(flown, safety, sol), sol.runtime_s))
    first = [st.flown for st in state]
    active = list(range(len(items)))
    for _ in range(rounds):
        active = [j for j in active if state[j].error > 1.0]
        if not active:
            break
        jobs = []
        for j in active:
            problem, lin = items[j][:2]
            drift, arrival = biases(problem, lin, state[j].model, state[j].solution, state[j].path)
            jobs.append((replace(problem, xf=problem.xf - arrival), lin, state[j].model.with_bias(drift),
                         state[j].solution))
        new = resolve(jobs)
        for j, s_new in zip(active, new):
            state[j].runtime_s += s_new.runtime_s
        kept = [(j, s_new, job[2]) for j, s_new, job in zip(active, new, jobs) if s_new.converged]
        paths = flights([j for j, _, _ in kept], [s_new for _, s_new, _ in kept])
        still = []
        for (j, s_new, biased), new_path in zip(kept, paths):
            problem, _, safety, _ = items[j]
            new_flown = new_path.check(problem, safety)
            new_err = error(new_flown, biased, s_new)
            if new_err >= state[j].error:  # the re-solve moved to another trajectory, whose error the biases do not describe
                continue
            s_new.method = state[j].solution.method
            st = state[j]
            st.solution, st.model, st.rounds, st.path, st.flown, st.error = (s_new, biased, st.rounds + 1, new_path,
                                                                             new_flown, new_err)
            still.append(j)
        active = still  # an item whose round was discarded (no convergence, no less error) is done
    out = []
    for st, f in zip(state, first):
        st.solution.runtime_s = st.runtime_s
        out.append(Closed(st.solution, st.model, st.flown, st.rounds, f))
    return out
