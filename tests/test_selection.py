"""Closed-loop model selection: the score is the declared criterion of what the pipeline delivers."""

import numpy as np
import pytest

pytest.importorskip("torch")

from tradespace.evaluation.selection import SELECTION_SEED, SelectionSet, Selector, score  # noqa: E402
from tradespace.evaluation.sources import DEFAULT_SEED  # noqa: E402
from tradespace.mission import pipeline  # noqa: E402
from tradespace.model.checkpoint import load, shipped  # noqa: E402


def test_the_score_is_failures_plus_the_delivered_dv_error_against_scp_min():
    sset = SelectionSet.build("leo", 3, fidelity="linear")
    assert SELECTION_SEED != DEFAULT_SEED and all(p.seed == SELECTION_SEED for p in sset.problems)
    ckpt = load(shipped("leo"))
    s = score(ckpt, sset)
    # the same pipeline, by hand
    outcomes = pipeline.run(
        sset.problems, ckpt, pipeline.Stages(art_scp=True, cvx_scp=True, fidelity="linear")
    ).outcomes
    ok = [o.art_scp.converged for o in outcomes]
    best = [
        min(
            c
            for c in (
                o.art_scp.cost if o.art_scp.converged else np.inf,
                o.cvx_scp.cost if o.cvx_scp.converged else np.inf,
            )
        )
        for o in outcomes
    ]
    err = np.mean([abs(o.art.cost - b) / b for o, b in zip(outcomes, best) if np.isfinite(b)])
    assert s["art_scp_success"] == pytest.approx(np.mean(ok))
    assert s["dv_error"] == pytest.approx(err, rel=1e-6)
    assert s["score"] == pytest.approx(1 - np.mean(ok) + err, rel=1e-6)
    assert s["dv_error_cvx"] >= 0 and s["art_c1"] >= 0
    assert not ckpt.net.training
    # what training is given: the same score, its set built on the first call only, for the
    # checkpoint's scenario
    lines = []
    sel = Selector(3, "linear", log=lines.append)
    assert sel(ckpt) == pytest.approx(s) and sel(ckpt) == pytest.approx(s)
    assert len(lines) == 1 and "3 leo problems" in lines[0]
