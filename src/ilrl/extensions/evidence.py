"""The learner's evidence in models: which sequences may run alone where (ours).

This part replaces a record of the teacher's answers with a model of them,
the :class:`~ilrl.models.OutcomeModel`: one GP per task class and sequence of
whether the sequence works, whose lengthscale is fitted to the outcomes.

- **Outcomes.** Every executed sequence is an outcome in its episode's state:
  ``+1`` if it succeeded, ``-1`` if not; a proposal the teacher rejected is
  ``-1`` for that proposal in that state, and nothing more.
- **Act alone** (a candidate filter): a sequence tried in the current task
  class may run alone where its outcome's lower bound ``mu - kappa * sigma``
  is above zero. A sequence never tried in the class may run alone only on
  the value model's bound ``mu - kappa * sigma > 0`` and only if it has no
  step of a local primitive.
- **How far a success carries** is the fitted lengthscale: a candidate source
  adds the sequences tried in the class whose bound is positive at the
  current state, and eq. (4) measures each positive example's distance in
  units of its own sequence's fitted lengthscale.
- **What to ask**, whenever the learner asks: of the sequences tried in
  this class whose outcome mean here is above zero, the one whose approval
  carries furthest (the longest fitted lengthscale, then the highest mean);
  else the learner's own proposal. An approval of a sequence with a local
  step carries the shortest lengthscale, so where only such a sequence is
  known to work, the learner asks first about the same sequence with its
  local steps done by another primitive at the same reference points (or
  left out): of those whose primitives, in that order, have made a success
  somewhere in the task, the one the value model rates best here, if it
  rates it above zero. The value model alone cannot pick it (measured: on
  the workshop it rates ``grasp:tool grasp:bin retract:rest``, which
  nothing supports, above the lift that works; asking about the value
  model's best alone left the workshop at 88 requests, with this
  restriction 66; docs: the method page).

A task's local primitives (:attr:`~ilrl.tasks.layout.StateLayout.local`)
are the task author's word that a primitive's outcome changes within a few
centimetres (a push beside an obstacle's corner): a sequence with one of
their steps keeps the outcome model's shortest lengthscale, a quarter of
``lengthscale``, and its largest noise, however its outcomes fit (measured:
with the prior's median instead, the held-out workshop task collided in 5 of
6 runs; with the noise fitted, the sorting example collided once in 40 runs,
a slide run alone 2 cm from its one success). Before its first failure
nothing in a push's successes tells it from a lift's, and a fitted width
would let ten clear pushes carry the eleventh into the obstacle (docs: the
method page).
"""

from __future__ import annotations

import itertools
import math
from typing import TYPE_CHECKING

import torch
from pydantic import Field
from torch import Tensor

from ilrl.actions import ActionSequence, Step
from ilrl.extensions.base import LearnerPart, PartView
from ilrl.models.outcome import OutcomeModel
from ilrl.tables import Table

if TYPE_CHECKING:
    from ilrl.records import Episode

__all__ = ["Evidence", "EvidenceSettings"]

#: The most alternatives without local steps considered for one proposal.
_MAX_ALTERNATIVES = 1024


def _normal_cdf(z: float) -> float:
    return 0.5 * (1.0 + math.erf(z / math.sqrt(2.0)))


class EvidenceSettings(Table):
    """Settings of the evidence part (``[learner.evidence]``).

    Attributes:
        confidence: ``kappa`` of the lower bounds ``mu - kappa * sigma`` a
            candidate needs to run alone: the outcome's, or the value's for a
            sequence never tried in the class. 2: a one-sided 97.7 % bound,
            the value bound's width that the tabletop was tuned with.
        lengthscale: The outcome model's prior median lengthscale, in the
            model's state units (the continuous features' range is
            ``state_scale``): 0.25, the value model's success width.
    """

    confidence: float = Field(2.0, gt=0.0, le=100.0)
    lengthscale: float = Field(0.25, gt=0.0, le=1e6)

    def build(self) -> Evidence:
        """The learner part these settings describe."""
        return Evidence(self)


