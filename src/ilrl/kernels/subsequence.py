r"""The string subsequence kernel of Lodhi et al. (2002), exact and differentiable.

Paper eqs. (1)-(2) (:ref:`method-kernels`): for sequences ``x`` and ``x'`` of symbol ids,

    k(x, x') = Σ_{m=1}^{M} Σ_{u ∈ A^m} φ_u(x) φ_u(x'),   φ_u(x) = Σ_{i : x[i] = u} λ^{l(i)},

where ``i`` runs over strictly increasing index tuples and ``l(i)`` is the span
``i_last - i_first + 1``. ``M = max_order``; ``None`` takes every order, which
for a pair means orders up to the shorter of the two (higher ones vanish).

The dynamic programme runs compiled (numba, see :mod:`ilrl.kernels._ssk_numba`)
on the CPU in float64 and carries ``∂k/∂λ`` forward in the same pass when a
gradient is needed; a :class:`torch.autograd.Function` turns that into the
backward pass. Identical rows are computed once.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
import torch
from gpytorch.constraints import Interval
from gpytorch.kernels import Kernel
from gpytorch.priors import Prior
from torch import Tensor

from ilrl.kernels import _ssk_numba

__all__ = [
    "DecayInterval",
    "SubsequenceStringKernel",
    "collapse_copies",
    "restore_batch",
    "sequence_covariance",
    "validate_ids",
]

#: A raw value whose sigmoid is exactly 1.0 in float32 and float64.
_RAW_AT_ONE = 40.0


class DecayInterval(Interval):
    """The interval ``(0, 1]`` of a decay, through a sigmoid.

    A plain :class:`~gpytorch.constraints.Interval` cannot represent its upper
    bound: ``logit(1) = inf``. The decay ``λ = 1`` (no gap penalty) is part of
    the model (paper eq. 2: ``λ ∈ (0, 1]``), so this constraint maps it to the finite raw
    value ``40``, whose sigmoid rounds to exactly ``1.0`` in float32 and float64.
    At that raw value the gradient is ~1e-17: a decay set to 1.0 stays there
    under fitting; start fits from the interior.
    """

    def __init__(self, initial_value: Tensor | float | None = None) -> None:
        super().__init__(0.0, 1.0, initial_value=initial_value)

    def inverse_transform(self, transformed_tensor: Tensor) -> Tensor:
        raw = super().inverse_transform(transformed_tensor.clamp(max=1.0))
        return torch.where(transformed_tensor >= 1.0, torch.full_like(raw, _RAW_AT_ONE), raw)


#: The largest symbol id the kernels take: ids pass through float64, exact up to 2**53.
MAX_ID = 2**53 - 1


def validate_ids(x: Tensor, name: str = "x") -> None:
    """Check that ``x`` holds id sequences: integers ``>= 0``, right-padded with ``-1``.

    Args:
        x: A ``... x L`` tensor.
        name: How to call ``x`` in the error message.

    Raises:
        ValueError: On non-integer or non-finite ids, ids below ``-1`` or above
            :data:`MAX_ID`, or a padding entry followed by an id.
    """
    if x.dim() < 1:
        raise ValueError(f"{name} must have at least one dimension (the sequence), got a scalar")
    if x.is_complex():
        raise ValueError(f"{name} must hold real ids, got dtype {x.dtype}")
    if x.numel() == 0:
        return
    xd = x.detach()
    if xd.is_floating_point():
        bad = ~torch.isfinite(xd) | (xd != torch.round(xd))
        if bool(bad.any()):
            idx = tuple(int(i) for i in bad.nonzero()[0])
            raise ValueError(
                f"{name} holds a non-integer id {float(xd[idx])!r} at index {idx}: "
                "ids must be integers >= 0, padded with -1"
            )
    low = xd < -1
    if bool(low.any()):
        idx = tuple(int(i) for i in low.nonzero()[0])
        raise ValueError(
            f"{name} holds id {float(xd[idx])!r} at index {idx}: ids must be >= 0, "
            "and -1 is the padding"
        )
    high = xd > MAX_ID
    if bool(high.any()):
        idx = tuple(int(i) for i in high.nonzero()[0])
        raise ValueError(
            f"{name} holds id {xd[idx].item()!r} at index {idx}: ids must be at most "
            f"{MAX_ID} (2**53 - 1, the largest a float64 holds exactly; larger ids would be "
            "rounded, so different ids would match); renumber the symbols"
        )
    pad = xd == -1
    gap = pad[..., :-1] & ~pad[..., 1:]
    if bool(gap.any()):
        idx = tuple(int(i) for i in gap.nonzero()[0])
        raise ValueError(
            f"{name} has padding followed by an id in the sequence at index {idx[:-1]} "
            f"(position {idx[-1]}): sequences must be right-padded with -1"
        )


# Random odd weights of a multiplicative row hash (fixed seed: reproducible).
_HASH_WEIGHTS = np.random.default_rng(20130101).integers(1, 2**62, 4096, dtype=np.uint64) | 1


def _hashed_unique_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The unique rows of ``rows`` and each row's index among them, by row hash.

    Sorting 64-bit row hashes is many times faster than numpy's row-wise
    unique. The result is checked: ``None`` when two different rows share a
    hash, or when the rows are wider than the hash's weights.

    Returns:
        ``(uniq, inv)`` with ``uniq[inv] == rows`` and no row twice in
        ``uniq`` (ordered by hash), or ``None``.
    """
    width = rows.shape[1]
    if width > len(_HASH_WEIGHTS):
        return None
    keys = ((rows + 2).astype(np.uint64) * _HASH_WEIGHTS[:width]).sum(axis=1, dtype=np.uint64)
    _, first, inv = np.unique(keys, return_index=True, return_inverse=True)
    uniq = rows[first]
    inv = inv.reshape(-1)
    if not np.array_equal(uniq[inv], rows):
        return None
    return uniq, inv


