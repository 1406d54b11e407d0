"""The osculating closure: a converged refinement corrected by its own two-body + J2 flight, where
that flight shows the model's residual error.

The refinement model (``mean-j2``) differs from the real dynamics by J2's higher-order terms: flown
through two-body + J2, its solutions miss the waypoint by metres to tens of metres on eccentric
chiefs, and a drift's closest approach moves by as much. The closure flies the solution, takes the
flown-minus-model offsets as constant biases of the model and solves again (SCvx* continued from
where the refinement stopped):

* every drift position r_{k,i} gets b_{k,i} = flown − model (RTN, m; ``SafetyModel.position_bias``);
* the arrival gets b_T = Ψ_N⁻¹(flown − waypoint) − (model arrival − x_f) (a·ROE, m), applied as the
  shifted waypoint x_f − b_T.

A round runs only when the last flight shows the error (a terminal miss above ``MISS_TOL_M`` or a
drift closer to its sphere than the model says by more than ``MARGIN_TOL_M``), and is kept only if
its own flight shows less error and its SCvx* converged; otherwise the last kept solution stands.
Decision and evidence: docs/decisions/0007-osculating-closure.md (``benchmarks/bench_closure.py``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from tradespace.flight import FlownPath, NonlinearCheck, fly_batch, osculating_start
from tradespace.optimize.model import Model
from tradespace.optimize.result import Solution
from tradespace.optimize.safety import SafetyModel
from tradespace.optimize.scp import solve_scp

MISS_TOL_M = 5.0  # m: a flown terminal miss above this starts a round
# m: a flown drift margin this much below the model's (mean) margin starts one (≈ 20 % of a typical 3σ term)
MARGIN_TOL_M = 5.0
ROUNDS = 2  # rounds at most


@dataclass
class ClosureResult:
    """A refinement after the closure: the solution, the model it was last refined on (the
    biased safety model; c₁ is counted on it), its flight (:class:`NonlinearCheck`), the number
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


def biases(
    model: Model, safety: SafetyModel, sol: Solution, path: FlownPath
) -> tuple[np.ndarray, np.ndarray]:
    """(drift position bias ``(K, M, 3)`` m, arrival bias ``(6,)`` a·ROE m) of ``sol`` (a solution of
    ``model.problem``, last refined on ``safety``) from its flight ``path``: flown minus the model
    without bias (so repeated rounds do not accumulate)."""
    unbiased = safety.with_bias(None)
    drift = path.drift_at_model_epochs() - unbiased.positions(sol.states, sol.controls)
    arrival = model.motion.arrival(sol.states, sol.controls)
    flown_roe = np.linalg.solve(
        model.lin.psi[-1], path.final_rtn - path.target_rtn
    )  # flown miss as a·ROE
    return drift, flown_roe - (arrival - model.problem.xf)


def osculating_closure(
    model: Model,
    sol: Solution,
    start=None,
    rounds: int = ROUNDS,
    miss_tol_m: float = MISS_TOL_M,
    margin_tol_m: float = MARGIN_TOL_M,
) -> ClosureResult:
    """Fly ``sol`` (a refinement on ``model``) and, while the flight shows the model's error and
    rounds are left, re-solve on the model biased by it (module docstring). ``start``: the
    problem's ``flight.osculating_start`` if already computed. :func:`osculating_closure_batch` of one."""
    p = model.problem
    if start is None:
        start = osculating_start(p.chief, p.x0, p.kind, p.j2)
    return osculating_closure_batch(
        [(model, sol)], start, rounds=rounds, miss_tol_m=miss_tol_m, margin_tol_m=margin_tol_m
    )[0]


def resolve(job: tuple[Model, Solution]) -> Solution:
    """One re-solve of a round: SCvx* on the biased model from the warm start, continued from where
    the warm start's own SCvx* stopped (``Solution.scvx_state``: the biases move the optimum by
    metres, and started over SCvx* walks back for 16–29 iterations where continued it takes 3–7);
    where the continued run does not converge, started over on the same problem (the state where a
    run stopped can be a poor start: a trust radius shrunk to 1e-4 with a weight of 1e3), the two
    runtimes added."""
    biased, sol = job
    out = solve_scp(biased, initial=sol, resume=sol.scvx_state)
    if out.converged or sol.scvx_state is None:
        return out
    again = solve_scp(biased, initial=sol)
    again.runtime_s += out.runtime_s
    return again


