"""The paper's RQ1/RQ2 evaluation: CVX-SCP against ART-SCP on test scenarios disjoint from training.

    from tradespace.evaluation import EvaluationConfig, run, results_markdown
    res = run(EvaluationConfig("leo", count=2000, out=Path("eval-leo"), model_dir=Path("models/leo")))
    print(results_markdown(res.summary))

Modules: ``sources`` (experiments, debris chiefs), ``tasks`` (worker tasks: a chunk of scenarios,
the checks of one), ``summary`` (c₁ bins, statistics, targets), ``runner`` (the resumable
:func:`run`), ``markdown`` (the tables), ``figures`` (the PNGs), ``selection`` (closed-loop model
selection during training). The nonlinear flight of the
checks is :mod:`tradespace.flight`.
"""

from tradespace.evaluation.markdown import results_markdown
from tradespace.evaluation.runner import (
    EvaluationConfig,
    EvaluationError,
    EvaluationResult,
    run,
    validate,
)
from tradespace.evaluation.sources import DEFAULT_SEED, EXPERIMENTS, SCENARIO_OF
from tradespace.evaluation.summary import summarize

__all__ = [
    "DEFAULT_SEED",
    "EXPERIMENTS",
    "SCENARIO_OF",
    "EvaluationConfig",
    "EvaluationError",
    "EvaluationResult",
    "validate",
    "results_markdown",
    "run",
    "summarize",
]
