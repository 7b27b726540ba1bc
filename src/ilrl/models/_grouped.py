r"""Compiled group sums over the rows of a dense matrix (private).

The inverse-mode variance of :class:`~ilrl.models.gp.ExactGPComponent` needs
``T = P^T D_r A`` for a ``n x n`` matrix ``A``, a weight ``r_i`` per row and a
group ``inv_i`` per row (``P`` the ``n x U`` indicator), then ``M = T D_r P``.
As a sparse-dense product through PyTorch that is several times slower than
this one pass over ``A``: each thread owns a block of columns, so the rows
are summed into ``T`` without atomics and the inner loop runs over contiguous
memory. ``T`` (``U x n``) can be large: writing into a buffer that was
written before saves the page faults of a fresh one, which cost as much as
the pass itself.
"""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = ["grouped_column_sums", "grouped_row_sums"]

_BLOCK = 256


@nb.njit(cache=True, nogil=True, parallel=True)
def _grouped_row_sums(A, n, r, inv, out):  # pragma: no cover - compiled
    n_blocks = (n + _BLOCK - 1) // _BLOCK
    for b in nb.prange(n_blocks):
        lo = b * _BLOCK
        hi = min(n, lo + _BLOCK)
        for i in range(n):
            g = inv[i]
            ri = r[i]
            for j in range(lo, hi):
                out[g, j] += ri * A[i, j]


def grouped_row_sums(
    A: np.ndarray,
    n: int,
    r: np.ndarray,
    inv: np.ndarray,
    groups: int,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """``T[g, j] = sum_{i < n, inv_i = g} r_i A[i, j]`` for ``j < n``.

    Args:
        A: A C-contiguous float64 array with at least ``n`` rows and columns
            (the leading ``n x n`` block is read).
        n: The size of the block.
        r: ``n`` float64 row weights.
        inv: ``n`` int64 group indices in ``[0, groups)``.
        groups: ``U``, the number of groups.
        out: A C-contiguous ``U x n`` float64 array to write ``T`` into
            (``None``: a new one).

    Returns:
        The ``U x n`` float64 array ``T`` (``out`` itself when given).
    """
    if out is None:
        out = np.zeros((groups, n))
    else:
        if out.shape != (groups, n) or not out.flags.c_contiguous:
            raise ValueError(f"out must be a C-contiguous {groups} x {n} array, got {out.shape}")
        out.fill(0.0)
    _grouped_row_sums(A, n, np.ascontiguousarray(r), np.ascontiguousarray(inv), out)
    return out


@nb.njit(cache=True, nogil=True, parallel=True)
def _grouped_column_sums(T, r, inv, out):  # pragma: no cover - compiled
    for g in nb.prange(T.shape[0]):
        for j in range(T.shape[1]):
            out[g, inv[j]] += r[j] * T[g, j]


def grouped_column_sums(T: np.ndarray, r: np.ndarray, inv: np.ndarray, groups: int) -> np.ndarray:
    """``M[g, h] = sum_{j: inv_j = h} r_j T[g, j]``: the columns of ``T`` summed by group.

    Args:
        T: A C-contiguous ``m x n`` float64 array.
        r: ``n`` float64 column weights.
        inv: ``n`` int64 group indices in ``[0, groups)``.
        groups: ``U``, the number of groups.

    Returns:
        The ``m x U`` float64 array ``M``.
    """
    out = np.zeros((T.shape[0], groups))
    _grouped_column_sums(
        np.ascontiguousarray(T), np.ascontiguousarray(r), np.ascontiguousarray(inv), out
    )
    return out
