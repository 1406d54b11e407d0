"""The paper's RQ1/RQ2 evaluation: CVX-SCP against ART-SCP on test scenarios disjoint from training.

    from tradespace.evaluation import EvaluationConfig, run, results_markdown
    res = run(EvaluationConfig("leo", count=2000, out=Path("eval-leo"), model_dir=Path("models/leo")))
    print(results_markdown(res.summary))
"""

from tradespace.evaluation.experiments import (DEFAULT_SEED, EXPERIMENTS, SCENARIO_OF, EvaluationConfig,
                                               EvaluationError, EvaluationResult, results_markdown, run, summarize)

__all__ = ["DEFAULT_SEED", "EXPERIMENTS", "SCENARIO_OF", "EvaluationConfig", "EvaluationError", "EvaluationResult",
           "results_markdown", "run", "summarize"]
