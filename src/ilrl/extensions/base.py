"""The interface of a learner part: hooks into one episode loop.

The learner's loop is the paper's method (docs: the method, eqs. 4 and 5). A
:class:`LearnerPart` adds to it without a flag inside it; every hook does
nothing by default:

- :meth:`~LearnerPart.attach` is called once, with a :class:`PartView` of the
  learner: what a part may know of it (the action space, the state layout,
  the value model's posterior);
- :meth:`~LearnerPart.decision_weights` may reweigh eq. (4)'s state distance;
- :meth:`~LearnerPart.candidates` may add sequences to the autonomous search
  (a *candidate source*);
- :meth:`~LearnerPart.admit` may narrow, or widen, which candidates the
  search may execute (a *candidate filter*);
- :meth:`~LearnerPart.proposal` may replace the sequence the learner asks
  about;
- :meth:`~LearnerPart.explain` says, in a teacher's words, what the part's
  model makes of a proposal;
- :meth:`~LearnerPart.observe` sees every experience added to the value model;
- :meth:`~LearnerPart.record` sees every finished (or replayed) episode.

Parts run in the order given, each seeing what the ones before it decided.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import torch
from torch import Tensor

from ilrl.actions import ActionSequence, ActionSpace
from ilrl.tasks.layout import StateLayout

if TYPE_CHECKING:
    from ilrl.records import Episode

__all__ = ["LearnerPart", "PartView"]


@dataclass(frozen=True)
class PartView:
    """What a part knows of the learner it joins.

    Attributes:
        space: The env's action space (it encodes the candidates' sequences).
        layout: The env's state layout (``None``: the env declares none).
        state_dim: ``d_s``, the number of leading state columns of an input.
        q_max: The best possible reward.
        value: The value model's posterior mean and variance at inputs
            ``k x d``, each a ``k`` tensor (the learner's current model).
    """

    space: ActionSpace
    layout: StateLayout | None
    state_dim: int
    q_max: float
    value: Callable[[Tensor], tuple[Tensor, Tensor]]

    def inputs(self, state: Tensor, sequences: list[ActionSequence]) -> Tensor:
        """The model inputs of ``sequences`` at ``state`` (``d_s``), ``k x d``."""
        A = self.space.encode(sequences, dtype=state.dtype, device=state.device)
        return torch.cat([state.expand(A.shape[0], -1), A], -1)


class LearnerPart:
    """A part of the learner's loop (see the module docs); subclass and override hooks."""

    #: The name of the part's settings table, e.g. ``"evidence"`` for ``[learner.evidence]``.
    name: str = ""

    def attach(self, learner: PartView) -> None:
        """Called once when the learner is built, before any experience."""
        self.learner = learner

    def decision_weights(self, positives: Tensor) -> Tensor | None:
        """Weights of eq. (4)'s distance between model features: a ``d_s`` tensor, or one
        row per positive experience (``positives``: ``n+ x d``), ``n+ x d_s``."""
        return None

    def candidates(self, state: Tensor) -> list[ActionSequence]:
        """Sequences to add to the autonomous search at ``state`` (model features)."""
        return []

    def admit(
        self, state: Tensor, X: Tensor, mean: Tensor, variance: Tensor, admitted: Tensor
    ) -> Tensor:
        """Which candidates may be executed.

        Row by row, and monotone in the posterior: a candidate admitted at some
        mean and variance is admitted at any higher mean and lower variance. The
        search may then ask at bounds on a large model's posterior (once at the
        lower mean and higher variance, once at the other corner) and predict
        exactly only the candidates that can win
        (:func:`~ilrl.acquisition.neighborhood.optimize_neighborhood`).

        Args:
            state: The current state's model features, ``d_s``.
            X: The candidates, ``b x 1 x d``.
            mean: Their posterior means, ``b``.
            variance: Their posterior variances, ``b``.
            admitted: What the parts before this one admitted, a ``b`` bool tensor.

        Returns:
            A ``b`` bool tensor.
        """
        return admitted

    def explain(self, state: Tensor, sequence: ActionSequence) -> tuple[str, str] | None:
        """What the part's model says of ``sequence`` at ``state``, for the teacher.

        Returns:
            ``(words, numbers)``: a clause in the teacher's words, then the
            model's quantities behind it (``""``: none); ``None``: nothing to say.
        """
        return None

    def proposal(self, state: Tensor, proposal: ActionSequence) -> ActionSequence:
        """What to ask the teacher about at ``state``.

        Args:
            state: The current state's model features, ``d_s``.
            proposal: What the parts before this one would propose (first: the
                learner's best known sequence).

        Returns:
            The sequence to propose.
        """
        return proposal

    def observe(self, X: Tensor, Y: Tensor) -> None:
        """An experience ``X`` (``1 x d``) with reward ``Y`` (``1 x 1``) joined the value model."""

    def record(self, episode: Episode, state: Tensor) -> None:
        """A finished or replayed episode, with its state's model features."""