class Evidence(LearnerPart):
    """The evidence part (see the module docs)."""

    name = "evidence"

    def __init__(self, settings: EvidenceSettings | None = None) -> None:
        self.settings = settings if settings is not None else EvidenceSettings()

    def attach(self, learner: PartView) -> None:
        """Build the empty outcome model from the learner's layout."""
        super().attach(learner)
        layout = learner.layout
        if layout is None:
            raise ValueError(
                "the evidence part models outcomes per task class over the continuous "
                "features, so it needs the env's state layout"
            )
        space = learner.space
        unknown = sorted(set(layout.local) - set(space.primitives))
        if unknown:
            raise ValueError(
                f"the state layout declares local primitives {unknown} that the action space "
                f"does not have (its primitives: {', '.join(space.primitives)}); "
                f"fix StateLayout.local"
            )
        self._local_ids = [space.primitives.index(p) for p in layout.local]
        self.model = OutcomeModel(
            learner.state_dim,
            space.max_length,
            continuous=layout.continuous,
            context=layout.context,
            lengthscale=self.settings.lengthscale,
            capped=self._local_ids,
        )
        # How many of each (class, sequence)'s failures were collisions: words for the
        # teacher only; the outcome model counts every failure alike.
        self._collisions: dict[tuple, int] = {}
        self._worked: set[tuple[str, ...]] = set()
        # The last alternative asked about, the sequence it stands in for, the state and
        # its value: for the words of that question.
        self._instead_of: tuple[ActionSequence, ActionSequence, Tensor, float] | None = None
        self._continuous = torch.zeros(learner.state_dim, dtype=torch.bool)
        self._continuous[list(layout.continuous)] = True

    # -------------------------------------------------------------- evidence
    def record(self, episode: Episode, state: Tensor) -> None:
        """The executed sequence's outcome in the episode's state.

        A rejected proposal was not executed, so it says nothing of whether it
        works: the teacher may prefer another sequence that works as well. Its
        ``-1`` is the value model's (the paper's rule), where the search's values
        and the proposals see it.
        """
        x = self.learner.inputs(state, [episode.executed])
        self.model.add(x, torch.tensor([1.0 if episode.success else -1.0], dtype=torch.float64))
        if episode.success:
            self._worked.add(episode.executed.primitives)
        if episode.collision:
            key = self.model.key(x[0])
            self._collisions[key] = self._collisions.get(key, 0) + 1

    def _tried_here(self, state: Tensor) -> list[ActionSequence]:
        """The sequences with outcomes in ``state``'s task class, in first-tried order."""
        learner = self.learner
        ctx = tuple(float(v) for v in state[self.model.context])
        codes = [seq for (c, seq) in self.model.groups() if c == ctx]
        if not codes:
            return []
        A = torch.tensor(codes, dtype=torch.float64)
        return learner.space.decode(A)

    # ----------------------------------------------------------------- hooks
    def decision_weights(self, positives: Tensor) -> Tensor:
        """Each positive's continuous distance in units of its sequence's fitted lengthscale."""
        weights = torch.ones_like(positives[:, : self.learner.state_dim])
        ratio = (self.settings.lengthscale / self.model.lengthscales_of(positives)).nan_to_num(1.0)
        weights[:, self._continuous] = ratio.unsqueeze(-1).to(weights.dtype)
        return weights

    def candidates(self, state: Tensor) -> list[ActionSequence]:
        """The sequences tried in this class whose outcome's bound is positive here."""
        tried = self._tried_here(state)
        if not tried:
            return []
        lower = self.model.lower_bound(self.learner.inputs(state, tried), self.settings.confidence)
        return [seq for seq, v in zip(tried, lower.tolist(), strict=True) if v > 0]

    def admit(
        self, state: Tensor, X: Tensor, mean: Tensor, variance: Tensor, admitted: Tensor
    ) -> Tensor:
        """Tried sequences on their outcome's bound; the others on the value's, never local."""
        learner, kappa = self.learner, self.settings.confidence
        rows = X[:, 0, :]
        tried = self.model.group_index(rows) >= 0
        outcome_ok = self.model.lower_bound(rows, kappa) > 0
        value_ok = mean - kappa * variance.clamp_min(0).sqrt() > 0
        if self._local_ids:
            local = learner.space.holds_primitive(
                rows[:, learner.state_dim :], learner.layout.local
            )
            value_ok = value_ok & ~local
        return admitted & torch.where(tried, outcome_ok, value_ok)

    def explain(self, state: Tensor, sequence: ActionSequence) -> tuple[str, str] | None:
        """How often ``sequence`` ran in this class and how it went; how sure the model is here.

        The words say whether any of its outcomes lies within one fitted
        lengthscale of ``state`` (how far one outcome carries); the numbers
        give the outcome model's posterior and fit.
        """
        x = self.learner.inputs(state, [sequence])
        group = self.model.group_of(x[0])
        kappa = self.settings.confidence
        need = f"it acts alone only when {100 * _normal_cdf(kappa):.1f} % sure"
        if group is None or group.fit is None:
            words = f"it has not run {sequence} in this kind of task yet ({need})"
            numbers = f"outcome model of {sequence} in this class: no outcome, prior N(0, 1)"
            instead = self._instead_of
            if instead is not None and instead[0] == sequence and torch.equal(instead[2], state):
                local = ", ".join(
                    sorted(set(instead[1].primitives) & set(self.learner.layout.local))
                )
                words = (
                    f"it asks about {sequence}, not yet run in this kind of task, rather than "
                    f"{instead[1]}, which has worked in it: a {local} step counts only close "
                    f"to where it worked, and these primitives in this order have worked "
                    f"elsewhere in the task ({need})"
                )
                numbers = f"{numbers}; in place of {instead[1]}, value model mean {instead[3]:.2f}"
            return words, numbers
        n = group.y.shape[0]
        worked = int((group.y > 0).sum())
        collided = self._collisions.get(self.model.key(x[0]), 0)
        failed = n - worked - collided
        how = [f"{worked} worked"]
        if failed:
            how.append(f"{failed} failed")
        if collided:
            how.append(f"{collided} collided")
        fit = group.fit
        near = torch.cdist(x[:, self.model.continuous].to(group.S.dtype), group.S).min()
        close = float(near) <= fit.lengthscale
        if n == 1:
            where = "close to here" if close else "but not close to here"
        else:
            where = "some of them close to here" if close else "but none of them close to here"
        mean, var = self.model.predict(x)
        sd = max(float(var[0]) ** 0.5, 1e-12)
        sure = _normal_cdf(float(mean[0]) / sd)
        runs = "once" if n == 1 else f"{n} times"
        words = (
            f"it has run {sequence} {runs} in this kind of task ({', '.join(how)}), {where}: "
            f"it is {100 * sure:.0f} % sure that it works here, and {need}"
        )
        numbers = (
            f"outcome model of {sequence} in this class: mean {float(mean[0]):.2f}, "
            f"sd {sd:.2f}, bound mean - {kappa:g} sd = {float(mean[0]) - kappa * sd:.2f}; "
            f"fitted lengthscale {fit.lengthscale:g} (the nearest outcome {float(near):.3g} "
            f"away), noise {fit.noise:g}, {n} outcome{'s' if n != 1 else ''}"
        )
        return words, numbers

    def proposal(self, state: Tensor, proposal: ActionSequence) -> ActionSequence:
        """Of the sequences tried here with a positive outcome mean, the one whose
        approval carries furthest (the longest fitted lengthscale; then the mean).

        An approval of a sequence with a local step carries the shortest
        lengthscale. When nothing else is known to work here, the learner asks
        first about that sequence with its local steps done by another primitive
        (or left out), the one the value model rates best, if it rates it above zero.
        """
        self._instead_of = None
        tried = self._tried_here(state)
        base = proposal
        if tried:
            X = self.learner.inputs(state, tried)
            mean, _ = self.model.predict(X)
            reach = self.model.lengthscales_of(X)
            good = [i for i in range(len(tried)) if float(mean[i]) > 0]
            if good:
                best = max(good, key=lambda i: (float(reach[i]), float(mean[i]), -i))
                base = tried[best]
        if not self._local_ids or not self._is_local(base):
            return base
        known = set(tried)
        options = [
            seq
            for seq in self._without_local(base)
            if seq not in known and seq.primitives in self._worked
        ]
        if not options:
            return base
        value, _ = self.learner.value(self.learner.inputs(state, options))
        best = int(value.argmax())
        if float(value[best]) <= 0:
            return base
        self._instead_of = (options[best], base, state.clone(), float(value[best]))
        return options[best]

    def _is_local(self, sequence: ActionSequence) -> bool:
        return any(p in self.learner.layout.local for p in sequence.primitives)

    def _without_local(self, sequence: ActionSequence) -> list[ActionSequence]:
        """``sequence`` with each local step done by another primitive at its reference,
        or left out, in every combination; the local primitives' names in the layout."""
        local = set(self.learner.layout.local)
        others = [p for p in self.learner.space.primitives if p not in local]
        choices = []
        for step in sequence.steps:
            if step.primitive in local:
                choices.append([None, *(Step(p, step.reference) for p in others)])
            else:
                choices.append([step])
        if math.prod(len(c) for c in choices) > _MAX_ALTERNATIVES:
            return []
        out: list[ActionSequence] = []
        for combo in itertools.product(*choices):
            steps = [step for step in combo if step is not None]
            if steps:
                seq = ActionSequence(steps)
                if seq not in out:
                    out.append(seq)
        return out
