"""Sparse assembly helpers: CSC patterns with precomputed scatter maps (no COO conversion per evaluation)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def csc_scatter(rows, cols, shape):
    """The CSC pattern of triplets (rows, cols), duplicates summed, and each triplet's position in its data,
    so that triplet values v fill the matrix as ``np.bincount(map, weights=v, minlength=pattern.nnz)``.
    Returns (pattern, map, position), ``position(r, c)`` giving the data positions of other entries."""
    pattern = sp.csc_matrix((np.ones(len(rows)), (rows, cols)), shape=shape)
    pattern.sum_duplicates()
    pattern.sort_indices()
    lookup = sp.csc_matrix((np.arange(pattern.nnz, dtype=float) + 1, pattern.indices, pattern.indptr), shape=shape)

    def position(r, c):
        return (np.asarray(lookup[r, c]).ravel() - 1).astype(np.int64)

    return pattern, position(rows, cols), position
