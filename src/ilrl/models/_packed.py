r"""A symmetric matrix held as its packed lower triangle, with compiled products (private).

:class:`~ilrl.models.gp.ExactGPComponent` keeps the inverse ``W`` of a large
training covariance. ``W`` is symmetric, so its lower triangle, row by row
(entry ``(i, j)``, ``j <= i``, at ``i (i + 1) / 2 + j``), holds all of it in
half the memory of the square, and every pass over it (the products below)
reads half the bytes. Appending a row writes at the end of the array, so the
rows already stored never move.

The group products over the triangle are :mod:`ilrl.models._grouped`'s, which
take where each row starts.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import scipy.linalg.blas as blas
import scipy.linalg.lapack as lapack

__all__ = [
    "add_lower",
    "diagonal",
    "factor_inverse_in_place",
    "full_rows",
    "mirror_upper",
    "offset",
    "pack_in_place",
    "row_starts",
    "symmetric_times",
]


def offset(i: int) -> int:
    """Where row ``i`` starts."""
    return i * (i + 1) // 2


def row_starts(n: int) -> np.ndarray:
    """Where rows ``0 .. n - 1`` start, ``n`` int64."""
    i = np.arange(n, dtype=np.int64)
    return i * (i + 1) // 2


def diagonal(packed: np.ndarray, n: int) -> np.ndarray:
    """The diagonal, ``n`` (a copy)."""
    return packed[row_starts(n) + np.arange(n, dtype=np.int64)]


@nb.njit(cache=True, nogil=True)
def _pack(flat, n):  # pragma: no cover - compiled
    # Row i's packed place starts at or before its square one and ends before row
    # i + 1's square one: copying forwards, row after row, reads every entry first.
    for i in range(1, n):
        src = i * n
        dst = i * (i + 1) // 2
        for j in range(i + 1):
            flat[dst + j] = flat[src + j]


def pack_in_place(square: np.ndarray) -> np.ndarray:
    """Pack the lower triangle of a C-contiguous ``n x n`` array into its own memory.

    Returns:
        A 1-d view of ``square``'s memory whose first ``n (n + 1) / 2`` entries
        are the packed triangle (the rest is left over).
    """
    n = square.shape[0]
    flat = square.reshape(-1)
    _pack(flat, n)
    return flat


def factor_inverse_in_place(square: np.ndarray) -> int:
    """Overwrite the lower triangle of ``square`` (``n x n``, C-contiguous, SPD) by its inverse's.

    LAPACK's ``potrf`` and ``potri`` on the transposed (Fortran-ordered) view
    touch only one triangle, so the strict upper triangle still holds the
    input afterwards.

    Returns:
        LAPACK's ``info``: 0, or ``k > 0`` when the leading ``k x k`` block is
        not positive definite (the lower triangle is then partly overwritten).
    """
    fortran = square.T
    factor = lapack.get_lapack_funcs("potrf", (fortran,))
    invert = lapack.get_lapack_funcs("potri", (fortran,))
    c, info = factor(fortran, lower=0, clean=0, overwrite_a=1)
    if info < 0:  # pragma: no cover - the arguments are ours
        raise RuntimeError(f"LAPACK potrf refused argument {-info}")
    if info != 0:
        return int(info)
    if not np.shares_memory(c, square):  # pragma: no cover - LAPACK's wrappers copy no F-array
        raise RuntimeError("LAPACK copied the covariance: it must be float C-contiguous")
    _, info = invert(c, lower=0, overwrite_c=1)
    return int(info)


@nb.njit(cache=True, nogil=True)
def _mirror_upper(A, tile):  # pragma: no cover - compiled
    n = A.shape[0]
    for it in range(0, n, tile):
        for jt in range(0, it + 1, tile):
            for i in range(it, min(it + tile, n)):
                for j in range(jt, min(jt + tile, i)):
                    A[i, j] = A[j, i]


def mirror_upper(square: np.ndarray) -> None:
    """Copy the strict upper triangle of a square array onto its lower one, in place."""
    _mirror_upper(square, _TILE)


def symmetric_times(packed: np.ndarray, n: int, X: np.ndarray) -> np.ndarray:
    """``W X`` for the packed ``n x n`` symmetric ``W`` and ``X`` (``n x m``).

    One column goes through BLAS's packed product (``spmv``: the packed lower
    triangle by rows is its upper one by columns). More go through BLAS's
    dense product on blocks of whole rows (:func:`full_rows`) of ``_BLOCK``
    entries at most, one at a time (one block: the whole square, while it is
    small).
    """
    X = np.ascontiguousarray(X)
    if X.shape[1] == 1:
        spmv = blas.get_blas_funcs("spmv", (packed, X))
        return spmv(n, 1.0, packed, X[:, 0], lower=0)[:, None]
    out = np.empty((n, X.shape[1]), dtype=np.result_type(packed, X))
    block = max(1, _BLOCK // max(n, 1))
    for i0 in range(0, n, block):
        i1 = min(i0 + block, n)
        out[i0:i1] = full_rows(packed, n, i0, i1) @ X
    return out


#: The entries of a block of rows in :func:`symmetric_times` (128 MB in float64).
_BLOCK = 1 << 24


@nb.njit(cache=True, nogil=True)
def _full_rows(P, n, i0, i1, out):  # pragma: no cover - compiled
    B = i1 - i0
    for a in range(B):
        i = i0 + a
        o = i * (i + 1) // 2
        for j in range(i + 1):
            out[a, j] = P[o + j]
    # Above the diagonal, W[i, j] = W[j, i]: in row j of the triangle, the entries
    # of the block's rows lie side by side. Tiles of _TILE x _TILE keep both the
    # rows read and the columns written in cache.
    for jt in range(i0 + 1, n, _TILE):
        je = min(jt + _TILE, n)
        for at in range(0, B, _TILE):
            ae = min(at + _TILE, B)
            for j in range(jt, je):
                o = j * (j + 1) // 2 + i0
                top = min(ae, j - i0)
                for a in range(at, top):
                    out[a, j] = P[o + a]


_TILE = 32


def full_rows(packed: np.ndarray, n: int, i0: int, i1: int) -> np.ndarray:
    """Rows ``i0 .. i1 - 1`` of the packed symmetric ``W`` up to column ``n``, ``(i1 - i0) x n``."""
    out = np.empty((i1 - i0, n), dtype=packed.dtype)
    _full_rows(packed, n, i0, i1, out)
    return out


@nb.njit(cache=True, nogil=True)
def _add_lower(P, i0, T):  # pragma: no cover - compiled
    for a in range(T.shape[0]):
        i = i0 + a
        o = i * (i + 1) // 2
        for j in range(i + 1):
            P[o + j] += T[a, j]


def add_lower(packed: np.ndarray, i0: int, T: np.ndarray) -> None:
    """Add the lower part of ``T`` (rows ``i0 ..``, columns from 0) into the packed rows."""
    _add_lower(packed, i0, np.ascontiguousarray(T))
