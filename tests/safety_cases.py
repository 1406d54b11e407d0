"""Shared cases of the passive-safety tests (test_safety, test_safety_loops, test_montecarlo): the
LEO and elliptic safety models on the paper's N_s drift epochs, a family of hand trajectories, and
their scaling to a given worst h."""

import numpy as np

from tradespace import scenarios
from tradespace.optimize.safety import SafetyModel


def leo_case():
    """(problem, lin, SafetyModel) of LEO seed 0 index 0 with 30 steps, on the paper's N_s epochs."""
    problem = scenarios.sample("leo", 0, 0, n_steps=30)
    lin = problem.dynamics()
    return problem, lin, SafetyModel.build(problem, lin, oversample=1)  # the paper's N_s epochs


def elliptic_case():
    """(problem, lin, SafetyModel) of elliptic seed 0 index 3, on the paper's N_s epochs."""
    problem = scenarios.sample("elliptic", 0, 3)
    lin = problem.dynamics()
    return problem, lin, SafetyModel.build(problem, lin, oversample=1)  # the paper's N_s epochs


def hand_trajectory(n, scale=1.0):
    """A family of drifting e/i-separated relative orbits (a·ROE, m) with small controls (m/s)."""
    k = np.arange(n)
    base = scale * np.stack(
        [
            np.zeros(n),
            150.0 + 5.0 * k,
            np.zeros(n),
            np.full(n, 300.0),
            np.zeros(n),
            np.full(n, 250.0),
        ],
        axis=1,
    )
    u = np.zeros((n, 3))
    u[:, 0] = 0.005
    u[:, 1] = 0.01 * np.cos(k)
    return base, u


def scaled_to(model, base, u, target=0.0, iters=70):
    """States α_k·base_k with α_k (per constrained step, bisection) such that max_i h_{k,i} = target."""
    K = model.n_constrained
    lo, hi = np.full(K, 1e-2), np.full(K, 50.0)

    def worst(alpha):
        a = np.ones(model.n_steps)
        a[model.steps] = alpha
        return model.evaluate(a[:, None] * base, u).worst - target

    assert np.all(worst(lo) > 0) and np.all(worst(hi) < 0)
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        pos = worst(mid) > 0
        lo, hi = np.where(pos, mid, lo), np.where(pos, hi, mid)
    a = np.ones(model.n_steps)
    a[model.steps] = hi
    return a[:, None] * base
