"""Broad reach (ours): let the teacher's vetting carry a success across its task class.

One state-kernel width serves every sequence, but a lift works anywhere in
its task class and a push only where its path is clear. :class:`Vetting`
keeps the teacher's evidence that tells them apart; this part uses it:

- a sequence that *reaches* in the current class (vetted there, never failed
  or rejected there, each step cleared or of a proven primitive) may enter the
  safe set by its bound under a second value model, the *reach model*, whose
  continuous features are scaled by ``scale`` instead of the learner's
  ``state_scale``, so its successes speak for the whole class;
- the reach model learns from successes alone: the failures a reaching
  sequence would meet are other sequences', which the squeezed positions
  would spread across the class;
- sequences that reach join the autonomous search's candidates even when they
  are more than one edit from its start (a candidate source);
- a candidate that holds a blamed step is not executed alone, in any class
  (its step works in some states and not in others, along a boundary the
  learner cannot see), unless the step's failures are known to be harmless
  (:attr:`~ilrl.extensions.vetting.Vetting.harmless`); such a candidate, and
  one that failed or was rejected in this class, need the strict bound
  ``mu - strict_confidence * sigma > 0``: close evidence (candidate filters);
- a candidate with a step of a primitive the layout declares local
  (:attr:`~ilrl.tasks.layout.StateLayout.local`) needs the safe set's bound
  under a third value model too, the *local model*, whose continuous
  features are scaled by ``local_scale`` (four times the learner's
  ``state_scale`` by default), so that its successes speak for a quarter as far:
  a local primitive's outcome can change a few centimetres from a success
  (candidate filters);
- eq. (4) measures the continuous features with ``scale`` too, so the safe
  set, not the distance, decides when a known class needs the teacher;
- when no candidate may run alone, the learner asks about a sequence whose
  approval carries: of the sequences that ever succeeded, one that would
  reach across the class once vetted there
  (:meth:`~ilrl.extensions.vetting.Vetting.would_reach`) and that the
  ordinary model predicts to succeed here (the highest posterior mean, if
  above zero); else the best known sequence.

It needs the safe set, and a :class:`~ilrl.tasks.layout.StateLayout` whose context
group names the task class (docs: concepts, "Broad reach").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import torch
from torch import Tensor

from ilrl.acquisition import expected_deviation_and_posterior
from ilrl.actions import ActionSequence
from ilrl.decision import known_sequence_means
from ilrl.extensions.base import LearnerPart
from ilrl.extensions.vetting import Vetting

if TYPE_CHECKING:
    from ilrl.learner import InteractiveLearner
    from ilrl.models import MixtureQModel
    from ilrl.records import Episode

__all__ = ["BroadReach", "BroadReachSettings"]


def _positive_int(name: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"broad_reach.{name} must be an integer >= 1, got {value!r}")


@dataclass(frozen=True)
class BroadReachSettings:
    """Settings of broad reach (``[learner.broad_reach]``).

    Attributes:
        scale: Factor of the continuous features in the reach model and in
            eq. (4) (the learner's ``state_scale`` is the factor elsewhere).
        vetting: Shown or approved successes a sequence needs in a task class
            before it may reach across it.
        strict_confidence: ``kappa`` of the strict bound for a sequence with a
            harmless blamed step, or that failed or was rejected in the
            current class.
        proven: Shown or approved successes that prove a primitive, so that
            a vetted sequence of proven primitives reaches (see :class:`Vetting`);
            the primitives the env's layout declares local never reach.
        local_scale: Factor of the continuous features in the local model,
            which judges the candidates with a step of a local primitive
            (at least the learner's ``state_scale``: it can only narrow).
    """

    scale: float = 0.1
    vetting: int = 1
    strict_confidence: float = 5.0
    proven: int = 10
    local_scale: float = 2.0

    def __post_init__(self) -> None:
        for name in ("scale", "strict_confidence", "local_scale"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
                raise ValueError(f"broad_reach.{name} must be a number > 0, got {v!r}")
        _positive_int("vetting", self.vetting)
        _positive_int("proven", self.proven)

    def build(self, confidence: float) -> BroadReach:
        """The learner part, with the safe set's ``confidence`` for the reach model's bound."""
        return BroadReach(self, confidence)


class BroadReach(LearnerPart):
    """The broad-reach part (see the module docs).

    Args:
        settings: Its settings.
        confidence: The safe set's ``kappa``, the reach model's bound.
    """

    name = "broad_reach"

    def __init__(self, settings: BroadReachSettings, confidence: float) -> None:
        self.settings = settings
        self.confidence = float(confidence)
        self._reaching: list[ActionSequence] = []

    def attach(self, learner: InteractiveLearner) -> None:
        """Build the vetting record and the empty reach model from the learner's layout."""
        super().attach(learner)
        s = self.settings
        layout = learner.layout
        if layout is None or not layout.context:
            raise ValueError(
                "broad reach keeps its evidence per task class, so it needs a state layout "
                "with context features; declare them in the env's state_layout, or turn "
                "broad reach off (broad_reach=None)"
            )
        unknown = sorted(set(layout.local) - set(learner.space.primitives))
        if unknown:
            raise ValueError(
                f"the state layout declares local primitives {unknown} that the action space "
                f"does not have (its primitives: {', '.join(learner.space.primitives)}); "
                f"fix StateLayout.local"
            )
        self.vetting = Vetting(layout.context, s.vetting, s.proven, layout.local)
        reach = torch.as_tensor(layout.factors(s.scale), dtype=torch.float64)
        # From the model's state features to the reach model's (and eq. 4's).
        self.factor = reach / learner.state_factors
        self.model: MixtureQModel = learner.new_model()
        self.local_model: MixtureQModel | None = None
        if layout.local:
            narrow = torch.as_tensor(layout.factors(s.local_scale), dtype=torch.float64)
            self.local_factor = narrow / learner.state_factors
            self.local_model = learner.new_model()

    def decision_weights(self) -> Tensor:
        """Eq. (4) measures the continuous features with ``scale``."""
        return self.factor

    def _inputs(self, X: Tensor, factor: Tensor | None = None) -> Tensor:
        d = self.learner.state_dim
        f = self.factor if factor is None else factor
        return torch.cat([X[..., :d] * f, X[..., d:]], -1)

    def candidates(self, state: Tensor) -> list[ActionSequence]:
        """The sequences that reach across the current class."""
        self._reaching = self.vetting.reaching(state)
        return self._reaching

    def admit(
        self, state: Tensor, X: Tensor, mean: Tensor, variance: Tensor, admitted: Tensor
    ) -> Tensor:
        """No blamed steps alone unless harmless, the strict bound for harmless
        blamed steps and tainted candidates, the local model's bound for local
        primitives, and the reach model's bound for reaching ones."""
        learner, vetting = self.learner, self.vetting
        std = variance.clamp_min(0).sqrt()
        suspect = torch.zeros_like(admitted)
        if vetting.blamed:
            # A blamed step works in some states of a class and not in others,
            # along a boundary the learner cannot see. Unless its failures are
            # known to be harmless, it is not run alone; a harmless one runs
            # alone on close evidence, and may fail near the boundary.
            harmless = vetting.harmless
            unsafe = sorted(vetting.blamed - harmless)
            if unsafe:
                admitted = admitted & ~learner.rows_with_step(X, unsafe)
            if harmless:
                suspect |= learner.rows_with_step(X, sorted(harmless))
        tainted = vetting.tainted_in(state)
        if tainted:
            suspect |= learner.rows_of(X, tainted)
        if suspect.any():
            strict = mean - self.settings.strict_confidence * std > 0
            admitted = admitted & (strict | ~suspect)
        if self.local_model is not None:
            # A local primitive's success speaks for the states near it only.
            rows = admitted & learner.rows_with_primitive(X, sorted(vetting.local))
            idx = torch.nonzero(rows).reshape(-1)
            if idx.numel():
                _, m, v = expected_deviation_and_posterior(
                    self.local_model,
                    self._inputs(X[idx], self.local_factor),
                    0.0,
                    q_max=learner.settings.q_max,
                )
                admitted = admitted.clone()
                admitted[idx[m - self.confidence * v.clamp_min(0).sqrt() <= 0]] = False
        if self._reaching:
            # Few candidates reach, so only they meet the reach model.
            idx = torch.nonzero(learner.rows_of(X, self._reaching) & ~admitted).reshape(-1)
            if idx.numel():
                _, m, v = expected_deviation_and_posterior(
                    self.model, self._inputs(X[idx]), 0.0, q_max=learner.settings.q_max
                )
                lower = m - self.confidence * v.clamp_min(0).sqrt()
                admitted = admitted.clone()
                admitted[idx[lower > 0]] = True
        return admitted

    def proposal(self, state: Tensor, proposal: ActionSequence) -> ActionSequence:
        """A sequence that would reach once approved here, if one is predicted to succeed.

        An approval of ``proposal`` vouches for it near ``state`` only, when
        it would not reach (a local step, one not proven); an approval of a
        sequence that would reach lets it run alone across the class from then
        on (see the module docs).
        """
        learner, vetting = self.learner, self.vetting
        if vetting.would_reach(state, proposal):
            return proposal
        known, mean = known_sequence_means(learner.model, learner.space, state, learner.positives)
        carrying = torch.tensor([vetting.would_reach(state, seq) for seq in known])
        if not carrying.any():
            return proposal
        best = int(mean.masked_fill(~carrying, float("-inf")).argmax())
        return known[best] if float(mean[best]) > 0 else proposal

    def observe(self, X: Tensor, Y: Tensor) -> None:
        """Successes join the reach model, every experience the local model."""
        if float(Y) > 0:
            self.model.add_observations(self._inputs(X), Y)
        if self.local_model is not None:
            self.local_model.add_observations(self._inputs(X, self.local_factor), Y)

    def record(self, episode: Episode, state: Tensor) -> None:
        """Episodes update the vetting record."""
        self.vetting.observe(episode, state)
