"""The numpy form of the exact secular-J2 model's step (:mod:`tradespace.meanj2`), the reference of
its compiled propagation and step Jacobians (:mod:`tradespace.meanj2_loops`). Units: a·ROE m, Δv m/s."""

from __future__ import annotations

import numpy as np

from tradespace.orbits import propagate_mean


def step(model, k, x, u) -> np.ndarray:
    """f_k(x_k, u_k) ``(..., 6)`` of a :class:`tradespace.meanj2.MeanJ2Dynamics`: the state at t_{k+1}
    after the impulse at t_k and the coast of Δt (k, x, u batched alike: all steps of a trajectory
    in one call), composed of the model's burn and the numpy maps (secular propagation, ROE)."""
    k = np.asarray(k)
    return model.state(
        model._chief(k + 1), propagate_mean(model._burn(k, x, u), model.lin.dt, model.lin.j2)
    )
