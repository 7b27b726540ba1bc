r"""The alternatives ilrl is compared against, on the same env, teacher and metrics.

Each baseline is an :class:`~ilrl.learner.InteractiveLearner` that overrides
only :meth:`~ilrl.learner.InteractiveLearner.plan`, the episode's choice; the
episode loop, the teacher's part, the recording, the experience store and the
replay of ``--resume`` are the learner's own, so every baseline is as
deterministic per seed as ilrl, and a killed and resumed baseline run repeats
an uninterrupted one bit for bit. Broad reach (:mod:`ilrl.vetting`) is ilrl's own: the
baselines drop it from their settings
(:meth:`~ilrl.learner.LearnerSettings.without_broad_reach`), eq. (4)'s
weights included, so they behave as they did before it existed.
``ilrl run --learner NAME`` and ``ilrl sweep --learners`` select them by the
names of :data:`LEARNERS`:

``ilrl``
    :class:`~ilrl.learner.InteractiveLearner`, the method of the paper.

``always-demo``
    :class:`AlwaysDemoLearner`, learning from demonstration only. Our reading:
    in every episode it asks the teacher for a demonstration, segments it and
    executes (replays) the segmented sequence; it never acts on its own and
    never proposes. Its teacher requests equal its episodes: the upper bound
    of the teacher's burden, and a measure of how well segmentation and
    execution of demonstrations alone do.

``pure-rl``
    :class:`PureRLLearner`, reinforcement learning with expected improvement
    after one demonstration. Episode 1 is a demonstration; afterwards it never
    asks the teacher. Each episode it takes the sequence ``a_hat`` of the
    eq. (4) argmin example (without the threshold), and executes the
    candidate of the one-edit neighbourhood of ``a_hat`` (``a_hat`` included)
    with the highest expected improvement over ``Q_best``, the predicted value
    of ``a_hat`` at the current state: BoTorch's
    :class:`~botorch.acquisition.analytic.LogExpectedImprovement`, the
    logarithm of EI, whose argmax is EI's but which stays exact where EI
    underflows. Unlike expected deviation (SPEC section 5) nothing penalises
    a likely loss, so its collisions and failures show what the degradation
    term buys.

``confidence``
    :class:`ConfidenceLearner`, a confidence threshold on the predicted
    variance without the proposal step, in the spirit of Chernova and
    Veloso's confidence-based autonomy. It executes the best known sequence
    for the current state (of the distinct sequences with a positive reward,
    the one of highest posterior mean at the current state) when the
    posterior standard deviation of that sequence there is below
    :attr:`ConfidenceSettings.max_std`; otherwise it asks for a
    demonstration directly. It never proposes and never searches beyond the
    sequences it has seen succeed.

Example:
    >>> from ilrl.baselines import LEARNERS
    >>> sorted(LEARNERS)
    ['always-demo', 'confidence', 'ilrl', 'pure-rl']
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch
from botorch.acquisition.analytic import LogExpectedImprovement
from torch import Tensor

from ilrl.acquisition import optimize_neighborhood
from ilrl.actions import ActionSequence
from ilrl.decision import best_known_sequence
from ilrl.learner import InteractiveLearner, LearnerSettings, Plan
from ilrl.teaching import Segmenter, Teacher

__all__ = [
    "DEFAULT_LEARNER",
    "LEARNERS",
    "AlwaysDemoLearner",
    "ConfidenceLearner",
    "ConfidenceSettings",
    "PureRLLearner",
    "learner_class",
    "learner_options",
]

#: The learner of a run whose stored configuration names none.
DEFAULT_LEARNER = "ilrl"


class AlwaysDemoLearner(InteractiveLearner):
    """Learning from demonstration only: every episode is a demonstration.

    The value model is still updated (so the runs' stores are alike), but it
    never decides anything.

    Args:
        env: As for :class:`~ilrl.learner.InteractiveLearner`.
        teacher: As for :class:`~ilrl.learner.InteractiveLearner`.
        segmenter: As for :class:`~ilrl.learner.InteractiveLearner`.
        settings: The model's settings (default: their defaults).
        kwargs: ``seed`` and ``on_episode``, as for
            :class:`~ilrl.learner.InteractiveLearner`.
    """

    broad_reach = False

    def __init__(
        self,
        env: Any,
        teacher: Teacher,
        segmenter: Segmenter,
        settings: LearnerSettings | None = None,
        **kwargs: Any,
    ) -> None:
        # Spelled out (not inherited) so that the docs resolve the protocol types.
        super().__init__(env, teacher, segmenter, settings, **kwargs)

    def plan(self, state: Tensor) -> Plan:
        """Always ask the teacher for a demonstration."""
        return Plan("demonstrate")


class PureRLLearner(InteractiveLearner):
    """Expected improvement around the eq. (4) example, after one demonstration.

    Args:
        env: As for :class:`~ilrl.learner.InteractiveLearner`.
        teacher: As for :class:`~ilrl.learner.InteractiveLearner`.
        segmenter: As for :class:`~ilrl.learner.InteractiveLearner`.
        settings: The learner's settings; ``theta`` is not used (there is no
            threshold), ``alpha`` and the rest are.
        kwargs: ``seed`` and ``on_episode``, as for
            :class:`~ilrl.learner.InteractiveLearner`.
    """

    broad_reach = False

    def __init__(
        self,
        env: Any,
        teacher: Teacher,
        segmenter: Segmenter,
        settings: LearnerSettings | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(env, teacher, segmenter, settings, **kwargs)

    def plan(self, state: Tensor) -> Plan:
        """Episode 1: a demonstration; afterwards maximise EI around ``a_hat``."""
        if self.model.num_train == 0:
            return Plan("demonstrate")
        t0 = time.perf_counter()
        if self.positives.shape[0] > 0:
            decision = self.decide(state)
            start, score = decision.example_sequence, decision.score
        else:
            # The demonstration failed, so there is no positive example: start
            # from the experienced sequence predicted best here (never the teacher).
            start = best_known_sequence(self.model, self.space, state, self.model.train_inputs[0])
            score = None
        assert start is not None
        with torch.no_grad():
            best_f = float(self.model.posterior(self._input(state, start).unsqueeze(0)).mean)
        acq = LogExpectedImprovement(self.model, best_f=best_f)
        choice, _ = optimize_neighborhood(acq, self.space, state, start)
        self.timings["model"] += time.perf_counter() - t0
        return Plan("act", choice, score)


@dataclass(frozen=True)
class ConfidenceSettings(LearnerSettings):
    """:class:`~ilrl.learner.LearnerSettings` plus the confidence threshold.

    Attributes:
        max_std: Act when the posterior standard deviation of the best known
            sequence at the current state is below this; ask for a
            demonstration otherwise. The default 0.2 (the value model's prior
            standard deviation is 1) acts when two standard deviations, 0.4,
            are at most half the gap between a typical success (a reward near
            0.8) and a failure (0): when the model can tell the sequence's
            success from its failure there. How often that holds depends on
            the model's settings (its state scaling above all); a larger value
            asks less and risks more.
    """

    max_std: float = 0.2

    def __post_init__(self) -> None:
        parent = getattr(super(), "__post_init__", None)
        if parent is not None:
            parent()
        if not self.max_std > 0:
            raise ValueError(
                f"ConfidenceSettings.max_std must be a positive standard deviation, got "
                f"{self.max_std!r}"
            )

    @classmethod
    def from_config(cls, config: Any, *, max_std: float | None = None) -> ConfidenceSettings:
        """From an :class:`ilrl.experiments.config.LearnerConfig`, and ``max_std`` (default 0.2)."""
        base = LearnerSettings.from_config(config)
        fields = {f.name: getattr(base, f.name) for f in dataclasses.fields(LearnerSettings)}
        if max_std is not None:
            fields["max_std"] = max_std
        return cls(**fields)


class ConfidenceLearner(InteractiveLearner):
    """Act on the best known sequence when the model is sure of it, else ask for a demonstration.

    Args:
        env: As for :class:`~ilrl.learner.InteractiveLearner`.
        teacher: As for :class:`~ilrl.learner.InteractiveLearner`.
        segmenter: As for :class:`~ilrl.learner.InteractiveLearner`.
        settings: A :class:`ConfidenceSettings` (default: their defaults).
        kwargs: ``seed`` and ``on_episode``, as for
            :class:`~ilrl.learner.InteractiveLearner`.

    Raises:
        TypeError: If ``settings`` is not a :class:`ConfidenceSettings`.
    """

    broad_reach = False

    def __init__(
        self,
        env: Any,
        teacher: Teacher,
        segmenter: Segmenter,
        settings: ConfidenceSettings | None = None,
        **kwargs: Any,
    ) -> None:
        if settings is None:
            settings = ConfidenceSettings()
        if not isinstance(settings, ConfidenceSettings):
            raise TypeError(
                f"ConfidenceLearner needs ConfidenceSettings (they add max_std), got "
                f"{type(settings).__name__}; build them with ConfidenceSettings(...) or "
                f"ConfidenceSettings.from_config(...)"
            )
        super().__init__(env, teacher, segmenter, settings, **kwargs)
        assert isinstance(self.settings, ConfidenceSettings)

    def plan(self, state: Tensor) -> Plan:
        """Act on the best known sequence if its standard deviation is below ``max_std``.

        The plan's score is that standard deviation (``None`` without a
        positive experience).
        """
        if self.positives.shape[0] == 0:
            return Plan("demonstrate")
        t0 = time.perf_counter()
        sequences = list(dict.fromkeys(self.space.decode(self.positives[:, self.state_dim :])))
        mean, std = _predict(self, state, sequences)
        best = int(mean.argmax())
        sigma = float(std[best])
        self.timings["model"] += time.perf_counter() - t0
        if sigma < self.settings.max_std:
            return Plan("act", sequences[best], sigma)
        return Plan("demonstrate", None, sigma)


def _predict(
    learner: InteractiveLearner, state: Tensor, sequences: list[ActionSequence]
) -> tuple[Tensor, Tensor]:
    """Posterior means and standard deviations of ``sequences`` at ``state``."""
    A = learner.space.encode(sequences, dtype=state.dtype, device=state.device)
    X = torch.cat([state.expand(A.shape[0], -1), A], dim=-1).unsqueeze(-2)
    with torch.no_grad():
        post = learner.model.posterior(X)
    return post.mean.reshape(-1), post.variance.clamp_min(0.0).sqrt().reshape(-1)


#: The learners by name, with the settings class each is built with.
LEARNERS: Mapping[str, tuple[type[InteractiveLearner], type[LearnerSettings]]] = {
    "ilrl": (InteractiveLearner, LearnerSettings),
    "always-demo": (AlwaysDemoLearner, LearnerSettings),
    "pure-rl": (PureRLLearner, LearnerSettings),
    "confidence": (ConfidenceLearner, ConfidenceSettings),
}


def learner_class(name: str) -> tuple[type[InteractiveLearner], type[LearnerSettings]]:
    """The learner class and its settings class of a name of :data:`LEARNERS`.

    Raises:
        ValueError: For an unknown name, listing the known ones.
    """
    if name not in LEARNERS:
        raise ValueError(f"unknown learner {name!r}; choose one of {', '.join(LEARNERS)}")
    return LEARNERS[name]


def learner_options(name: str) -> dict[str, Any]:
    """A learner's own settings beyond :class:`~ilrl.learner.LearnerSettings`, at their defaults.

    They are what :func:`ilrl.experiments.run.make_learner` builds the learner
    with, and are stored with its runs. Example: ``{"max_std": 0.2}`` for
    ``confidence``, ``{}`` for ``ilrl``.

    Raises:
        ValueError: For an unknown name.
    """
    _, settings_cls = learner_class(name)
    shared = {f.name for f in dataclasses.fields(LearnerSettings)}
    return {f.name: f.default for f in dataclasses.fields(settings_cls) if f.name not in shared}
