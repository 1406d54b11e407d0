"""Training batches: an epoch's order of whole batches of similar horizons."""

import numpy as np
import pytest

pytest.importorskip("torch")

from tradespace.model.batches import epoch_order  # noqa: E402


def test_an_epoch_leaves_out_a_random_remainder_not_the_longest_horizons():
    """Whole batches of similar horizons, each sequence at most once per epoch, and over a few
    epochs every sequence is trained on, the longest included (the remainder was once cut after the
    sort by horizon, so a small dataset's longest sequences were never seen)."""
    rng = np.random.default_rng(0)
    lengths = np.array([30] * 8 + [50] * 4)
    seen = set()
    for _ in range(10):
        order = epoch_order(rng, lengths, 8)
        assert len(order) == 8 and len(set(order.tolist())) == 8
        seen |= set(order.tolist())
    assert seen == set(range(12))
    big = rng.integers(30, 51, size=5000)
    order = epoch_order(rng, big, 32).reshape(-1, 32)
    assert order.shape == (156, 32) and len(np.unique(order)) == 156 * 32
    assert np.median(np.ptp(big[order], axis=1)) <= 2  # batches of similar horizons (less padding)
