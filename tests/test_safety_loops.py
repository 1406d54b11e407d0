"""The passive-safety model's compiled loops (tradespace.optimize.safety_loops) against the numpy
forms they transcribe: the drift maps and process noise against tradespace.dynamics' matrices, the
highest epochs against a full sort. (Σ₀, the values and the gradients: tests/test_safety.py.)"""

import numpy as np
import pytest

from tradespace import scenarios
from tradespace.optimize import safety_loops


@pytest.mark.parametrize("scenario, index", [("elliptic", 3), ("leo", 0)])
def test_safety_drift_maps_are_the_numpy_formulas(scenario, index):
    """SafetyModel.build's compiled B = Ψ_pos(τ)Φ(τ)/a and Q^pos equal the numpy forms of
    dynamics.rtn_matrix, dynamics.stm and the process-noise sum to rounding (eROE and qns), and Q^pos
    is exactly symmetric."""
    from tradespace.dynamics import rtn_matrix, stm
    from tradespace.optimize.safety import SafetyModel
    from tradespace.orbits import propagate_mean
    from tradespace.roe import qns_to_eroe_matrix

    p = scenarios.sample(scenario, 500, index)
    lin = p.dynamics()
    sm = SafetyModel.build(p, lin)
    chief_k = lin.chief[sm.steps, None]
    chief_ki = propagate_mean(chief_k, sm.tau[None, :], lin.j2)
    B = (rtn_matrix(chief_ki, "qns", position_only=True) / float(lin.a)) @ stm(
        chief_k, sm.tau[None, :], "qns", lin.j2
    )
    if lin.kind == "eroe":
        B = B @ np.linalg.inv(qns_to_eroe_matrix(chief_k))
    phi_inv = np.linalg.inv(stm(chief_k, sm.tau[None, sm.noise_epochs], lin.kind, lin.j2))
    mm = np.zeros(B.shape[:2] + (6, 6))
    mm[:, sm.noise_epochs] = phi_inv @ np.swapaxes(phi_inv, -1, -2)
    q_pos = B @ (float(p.uncertainty.q_process) * np.cumsum(mm, axis=1)) @ np.swapaxes(B, -1, -2)
    assert np.abs(sm.B - B).max() <= 1e-12 * np.abs(B).max()
    assert np.abs(sm.q_pos - q_pos).max() <= 1e-12 * np.abs(q_pos).max()
    assert np.array_equal(sm.q_pos, np.swapaxes(sm.q_pos, -1, -2))
    assert (
        sm.noise_epochs.sum() == p.safety.n_s - 1
        and np.abs(sm.q_pos[:, ~np.cumsum(sm.noise_epochs).astype(bool)]).max() == 0.0
    )


def test_top_epochs_are_argmax_then_the_next_highest(rng):
    """safety_loops.top_epochs: column 0 is np.argmax (ties to the earlier epoch, NaN first), then the
    next highest values in order, as a full sort would give them."""
    h = rng.normal(size=(40, 465))
    h[3, [10, 20, 30]] = 5.0  # a tie at the top: the earlier epochs first
    h[4, 7], h[4, 9] = np.nan, np.nan
    h[5, :] = 1.0
    idx, val = safety_loops.top_epochs(h, 3)
    assert np.array_equal(idx[:, 0], np.argmax(h, axis=1))
    order = np.argsort(-np.nan_to_num(h, nan=np.inf), axis=1, kind="stable")[:, :3]
    assert np.array_equal(idx, order)
    assert np.array_equal(np.take_along_axis(h, idx, axis=1), val, equal_nan=True)
    assert list(idx[3]) == [10, 20, 30] and list(idx[5]) == [0, 1, 2]
