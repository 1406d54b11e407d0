"""The pipeline's refinement: ART-SCP's second start (pipeline.refine)."""

from dataclasses import replace

import numpy as np

from tradespace import scenarios
from tradespace.mission import pipeline
from tradespace.optimize import solve_cvx
from tradespace.optimize.model import Model


def _case():
    p = scenarios.sample("elliptic", seed=77, index=1)
    model = Model.build(p, "linear")
    return model, solve_cvx(p, model.lin)


def test_a_refinement_that_fails_restarts_from_the_second_start_and_counts_both_runs():
    """A first start SCvx* cannot use (non-finite: "numerical" at once) is followed by a run from
    the second start: its converged solution, marked restarted, with both runs' iterations. A first
    start that converges never runs the second; two failures return the first."""
    model, cvx = _case()
    bad = replace(cvx, controls=np.full_like(cvx.controls, np.nan))
    alone = pipeline.refine(model, cvx, "cvx_scp")
    assert alone.converged and not alone.restarted

    got = pipeline.refine(model, bad, "art_scp", second=cvx)
    assert got.converged and got.restarted and got.method == "art_scp"
    assert got.iterations == alone.iterations  # the failed first run took no iteration
    np.testing.assert_array_equal(got.controls, alone.controls)

    first = pipeline.refine(model, cvx, "art_scp", second=bad)
    assert first.converged and not first.restarted and first.iterations == alone.iterations

    neither = pipeline.refine(model, bad, "art_scp", second=bad)
    assert not neither.converged and not neither.restarted and neither.status == "numerical"


def test_art_scp_gets_the_closed_rollout_as_its_second_start():
    """pipeline.run keeps the closed rollout (before the repair) as ART-SCP's second start; the
    records say whether a refinement restarted."""
    from tradespace.model.checkpoint import load

    problems = [scenarios.sample("elliptic", seed=77, index=i) for i in range(2)]
    outcomes = pipeline.run(
        problems, load("models/elliptic"), pipeline.Stages(art_scp=True, fidelity="linear")
    ).outcomes
    for o in outcomes:
        assert o.art_closed is not None and o.art_closed.cost == o.art_closed_dv
        assert "restarted" in o.result("art_scp").to_dict()
