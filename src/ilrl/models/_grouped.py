r"""Compiled group sums of a symmetric matrix from its lower triangle (private).

The inverse-mode variance of :class:`~ilrl.models.gp.ExactGPComponent` needs
``M = P^T D_r A D_r P`` for the ``n x n`` inverse ``A``, a weight ``r_i`` and
a group ``inv_i`` per row (``P`` the ``n x U`` indicator). Through PyTorch
that is a sparse-dense product several times slower than one pass over ``A``,
and it materialises the ``U x n`` intermediate ``P^T D_r A``. Here one pass
reads the lower triangle only (``A`` is symmetric): ``T[g_i, g_j]`` sums
``r_i r_j A_ij`` over ``j < i`` and half the diagonal terms, and
``M = T + T^T``. The triangle's rows may lie in a square (row ``i`` at
``i * stride``) or packed (at ``i (i + 1) / 2``): the pass takes where each
row starts. Each thread owns whole groups ``h`` (the rows ``T[h]``), so no two
threads write one entry and every sum runs in one order whatever the number of
threads.
"""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = ["grouped_products"]


@nb.njit(cache=True, nogil=True, parallel=True)
def _grouped_products(A, rows, r, inv, order, starts, T):  # pragma: no cover - compiled
    for h in nb.prange(T.shape[0]):
        row = T[h]
        for t in range(starts[h], starts[h + 1]):
            i = order[t]
            o = rows[i]
            ri = r[i]
            for j in range(i):
                row[inv[j]] += ri * r[j] * A[o + j]
            row[h] += 0.5 * ri * ri * A[o + i]


def grouped_products(
    flat: np.ndarray, rows: np.ndarray, r: np.ndarray, inv: np.ndarray, groups: int
) -> np.ndarray:
    """``M = P^T D_r A D_r P`` for a symmetric ``A``, from its lower triangle.

    ``M = T + T^T`` with ``T[h, g] = sum_{i: inv_i = h} sum_{j < i: inv_j = g}
    r_i r_j A[i, j]``, plus ``r_i^2 A[i, i] / 2`` at ``T[h, h]``; the rows ``i``
    of a group in ascending order, then the columns ``j``.

    Args:
        flat: A 1-d float array holding the rows of the lower triangle.
        rows: ``n`` int64 positions in ``flat`` of ``A[i, 0]``.
        r: ``n`` float64 weights.
        inv: ``n`` int64 group indices in ``[0, groups)``.
        groups: ``U``.

    Returns:
        The symmetric ``U x U`` float64 array ``M`` (summed in float64 whatever
        the float type of ``flat``).
    """
    n = rows.shape[0]
    inv = np.ascontiguousarray(inv[:n])
    order = np.argsort(inv, kind="stable")
    starts = np.searchsorted(inv[order], np.arange(groups + 1))
    T = np.zeros((groups, groups))
    _grouped_products(flat, rows, np.ascontiguousarray(r[:n]), inv, order, starts, T)
    return T + T.T
