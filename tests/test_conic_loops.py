"""The conic problems' compiled COO → CSC assembly (tradespace.optimize.conic_loops) against scipy."""

import numpy as np

from tradespace.optimize.conic_loops import csc_from_coo


def test_csc_from_coo_is_scipys_canonical_csc(rng):
    """csc_from_coo = scipy's COO → CSC (sorted rows, duplicates summed), empty columns and
    repeated entries included."""
    import scipy.sparse as sp

    for trial in range(50):
        m, n = rng.integers(1, 40, size=2)
        k = int(rng.integers(0, 200))
        r, c, v = rng.integers(0, m, k), rng.integers(0, n, k), rng.normal(size=k)
        indptr, indices, data = csc_from_coo(r, c, v, n)
        ref = sp.csc_matrix((v, (r, c)), shape=(m, n))
        ref.sum_duplicates()
        assert np.array_equal(indptr, ref.indptr) and np.array_equal(indices, ref.indices), trial
        np.testing.assert_allclose(data, ref.data, rtol=1e-15, atol=1e-15)
