"""Closed-loop model selection: score a model by what the product does with it, not by its loss.

The teacher-forced validation loss does not rank checkpoints by what matters (docs/model.md showed
a lower loss with a worse ART-SCP). During training, every ``select_every`` steps, the network is
scored on a fixed set of validation problems drawn with ``SELECTION_SEED`` (disjoint from the
dataset seeds and from the evaluation's test seed 1000), through the product's own pipeline
(:func:`tradespace.mission.pipeline.run`): CVX, the batched ART rollout, its c₁, and ART-SCP from
it, against CVX-SCP solved once when the set is built.

Declared criterion (lower is better)::

    score = (1 − ART-SCP success rate) + mean over the set of |Δv_ART − Δv_best| / Δv_best

Δv_ART is the rollout's delivered Δv (what ``sweep`` ranks by and ``pareto`` shows as the fast
answer), Δv_best the lower of the converged ART-SCP and CVX-SCP costs (the paper's SCP-min;
problems where neither converged are left out of the mean). A failed refinement thus weighs as
much as a 100 % Δv error. The checkpoint written to the training directory is the best-scoring
one; ``resume.pt`` keeps the latest, and ``history.json`` every score. Training takes the scorer
as a callable (``tradespace train --select-every N`` wires it), so the model package never imports
the mission tools.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from tradespace import scenarios
from tradespace.fidelity import DEFAULT_FIDELITY
from tradespace.mission import pipeline
from tradespace.scenarios import Problem

SELECTION_SEED = (
    4242  # validation problems for selection: not a dataset seed, not the test seed 1000
)


@dataclass
class SelectionSet:
    """The fixed problems a model is scored on, with their CVX-SCP costs (m/s; NaN: not converged)."""

    problems: list[Problem]
    cvx_scp_dv: np.ndarray  # (n,)
    fidelity: str

    @classmethod
    def build(
        cls, scenario: str, count: int, seed: int = SELECTION_SEED, fidelity: str = DEFAULT_FIDELITY
    ) -> SelectionSet:
        """``count`` problems of ``scenario`` drawn with ``seed``, CVX-SCP solved on ``fidelity``."""
        problems = [scenarios.sample(scenario, seed, i) for i in range(int(count))]
        outcomes = pipeline.run(
            problems, None, pipeline.Stages(cvx_scp=True, trajectories=False, fidelity=fidelity)
        ).outcomes
        dv = np.array(
            [
                o.cvx_scp.cost if o.cvx_scp is not None and o.cvx_scp.converged else np.nan
                for o in outcomes
            ]
        )
        return cls(problems, dv, fidelity)


def score(ckpt, sset: SelectionSet) -> dict[str, float]:
    """The criterion of the module docstring and its parts for a loaded checkpoint (or one built in
    memory around a training network): score, art_scp_success, dv_error (mean relative),
    art_c1 (mean c₁ of the rollouts), dv_error_cvx (the relaxation's, for comparison)."""
    net = ckpt.net
    was_training = net.training
    net.eval()
    try:
        outcomes = pipeline.run(
            sset.problems,
            ckpt,
            pipeline.Stages(art_scp=True, trajectories=False, fidelity=sset.fidelity),
        ).outcomes
    finally:
        net.train(was_training)
    ok, err, err_cvx, c1 = [], [], [], []
    for o, cvx_scp in zip(outcomes, sset.cvx_scp_dv):
        art_scp = o.result("art_scp")
        converged = art_scp is not None and art_scp.converged
        ok.append(converged)
        best = (
            np.nanmin([art_scp.cost if converged else np.nan, cvx_scp])
            if (converged or np.isfinite(cvx_scp))
            else np.nan
        )
        art = o.result("art")
        if art is not None and art.c1 is not None:
            c1.append(art.c1)
        if np.isfinite(best) and art is not None:
            err.append(abs(art.cost - best) / best)
            err_cvx.append(abs(o.result("cvx").cost - best) / best)
    success = float(np.mean(ok)) if ok else 0.0
    dv_error = float(np.mean(err)) if err else float("inf")
    return {
        "score": (1.0 - success) + dv_error,
        "art_scp_success": success,
        "dv_error": dv_error,
        "art_c1": float(np.mean(c1)) if c1 else float("nan"),
        "dv_error_cvx": float(np.mean(err_cvx)) if err_cvx else float("nan"),
    }


@dataclass
class Selector:
    """The scorer training is given (``train(..., selector=Selector(32))``): builds its
    :class:`SelectionSet` on the first call, for the scenario of the checkpoint it scores, so that
    nothing is solved before training has validated its request. ``log`` receives one line when
    the set is being built (it solves CVX-SCP on every problem)."""

    count: int
    fidelity: str = DEFAULT_FIDELITY
    seed: int = SELECTION_SEED
    log: Callable[[str], None] | None = None
    _set: SelectionSet | None = field(default=None, init=False, repr=False)

    def __call__(self, ckpt) -> dict[str, float]:
        if self._set is None:
            if self.log is not None:
                self.log(
                    f"closed-loop selection: CVX-SCP on {self.count} {ckpt.scenario} problems of seed "
                    f"{self.seed} ({self.fidelity}) ..."
                )
            self._set = SelectionSet.build(ckpt.scenario, self.count, self.seed, self.fidelity)
        return score(ckpt, self._set)