Map = Callable[[Callable, list], list]


def _map_here(fn: Callable, items: list) -> list:
    """``[fn(item) for item in items]``: a round's re-solves one after another, in this process."""
    return [fn(item) for item in items]


@dataclass
class _Item:
    """Where one refinement's closure stands: its solution and the safety model it was refined on,
    the rounds done, its last flight and that flight's error (in tolerance units), the runtime so far."""

    solution: Solution
    safety: SafetyModel
    rounds: int
    path: FlownPath
    flown: NonlinearCheck
    error: float
    runtime_s: float


def osculating_closure_batch(
    items: list[tuple[Model, Solution]],
    start,
    rounds: int = ROUNDS,
    miss_tol_m: float = MISS_TOL_M,
    margin_tol_m: float = MARGIN_TOL_M,
    map: Map = _map_here,
) -> list[ClosureResult]:
    """:func:`osculating_closure` of several refinements that share one osculating ``start`` (a
    trade study's flight times and methods), their flights flown together in each round
    (:func:`tradespace.flight.fly_batch`). ``items``: (model, converged solution) each. ``map``:
    ``map(fn, jobs)`` → ``[fn(job) ...]`` in order, how a round's re-solves (:func:`resolve`) run
    (default here, one after another; the pipeline passes its process pool). Each item's rounds
    are exactly :func:`osculating_closure`'s; the results do not depend on what is batched with it."""

    def error(flight: NonlinearCheck, safety: SafetyModel, s: Solution) -> float:
        """The flight's model error in units of the tolerances (≤ 1: nothing to close)."""
        loss = model_margin(safety, s.states, s.controls) - flight.min_drift_margin_m
        return max(flight.terminal_miss_m / miss_tol_m, loss / margin_tol_m)

    def flights(which: list[int], solutions: list[Solution]) -> list[FlownPath]:
        models = [items[j][0] for j in which]
        return (
            fly_batch(
                [m.problem for m in models],
                [m.lin for m in models],
                [s.controls for s in solutions],
                [m.safety for m in models],
                start,
            )
            if which
            else []
        )

    state = []
    for (model, sol), path in zip(items, flights(list(range(len(items))), [it[1] for it in items])):
        flown = path.assess(model.problem, model.safety)
        state.append(
            _Item(sol, model.safety, 0, path, flown, error(flown, model.safety, sol), sol.runtime_s)
        )
    first = [st.flown for st in state]
    active = list(range(len(items)))
    for _ in range(rounds):
        active = [j for j in active if state[j].error > 1.0]
        if not active:
            break
        jobs = []
        for j in active:
            model, st = items[j][0], state[j]
            drift, arrival = biases(model, st.safety, st.solution, st.path)
            jobs.append((model.biased(model.problem.xf - arrival, drift), st.solution))
        new = map(resolve, jobs)
        for j, s_new in zip(active, new):
            state[j].runtime_s += s_new.runtime_s
        kept = [
            (j, s_new, job[0].safety) for j, s_new, job in zip(active, new, jobs) if s_new.converged
        ]
        paths = flights([j for j, _, _ in kept], [s_new for _, s_new, _ in kept])
        still = []
        for (j, s_new, biased), new_path in zip(kept, paths):
            model = items[j][0]
            new_flown = new_path.assess(model.problem, model.safety)
            new_err = error(new_flown, biased, s_new)
            if (
                new_err >= state[j].error
            ):  # the re-solve moved to another trajectory, whose error the biases do not describe
                continue
            s_new.method = state[j].solution.method
            st = state[j]
            st.solution, st.safety, st.rounds, st.path, st.flown, st.error = (
                s_new,
                biased,
                st.rounds + 1,
                new_path,
                new_flown,
                new_err,
            )
            still.append(j)
        active = still  # an item whose round was discarded (no convergence, no less error) is done
    out = []
    for st, f in zip(state, first):
        st.solution.runtime_s = st.runtime_s
        out.append(ClosureResult(st.solution, st.safety, st.flown, st.rounds, f))
    return out
