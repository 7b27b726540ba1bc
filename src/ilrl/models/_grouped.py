r"""Compiled group sums of a dense symmetric matrix (private).

The inverse-mode variance of :class:`~ilrl.models.gp.ExactGPComponent` needs
``M = P^T D_r A D_r P`` for the ``n x n`` inverse ``A``, a weight ``r_i`` and
a group ``inv_i`` per row (``P`` the ``n x U`` indicator). Through PyTorch
that is a sparse-dense product several times slower than one pass over ``A``,
and it materialises the ``U x n`` intermediate ``P^T D_r A``. Here each thread
owns whole groups ``h`` of columns of ``M`` and reads their rows of ``A``
(contiguous: ``A`` is symmetric), summing each row into a ``U``-vector by group
and that vector into its column of ``M``: no atomics, no intermediate.
"""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = ["grouped_products"]


@nb.njit(cache=True, nogil=True, parallel=True)
def _grouped_products(A, n, r, inv, order, starts, out):  # pragma: no cover - compiled
    U = out.shape[0]
    for h in nb.prange(U):
        acc = np.zeros(U)
        column = np.empty(U)
        for t in range(starts[h], starts[h + 1]):
            j = order[t]
            column[:] = 0.0
            for i in range(n):  # row j of the symmetric A is its column j
                column[inv[i]] += r[i] * A[j, i]
            rj = r[j]
            for g in range(U):
                acc[g] += rj * column[g]
        for g in range(U):
            out[g, h] = acc[g]


def grouped_products(
    A: np.ndarray, n: int, r: np.ndarray, inv: np.ndarray, groups: int
) -> np.ndarray:
    """``M = P^T D_r A D_r P`` for a symmetric ``A``, without the ``U x n`` intermediate.

    ``M[g, h] = sum_{j: inv_j = h} r_j T[g, j]`` with
    ``T[g, j] = sum_{i: inv_i = g} r_i A[i, j]``, each sum over ascending rows.

    Args:
        A: A C-contiguous float64 array whose leading ``n x n`` block is symmetric.
        n: The size of the block.
        r: ``n`` float64 weights.
        inv: ``n`` int64 group indices in ``[0, groups)``.
        groups: ``U``.

    Returns:
        The ``U x U`` float64 array ``M``.
    """
    inv = np.ascontiguousarray(inv[:n])
    order = np.argsort(inv, kind="stable")
    starts = np.searchsorted(inv[order], np.arange(groups + 1))
    out = np.empty((groups, groups))
    _grouped_products(A, n, np.ascontiguousarray(r), inv, order, starts, out)
    return out
