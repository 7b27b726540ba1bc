r"""The two ways an exact GP component holds its inverse covariance ``W`` (private).

Both keep the leading ``n x n`` block of a buffer with room for more rows, so
that appending a point (bordering) writes one row instead of copying ``n^2``,
and both offer the same few operations to
:class:`~ilrl.models.gp.ExactGPComponent`:

- :class:`DenseInverse`, the square: BLAS reads it directly, the fastest for
  products with many columns;
- :class:`PackedInverse`, the lower triangle by rows (:mod:`ilrl.models._packed`):
  half the memory, and half the bytes for the passes that dominate a large
  model's episode (the group products, the product with one vector); a
  product with many columns unpacks it block by block first.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from ilrl.models import _packed
from ilrl.models._grouped import grouped_products

__all__ = ["DenseInverse", "PackedInverse"]


def _capacity(n: int) -> int:
    # 12.5 % spare rows: a copy of the buffer every ~n/8 appends, O(n) amortised.
    return n + max(64, n // 8)


class DenseInverse:
    """``W`` as the leading block of a square buffer (a torch tensor)."""

    def __init__(self, W: Tensor) -> None:
        n = W.shape[0]
        self.buffer = W.new_zeros(_capacity(n), _capacity(n))
        self.buffer[:n, :n] = W

    @property
    def nbytes(self) -> int:
        return self.buffer.numel() * self.buffer.element_size()

    def view(self, n: int) -> Tensor:
        return self.buffer[:n, :n]

    def dense(self, n: int) -> Tensor:
        return self.view(n).clone()

    def times(self, n: int, K: Tensor) -> Tensor:
        return self.view(n) @ K

    def diagonal(self, n: int) -> Tensor:
        return self.view(n).diagonal()

    def grouped(self, n: int, r: np.ndarray, inv: np.ndarray, groups: int) -> np.ndarray:
        rows = np.arange(n, dtype=np.int64) * self.buffer.shape[1]
        return grouped_products(self.buffer.numpy().reshape(-1), rows, r, inv, groups)

    def add_outer(self, n: int, E: Tensor) -> None:
        view = self.view(n)
        for start in range(0, n, 512):
            view[start : start + 512] += E[start : start + 512] @ E.mT

    def append_row(self, n: int, row: Tensor, corner: Tensor) -> None:
        if self.buffer.shape[0] < n + 1:
            grown = self.buffer.new_zeros(_capacity(n + 1), _capacity(n + 1))
            grown[:n, :n] = self.view(n)
            self.buffer = grown
        self.buffer[n, :n] = row
        self.buffer[:n, n] = row
        self.buffer[n, n] = corner


class PackedInverse:
    """``W`` as its packed lower triangle in a 1-d buffer (a torch tensor)."""

    def __init__(self, buffer: Tensor) -> None:
        self.buffer = buffer

    @classmethod
    def from_square_in_place(cls, square: np.ndarray) -> PackedInverse:
        """Pack the lower triangle of a C-contiguous array that owns its memory, in it.

        Shrinking the array to the packed rows and their room (``realloc``) keeps
        the peak memory at the one square.
        """
        n = square.shape[0]
        _packed.pack_in_place(square)
        square.resize(_packed.offset(_capacity(n)), refcheck=False)
        return cls(torch.from_numpy(square))

    @classmethod
    def from_dense(cls, store: DenseInverse, n: int) -> PackedInverse:
        view = store.view(n).numpy()
        buffer = torch.empty(_packed.offset(_capacity(n)), dtype=store.buffer.dtype)
        packed = buffer.numpy()
        for i in range(n):
            packed[_packed.offset(i) : _packed.offset(i + 1)] = view[i, : i + 1]
        return cls(buffer)

    @property
    def nbytes(self) -> int:
        return self.buffer.numel() * self.buffer.element_size()

    def _rows(self, n: int) -> np.ndarray:
        return self.buffer[: _packed.offset(n)].numpy()

    def dense(self, n: int) -> Tensor:
        return torch.from_numpy(_packed.full_rows(self._rows(n), n, 0, n))

    def times(self, n: int, K: Tensor) -> Tensor:
        return _PackedTimes.apply(self.buffer[: _packed.offset(n)], K)

    def diagonal(self, n: int) -> Tensor:
        return torch.from_numpy(_packed.diagonal(self._rows(n), n))

    def grouped(self, n: int, r: np.ndarray, inv: np.ndarray, groups: int) -> np.ndarray:
        return grouped_products(self._rows(n), _packed.row_starts(n), r, inv, groups)

    def add_outer(self, n: int, E: Tensor) -> None:
        rows = self._rows(n)
        for start in range(0, n, 512):
            block = E[start : start + 512] @ E[: start + 512].mT
            _packed.add_lower(rows, start, block.numpy())
        # Written through NumPy: an in-place no-op through torch moves the buffer's
        # version, so that a graph saved before refuses its backward, as the square's does.
        self.buffer[:0].add_(0.0)

    def append_row(self, n: int, row: Tensor, corner: Tensor) -> None:
        at = _packed.offset(n)
        if self.buffer.shape[0] < at + n + 1:
            grown = self.buffer.new_empty(_packed.offset(_capacity(n + 1)))
            grown[:at] = self.buffer[:at]
            self.buffer = grown
        self.buffer[at : at + n] = row
        self.buffer[at + n] = corner


class _PackedTimes(torch.autograd.Function):
    # W K for the packed symmetric W (a constant) and K (n x m): W^T = W, so the
    # gradient towards K is W times the output's (itself differentiable).
    @staticmethod
    def forward(ctx, packed: Tensor, K: Tensor) -> Tensor:
        ctx.save_for_backward(packed)
        out = _packed.symmetric_times(packed.numpy(), K.shape[0], K.detach().numpy())
        return torch.from_numpy(out).to(K)

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[None, Tensor]:
        (packed,) = ctx.saved_tensors
        return None, _PackedTimes.apply(packed, grad)
