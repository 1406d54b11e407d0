"""The pipeline: ART-SCP's second start (pipeline.refine), and its stages run on a Dask cluster."""

from dataclasses import replace

import numpy as np
import pytest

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


def test_the_pipeline_on_a_dask_cluster_gives_what_it_gives_here():
    """pipeline.run's per-trajectory stages (repairs, both refinements) handed to a Dask cluster
    (a LocalCluster, threads) give the same records as run in this process: the map is pluggable
    and the results do not depend on where the stages run."""
    pytest.importorskip("distributed")
    from distributed import Client, LocalCluster

    from tradespace.mission.pareto import representative
    from tradespace.model.checkpoint import load, shipped
    from tradespace.parallel import Work

    problems = representative(count=2).problems()
    ckpt = load(shipped("elliptic"))
    stages = pipeline.Stages(art_scp=True, cvx_scp=True, fidelity="linear")
    here = pipeline.run(problems, ckpt, stages)
    with LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
    ) as cluster:
        with Client(cluster) as client:
            there = pipeline.run(problems, ckpt, stages, Work(client))
    for a, b in zip(here.outcomes, there.outcomes):
        for m in pipeline.METHODS:
            ra, rb = a.result(m), b.result(m)
            assert (ra.cost, ra.c1, ra.converged, ra.iterations) == (
                rb.cost,
                rb.c1,
                rb.converged,
                rb.iterations,
            )
            np.testing.assert_array_equal(ra.controls, rb.controls)


def test_problems_that_share_a_chief_get_their_own_start_and_waypoint():
    """Problems that share one model (the same chief, Δt and horizon, as LEO scenarios do) differ in
    x0 and x_f: in one pipeline run each gets exactly what it gets alone."""
    a = scenarios.sample("leo", seed=5, index=0)
    b = scenarios.sample("leo", seed=5, index=1).with_steps(a.n_steps)
    assert not np.array_equal(a.x0, b.x0)
    stages = pipeline.Stages(cvx_scp=True, fidelity="linear")
    both = pipeline.run([a, b], None, stages).outcomes
    for o, p in zip(both, (a, b)):
        (alone,) = pipeline.run([p], None, stages).outcomes
        assert o.model.problem is p and o.model.motion.problem is p
        for m in ("cvx", "cvx_scp"):
            np.testing.assert_array_equal(o.result(m).controls, alone.result(m).controls)
            assert o.result(m).c1 == alone.result(m).c1