def _unique_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(rows, axis=0, return_inverse=True)`` up to order, but fast.

    By :func:`_hashed_unique_rows`; where the hash cannot tell the rows apart,
    by numpy's row-wise unique.
    """
    hashed = _hashed_unique_rows(rows)
    if hashed is not None:
        return hashed
    uniq, inv = np.unique(rows, axis=0, return_inverse=True)
    return uniq, inv.reshape(-1)


def refuse_last_dim_is_batch(last_dim_is_batch: bool) -> None:
    """Refuse GPyTorch's ``last_dim_is_batch``: a string kernel compares whole sequences.

    A sequence's encoding spans all its columns, so one kernel per input
    dimension (what the flag asks for) compares nothing meaningful.
    """
    if last_dim_is_batch:
        raise ValueError(
            "string kernels compare whole sequences, so last_dim_is_batch (one kernel per "
            "input dimension) has no meaning for them; call the kernel without it"
        )


def collapse_copies(x1: Tensor, x2: Tensor) -> tuple[Tensor, Tensor, torch.Size]:
    """Both inputs with their repeated batch dimensions collapsed (see
    :func:`_collapse_copies`), and the broadcast batch shape to restore with
    :func:`restore_batch`."""
    full_batch = torch.broadcast_shapes(x1.shape[:-2], x2.shape[:-2])
    c1 = _collapse_copies(x1)
    return c1, (c1 if x2 is x1 else _collapse_copies(x2)), full_batch


def restore_batch(res: Tensor, full_batch: torch.Size, diag: bool) -> Tensor:
    """Expand a covariance computed on collapsed inputs back to ``full_batch``."""
    tail = 1 if diag else 2
    batch = torch.broadcast_shapes(full_batch, res.shape[: res.dim() - tail])
    return res.expand(*batch, *res.shape[res.dim() - tail :])


def _collapse_copies(x: Tensor) -> Tensor:
    """Narrow to size 1 every batch dimension along which ``x`` only repeats itself.

    GPyTorch hands its training inputs to the kernel expanded (or copied) over
    the test batch, e.g. `b x n x L` for ``b`` test points; computing on one
    copy and broadcasting the result saves ``b - 1`` copies of the work.
    """
    for dim in range(x.dim() - 2):
        if x.shape[dim] > 1 and (x.stride(dim) == 0 or bool((x == x.narrow(dim, 0, 1)).all())):
            x = x.narrow(dim, 0, 1)
    return x


def _as_ids(x: Tensor) -> np.ndarray:
    return x.detach().to("cpu", torch.float64).reshape(-1, x.shape[-1]).numpy().astype(np.int64)


class _Plan:
    """What to compute for one call: a table of unique rows and the entries wanted."""

    def __init__(
        self,
        seqs: np.ndarray,
        max_order: int,
        normalize: bool,
        mode: str,
        first: np.ndarray,
        second: np.ndarray,
        out_shape: tuple[int, ...],
        gather: tuple[np.ndarray, ...] | None = None,
    ) -> None:
        self.table = _ssk_numba.make_table(seqs)
        self.max_order = max_order
        self.normalize = normalize
        self.mode = mode
        self.first = np.ascontiguousarray(first, dtype=np.int64)
        self.second = np.ascontiguousarray(second, dtype=np.int64)
        self.out_shape = out_shape
        # Indices that spread the computed (unique) entries over the output;
        # done here in numpy rather than as a differentiable torch gather,
        # whose backward (a scatter-add) would cost more than the kernel.
        self.gather = gather

    def _spread(self, K: np.ndarray) -> np.ndarray:
        if self.gather is not None:
            K = K[self.gather]
        return K.reshape(self.out_shape)

    def run(self, lam: float, want_grad: bool) -> tuple[np.ndarray, np.ndarray]:
        if self.normalize:
            d, dd = _ssk_numba.ssk_diag(self.table, self.max_order, lam, want_grad)
        else:
            d = dd = np.zeros(1)
        args = (self.max_order, lam, want_grad, self.normalize, d, dd)
        if self.mode == "symmetric":
            K, dK = _ssk_numba.ssk_symmetric(self.table, self.first, *args)
        elif self.mode == "cross":
            K, dK = _ssk_numba.ssk_cross(self.table, self.first, self.second, *args)
        else:
            K, dK = _ssk_numba.ssk_pairs(self.table, self.first, self.second, *args)
        K = self._spread(K)
        return K, (self._spread(dK) if want_grad else dK)


class _SSKFunction(torch.autograd.Function):
    """``decay -> K`` with ``∂K/∂λ`` from the forward-mode DP."""

    @staticmethod
    def forward(ctx: Any, decay: Tensor, plan: _Plan, want_grad: bool) -> Tensor:
        K, dK = plan.run(float(decay), want_grad)
        if want_grad:
            ctx.save_for_backward(torch.from_numpy(np.ascontiguousarray(dK)))
        return torch.from_numpy(np.ascontiguousarray(K))

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx: Any, grad_out: Tensor) -> tuple[Tensor | None, None, None]:
        (dK,) = ctx.saved_tensors
        return (grad_out * dK).sum().to(grad_out.dtype).reshape(()), None, None


def _single_decay_covariance(
    x1: Tensor, x2: Tensor, decay: Tensor, max_order: int, normalize: bool, diag: bool
) -> Tensor:
    """Float64 CPU covariance for one scalar decay; shapes as :func:`sequence_covariance`."""
    b1, b2 = x1.shape[:-2], x2.shape[:-2]
    n1, n2 = x1.shape[-2], x2.shape[-2]
    batch = torch.broadcast_shapes(b1, b2)
    same = x1 is x2 or (x1.shape == x2.shape and torch.equal(x1, x2))
    if diag:
        out_shape = (*batch, n1)
    else:
        out_shape = (*batch, n1, n2)
    if math.prod(out_shape) == 0:
        return torch.zeros(out_shape, dtype=torch.float64) + 0.0 * decay
    if diag and same and normalize:
        # k(x, x) / sqrt(k(x, x) k(x, x)) = 1 (an all-padding row is 1 with itself too):
        # the prior variance GP predictions ask for on every call needs no DP.
        return torch.ones(out_shape, dtype=torch.float64) + 0.0 * decay

    a1 = _as_ids(x1)
    rows = a1 if same else np.concatenate([a1, _as_ids(x2)])
    uniq, inv = _unique_rows(rows)
    if len(uniq) == len(rows):
        # No duplicates: keep the rows' own order so the common Gram needs no gather.
        uniq, inv = rows, np.arange(len(rows))
    inv1 = inv[: len(a1)].reshape(*b1, n1)
    inv2 = inv1 if same else inv[len(a1) :].reshape(*b2, n2)
    n_unique = len(uniq)
    want_grad = torch.is_grad_enabled() and decay.requires_grad

    if diag:
        first = np.broadcast_to(inv1, (*batch, n1)).ravel()
        second = np.broadcast_to(inv2, (*batch, n1)).ravel()
        plan = _Plan(uniq, max_order, normalize, "pairs", first, second, out_shape)
        return _SSKFunction.apply(decay, plan, want_grad)

    set1 = np.unique(inv1)
    set2 = set1 if same else np.unique(inv2)
    symmetric = same or (len(set1) == len(set2) and bool(np.all(set1 == set2)))
    dense_cost = len(set1) * (len(set1) + 1) // 2 if symmetric else len(set1) * len(set2)
    wanted = math.prod(out_shape)
    if dense_cost <= wanted:
        pos1 = np.searchsorted(set1, inv1)
        pos2 = np.searchsorted(set2, inv2)
        identity = (
            math.prod(b1) == 1
            and math.prod(b2) == 1
            and len(set1) == n1
            and len(set2) == n2
            and bool(np.all(pos1.ravel() == np.arange(n1)))
            and bool(np.all(pos2.ravel() == np.arange(n2)))
        )
        gather = None if identity else (pos1[..., :, None], pos2[..., None, :])
        mode = "symmetric" if symmetric else "cross"
        plan = _Plan(uniq, max_order, normalize, mode, set1, set2, out_shape, gather)
        return _SSKFunction.apply(decay, plan, want_grad)

    # Batches of different inputs: compute only the (unique) pairs wanted.
    first = np.broadcast_to(inv1[..., :, None], out_shape).ravel()
    second = np.broadcast_to(inv2[..., None, :], out_shape).ravel()
    if same:
        first, second = np.minimum(first, second), np.maximum(first, second)
    keys, key_inv = np.unique(first * n_unique + second, return_inverse=True)
    plan = _Plan(
        uniq,
        max_order,
        normalize,
        "pairs",
        keys // n_unique,
        keys % n_unique,
        out_shape,
        (key_inv.reshape(out_shape),),
    )
    return _SSKFunction.apply(decay, plan, want_grad)


def sequence_covariance(
    x1: Tensor,
    x2: Tensor,
    decay: Tensor | float,
    max_order: int | None = None,
    normalize: bool = True,
    diag: bool = False,
) -> Tensor:
    """The subsequence kernel between two batches of id sequences.

    Args:
        x1: `... x n x L` ids, right-padded with ``-1``.
        x2: `... x m x L` ids (batch shape broadcastable with ``x1``'s).
        decay: The decay ``λ ∈ (0, 1]``: a float, or a tensor whose shape
            broadcasts against the batch shape (e.g. a kernel's batch shape).
        max_order: The highest order ``M``; ``None`` for all orders.
        normalize: Divide by ``sqrt(k(x, x) k(x', x'))``.
        diag: Return only ``k(x1[..., i, :], x2[..., i, :])`` (needs ``n == m``).

    Returns:
        `... x n x m` (or `... x n` with ``diag``), in ``x1``'s floating dtype
        (the default dtype for integer input) and on its device. Differentiable
        with respect to ``decay``.

    Raises:
        ValueError: On invalid ids, mismatched widths, ``n != m`` with
            ``diag``, a decay outside ``(0, 1]``, or a bad ``max_order``.
    """
    if x1.dim() < 2 or x2.dim() < 2:
        raise ValueError(
            f"inputs must be `... x n x L`, got shapes {tuple(x1.shape)} and {tuple(x2.shape)}"
        )
    if x1.shape[-1] != x2.shape[-1]:
        raise ValueError(
            f"x1 and x2 must have the same sequence width, got {x1.shape[-1]} and {x2.shape[-1]}"
        )
    if diag and x1.shape[-2] != x2.shape[-2]:
        raise ValueError(
            f"diag=True needs as many rows in x1 as in x2, got {x1.shape[-2]} and {x2.shape[-2]}"
        )
    x1, x2, full_batch = collapse_copies(x1, x2)
    validate_ids(x1, "x1")
    if x2 is not x1:
        validate_ids(x2, "x2")
    order = _check_max_order(max_order)
    if order is None:
        order = max(int(x1.shape[-1]), 1)
    out_dtype = x1.dtype if x1.is_floating_point() else torch.get_default_dtype()
    # A float decay must not pass through float32 (the default dtype).
    decay_t = decay if isinstance(decay, Tensor) else torch.tensor(decay, dtype=torch.float64)
    decay64 = decay_t.to(device="cpu", dtype=torch.float64)
    if bool(((decay64 <= 0) | (decay64 > 1) | ~torch.isfinite(decay64)).any()):
        raise ValueError(f"decay must lie in (0, 1], got {decay64.detach().tolist()}")
    _check_no_overflow(x1, x2, float(decay64.detach().max()), order)

    tail = 1 if diag else 2
    if decay64.numel() == 1:
        res = _single_decay_covariance(x1, x2, decay64.reshape(()), order, normalize, diag)
        # Restore the batch dimensions collapsed above, and any leading ones
        # a kernel batch shape of ones adds.
        target = torch.broadcast_shapes(full_batch, decay64.shape)
        res = res.expand(*target, *res.shape[res.dim() - tail :])
        return res.to(device=x1.device, dtype=out_dtype)

    # A batch of decays (a kernel with a batch shape): one DP per batch element.
    tail1, tail2 = x1.shape[-2:], x2.shape[-2:]
    batch = torch.broadcast_shapes(x1.shape[:-2], x2.shape[:-2], decay64.shape)
    x1e = x1.expand(*batch, *tail1).reshape(-1, *tail1)
    x2e = x2.expand(*batch, *tail2).reshape(-1, *tail2)
    de = decay64.expand(batch).reshape(-1)
    parts = [
        _single_decay_covariance(x1e[b], x2e[b], de[b], order, normalize, diag)
        for b in range(de.numel())
    ]
    res = torch.stack(parts).reshape(*batch, *parts[0].shape)
    target = torch.broadcast_shapes(full_batch, decay64.shape)
    return res.expand(*target, *res.shape[res.dim() - tail :]).to(device=x1.device, dtype=out_dtype)


#: The largest unnormalised kernel value the float64 DP may reach (float64 ends near 1.8e308).
_LARGEST_VALUE = 1e300


@functools.lru_cache(maxsize=256)
def _log_bound(n: int, decay: float, max_order: int) -> float:
    """``log sum_k C(n, k)^2 decay^(2k)``, ``k = 1 .. min(max_order, n)``."""
    log_decay = math.log(decay)
    terms = [
        2 * (math.lgamma(n + 1) - math.lgamma(k + 1) - math.lgamma(n - k + 1)) + 2 * k * log_decay
        for k in range(1, min(max_order, n) + 1)
    ]
    top = max(terms)
    return top + math.log(sum(math.exp(t - top) for t in terms))


def _check_no_overflow(x1: Tensor, x2: Tensor, decay: float, max_order: int) -> None:
    """Refuse inputs whose unnormalised kernel could overflow float64 (and turn into NaN).

    ``k(x, x') <= sum_k C(n, k)^2 decay^(2k)`` over subsequence lengths ``k <=
    max_order``, ``n`` the longest sequence: every pair of index tuples counts
    at most once, with a span weight of at most ``decay^k`` each.
    """
    width = int(x1.shape[-1])
    if width == 0 or _log_bound(width, decay, max_order) <= math.log(_LARGEST_VALUE):
        return  # not even sequences that fill the encoding can overflow
    n = max(int((x1 >= 0).sum(-1).max()) if x1.numel() else 0,
            int((x2 >= 0).sum(-1).max()) if x2.numel() else 0)  # fmt: skip
    if n and _log_bound(n, decay, max_order) > math.log(_LARGEST_VALUE):
        raise ValueError(
            f"sequences of {n} steps at decay {decay:g} (max_order {max_order}) would overflow "
            f"the string kernel's float64 sums; use shorter sequences, a smaller decay or a "
            f"smaller max_order"
        )


def _check_max_order(max_order: int | None) -> int | None:
    if max_order is None:
        return None
    if isinstance(max_order, bool) or not isinstance(max_order, (int, np.integer)):
        raise ValueError(f"max_order must be a positive int or None, got {max_order!r}")
    if max_order < 1:
        raise ValueError(f"max_order must be >= 1 or None, got {max_order}")
    return int(max_order)


class SubsequenceStringKernel(Kernel):
    r"""Lodhi's string subsequence kernel, summed over orders 1..``max_order``.

    Paper eqs. (1)-(2) exactly: ``k(x, x') = Σ_u φ_u(x) φ_u(x')`` over all
    subsequences ``u`` of length ``1..max_order``, with span decay ``λ``,
    optionally normalised to ``k(x, x') / sqrt(k(x, x) k(x', x'))``. Under
    normalisation an empty (all-padding) sequence has similarity 1 with itself
    and 0 with anything else; unnormalised it is 0 everywhere.

    Args:
        max_order: The highest subsequence length; ``None`` takes every length.
        decay: Initial ``λ ∈ (0, 1]``.
        normalize: Normalise the kernel (the default, ilrl's own:
            :ref:`method-kernel-choices`).
        decay_prior: Optional prior on ``decay``.
        decay_constraint: Constraint on ``decay``; default :class:`DecayInterval`.
        **kwargs: Passed to :class:`gpytorch.kernels.Kernel` (``batch_shape``,
            ``active_dims``).

    Inputs are `... x n x L` float ids (integers ``>= 0``), right-padded with
    ``-1``; the output is `... x n x m`, in the inputs' dtype and device.

    Example:
        >>> k = SubsequenceStringKernel(max_order=3, decay=0.5)
        >>> X = torch.tensor([[0.0, 1.0, 2.0], [0.0, 2.0, -1.0]])
        >>> k(X).to_dense().shape
        torch.Size([2, 2])
    """

    has_lengthscale = False

    def __init__(
        self,
        max_order: int | None = None,
        decay: float | Tensor = 0.5,
        normalize: bool = True,
        decay_prior: Prior | None = None,
        decay_constraint: Interval | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(**kwargs)
        self.max_order = _check_max_order(max_order)
        self.normalize = bool(normalize)
        self.register_parameter(
            name="raw_decay", parameter=torch.nn.Parameter(torch.zeros(*self.batch_shape, 1))
        )
        self.register_constraint(
            "raw_decay", DecayInterval() if decay_constraint is None else decay_constraint
        )
        if decay_prior is not None:
            self.register_prior(
                "decay_prior", decay_prior, lambda m: m.decay, lambda m, v: m._set_decay(v)
            )
        self.decay = decay

    @property
    def decay(self) -> Tensor:
        """The decay ``λ``, `*batch_shape x 1`."""
        return self.raw_decay_constraint.transform(self.raw_decay)

    @decay.setter
    def decay(self, value: float | Tensor) -> None:
        self._set_decay(value)

    def _set_decay(self, value: float | Tensor) -> None:
        value = torch.as_tensor(value, dtype=self.raw_decay.dtype, device=self.raw_decay.device)
        if bool(((value <= 0) | (value > 1) | ~torch.isfinite(value)).any()):
            raise ValueError(f"decay must lie in (0, 1], got {value.tolist()}")
        # initialize() broadcasts a single value over the batch itself.
        self.initialize(raw_decay=self.raw_decay_constraint.inverse_transform(value))

    def forward(
        self,
        x1: Tensor,
        x2: Tensor,
        diag: bool = False,
        last_dim_is_batch: bool = False,
        **params: Any,
    ) -> Tensor:
        refuse_last_dim_is_batch(last_dim_is_batch)
        return sequence_covariance(
            x1, x2, self.decay.squeeze(-1), self.max_order, self.normalize, diag
        )
