"""The decoding step's key/value cache: dropping finished rows keeps the others without a copy."""

import numpy as np
import pytest

pytest.importorskip("torch")

from tradespace.model.network import ARTConfig  # noqa: E402


def test_the_cache_keeps_its_first_rows_without_copying():
    from tradespace.model.cache import KVCache

    cfg = ARTConfig(n_layer=2, n_head=2, n_embd=8)
    cache = KVCache(cfg, 3, 12, initial=6)
    keys = [np.arange(3 * 2 * 4 * 6, dtype=np.float32).reshape(3, 2, 4, 6) for _ in range(2)]
    values = [np.ones((3, 2, 6, 4), np.float32) for _ in range(2)]
    cache.append(keys, values)
    before = cache.kT[0]
    cache.keep(2)
    assert cache.batch == 2 and np.shares_memory(cache.kT[0], before)
    np.testing.assert_array_equal(cache.kT[1][..., :6], keys[1][:2])
    cache.append([k[:2] for k in keys], [v[:2] for v in values])  # grows past its first block
    assert cache.length == 12 and cache.kT[0].shape == (2, 2, 4, 12)
    np.testing.assert_array_equal(cache.kT[0][..., 6:], keys[0][:2])
