"""Tokens: the zero-effort miss, as the rollout computes it and as training rebuilds it."""

import numpy as np
import pytest

pytest.importorskip("torch")

from tradespace import scenarios  # noqa: E402
from tradespace.dynamics import stack  # noqa: E402
from tradespace.model.batches import drift_maps  # noqa: E402
from tradespace.model.tokens import drift_to_end, zero_effort_miss  # noqa: E402


def test_the_zero_effort_miss_is_where_a_free_drift_arrives_and_training_computes_the_rollouts():
    from types import SimpleNamespace

    problems = [scenarios.sample("elliptic", 3, i, n_steps=n) for i, n in enumerate((35, 50, 41))]
    lins = [p.dynamics() for p in problems]
    n = np.array([p.n_steps for p in problems])
    stm, _ = stack(lins)  # the rollout's padded matrices
    drift = drift_to_end(stm, n)
    # training rebuilds the maps from a split's stored chiefs and Δt (a split of these three problems)
    split = SimpleNamespace(
        scenario="elliptic",
        mask=np.arange(50)[None, :] < n[:, None],
        dt=np.full(3, problems[0].dt),
        chief=np.stack([p.chief.as_array() for p in problems]),
        n_steps=n,
    )
    np.testing.assert_allclose(drift_maps(split), drift, rtol=1e-12, atol=1e-12)
    g = np.random.default_rng(0)
    states = g.standard_normal((3, 50, 6)) * 1e4
    xf = np.stack([p.xf for p in problems])
    zem = zero_effort_miss(drift, states, xf)
    for b, (p, lin) in enumerate(zip(problems, lins)):
        for k in (0, 17, p.n_steps - 2, p.n_steps - 1):
            x = states[b, k]
            for j in range(k, p.n_steps - 1):  # coast, no burn, to the last epoch
                x = lin.stm[j] @ x
            np.testing.assert_allclose(zem[b, k], x - p.xf, rtol=1e-9, atol=1e-6)
        np.testing.assert_array_equal(
            drift[b, p.n_steps - 1 :], np.broadcast_to(np.eye(6), (50 - p.n_steps + 1, 6, 6))
        )
