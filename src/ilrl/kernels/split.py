r"""The split kernel over an encoded action sequence (paper eq. 3).

An action sequence is encoded as ``max_length`` primitive ids followed by
``max_length`` reference ids (:ref:`method-kernel-choices`). The split kernel is the product
of one string subsequence kernel over the primitive half and one over the
reference half.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import torch
from gpytorch.kernels import Kernel
from torch import Tensor

from ilrl.kernels.subsequence import (
    SubsequenceStringKernel,
    collapse_copies,
    refuse_last_dim_is_batch,
    restore_batch,
    sequence_covariance,
)

__all__ = ["SplitSequenceKernel"]


class SplitSequenceKernel(Kernel):
    r"""``k(a, a') = k_str(prim(a), prim(a')) · k_str(ref(a), ref(a'))``.

    The paper has a single decay ``λ`` (eq. 2), so by default both halves share
    one: one hyperparameter, ``decay``, which matters when a value model is
    fitted to the handful of examples of the first episodes. With
    ``share_decay=False`` each half has its own (``primitive_kernel.decay``,
    ``reference_kernel.decay``), since the two alphabets (4 primitives, 13
    reference points) may call for different gap penalties.

    Args:
        max_length: The longest sequence; inputs have ``2 * max_length`` columns.
        max_order: The highest subsequence length of both string kernels;
            ``None`` for all.
        decay: Initial decay ``λ ∈ (0, 1]`` of both halves.
        normalize: Normalise each string kernel (the default).
        share_decay: One decay for both halves (the default) or one each.
        **kwargs: Passed to :class:`gpytorch.kernels.Kernel`.

    Inputs are `... x n x 2*max_length`: primitive ids, then reference ids, each
    right-padded with ``-1`` to the same length per row.
    """

    has_lengthscale = False

    def __init__(
        self,
        max_length: int,
        max_order: int | None = None,
        decay: float | Tensor = 0.5,
        normalize: bool = True,
        share_decay: bool = True,
        **kwargs: Any,
    ) -> None:
        batch_shape = torch.Size(kwargs.pop("batch_shape", torch.Size([])))
        super().__init__(**kwargs)
        if isinstance(max_length, bool) or not isinstance(max_length, int) or max_length < 1:
            raise ValueError(f"max_length must be a positive int, got {max_length!r}")
        self.max_length = max_length
        self.share_decay = bool(share_decay)
        self.primitive_kernel = SubsequenceStringKernel(
            max_order=max_order, decay=decay, normalize=normalize, batch_shape=batch_shape
        )
        self.reference_kernel = (
            None
            if self.share_decay
            else SubsequenceStringKernel(
                max_order=max_order, decay=decay, normalize=normalize, batch_shape=batch_shape
            )
        )

    @property
    def batch_shape(self) -> torch.Size:
        # Only the sub-kernels' batch shapes count: expand_batch and __getitem__
        # keep those right, while this kernel has no parameter of its own that
        # would carry an index.
        shapes = [k.batch_shape for _, k in self.named_sub_kernels()]
        return torch.broadcast_shapes(*shapes)

    @batch_shape.setter
    def batch_shape(self, val: torch.Size) -> None:
        self._batch_shape = val

    def named_sub_kernels(self) -> Iterator[tuple[str, Kernel]]:
        # Direct children only, so that expand_batch and __getitem__ rebuild
        # each sub-kernel once, under its own attribute name.
        for name, module in self.named_children():
            if isinstance(module, Kernel):
                yield name, module

    @property
    def max_order(self) -> int | None:
        return self.primitive_kernel.max_order

    @property
    def normalize(self) -> bool:
        return self.primitive_kernel.normalize

    @property
    def decay(self) -> Tensor:
        """The shared decay, `*batch_shape x 1` (only with ``share_decay=True``)."""
        if not self.share_decay:
            # Not AttributeError: torch.nn.Module.__getattr__ would replace the message.
            raise RuntimeError(
                "this SplitSequenceKernel has one decay per half: use "
                "primitive_kernel.decay and reference_kernel.decay"
            )
        return self.primitive_kernel.decay

    @decay.setter
    def decay(self, value: float | Tensor) -> None:
        self.primitive_kernel.decay = value
        if self.reference_kernel is not None:
            self.reference_kernel.decay = value

    def check_input(self, x: Tensor, name: str = "x") -> None:
        """Raise ``ValueError`` unless ``x`` is a valid `... x 2*max_length` encoding."""
        width = 2 * self.max_length
        if x.dim() < 2 or x.shape[-1] != width:
            raise ValueError(
                f"{name} must be `... x n x {width}` (2 * max_length = {width} columns: "
                f"primitive ids, then reference ids), got shape {tuple(x.shape)}"
            )
        pad_p = x[..., : self.max_length] == -1
        pad_r = x[..., self.max_length :] == -1
        mismatch = (pad_p != pad_r).any(dim=-1)
        if bool(mismatch.any()):
            idx = tuple(int(i) for i in mismatch.nonzero()[0])
            raise ValueError(
                f"{name} row {idx} has {int((~pad_p[idx]).sum())} primitive ids but "
                f"{int((~pad_r[idx]).sum())} reference ids: both halves must have the "
                "same length"
            )

    def forward(
        self,
        x1: Tensor,
        x2: Tensor,
        diag: bool = False,
        last_dim_is_batch: bool = False,
        **params: Any,
    ) -> Tensor:
        refuse_last_dim_is_batch(last_dim_is_batch)
        x1, x2, full_batch = collapse_copies(x1, x2)
        self.check_input(x1, "x1")
        if x2 is not x1:
            self.check_input(x2, "x2")
        L = self.max_length
        same = x1 is x2
        p1, r1 = x1[..., :L], x1[..., L:]
        p2, r2 = (p1, r1) if same else (x2[..., :L], x2[..., L:])
        ref = self.primitive_kernel if self.reference_kernel is None else self.reference_kernel
        k_p = sequence_covariance(
            p1, p2, self.primitive_kernel.decay.squeeze(-1), self.max_order, self.normalize, diag
        )
        k_r = sequence_covariance(
            r1, r2, ref.decay.squeeze(-1), self.max_order, self.normalize, diag
        )
        return restore_batch(torch.mul(k_p, k_r), full_batch, diag)
