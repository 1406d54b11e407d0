"""Monte Carlo checks of the passive-safety chance constraint (tradespace.optimize.montecarlo): at
the surrogate's limit the empirical entry rates stay below Δ, above it they do not, and the
sampling is seeded."""

import numpy as np
import pytest
from safety_cases import hand_trajectory, leo_case, scaled_to

from tradespace.optimize.montecarlo import monte_carlo


@pytest.fixture(scope="module")
def leo():
    return leo_case()


def test_monte_carlo_at_the_limit_stays_below_delta(leo):
    """Every step scaled so that max_i h = 0: the empirical rate at each (k, i) is ≤ Δ + 3 SE."""
    problem, _, m = leo
    x, u = hand_trajectory(problem.n_steps)
    x = scaled_to(m, x, u, target=0.0)
    ev = m.evaluate(x, u)
    np.testing.assert_allclose(ev.worst, 0.0, atol=1e-9)
    res = monte_carlo(m, x, u, 20000, np.random.default_rng(2024))
    assert res.per_epoch.shape == (m.n_constrained, m.tau.shape[0]) and res.per_step.shape == (
        m.n_constrained,
    )
    assert res.n_samples == 20000 and res.stderr_delta == pytest.approx(
        np.sqrt(0.003 * 0.997 / 20000)
    )
    assert res.max_per_epoch <= m.delta + 3 * res.stderr_delta
    at_worst = res.per_epoch[np.arange(m.n_constrained), ev.worst_epoch]
    assert res.max_per_epoch == pytest.approx(res.per_epoch.max())
    # not vacuous: at the limit the surrogate is close to tight where the sphere looks flat
    assert at_worst.mean() > m.delta / 4
    # the any-epoch rate is at least the per-epoch rate
    assert np.all(res.per_step >= res.per_epoch.max(axis=1))


def test_monte_carlo_positive_h_is_unsafe(leo):
    problem, _, m = leo
    x, u = hand_trajectory(problem.n_steps)
    x = scaled_to(m, x, u, target=0.1)
    res = monte_carlo(m, x, u, 2000, np.random.default_rng(5), chunk=700)
    at_worst = res.per_epoch[np.arange(m.n_constrained), m.evaluate(x, u).worst_epoch]
    assert at_worst.min() > 30 * m.delta and np.median(at_worst) > 0.5  # far above Δ
    inside = monte_carlo(
        m,
        np.tile([0.0, 100.0, 0, 0, 0, 0], (problem.n_steps, 1)),
        np.zeros((problem.n_steps, 3)),
        500,
        11,
    )
    assert inside.per_step.min() == 1.0


def test_monte_carlo_is_seeded(leo):
    problem, _, m = leo
    x, u = hand_trajectory(problem.n_steps)
    a = monte_carlo(m, x, u, 300, np.random.default_rng(9))
    b = monte_carlo(m, x, u, 300, np.random.default_rng(9))
    np.testing.assert_array_equal(a.per_epoch, b.per_epoch)
    with pytest.raises(ValueError):
        monte_carlo(m, x, u, 0, 1)
