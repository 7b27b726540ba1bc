r"""Choosing how to learn in an episode (paper eq. 4, :ref:`method-decision`).

Over the positive experiences ``X+`` (reward > 0) the learner finds

.. math::

    \hat{x} = \arg\min_{(s, a) \in X^+} \alpha (Q_{max} - \mu(s, a))
              + \lVert s_{curr} - s \rVert_2 ,

a sequence that worked well in a similar state. If the score is below
``theta`` it acts on its own, searching around ``a_hat`` (paper eq. 5);
otherwise it proposes its best known sequence to the teacher, who approves or
rejects it. Without any positive experience it asks for a demonstration.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import torch
from botorch.models.model import Model
from torch import Tensor

from ilrl.actions import ActionSequence, ActionSpace, unique_codes

__all__ = [
    "Assessment",
    "Decision",
    "best_known_sequence",
    "decide",
    "decision_scores",
    "known_sequence_means",
]


class Decision(str, Enum):
    """What the learner does in an episode: the one vocabulary of eq. (4), plans and records.

    Eq. (4)'s :class:`Assessment`, a planning policy's
    :class:`~ilrl.learner.Plan` and a stored :class:`~ilrl.records.Episode`
    all say it with these three values; whether the teacher approved a
    proposal is the episode's ``approved``.
    """

    #: Act alone: execute a sequence without asking.
    ACT = "act"
    #: Propose a sequence to the teacher, who approves or rejects it (and then demonstrates).
    PROPOSE = "propose"
    #: Ask the teacher for a demonstration directly.
    DEMONSTRATE = "demonstrate"

    def __str__(self) -> str:
        return self.value


ACT, PROPOSE, DEMONSTRATE = Decision.ACT, Decision.PROPOSE, Decision.DEMONSTRATE


@dataclass(frozen=True)
class Assessment:
    """The outcome of eq. (4) for one episode.

    Attributes:
        kind: :attr:`Decision.ACT` (on its own), :attr:`Decision.PROPOSE` (to
            the teacher) or :attr:`Decision.DEMONSTRATE` (ask for a
            demonstration: no positive experience).
        score: The eq. (4) score of the chosen example (``None`` without one).
        example_index: Index of the chosen example among the positives.
        example_state: Its state, a ``d_s`` tensor.
        example_sequence: Its sequence ``a_hat``, where autonomous search starts.
        proposal: What to execute or show: ``a_hat`` when acting, the best
            known sequence for the current state when proposing.
    """

    kind: Decision
    score: float | None = None
    example_index: int | None = None
    example_state: Tensor | None = None
    example_sequence: ActionSequence | None = None
    proposal: ActionSequence | None = None


def _distances(
    positives: Tensor, state: Tensor, state_dim: int, state_weights: Tensor | None
) -> Tensor:
    diff = positives[:, :state_dim] - state
    if state_weights is not None:
        diff = diff * state_weights
    return torch.linalg.vector_norm(diff, dim=-1)


def decision_scores(
    model: Model,
    positives: Tensor,
    state: Tensor,
    *,
    state_dim: int,
    alpha: float = 1.0,
    q_max: float = 1.0,
    state_weights: Tensor | None = None,
) -> Tensor:
    r"""The eq. (4) score of every positive experience.

    Args:
        model: The value model.
        positives: A ``n+ x d`` tensor of positive experiences.
        state: The current state, a ``d_s`` tensor.
        state_dim: ``d_s``, the number of leading state columns.
        alpha: Weight of the value gap against the state distance.
        q_max: The best possible value.
        state_weights: Per-feature weights ``w`` of the distance
            ``||w * (s_curr - s)||`` (``None``: all ones), a ``d_s`` tensor. They
            let the state's scale in eq. (4) differ from its scale in the kernel.

    Returns:
        A ``n+`` tensor of scores (lower is better).
    """
    if positives.shape[0] == 0:
        return positives.new_zeros(0)
    distance = _distances(positives, state, state_dim, state_weights)
    with torch.no_grad():
        mu = model.posterior(positives.unsqueeze(-2)).mean.reshape(-1)
    return alpha * (q_max - mu) + distance


def _best_score(
    model: Model,
    positives: Tensor,
    state: Tensor,
    *,
    state_dim: int,
    alpha: float,
    q_max: float,
    state_weights: Tensor | None,
    chunk: int = 64,
) -> tuple[int, float]:
    """The argmin of :func:`decision_scores` and its score, evaluating few positives.

    When ``positives`` are the success GP's own training inputs, a cheap upper
    bound on their posterior means gives a lower bound on their scores; they are
    scored exactly in order of that bound until no unscored one can win. The
    result is the exact argmin (ties to the lower index). A model's
    ``positive_posterior_mean(index)`` may give those means from its training
    data (or ``None``: the posterior does).
    """
    bound_fn = getattr(model, "positive_mean_upper_bound", None)
    success_X = getattr(getattr(model, "success_gp", None), "train_X", None)
    if bound_fn is None or success_X is None or positives is not success_X:
        scores = decision_scores(
            model,
            positives,
            state,
            state_dim=state_dim,
            alpha=alpha,
            q_max=q_max,
            state_weights=state_weights,
        )
        index = int(scores.argmin())
        return index, float(scores[index])
    positive_mean = getattr(model, "positive_posterior_mean", None)
    distance = _distances(positives, state, state_dim, state_weights)
    # The slack covers rounding between the bound and the posterior's own arithmetic.
    lower = alpha * (q_max - bound_fn()) + distance - 1e-9
    order = torch.argsort(lower, stable=True)
    best_i, best = -1, float("inf")
    for start in range(0, order.shape[0], chunk):
        idx = order[start : start + chunk]
        if float(lower[idx[0]]) > best:
            break
        with torch.no_grad():
            mu = positive_mean(idx) if positive_mean is not None else None
            if mu is None:
                mu = model.posterior(positives[idx].unsqueeze(-2)).mean.reshape(-1)
        scores = alpha * (q_max - mu) + distance[idx]
        for i, v in zip(idx.tolist(), scores.tolist(), strict=True):
            if v < best or (v == best and i < best_i):
                best_i, best = i, v
    return best_i, best


def _distinct_codes(positives: Tensor, state: Tensor) -> Tensor:
    """The distinct sequence encodings of ``positives`` in first-seen order, ``k x 2L``."""
    if positives.dim() != 2 or positives.shape[0] == 0:
        raise ValueError(
            f"best_known_sequence needs a non-empty n x d tensor of positives, got shape "
            f"{tuple(positives.shape)}; ask for a demonstration first"
        )
    codes = positives[:, state.shape[0] :]
    _, inverse = unique_codes(codes)
    rows = torch.arange(codes.shape[0], device=codes.device)
    first = rows.new_full((int(inverse.max()) + 1,), codes.shape[0])
    first = first.scatter_reduce(0, inverse, rows, reduce="amin").sort().values
    return codes[first].to(dtype=state.dtype, device=state.device)


def _means_at(model: Model, state: Tensor, codes: Tensor) -> Tensor:
    X = torch.cat([state.expand(codes.shape[0], -1), codes], dim=-1).unsqueeze(-2)
    with torch.no_grad():
        return model.posterior(X).mean.reshape(-1)


def known_sequence_means(
    model: Model, space: ActionSpace, state: Tensor, positives: Tensor
) -> tuple[list[ActionSequence], Tensor]:
    """The distinct sequences of ``positives``, in first-seen order, and their means at ``state``.

    Args:
        model: The value model.
        space: The action space of the encoding.
        state: The current state, a ``d_s`` tensor.
        positives: A non-empty ``n+ x (d_s + 2*max_length)`` tensor of experiences.

    Returns:
        The ``k`` sequences and their posterior means, a ``k`` tensor.
    """
    # Decoding is Python work per row, and encode gives one row per sequence:
    # the distinct rows are the distinct sequences, decoded once each.
    codes = _distinct_codes(positives, state)
    return space.decode(codes), _means_at(model, state, codes)


def best_known_sequence(
    model: Model, space: ActionSpace, state: Tensor, positives: Tensor
) -> ActionSequence:
    """Of the distinct sequences of ``positives``, the one predicted best at ``state``.

    Args:
        model: The value model.
        space: The action space of the encoding.
        state: The current state, a ``d_s`` tensor.
        positives: A non-empty ``n+ x (d_s + 2*max_length)`` tensor of experiences.

    Returns:
        The sequence with the highest posterior mean at ``state`` (ties: the first).
    """
    codes = _distinct_codes(positives, state)
    # A model may find the argmax without every variance (MixtureQModel.mean_argmax).
    argmax = getattr(model, "mean_argmax", None)
    if argmax is None:
        return space.decode(codes[int(_means_at(model, state, codes).argmax())])[0]
    return space.decode(codes[argmax(torch.cat([state.expand(codes.shape[0], -1), codes], -1))])[0]


def decide(
    model: Model,
    space: ActionSpace,
    state: Tensor,
    positives: Tensor,
    *,
    theta: float = 0.25,
    alpha: float = 1.0,
    q_max: float = 1.0,
    state_weights: Tensor | None = None,
) -> Assessment:
    """Decide between acting, proposing and asking for a demonstration (eq. 4).

    Args:
        model: The value model.
        space: The action space of the encoding.
        state: The current state, a ``d_s`` tensor.
        positives: A ``n+ x (d_s + 2*max_length)`` tensor of the experiences with
            positive reward (``n+`` may be 0).
        theta: Act alone when the best score is below this.
        alpha: Weight of the value gap against the state distance.
        q_max: The best possible value.
        state_weights: Per-feature weights of the state distance (see
            :func:`decision_scores`).

    Returns:
        The :class:`Assessment`.
    """
    if theta <= 0 or alpha < 0:
        raise ValueError(f"need theta > 0 and alpha >= 0, got theta={theta}, alpha={alpha}")
    if state.dim() != 1:
        raise ValueError(f"state must be a 1-d tensor, got shape {tuple(state.shape)}")
    state_dim = state.shape[0]
    if positives.dim() != 2 or positives.shape[-1] != state_dim + space.dim:
        raise ValueError(
            f"positives must be n x {state_dim + space.dim} (state_dim={state_dim} + "
            f"{space.dim}), got {tuple(positives.shape)}"
        )
    if state_weights is not None and (
        state_weights.shape not in (state.shape, (positives.shape[0], state_dim))
        or bool((state_weights < 0).any())
    ):
        raise ValueError(
            f"state_weights must be {state_dim} non-negative weights, or one row of them per "
            f"positive, got {state_weights.tolist()}"
        )
    if positives.shape[0] == 0:
        return Assessment(kind=DEMONSTRATE)
    index, score = _best_score(
        model,
        positives,
        state,
        state_dim=state_dim,
        alpha=alpha,
        q_max=q_max,
        state_weights=state_weights,
    )
    example_sequence = space.decode(positives[index, state_dim:])[0]
    common = dict(
        score=score,
        example_index=index,
        example_state=positives[index, :state_dim],
        example_sequence=example_sequence,
    )
    if score < theta:
        return Assessment(kind=ACT, proposal=example_sequence, **common)
    proposal = best_known_sequence(model, space, state, positives)
    return Assessment(kind=PROPOSE, proposal=proposal, **common)
