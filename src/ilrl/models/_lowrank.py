r"""A compiled partial pivoted Cholesky factorisation (private).

:meth:`~ilrl.models.gp.ExactGPComponent.predict_bounds` brackets variance
reductions ``q^T M q`` by a rank-``R`` factor ``M ~ L L^T`` of a ``U x U``
positive semi-definite ``M``. Each of the ``R`` steps is a ``U x k`` product;
in Python the per-step overhead of a few tensor calls costs more than the
arithmetic, so the loop runs compiled.
"""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = ["pivoted_cholesky"]


@nb.njit(cache=True, nogil=True)
def _pivoted(M, rank, floor, Lt, remaining):  # pragma: no cover - compiled
    U = M.shape[0]
    column = np.empty(U)
    k = 0
    while k < rank:
        j = 0
        pivot = -1.0
        for u in range(U):
            if remaining[u] > pivot:
                pivot = remaining[u]
                j = u
        if pivot <= floor:
            break
        for u in range(U):
            column[u] = M[u, j]
        # Row c of Lt is column c of L: the inner loop runs over contiguous memory.
        for c in range(k):
            a = Lt[c, j]
            for u in range(U):
                column[u] -= a * Lt[c, u]
        scale = 1.0 / np.sqrt(pivot)
        for u in range(U):
            v = column[u] * scale
            Lt[k, u] = v
            v = remaining[u] - v * v
            remaining[u] = v if v > 0.0 else 0.0
        remaining[j] = 0.0
        k += 1
    return k


def pivoted_cholesky(M: np.ndarray, rank: int) -> tuple[np.ndarray, np.ndarray]:
    """``L`` (``U x k``, ``k <= rank``) with ``M - L L^T`` positive semi-definite and small.

    Greedy on the largest remaining diagonal; stops early once what remains is
    rounding (``4 U eps max M_uu``).

    Args:
        M: A ``U x U`` symmetric positive semi-definite float64 array.
        rank: The largest ``k``.

    Returns:
        ``L`` and the diagonal of ``M - L L^T`` (``U``).
    """
    U = M.shape[0]
    remaining = np.clip(np.diagonal(M).astype(np.float64), 0.0, None)
    floor = 4 * U * np.finfo(np.float64).eps * (float(remaining.max()) if U else 0.0)
    Lt = np.zeros((max(min(rank, U), 0), U))
    k = _pivoted(np.ascontiguousarray(M, dtype=np.float64), Lt.shape[0], floor, Lt, remaining)
    return np.ascontiguousarray(Lt[:k].T), remaining
