"""Maximise an acquisition function over the one-edit neighbourhood of a sequence.

Action sequences have no useful gradient, so, as in the paper, the search is
local and exhaustive: the known good sequence and every sequence one edit away
from it (:meth:`ilrl.actions.ActionSpace.neighbors`), all at the current state,
evaluated in batches. This is what BoTorch's ``optimize_acqf_discrete`` does
for a fixed choice set; building the set needs the action space.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from botorch.acquisition import AcquisitionFunction
from torch import Tensor

from ilrl.actions import ActionSequence, ActionSpace

__all__ = ["neighborhood_inputs", "optimize_neighborhood"]


def neighborhood_inputs(
    space: ActionSpace, state: Tensor, start_sequence: ActionSequence, include_start: bool = True
) -> Tensor:
    """The model inputs of the candidates at ``state``.

    Args:
        space: The action space.
        state: The current state, a ``d_s`` tensor.
        start_sequence: The known good sequence.
        include_start: Put ``start_sequence`` itself first among the candidates.

    Returns:
        A ``b x 1 x (d_s + 2*max_length)`` tensor; its rows follow
        ``[start_sequence] + space.neighbors(start_sequence)``.
    """
    if state.dim() != 1:
        raise ValueError(f"state must be a 1-d tensor of features, got shape {tuple(state.shape)}")
    A = space.encode_neighbors(
        start_sequence, include_self=include_start, dtype=state.dtype, device=state.device
    )
    return torch.cat([state.expand(A.shape[0], -1), A], dim=-1).unsqueeze(-2)


def optimize_neighborhood(
    acq_function: AcquisitionFunction,
    space: ActionSpace,
    state: Tensor,
    start_sequence: ActionSequence,
    *,
    include_start: bool = True,
    extra: Sequence[ActionSequence] = (),
    admit: Callable[[Tensor, Tensor, Tensor], Tensor] | None = None,
    max_batch_size: int = 4096,
) -> tuple[ActionSequence, float] | None:
    """The candidate of highest acquisition value among ``start_sequence`` and its neighbours.

    Ties go to the earliest candidate, so ``start_sequence`` wins a tie.

    When the acquisition function has ``bounds(X)``
    (:class:`~ilrl.acquisition.expected_deviation.ExpectedDeviation` of a model
    with ``posterior_bounds``, a large :class:`~ilrl.models.mixture.MixtureQModel`),
    only the candidates whose bounds leave them a chance are evaluated exactly;
    the answer is the same.

    Args:
        acq_function: An acquisition function taking ``b x 1 x d`` inputs; with
            ``admit``, one with ``moments(X) -> (values, mean, variance)``, such as
            :class:`~ilrl.acquisition.ExpectedDeviation`.
        space: The action space.
        state: The current state, a ``d_s`` tensor (the model's dtype).
        start_sequence: The known good sequence to search around.
        include_start: Whether ``start_sequence`` itself is a candidate.
        extra: Further candidate sequences, after the neighbourhood (those already in it
            are not repeated).
        admit: ``admit(X, mean, variance)``: which of the candidates ``X``
            (``b x 1 x d``) may be chosen, a ``b`` bool tensor, from the
            posterior the values came from; row by row, and monotone (admitted
            at a mean and variance, admitted at a higher mean and lower variance).

        max_batch_size: Candidates evaluated per call, to bound memory.

    Returns:
        The best sequence and its acquisition value; ``None`` when ``admit``
        admits no candidate.
    """
    X = neighborhood_inputs(space, state, start_sequence, include_start)
    if extra:
        d = state.shape[0]
        codes = space.encode(extra, dtype=X.dtype, device=X.device)
        codes = codes[~(codes.unsqueeze(1) == X[:, 0, d:]).all(-1).any(-1)]
        if codes.shape[0]:
            rows = torch.cat([state.expand(codes.shape[0], -1), codes], -1)
            X = torch.cat([X, rows.unsqueeze(-2)])
    bounds = getattr(acq_function, "bounds", None)
    found = bounds(X) if bounds is not None and X.shape[0] > 1 else None
    if found is not None:
        best = _best_within_bounds(acq_function, X, found, admit)
        if best is None:
            return None
        return space.decode(X[best[0], 0, state.shape[0] :])[0], best[1]
    with torch.no_grad():
        if admit is None:
            values = torch.cat([acq_function(chunk) for chunk in X.split(max_batch_size)])
        else:
            values, mean, variance = acq_function.moments(X)
    if not torch.isfinite(values).all():
        raise RuntimeError("the acquisition function returned non-finite values")
    if admit is not None:
        values = values.masked_fill(~admit(X, mean, variance), float("-inf"))
        if not torch.isfinite(values).any():
            return None
    best = int(values.argmax())
    return space.decode(X[best, 0, state.shape[0] :])[0], float(values[best])


def _best_within_bounds(
    acq_function: AcquisitionFunction,
    X: Tensor,
    bounds: tuple[Tensor, ...],
    admit: Callable[[Tensor, Tensor, Tensor], Tensor] | None,
    chunk: int = 64,
) -> tuple[int, float] | None:
    """The search's answer from bounds on every candidate and exact values for a few.

    ``admit`` is row by row and monotone (see :meth:`ilrl.extensions.base.Part.admit`):
    a candidate admitted at the lowest mean and highest variance of its bounds is
    admitted whatever its posterior, one refused at the highest mean and lowest
    variance is refused. Only the candidates that may be admitted and whose upper
    bound reaches the best lower bound of a surely admitted one can win. They are
    evaluated exactly, ``chunk`` at a time in the order of their upper bounds,
    until no upper bound left reaches the best exact value; ties go to the
    earliest candidate, as in the plain search.
    """
    lo, hi, mean_lo, mean_hi, var_lo, var_hi = bounds
    if not (torch.isfinite(lo).all() and torch.isfinite(hi).all()):
        raise RuntimeError("the acquisition function returned non-finite bounds")
    if admit is None:
        sure = maybe = torch.ones(X.shape[0], dtype=torch.bool, device=X.device)
    else:
        sure = admit(X, mean_lo, var_hi)
        maybe = admit(X, mean_hi, var_lo) | sure
    floor = lo.masked_fill(~sure, float("-inf")).max()
    index = torch.nonzero(maybe & (hi >= floor)).reshape(-1)
    index = index[torch.argsort(-hi[index], stable=True)]
    best_i, best = -1, float("-inf")
    for part in index.split(chunk):
        if best_i >= 0 and float(hi[part[0]]) < best:
            break
        with torch.no_grad():
            if admit is None:
                values = acq_function(X[part])
            else:
                values, mean, variance = acq_function.moments(X[part])
        if not torch.isfinite(values).all():
            raise RuntimeError("the acquisition function returned non-finite values")
        if admit is not None:
            values = values.masked_fill(~admit(X[part], mean, variance), float("-inf"))
        for i, v in zip(part.tolist(), values.tolist(), strict=True):
            if v > best or (v == best and best_i >= 0 and i < best_i):
                best_i, best = i, v
    if best_i < 0:
        return None
    return best_i, best
