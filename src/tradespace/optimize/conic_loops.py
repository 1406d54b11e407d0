"""The conic problems' compiled sparse assembly (:mod:`tradespace.optimize.conic`): COO entries to
the compressed-sparse-column arrays Clarabel takes (indices int64, values float, no units).

Why compiled (numba, ``cache=True``, :mod:`tradespace.jit`): scipy's COO → CSC route costs a
noticeable part of each of the safety repair's small conic solves (docs/mission.md);
``tests/test_conic_loops.py`` holds this to scipy's canonical CSC.
"""

from __future__ import annotations

import numpy as np

from tradespace.jit import compiled, warms

__all__ = ["csc_from_coo"]


@compiled
def csc_from_coo(rows, cols, vals, n_cols):
    """The compressed-sparse-column parts (indptr ``(n_cols + 1,)``, indices, data) of the COO
    entries ``rows``, ``cols``, ``vals`` (int64, int64, float): row indices sorted within each
    column, duplicates summed in input order (what ``scipy.sparse.csc_matrix((vals, (rows, cols)))``
    holds), for :func:`tradespace.optimize.conic.solve`'s constraint matrices."""
    n = rows.shape[0]
    start = np.zeros(n_cols + 1, dtype=np.int64)
    for e in range(n):
        start[cols[e] + 1] += 1
    for c in range(n_cols):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    r_out = np.empty(n, dtype=np.int64)
    v_out = np.empty(n)
    for e in range(n):  # scatter in input order, then an insertion sort per column (stable)
        c = cols[e]
        j = fill[c]
        fill[c] += 1
        while j > start[c] and r_out[j - 1] > rows[e]:
            r_out[j], v_out[j] = r_out[j - 1], v_out[j - 1]
            j -= 1
        r_out[j], v_out[j] = rows[e], vals[e]
    indptr = np.zeros(n_cols + 1, dtype=np.int64)
    m = 0
    for c in range(n_cols):  # merge repeated rows of a column
        for j in range(start[c], start[c + 1]):
            if m > indptr[c] and r_out[m - 1] == r_out[j]:
                v_out[m - 1] += v_out[j]
            else:
                r_out[m], v_out[m] = r_out[j], v_out[j]
                m += 1
        indptr[c + 1] = m
    return indptr, r_out[:m].copy(), v_out[:m].copy()


@warms(1, csc_from_coo)
def _warm_csc() -> None:
    csc_from_coo(np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int64), np.ones(1), 1)
