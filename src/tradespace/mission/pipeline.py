"""The one pipeline behind `solve`, `pareto`, `sweep` and `evaluate`:

    relax (CVX) → ART rollout → terminal closing → safety repair → refine (SCvx*) → osculating closure

:func:`run` is the only place the stages are put together. Per problem: its
:class:`tradespace.optimize.model.Model` (problems that share a chief share one, cut to each
horizon), the convex relaxation; where CVX solved and a checkpoint is given, ONE batched ART
rollout over all of them (RTG₀ = the CVX optimum; the rollout closes its terminal state), each
closed rollout safety-repaired (ART's answer); with ``Stages.cvx_scp``/``art_scp`` SCvx* from the
relaxation and from ART's answer (and once more from the closed rollout where that does not
converge: :func:`refine`); with ``Stages.closure`` every converged refinement flown through
two-body + J2 and corrected on its flight (:mod:`tradespace.optimize.closure`). The
per-trajectory stages (repairs, refinements, the closure's re-solves) run on a
:class:`tradespace.parallel.Work`: in this process, or on a local pool's workers, each handed out
as soon as its start exists (CVX-SCP while this process runs ART). The results do not depend on
where they run. A problem whose dynamics cannot be built gets an ``error`` and nothing else.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace

import numpy as np

from tradespace.fidelity import DEFAULT_FIDELITY
from tradespace.flight import NonlinearCheck, osculating_start
from tradespace.optimize import solve_cvx, solve_scp
from tradespace.optimize.closure import ClosureResult, osculating_closure_batch
from tradespace.optimize.model import Model
from tradespace.optimize.repair import repaired_solution
from tradespace.optimize.result import MethodResult, Solution
from tradespace.optimize.safety import SafetyModel
from tradespace.parallel import Work
from tradespace.scenarios import Problem

METHODS = ("cvx", "art", "art_scp", "cvx_scp")
REFINED = ("art_scp", "cvx_scp")


@dataclass(frozen=True)
class Stages:
    """Which stages :func:`run` runs after the relaxation, and how.

    repair: ART's answer is its closed rollout after the safety repair (False: the closed rollout
    as it is, for ablations). art_scp, cvx_scp: SCvx* from ART's answer and from CVX. closure: the
    osculating closure of every converged refinement. fidelity: the model SCvx*, the repair and the
    closure fly on and c₁ is counted on (:mod:`tradespace.optimize.model`); CVX and the rollout
    always use the LTV model. precision: the rollout's ("fp32", "bf16"). trajectories: keep states
    and controls in the records (a catalog sweep reports costs only). cvx_c1: count the
    relaxation's c₁ too.
    """

    repair: bool = True
    art_scp: bool = False
    cvx_scp: bool = False
    closure: bool = False
    fidelity: str = DEFAULT_FIDELITY
    precision: str = "fp32"
    trajectories: bool = True
    cvx_c1: bool = True


@dataclass
class Outcome:
    """One problem through the pipeline. Methods not run (or not reachable: CVX failed) are None.

    results: the record of each method that ran, keyed by name (``METHODS``); art_raw_dv: the
    rollout's own Σ‖Δv‖ before its terminal closing, m/s; art_terminal_error: its terminal miss
    before closing, m; art_closed_dv: its Σ‖Δv‖ after the closing and before the safety repair,
    m/s; art_closed: that closed rollout (ART-SCP's second start); flown and closure_rounds: per
    refined method, its flight through two-body + J2 after the osculating closure and the rounds
    the closure ran (0: the first flight needed none).
    """

    problem: Problem
    model: Model | None = None
    cvx: Solution | None = None
    art: Solution | None = None
    art_raw_dv: float | None = None
    art_closed_dv: float | None = None
    art_terminal_error: float | None = None
    art_closed: Solution | None = None
    art_scp: Solution | None = None
    cvx_scp: Solution | None = None
    error: str | None = None
    results: dict[str, MethodResult] = field(default_factory=dict)
    flown: dict[str, NonlinearCheck] = field(default_factory=dict)
    closure_rounds: dict[str, int] = field(default_factory=dict)

    @property
    def solved(self) -> bool:
        """Whether the relaxation solved (every later stage starts from it)."""
        return self.cvx is not None and self.cvx.ok

    def result(self, method: str) -> MethodResult | None:
        """The record of ``method`` ("cvx", "art", "art_scp", "cvx_scp"), None if it did not run."""
        return self.results.get(method)

    def record(
        self,
        method: str,
        sol: Solution,
        trajectory: bool,
        safety: SafetyModel | None = None,
        count: bool = True,
    ) -> None:
        """Keep ``sol`` as ``method``'s solution and its record (c₁ on ``safety``, default the
        model's; the osculating closure passes the biased model it refined on; none without ``count``)."""
        setattr(self, method, sol)
        self.results[method] = MethodResult.of(
            sol, self.model.safety if safety is None else safety, trajectory, count
        )


@dataclass
class PipelineRun:
    """What :func:`run` returns. art_s: wall time of ART, s (the batched rollout and its repairs);
    timing_s: wall seconds of the phases, "cvx_and_art" (models, relaxations, the rollout),
    "refinements" (until the last repair or refinement ended; with SCvx* only) and "closure"."""

    outcomes: list[Outcome]
    art_s: float
    timing_s: dict[str, float]


@dataclass(frozen=True)
class _Job:
    """One per-trajectory task (picklable). ``method`` "cvx_scp": SCvx* from ``initial``, the
    relaxation. "art": the safety repair of ``initial``, the closed rollout (``repair``), then with
    ``refine`` ART-SCP from the result and, where that does not converge, from the closed rollout."""

    index: int
    method: str
    model: Model
    initial: Solution
    refine: bool = True
    repair: bool = True


def _run_job(job: _Job) -> tuple[int, str, Solution | None, Solution | None]:
    """(index, "cvx_scp" or "art_scp", the refinement or None, ART's answer or None)."""
    if job.method == "cvx_scp":
        return job.index, "cvx_scp", refine(job.model, job.initial, "cvx_scp"), None
    art = repaired_solution(job.model, job.initial) if job.repair else job.initial
    second = job.initial if job.repair else None
    sol = refine(job.model, art, "art_scp", second) if job.refine else None
    return job.index, "art_scp", sol, art


def run(
    problems: list[Problem],
    ckpt=None,
    stages: Stages = Stages(),
    work: Work | None = None,
    while_waiting: tuple[Callable[[], object], ...] = (),
) -> PipelineRun:
    """The pipeline on ``problems`` (module docstring); outcomes in the given order.

    ``ckpt``: a loaded :class:`tradespace.model.checkpoint.Checkpoint`, or None for no ART.
    ``work``: where the per-trajectory stages run (default: here). ``while_waiting``: callables
    run on a side thread of this process while the workers refine (a caller's imports for its
    report); their results are dropped and their exceptions raised.
    """
    t_start = time.perf_counter()
    work = Work() if work is None else work
    outcomes = relax(problems, stages)
    solved = [(b, o) for b, o in enumerate(outcomes) if o.solved]
    longest_first = lambda jobs: sorted(jobs, key=lambda j: -j.model.problem.n_steps)  # noqa: E731
    tasks = work.start(
        _run_job,
        longest_first([_Job(b, "cvx_scp", o.model, o.cvx) for b, o in solved if stages.cvx_scp]),
    )
    rolled, art_s = (
        art_rollouts([o for _, o in solved], ckpt, stages.precision)
        if ckpt is not None
        else ([], 0.0)
    )
    timing = {"cvx_and_art": time.perf_counter() - t_start}
    tasks += work.start(
        _run_job,
        longest_first(
            [
                _Job(b, "art", o.model, closed, stages.art_scp, stages.repair)
                for (b, o), closed in zip(solved, rolled)
            ]
        ),
    )
    refining = stages.art_scp or stages.cvx_scp
    with ThreadPoolExecutor(1) as side:  # this process only waits for the workers meanwhile
        starting = (
            side.submit(_osculating_starts, problems) if stages.closure and refining else None
        )
        extra = [side.submit(task) for task in while_waiting]
        finished = sorted(work.results(tasks), key=lambda r: (r[0], r[1]))
        if refining and finished:
            timing["refinements"] = time.perf_counter() - t_start - timing["cvx_and_art"]
        starts = None if starting is None else starting.result()
        for task in extra:
            task.result()
    answers = {i: a for i, _, _, a in finished if a is not None}
    for (b, o), closed in zip(solved, rolled):  # ART's answer's time includes its repair
        o.art_closed = closed if stages.repair else None
        o.record("art", answers[b], stages.trajectories)
        art_s += answers[b].runtime_s - closed.runtime_s
    done = [(b, m, sol) for b, m, sol, _ in finished if sol is not None]
    closures: dict[tuple[int, str], ClosureResult] = {}
    if starts is not None:
        t_close = time.perf_counter()
        closures = _close(
            outcomes, [(b, m, sol) for b, m, sol in done if sol.converged], starts, work
        )
        timing["closure"] = time.perf_counter() - t_close
    for b, m, sol in done:
        o = outcomes[b]
        if (b, m) in closures:  # c₁ on the biased model the closure refined on
            c = closures[b, m]
            o.record(m, c.solution, stages.trajectories, c.safety)
            o.flown[m], o.closure_rounds[m] = c.flown, c.rounds
        else:
            o.record(m, sol, stages.trajectories)
    return PipelineRun(outcomes, art_s, timing)


def relax(problems: list[Problem], stages: Stages = Stages()) -> list[Outcome]:
    """:func:`run`'s first stage: each problem's model and convex relaxation (the outcomes in
    order; a problem whose dynamics cannot be built gets its ``error``)."""
    outcomes = [Outcome(p) for p in problems]
    models = _per_chief(problems, stages.fidelity)
    for o in outcomes:
        try:
            o.model = models(o.problem)
            lin = o.model.lin
            if not (np.all(np.isfinite(lin.stm)) and np.all(np.isfinite(lin.cim))):
                raise ValueError("non-finite relative dynamics (singular elements)")
            o.model.safety  # built here: a chief the safety model cannot take fails with its dynamics
        except (ValueError, np.linalg.LinAlgError) as exc:
            o.error, o.model = str(exc), None
            continue
        o.record("cvx", solve_cvx(o.problem, o.model.lin), stages.trajectories, count=stages.cvx_c1)
    return outcomes


def art_rollouts(
    outcomes: list[Outcome], ckpt, precision: str = "fp32"
) -> tuple[list[Solution], float]:
    """One batched ART rollout over ``outcomes`` (each with a solved CVX: RTG₀ = its optimum),
    terminal closing included: the closed rollouts, in order, and the rollout's wall time in s.
    Fills each outcome's ``art_raw_dv``, ``art_terminal_error`` and ``art_closed_dv``."""
    if not outcomes:
        return [], 0.0
    from tradespace.model.rollout import rollout

    roll = rollout(
        ckpt,
        [o.problem for o in outcomes],
        np.array([o.cvx.cost for o in outcomes]),
        [o.model.lin for o in outcomes],
        precision=precision,
    )
    closed = []
    for b, o in enumerate(outcomes):
        sol = roll.solution(b)
        o.art_raw_dv, o.art_terminal_error = float(roll.dv_raw[b]), float(roll.terminal_error[b])
        o.art_closed_dv = sol.cost
        closed.append(sol)
    return closed, roll.runtime_s


def refine(
    model: Model, initial: Solution, method: str, second: Solution | None = None
) -> Solution:
    """SCvx* from ``initial`` on ``model``, the solution named ``method`` ("art_scp", "cvx_scp");
    where it does not converge and a ``second`` start is given, SCvx* once more from that one. The
    second run's solution is returned if it converged (``restarted`` set), else the first's; either
    way with the iterations and the wall time of both runs, so a restart costs what it costs.
    Why ART-SCP has a second start: docs/decisions/0006-art-scp-second-start.md."""
    sol = solve_scp(model, initial=initial)
    if not sol.converged and second is not None:
        again = solve_scp(model, initial=second)
        total = {
            "iterations": sol.iterations + again.iterations,
            "runtime_s": sol.runtime_s + again.runtime_s,
        }
        sol = replace(again, restarted=True, **total) if again.converged else replace(sol, **total)
    sol.method = method
    return sol


def _start_key(p: Problem) -> bytes:
    """Problems with equal keys share their osculating start (chief, x0, ROE set, J2)."""
    return (
        p.chief.as_array().tobytes()
        + np.asarray(p.x0, dtype=float).tobytes()
        + p.kind.encode()
        + bytes([p.j2])
    )


def _osculating_starts(problems: list[Problem]) -> dict[bytes, object]:
    """One :func:`tradespace.flight.osculating_start` per distinct start of ``problems``."""
    firsts: dict[bytes, Problem] = {}
    for p in problems:
        firsts.setdefault(_start_key(p), p)
    return {k: osculating_start(p.chief, p.x0, p.kind, p.j2) for k, p in firsts.items()}


def _close(
    outcomes: list[Outcome], converged: list[tuple[int, str, Solution]], starts: dict, work: Work
) -> dict[tuple[int, str], ClosureResult]:
    """The osculating closure of every converged refinement, those that share a start flown as one
    batch per round, the re-solves on ``work``."""
    groups: dict[bytes, list[tuple[int, str, Solution]]] = {}
    for item in converged:
        groups.setdefault(_start_key(outcomes[item[0]].problem), []).append(item)
    out = {}
    for key, members in groups.items():
        items = [(outcomes[b].model, sol) for b, _, sol in members]
        for (b, m, _), c in zip(
            members, osculating_closure_batch(items, starts[key], map=work.map)
        ):
            out[b, m] = c
    return out


def _per_chief(problems: list[Problem], fidelity: str) -> Callable[[Problem], Model]:
    """problem → its Model, built once per chief (for the longest horizon) and cut to the shorter
    ones: the flight times of one target share everything but N, and step k depends only on t_k."""
    longest: dict[tuple, Problem] = {}
    for p in problems:
        key = _chief_key(p)
        if key not in longest or p.n_steps > longest[key].n_steps:
            longest[key] = p
    built: dict[tuple, Model] = {}

    def model(p: Problem) -> Model:
        key = _chief_key(p)
        if key not in built:
            q = longest[key]
            built[key] = Model.build(q, fidelity, lin=q.dynamics().prefix(q.n_steps))
        return built[key].prefix(p)

    return model


def _chief_key(p: Problem) -> tuple:
    return (tuple(p.chief.as_array().round(12)), p.dt, p.kind, p.j2, p.safety, p.uncertainty)
