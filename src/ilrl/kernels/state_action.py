r"""The joint kernel over (state, action sequence) pairs (:ref:`method-kernels`).

``k((s, a), (s', a')) = k_rbf(s, s') · k̂_str(a, a')``, with the split kernel
:class:`~ilrl.kernels.split.SplitSequenceKernel` over the sequence encoding.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from gpytorch.kernels import Kernel
from gpytorch.kernels.rbf_kernel import postprocess_rbf
from torch import Tensor

from ilrl.kernels.split import SplitSequenceKernel
from ilrl.kernels.subsequence import collapse_copies, refuse_last_dim_is_batch, restore_batch

__all__ = ["StateActionKernel"]


class StateActionKernel(Kernel):
    r"""RBF over the state columns times the split string kernel over the rest.

    ``k(x, x') = exp(-‖s - s'‖² / (2 ℓ²)) · k_prim(a, a') · k_ref(a, a')``.

    The RBF width is a model choice (:ref:`method-value-model`: 0.25 for the
    success GP, 0.055 for the failure GP), so the lengthscale is *fixed* by default:
    its raw parameter does not require grad and ``fit_gpytorch_mll`` leaves it
    alone. Pass ``fit_lengthscale=True`` to fit it (and ``ard=True`` for one
    lengthscale per state feature).

    Args:
        state_dim: Number of state features ``d_s`` (the first columns).
        max_length: The longest action sequence of the encoding.
        lengthscale: Initial (or fixed) RBF lengthscale ``ℓ``.
        max_order: The highest subsequence length; ``None`` for all.
        decay: Initial decay ``λ ∈ (0, 1]`` of the string kernels.
        normalize: Normalise the string kernels (the default).
        share_decay: One decay for primitives and references (the default).
        fit_lengthscale: Let the lengthscale be fitted.
        ard: One lengthscale per state feature (`*batch_shape x 1 x state_dim`).
        **kwargs: Passed to :class:`gpytorch.kernels.Kernel` (``batch_shape``,
            ``lengthscale_prior``, ``lengthscale_constraint``, ``active_dims``).

    Inputs are `... x n x (state_dim + 2*max_length)`: the state features, then
    the encoding of :meth:`ilrl.actions.ActionSpace.encode`.
    """

    has_lengthscale = True

    def __init__(
        self,
        state_dim: int,
        max_length: int,
        lengthscale: float | Tensor = 0.25,
        max_order: int | None = None,
        decay: float | Tensor = 0.5,
        normalize: bool = True,
        share_decay: bool = True,
        fit_lengthscale: bool = False,
        ard: bool = False,
        **kwargs: Any,
    ) -> None:
        if isinstance(state_dim, bool) or not isinstance(state_dim, int) or state_dim < 1:
            raise ValueError(f"state_dim must be a positive int, got {state_dim!r}")
        if "ard_num_dims" in kwargs:
            raise ValueError("use ard=True for one lengthscale per state feature")
        super().__init__(ard_num_dims=state_dim if ard else None, **kwargs)
        # gpytorch's debug check compares ard_num_dims with the whole input
        # width; the lengthscale covers the state columns only.
        self.ard_num_dims = None
        self.state_dim = state_dim
        self.sequence_kernel = SplitSequenceKernel(
            max_length,
            max_order=max_order,
            decay=decay,
            normalize=normalize,
            share_decay=share_decay,
            batch_shape=self.batch_shape,
        )
        self.lengthscale = lengthscale
        self.raw_lengthscale.requires_grad_(bool(fit_lengthscale))

    def named_sub_kernels(self) -> Iterator[tuple[str, Kernel]]:
        # Direct children only (see SplitSequenceKernel.named_sub_kernels).
        for name, module in self.named_children():
            if isinstance(module, Kernel):
                yield name, module

    @property
    def max_length(self) -> int:
        return self.sequence_kernel.max_length

    @property
    def decay(self) -> Tensor:
        """The string kernels' shared decay, `*batch_shape x 1`."""
        return self.sequence_kernel.decay

    @decay.setter
    def decay(self, value: float | Tensor) -> None:
        self.sequence_kernel.decay = value

    def _check_width(self, x: Tensor, name: str) -> None:
        width = self.state_dim + 2 * self.max_length
        if x.dim() < 2 or x.shape[-1] != width:
            raise ValueError(
                f"{name} must be `... x n x {width}` (state_dim {self.state_dim} + "
                f"2 * max_length {2 * self.max_length}), got shape {tuple(x.shape)}"
            )

    def state_covariance(self, s1: Tensor, s2: Tensor | None = None, diag: bool = False) -> Tensor:
        """The RBF factor ``exp(-‖s - s'‖² / (2 ℓ²))`` between state rows (no outputscale).

        The one RBF of the value model: :meth:`forward` and the mixture's
        memoised cross-covariances both use it.

        Args:
            s1: States, ``... x n x d_s``.
            s2: States, ``... x m x d_s`` (``None``: ``s1`` itself).
            diag: Only the diagonal (``s1`` against ``s2`` row by row).

        Returns:
            ``... x n x m`` (``... x n`` with ``diag``).
        """
        a = s1.div(self.lengthscale)
        b = a if s2 is None else s2.div(self.lengthscale)
        return postprocess_rbf(self.covar_dist(a, b, square_dist=True, diag=diag))

    def forward(
        self,
        x1: Tensor,
        x2: Tensor,
        diag: bool = False,
        last_dim_is_batch: bool = False,
        **params: Any,
    ) -> Tensor:
        refuse_last_dim_is_batch(last_dim_is_batch)
        self._check_width(x1, "x1")
        if x2 is not x1:
            self._check_width(x2, "x2")
        # GPyTorch's posterior passes the training inputs repeated over the
        # test batch: compute on one copy.
        x1, x2, full_batch = collapse_copies(x1, x2)
        d = self.state_dim
        same = x1 is x2
        k_state = self.state_covariance(x1[..., :d], None if same else x2[..., :d], diag=diag)
        a1 = x1[..., d:]
        a2 = a1 if same else x2[..., d:]
        k_seq = self.sequence_kernel.forward(a1, a2, diag=diag)
        return restore_batch(k_state * k_seq.to(k_state.dtype), full_batch, diag)
