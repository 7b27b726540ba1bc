r"""Memoised string-kernel values between query sequences and training sequences.

The value model asks, episode after episode, for the covariance of about a
thousand candidate sequences (the neighbourhood of a known good sequence) with
its training data. The string-kernel factor of that covariance depends only on
the two sequences, not on the states, and both the candidates and the training
sequences repeat heavily: a learner tries the same few sequences in many
states, and the neighbourhood of the same good sequence comes back whenever
that sequence is chosen again. :class:`SequenceKernelCache` keeps, for each
half of the encoding (primitive ids, reference ids), a table of every distinct
half-sequence seen and the kernel values between them and the training
half-sequences, computing only the pairs it has not seen.

It is used only for predictions without gradients and for fixed string-kernel
hyperparameters: a change of decay empties it.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import torch
from torch import Tensor

from ilrl.kernels import SplitSequenceKernel
from ilrl.kernels.subsequence import sequence_covariance

__all__ = ["SequenceKernelCache"]


class _HalfCache:
    """Kernel values of one half (``L`` ids per row) between seen rows and training rows."""

    def __init__(self) -> None:
        self.index: dict[int | bytes, int] = {}
        self.base: int | None = None  # ids + 1 as digits of one int64 key, or None: bytes
        empty = np.empty(0, dtype=np.int64)
        self.sorted_keys = (empty, empty)  # the int64 keys and their ids (base set)
        self.rows: list[np.ndarray] = []
        self.column = np.empty(0, dtype=np.int64)  # row id -> column position, -1: none
        self.columns: list[int] = []
        self.values = np.empty((0, 0))  # rows x columns, NaN where not computed yet
        # Per row, the columns computed: always a prefix, as columns only get added.
        self.done = np.empty(0, dtype=np.int64)

    def clear(self) -> None:
        self.__init__()

    def ids(self, A: np.ndarray) -> np.ndarray:
        """The row id of each row of ``A`` (``m x L`` int64), registering new rows."""
        keys = self._keys(A)
        uniq, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
        if self.base is not None:
            return self._int_ids(A, uniq, first)[inverse.reshape(-1)]
        ids = np.empty(len(uniq), dtype=np.int64)
        for i, (key, j) in enumerate(zip(uniq.tolist(), first.tolist(), strict=True)):
            found = self.index.get(key)
            if found is None:
                found = len(self.rows)
                self.index[key] = found
                self.rows.append(A[j])
            ids[i] = found
        return ids[inverse.reshape(-1)]

    def _int_ids(self, A: np.ndarray, uniq: np.ndarray, first: np.ndarray) -> np.ndarray:
        # The int64 keys seen so far, sorted, with their ids: a lookup is a search.
        known, known_ids = self.sorted_keys
        pos = np.searchsorted(known, uniq).clip(max=max(known.shape[0] - 1, 0))
        found = known[pos] == uniq if known.shape[0] else np.zeros(uniq.shape[0], dtype=bool)
        ids = np.where(found, known_ids[pos] if known.shape[0] else 0, -1)
        new = np.flatnonzero(~found)
        if new.shape[0]:
            ids[new] = np.arange(len(self.rows), len(self.rows) + new.shape[0])
            self.rows.extend(A[j] for j in first[new].tolist())
            keys = np.concatenate([known, uniq[new]])
            order = np.argsort(keys, kind="stable")
            self.sorted_keys = (keys[order], np.concatenate([known_ids, ids[new]])[order])
        return ids

    def reserve(self, max_id: int, width: int) -> None:
        """Choose (once) how rows become keys: the ids + 1 as digits of one int64 when
        they fit (fast to sort and hash), else bytes. A row must get the same key in
        every call, so a later, larger id empties the memo and switches to bytes."""
        if not self.rows:
            self.base = 2 ** (62 // width) if width <= 31 else None
        if self.base is not None and max_id + 1 >= self.base:
            self.clear()
            self.base = None

    def _keys(self, A: np.ndarray) -> np.ndarray:
        if self.base is None:
            return np.array([row.tobytes() for row in A], dtype=object)
        powers = self.base ** np.arange(A.shape[1], dtype=np.int64)
        return (A + 1) @ powers

    def add_columns(self, ids: np.ndarray) -> np.ndarray:
        """Make the rows ``ids`` training columns; return their column positions."""
        if self.column.shape[0] < len(self.rows):
            grown = np.full(len(self.rows), -1, dtype=np.int64)
            grown[: self.column.shape[0]] = self.column
            self.column = grown
        for i in np.unique(ids[self.column[ids] < 0]).tolist():
            self.column[i] = len(self.columns)
            self.columns.append(i)
        return self.column[ids]

    def fill(self, row_ids: np.ndarray, decay: Tensor, cfg: tuple) -> None:
        """Compute what the rows ``row_ids`` lack against the training columns."""
        n_rows, n_cols = len(self.rows), len(self.columns)
        if self.values.shape != (n_rows, n_cols):
            grown = np.full((n_rows, n_cols), np.nan)
            r, c = self.values.shape
            grown[:r, :c] = self.values
            self.values = grown
            done = np.zeros(n_rows, dtype=np.int64)
            done[: self.done.shape[0]] = self.done
            self.done = done
        # Rows asked for get every column they lack (a query row meets all the
        # training columns sooner or later), one rectangle per prefix already done.
        rows_u = np.unique(row_ids)
        need = rows_u[self.done[rows_u] < n_cols]
        max_order, normalize = cfg
        for start in np.unique(self.done[need]).tolist():
            need_r = need[self.done[need] == start]
            x1 = torch.as_tensor(np.stack([self.rows[i] for i in need_r]), dtype=torch.float64)
            x2 = torch.as_tensor(
                np.stack([self.rows[j] for j in self.columns[start:]]), dtype=torch.float64
            )
            with torch.no_grad():
                K = sequence_covariance(x1, x2, decay, max_order, normalize).numpy()
            self.values[need_r[:, None], np.arange(start, n_cols)[None, :]] = K
        self.done[need] = n_cols


class SequenceKernelCache:
    """Shared memo of the split kernel's two string kernels (see the module docstring).

    Args:
        kernel: The split kernel whose values are memoised; its decay and
            settings are read at every call, and a change empties the memo.
        max_rows: Distinct half-sequences kept before the memo starts afresh
            (bounds its memory at ``max_rows`` x training sequences values).
    """

    def __init__(self, kernel: SplitSequenceKernel, max_rows: int = 50_000) -> None:
        self.kernel = kernel
        self.max_rows = max_rows
        self.halves = (_HalfCache(), _HalfCache())
        self._key: tuple | None = None
        # The column positions of the last training tensor, kept with it (so its
        # identity stays its own) until the memo is emptied.
        self._train: tuple | None = None

    def _decays(self) -> tuple[Tensor, Tensor]:
        k = self.kernel
        ref = k.primitive_kernel if k.reference_kernel is None else k.reference_kernel
        return (
            k.primitive_kernel.decay.detach().reshape(()).to(torch.float64),
            ref.decay.detach().reshape(()).to(torch.float64),
        )

    def _check_key(self) -> None:
        decays = self._decays()
        key = (float(decays[0]), float(decays[1]), self.kernel.max_order, self.kernel.normalize)
        if key != self._key:
            self._clear()
            self._key = key

    def _clear(self) -> None:
        for half in self.halves:
            half.clear()
        self._train = None

    def _split(self, A: Tensor) -> tuple[np.ndarray, np.ndarray]:
        L = self.kernel.max_length
        ids = A.detach().to("cpu", torch.float64).numpy().astype(np.int64)
        return ids[:, :L], ids[:, L:]

    def cross(self, A: Tensor, A_train: Tensor) -> Tensor:
        """The split kernel between queries ``A`` (``m x 2L``) and training sequences (``n x 2L``).

        Returns:
            A ``m x n`` float64 tensor, equal to the split kernel's to rounding.
        """
        self._check_key()
        if sum(len(h.rows) for h in self.halves) > self.max_rows:
            self._clear()  # bound the memory; the memo refills as needed
        cfg = (self.kernel.max_order, self.kernel.normalize)
        index = []
        known = self._train[1] if self._train is not None and self._train[0] is A_train else None
        bases = [half.base for half in self.halves]
        train_parts = self._split(A_train) if known is None else (None, None)
        for h, (half, part, decay) in enumerate(
            zip(self.halves, self._split(A), self._decays(), strict=True)
        ):
            train = train_parts[h]
            top = (
                part.max(initial=-1)
                if train is None
                else max(part.max(initial=-1), train.max(initial=-1))
            )
            half.reserve(int(top), part.shape[1])
            if known is not None and half.base == bases[h] and len(half.columns):
                cols = known[h]
            else:
                if train is None:
                    train = self._split(A_train)[h]
                cols = half.add_columns(half.ids(train))
            rows = half.ids(part)
            half.fill(rows, decay, cfg)
            index.append((rows, cols))
        (r0, c0), (r1, c1) = index
        self._train = (A_train, (c0, c1))
        out = np.empty((r0.shape[0], c0.shape[0]))
        _gathered_product(self.halves[0].values, r0, c0, self.halves[1].values, r1, c1, out)
        return torch.from_numpy(out)


@nb.njit(cache=True, nogil=True, parallel=True)
def _gathered_product(V0, r0, c0, V1, r1, c1, out):  # pragma: no cover - compiled
    # out[i, j] = V0[r0[i], c0[j]] * V1[r1[i], c1[j]]: both halves' lookups in one pass.
    for i in nb.prange(out.shape[0]):
        a, b = r0[i], r1[i]
        for j in range(out.shape[1]):
            out[i, j] = V0[a, c0[j]] * V1[b, c1[j]]
