r"""The alternatives ilrl is compared against, on the same env, teacher and metrics.

Each baseline is a planning policy (:class:`~ilrl.learner.PlanningPolicy`):
it chooses what to do in an episode, and the rest of the loop (the teacher's
part, executing, recording, the experience store and the replay of
``--resume``) is the :class:`~ilrl.learner.InteractiveLearner`'s own, so every
baseline is as deterministic per seed as ilrl, and a killed and resumed
baseline run repeats an uninterrupted one bit for bit. The evidence part
(:mod:`ilrl.extensions.evidence`) is ilrl's own: :func:`make_learner` builds a
baseline without it, so eq. (4)'s distance is unweighted for it.
``ilrl run --learner NAME`` and ``ilrl sweep --learners`` select them by the
names of :data:`LEARNERS`:

``ilrl``
    :class:`~ilrl.learner.Eq4Policy`, with the parts of the settings: ilrl's method.

``paper``
    :class:`~ilrl.learner.Eq4Policy` with the ``paper`` preset of the
    settings (:meth:`~ilrl.learner.LearnerSettings.paper`): the paper's
    method as written, the project's reference. It is ``ilrl run X
    --config F`` with ``[learner] preset = "paper"`` in ``F``, under a name
    of its own for sweeps (:data:`PRESET_OF`).

``always-demo``
    :class:`AlwaysDemo`, learning from demonstration only. Our reading:
    in every episode it asks the teacher for a demonstration, segments it and
    executes (replays) the segmented sequence; it never acts on its own and
    never proposes. Its teacher requests equal its episodes: the upper bound
    of the teacher's burden, and a measure of how well segmentation and
    execution of demonstrations alone do.

``pure-rl``
    :class:`PureRL`, reinforcement learning with expected improvement
    after one demonstration. Episode 1 is a demonstration; afterwards it never
    asks the teacher. Each episode it takes the sequence ``a_hat`` of the
    eq. (4) argmin example (without the threshold), and executes the
    candidate of the one-edit neighbourhood of ``a_hat`` (``a_hat`` included)
    with the highest expected improvement over ``Q_best``, the predicted value
    of ``a_hat`` at the current state: BoTorch's
    :class:`~botorch.acquisition.analytic.LogExpectedImprovement`, the
    logarithm of EI, whose argmax is EI's but which stays exact where EI
    underflows. Unlike expected deviation (eq. 5) nothing penalises
    a likely loss, so its collisions and failures show what the degradation
    term buys.

``confidence``
    :class:`Confidence`, a confidence threshold on the predicted
    variance without the proposal step, in the spirit of Chernova and
    Veloso's confidence-based autonomy. It executes the best known sequence
    for the current state (of the distinct sequences with a positive reward,
    the one of highest posterior mean at the current state) when the
    posterior standard deviation of that sequence there is below
    :attr:`Confidence.max_std`; otherwise it asks for a
    demonstration directly. It never proposes and never searches beyond the
    sequences it has seen succeed.

Example:
    >>> from ilrl.baselines import LEARNERS
    >>> sorted(LEARNERS)
    ['always-demo', 'confidence', 'ilrl', 'paper', 'pure-rl']
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import torch
from botorch.acquisition.analytic import LogExpectedImprovement
from torch import Tensor

from ilrl.acquisition import optimize_neighborhood
from ilrl.actions import ActionSequence
from ilrl.decision import best_known_sequence
from ilrl.learner import (
    PRESETS,
    Eq4Policy,
    InteractiveLearner,
    LearnerSettings,
    Plan,
    PlanningPolicy,
)
from ilrl.teaching import Segmenter, Teacher

__all__ = [
    "DEFAULT_LEARNER",
    "LEARNERS",
    "PRESET_OF",
    "AlwaysDemo",
    "Confidence",
    "PureRL",
    "learner_options",
    "make_learner",
    "make_policy",
]

#: The learner of a run whose stored configuration names none.
DEFAULT_LEARNER = "ilrl"


class AlwaysDemo:
    """Learning from demonstration only: every episode is a demonstration.

    The value model is still updated (so the runs' stores are alike), but it
    never decides anything.
    """

    name = "always-demo"

    def plan(self, learner: InteractiveLearner, state: Tensor) -> Plan:
        """Always ask the teacher for a demonstration."""
        why = "this learner asks for a demonstration in every episode"
        return Plan("demonstrate", reason=why, cause="policy")


class PureRL:
    """Expected improvement around the eq. (4) example, after one demonstration.

    ``theta`` is not used (there is no threshold); ``alpha`` and the model's
    settings are.
    """

    name = "pure-rl"

    def plan(self, learner: InteractiveLearner, state: Tensor) -> Plan:
        """Episode 1: a demonstration; afterwards maximise EI around ``a_hat``."""
        if learner.model.num_train == 0:
            return Plan("demonstrate", reason="it has no experience yet", cause="no_success")
        t0 = time.perf_counter()
        if learner.positives.shape[0] > 0:
            decision = learner.decide(state)
            start, score = decision.example_sequence, decision.score
        else:
            # The demonstration failed, so there is no positive example: start
            # from the experienced sequence predicted best here (never the teacher).
            start = best_known_sequence(
                learner.model, learner.space, state, learner.model.train_inputs[0]
            )
            score = None
        assert start is not None
        with torch.no_grad():
            best_f = float(learner.model.posterior(learner._input(state, start).unsqueeze(0)).mean)
        acq = LogExpectedImprovement(learner.model, best_f=best_f)
        found = optimize_neighborhood(acq, learner.space, state, start)
        assert found is not None  # nothing filters the candidates
        choice = found[0]
        learner.timings["model"] += time.perf_counter() - t0
        return Plan("act", choice, score)


@dataclass(frozen=True)
class Confidence:
    """Act on the best known sequence when the model is sure of it, else ask for a demonstration.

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
    name = "confidence"

    def __post_init__(self) -> None:
        m = self.max_std
        if isinstance(m, bool) or not isinstance(m, (int, float)) or not m > 0:
            raise ValueError(f"Confidence.max_std must be a positive standard deviation, got {m!r}")

    def plan(self, learner: InteractiveLearner, state: Tensor) -> Plan:
        """Act on the best known sequence if its standard deviation is below ``max_std``.

        The plan's score is that standard deviation (``None`` without a
        positive experience).
        """
        if learner.positives.shape[0] == 0:
            return Plan("demonstrate", reason="it has no success yet", cause="no_success")
        t0 = time.perf_counter()
        sequences = list(
            dict.fromkeys(learner.space.decode(learner.positives[:, learner.state_dim :]))
        )
        mean, std = _predict(learner, state, sequences)
        best = int(mean.argmax())
        sigma = float(std[best])
        learner.timings["model"] += time.perf_counter() - t0
        if sigma < self.max_std:
            return Plan("act", sequences[best], sigma)
        why = (
            f"the standard deviation {sigma:.3f} of its best known sequence here is not below "
            f"max_std = {self.max_std:g}"
        )
        return Plan("demonstrate", None, sigma, why, "score", self.max_std)


def _predict(
    learner: InteractiveLearner, state: Tensor, sequences: list[ActionSequence]
) -> tuple[Tensor, Tensor]:
    """Posterior means and standard deviations of ``sequences`` at ``state``."""
    A = learner.space.encode(sequences, dtype=state.dtype, device=state.device)
    X = torch.cat([state.expand(A.shape[0], -1), A], dim=-1).unsqueeze(-2)
    with torch.no_grad():
        post = learner.model.posterior(X)
    return post.mean.reshape(-1), post.variance.clamp_min(0.0).sqrt().reshape(-1)


#: The learners by name: a factory of each one's planning policy from its own options.
LEARNERS: Mapping[str, Callable[..., PlanningPolicy]] = {
    "ilrl": Eq4Policy,
    "paper": Eq4Policy,
    "always-demo": AlwaysDemo,
    "pure-rl": PureRL,
    "confidence": Confidence,
}


#: The learners that are a preset of the settings (:data:`ilrl.learner.PRESETS`), by name.
PRESET_OF: Mapping[str, str] = {"paper": "paper"}


def _factory(name: str) -> Callable[..., PlanningPolicy]:
    if name not in LEARNERS:
        raise ValueError(f"unknown learner {name!r}; choose one of {', '.join(LEARNERS)}")
    return LEARNERS[name]


def learner_options(name: str) -> dict[str, Any]:
    """A learner's own settings, at their defaults.

    They are what :func:`make_policy` builds its policy with, and are stored
    with its runs. Example: ``{"max_std": 0.2}`` for ``confidence``, ``{}``
    for ``ilrl``.

    Raises:
        ValueError: For an unknown name.
    """
    factory = _factory(name)
    if not dataclasses.is_dataclass(factory):
        return {}
    return {f.name: f.default for f in dataclasses.fields(factory)}


def make_policy(name: str, **options: Any) -> PlanningPolicy:
    """The planning policy of a name of :data:`LEARNERS`, with its own options.

    Raises:
        ValueError: For an unknown name or option.
    """
    factory = _factory(name)
    valid = learner_options(name)
    unknown = sorted(set(options) - set(valid))
    if unknown:
        raise ValueError(
            f"learner {name!r} has no option {unknown[0]!r}; its options: {sorted(valid) or 'none'}"
        )
    return factory(**options)


def make_learner(
    name: str,
    env: Any,
    teacher: Teacher,
    segmenter: Segmenter,
    settings: LearnerSettings | None = None,
    *,
    options: Mapping[str, Any] | None = None,
    **kwargs: Any,
) -> InteractiveLearner:
    """An :class:`~ilrl.learner.InteractiveLearner` with the planning policy ``name``.

    ``ilrl`` runs with the parts of ``settings``; ``paper`` with ``settings``
    whose keys the paper's preset sets take its values (without
    ``settings``: :meth:`~ilrl.learner.LearnerSettings.paper`);
    a baseline runs without the parts
    (:meth:`~ilrl.learner.LearnerSettings.without_extensions`), since they
    are ilrl's own.

    Args:
        name: A name of :data:`LEARNERS`.
        env: As for the learner.
        teacher: As for the learner.
        segmenter: As for the learner.
        settings: As for the learner (default: the recommended ones).
        options: The policy's own options (:func:`learner_options`).
        kwargs: ``seed`` and ``on_episode``, as for the learner.

    Raises:
        ValueError: For an unknown name or option.
    """
    policy = make_policy(name, **dict(options or {}))
    settings = settings if settings is not None else LearnerSettings()
    preset = PRESET_OF.get(name)
    if preset is not None and settings.preset != preset:
        settings = settings.model_copy(update={"preset": preset, **PRESETS[preset]})
    if name != DEFAULT_LEARNER and preset is None:
        settings = settings.without_extensions()
    return InteractiveLearner(env, teacher, segmenter, settings, policy=policy, **kwargs)
