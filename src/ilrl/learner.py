r"""The interactive learner: one episode at a time (docs: the method, eqs. 4 and 5).

In every episode the learner observes the task, and its *planning policy*
chooses what to do. ilrl's policy (:class:`Eq4Policy`) decides with eq. (4)
whether it knows enough to act alone, and then

- **acts** (``act``): maximises expected deviation (eq. 5) over the
  one-edit neighbourhood of the chosen good sequence and executes the winner;
- **proposes** (``propose``) its best known sequence to the teacher: approved,
  it is executed; rejected, the learner records ``(state, proposal, -1)``,
  asks for a demonstration, segments it into a sequence and executes that;
- **asks for a demonstration** (``demonstrate``) directly when it has no
  positive experience.

Parts (:mod:`ilrl.extensions`: the evidence part and its outcome model) add
to this loop: candidate sources and candidate filters of the autonomous
search, weights of eq. (4), observers of the experience.
:class:`LearnerSettings` holds ilrl's recommended method: the evidence part,
with the state's continuous features scaled as their group says.
:meth:`LearnerSettings.paper` is the paper's method as written; with no parts
the loop is exactly that. The baselines of :mod:`ilrl.baselines` are
other planning policies in the same loop.

Every executed sequence and every rejected proposal becomes an experience of
the value model, which is updated in place by rank-one Cholesky extensions.

The env follows Gymnasium and the task contract (:mod:`ilrl.tasks.contract`;
docs: the task contract): ``reset(seed=...)`` returns the state vector,
``step`` accepts an :class:`~ilrl.actions.ActionSequence` and returns a
reward and ``info`` with the bools ``success`` and ``collision``; the env
declares ``action_sequence_space`` (the :class:`~ilrl.actions.ActionSpace`)
and ``state_layout`` (the :class:`~ilrl.tasks.layout.StateLayout`), read
through ``get_wrapper_attr`` so that a Gymnasium wrapper may declare them.
A step that breaks the contract stops the run with a one-line
:class:`~ilrl.tasks.contract.ContractError`. The teacher and the segmenter
follow :mod:`ilrl.teaching`.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal, Protocol

import numpy as np
import torch
from pydantic import Field, model_validator
from torch import Tensor

from ilrl.acquisition import ExpectedDeviation, optimize_neighborhood
from ilrl.actions import ActionSequence, ActionSpace
from ilrl.decision import (
    ACT,
    DEMONSTRATE,
    PROPOSE,
    Assessment,
    Decision,
    best_known_sequence,
    decide,
)
from ilrl.extensions import EvidenceSettings, LearnerPart, PartView
from ilrl.models import MixtureQModel
from ilrl.records import DemonstrationRecord, Episode, metrics_from_info
from ilrl.seeding import int_seed
from ilrl.tables import Table
from ilrl.tasks.contract import (
    ContractError,
    action_space_of,
    demonstration_problem,
    env_attribute,
    env_name,
    reset_problem,
    step_problem,
)
from ilrl.tasks.layout import StateLayout, state_layout_of
from ilrl.teaching import CountingTeacher, Permission, Question, Segmenter, Teacher, judgement

__all__ = [
    "PRESETS",
    "EpisodeOutcome",
    "Eq4Policy",
    "InteractiveLearner",
    "LearnerSettings",
    "Plan",
    "PlanningPolicy",
]


#: The learner's presets: the settings each one starts from, where they differ
#: from the fields' defaults (ilrl's recommended method). ``paper`` is the
#: paper's method as written: its ``theta = 0.25`` and failure width 0.055,
#: ``alpha = 1`` (the paper gives none), the fraction-of-variance weighting, no
#: state scaling and no evidence part.
PRESETS: Mapping[str, Mapping[str, Any]] = {
    "ilrl": {},
    "paper": {
        "alpha": 1.0,
        "failure_lengthscale": 0.055,
        "state_scale": None,
        "weighting": "reduction",
        "evidence": None,
    },
}


class LearnerSettings(Table):
    """The learner's parameters; the defaults are ilrl's recommended method.

    The one declaration of them: the ``[learner]`` table of a config file
    (:class:`~ilrl.experiments.config.LearnerConfig`) is this schema. Every
    setting is expressed per feature group of the env's
    :class:`~ilrl.tasks.layout.StateLayout`, so none names a feature index:
    the same defaults serve any task that declares its layout. They were
    tuned on the tabletop's seeds 0–39 and judged on other seeds and tasks
    (docs: results).

    ``preset`` names where the settings start (:data:`PRESETS`): a key that
    is not given takes the preset's value, else the field's default, so
    ``LearnerSettings(preset="paper", theta=0.3)`` is the paper's method
    with another threshold. :meth:`paper` is ``LearnerSettings(preset="paper")``.

    Attributes:
        preset: ``"ilrl"`` (the recommended method) or ``"paper"`` (the
            paper's method as written).
        theta: Act alone when the eq. (4) score is below this.
        alpha: Weight of the value gap against the state distance in eq. (4).
            The paper does not give it; 0.25 (ours) keeps a task whose best
            reward is near 0.5 from being always asked.
        q_max: The best possible reward.
        success_lengthscale: RBF width of the success GP's state kernel.
        failure_lengthscale: RBF width of the failure GP's state kernel. The
            paper's 0.055 makes a failure speak only for its close
            neighbourhood; the successes' 0.25 (ours) lets one collision warn
            across the states where the same path is blocked.
        state_scale: Factor of the continuous features in the model, after
            each is mapped to ``[0, 1]`` by the observation space's bounds
            (where they are finite); context features keep factor 1, so task
            classes stay apart (they are not scaled by their bounds: a task
            encodes its classes 0.5 or more apart, docs: the task contract).
            ``None``: the observation as it is, as in the paper (no state
            layout needed).
        weighting: The mixture's per-query weighting rule (see
            :class:`~ilrl.models.MixtureQModel`): ``"precision"`` (ours) or
            ``"reduction"``.
        evidence: The evidence part's settings (ours; ``None``: every
            candidate may be executed, as in the paper).
    """

    preset: Literal["ilrl", "paper"] = "ilrl"
    theta: float = Field(0.25, gt=0.0, le=1e6)
    alpha: float = Field(0.25, ge=0.0, le=1e6)
    q_max: float = Field(1.0, gt=0.0, le=1e6)
    success_lengthscale: float = Field(0.25, ge=1e-6, le=1e6)
    failure_lengthscale: float = Field(0.25, ge=1e-6, le=1e6)
    state_scale: float | None = Field(0.5, gt=0.0, le=1e6)
    weighting: Literal["precision", "reduction"] = "precision"
    evidence: EvidenceSettings | None = EvidenceSettings()

    @model_validator(mode="before")
    @classmethod
    def _start_from_preset(cls, data: Any) -> Any:
        if not isinstance(data, Mapping):
            return data
        name = data.get("preset", "ilrl")
        if not isinstance(name, str) or name not in PRESETS:
            return data  # the preset field's own check names the problem
        return {**cls.preset_values(name), **data}

    @classmethod
    def preset_values(cls, name: str) -> dict[str, Any]:
        """The values preset ``name`` gives, as this schema holds them (see :data:`PRESETS`)."""
        return dict(PRESETS[name])

    @classmethod
    def paper(cls) -> LearnerSettings:
        """The paper's method as written: the ``paper`` preset (see :data:`PRESETS`)."""
        return cls(preset="paper")

    def without_extensions(self) -> LearnerSettings:
        """These settings with ilrl's parts off (the baselines use them)."""
        return self.model_copy(update={"evidence": None})

    def parts(self) -> list[LearnerPart]:
        """The learner parts these settings ask for, in the order they run."""
        return [self.evidence.build()] if self.evidence is not None else []

    @property
    def needs_layout(self) -> bool:
        """Whether these settings need the env's :class:`~ilrl.tasks.layout.StateLayout`."""
        return self.state_scale is not None or self.evidence is not None


@dataclass(frozen=True)
class Plan:
    """A learner's choice for one episode, before the teacher is involved.

    Attributes:
        kind: A :class:`~ilrl.decision.Decision` (or its value): ``act``
            (execute ``sequence``), ``propose`` (show ``sequence`` to the
            teacher) or ``demonstrate`` (ask for a demonstration).
        sequence: The sequence to execute or propose (``None`` for ``demonstrate``).
        score: The decision's score, recorded with the episode (``None``: none).
        reason: Why, in words for the teacher (see :class:`~ilrl.teaching.Question`).
        cause: The reason as a key (see :class:`~ilrl.teaching.Question`).
        threshold: What ``score`` was compared with (``None``: nothing).
        details: The numbers behind ``reason``, in the method's terms.
    """

    kind: Decision
    sequence: ActionSequence | None = None
    score: float | None = None
    reason: str = ""
    cause: str = ""
    threshold: float | None = None
    details: str = ""

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "kind", Decision(self.kind))
        except ValueError:
            raise ValueError(
                f"a plan's kind must be 'act', 'propose' or 'demonstrate', got {self.kind!r}"
            ) from None
        if self.kind is not DEMONSTRATE and self.sequence is None:
            raise ValueError(f"a plan to {self.kind.value} needs a sequence")


@dataclass(frozen=True)
class EpisodeOutcome:
    """What one episode produced: its record, and its demonstration if any."""

    episode: Episode
    demonstration: DemonstrationRecord | None
    info: dict[str, Any]


class PlanningPolicy(Protocol):
    """Chooses what to do in an episode; the rest of the loop is the learner's.

    ``plan(learner, state)`` returns a :class:`Plan`: act on a sequence,
    propose one to the teacher, or ask for a demonstration. It may use the
    learner's model, its eq. (4) (:meth:`InteractiveLearner.decide`) and its
    search (:meth:`InteractiveLearner.choose_autonomously`).
    """

    def plan(self, learner: InteractiveLearner, state: Tensor) -> Plan: ...


class Eq4Policy:
    """ilrl's policy: eq. (4) decides; acting searches by expected deviation.

    When eq. (4) says act but the search admits no candidate (its parts' filters
    found none sure enough), the learner proposes instead, so a proposal may
    carry a score below ``theta``. What it proposes is its best known sequence,
    or what its parts propose in its place
    (:meth:`~ilrl.extensions.base.LearnerPart.proposal`); the reason it gives
    ends with what its parts say of that proposal here
    (:meth:`~ilrl.extensions.base.LearnerPart.explain`).
    """

    name = "ilrl"

    def plan(self, learner: InteractiveLearner, state: Tensor) -> Plan:
        """Eq. (4), then the search or a proposal (see the class docs)."""
        decision = learner.decide(state)
        theta = learner.settings.theta
        score = decision.score
        if decision.kind == DEMONSTRATE:
            why = "it has not succeeded at anything yet, so it needs you to show it once"
            return Plan(DEMONSTRATE, None, score, why, "no_success")
        assert score is not None
        eq4 = f"eq. (4) score {score:.3f}, θ = {theta:g}"
        if decision.kind == ACT:
            choice = learner.choose_autonomously(state, decision.proposal)
            if choice is not None:
                why = "it is sure enough of what to do here: it acts alone"
                return Plan(ACT, choice, score, why, "score", theta, f"{eq4}: below θ")
            cause = "no_safe_candidate"
            why = "it knows what it would do, but is not sure enough that it works here"
            numbers = f"{eq4}: below θ, but no candidate of its search passes its parts' bounds"
            proposal = learner.best_known_sequence(state)
        elif learner.in_new_task_class(state):
            cause = "new_task_class"
            why = (
                f"this kind of task is new to it: it has not yet solved one with these "
                f"{learner.context_names()}"
            )
            numbers = f"{eq4}: not below θ"
            proposal = decision.proposal
        else:
            cause = "score"
            why = (
                "none of its successes is close enough to this situation for it to be sure "
                "what to do"
            )
            numbers = f"{eq4}: not below θ (no success near enough and good enough)"
            proposal = decision.proposal
        assert proposal is not None
        t0 = time.perf_counter()
        for part in learner.parts:
            proposal = part.proposal(state, proposal)
        notes = [note for part in learner.parts if (note := part.explain(state, proposal))]
        learner.timings["model"] += time.perf_counter() - t0
        if notes:
            why = f"{why}; " + "; ".join(words for words, _ in notes)
            numbers = f"{numbers}; " + "; ".join(n for _, n in notes if n)
        return Plan(PROPOSE, proposal, score, why, cause, theta, numbers)


class InteractiveLearner:
    """Learns a task from a teacher and its own experience, episode by episode.

    Args:
        env: A Gymnasium env whose ``step`` takes an action sequence (see the
            module docs); with the recommended settings it declares a
            :class:`~ilrl.tasks.layout.StateLayout` as ``state_layout``.
        teacher: Judges proposals and gives demonstrations.
        segmenter: Turns a demonstration's trajectory into a sequence (e.g. a
            :class:`~ilrl.tasks.tabletop.PrimitiveLibrary`).
        settings: The learner's parameters (default: ilrl's recommended ones).
        policy: The planning policy (default: :class:`Eq4Policy`; the
            baselines of :mod:`ilrl.baselines` are others).
        parts: The loop's parts (default: those ``settings`` asks for).
        seed: The run's seed; episode ``t``'s randomness derives from
            ``(seed, t)`` alone, so a resumed run repeats an uninterrupted one.
        on_episode: Called with each :class:`EpisodeOutcome` once it is
            complete (e.g. to commit it to an experience store).

    The learner's ``unranged`` attribute names the continuous features that
    the observation space gives no finite range (measured as they are, times
    ``state_scale``; the learner warns once when built).

    Raises:
        TypeError: If the env declares no ``action_sequence_space``, or the
            settings need a state layout and the env declares none.
        ValueError: If the layout does not fit the env's observation.

    Example:
        >>> learner = InteractiveLearner(env, ScriptedTeacher(library, seed=0), library)
        >>> for outcome in learner.run(150):
        ...     print(outcome.episode.decision, outcome.episode.reward)
    """

    def __init__(
        self,
        env: Any,
        teacher: Teacher,
        segmenter: Segmenter,
        settings: LearnerSettings | None = None,
        *,
        policy: PlanningPolicy | None = None,
        parts: Sequence[LearnerPart] | None = None,
        seed: int = 0,
        on_episode: Callable[[EpisodeOutcome], None] | None = None,
    ) -> None:
        self.env = env
        self.teacher = teacher
        self.segmenter = segmenter
        self.settings = settings if settings is not None else LearnerSettings()
        self.policy: PlanningPolicy = policy if policy is not None else Eq4Policy()
        self.seed = int(seed)
        self.on_episode = on_episode
        self.space: ActionSpace = action_space_of(env)
        self.state_dim = int(np.prod(env.observation_space.shape))
        self.next_episode = 1
        self.timings = {"simulation": 0.0, "model": 0.0, "teacher": 0.0}
        s = self.settings
        self.layout: StateLayout | None = None
        if s.needs_layout:
            self.layout = state_layout_of(env)
            self.layout.check_size(self.state_dim)
        else:
            declared = env_attribute(env, "state_layout")
            self.layout = declared if isinstance(declared, StateLayout) else None
        self._offset, factors = self._feature_map(env.observation_space)
        self.state_factors = torch.as_tensor(factors, dtype=torch.float64)
        self._scaled = s.state_scale is not None
        empty = torch.empty(0, self.state_dim + self.space.dim, dtype=torch.float64)
        self._empty = empty
        self.model = self.new_model()
        self.parts: list[LearnerPart] = list(parts) if parts is not None else s.parts()
        view = PartView(self.space, self.layout, self.state_dim, s.q_max, self.value_moments)
        for part in self.parts:
            part.attach(view)
        # The autonomous episodes a person may still mark wrong, kept only for a
        # teacher that can mark them (a scripted run keeps nothing).
        self._markable: dict[int, Episode] = {}

    def _feature_map(self, space: Any) -> tuple[Tensor | None, tuple[float, ...]]:
        """The offset and per-feature factors from an observation to model features."""
        s = self.settings
        self.unranged: tuple[str, ...] = ()
        if s.state_scale is None:
            return None, (1.0,) * self.state_dim
        assert self.layout is not None
        factors = list(self.layout.factors(s.state_scale))
        low = np.asarray(getattr(space, "low", np.full(self.state_dim, -np.inf)), dtype=np.float64)
        high = np.asarray(getattr(space, "high", np.full(self.state_dim, np.inf)), dtype=np.float64)
        low, high = low.reshape(-1), high.reshape(-1)
        offset = np.zeros(self.state_dim)
        unranged = []
        for i in self.layout.continuous:
            # Continuous features are measured in units of their declared range.
            if np.isfinite(low[i]) and np.isfinite(high[i]) and high[i] > low[i]:
                offset[i] = low[i]
                factors[i] /= high[i] - low[i]
            else:
                unranged.append(self.layout.feature_names[i])
        self.unranged = tuple(unranged)
        if unranged:
            warnings.warn(
                f"{env_name(self.env)}.observation_space gives no finite range for the continuous "
                f"features {', '.join(unranged)}: they are measured as they are, times "
                f"state_scale; declare finite low and high bounds to measure them in units of "
                f"their range",
                UserWarning,
                stacklevel=3,
            )
        offset_tensor = torch.as_tensor(offset) if offset.any() else None
        return offset_tensor, tuple(factors)

    def new_model(self) -> MixtureQModel:
        """An empty value model with the learner's settings (parts build theirs with it)."""
        s = self.settings
        return MixtureQModel(
            self._empty,
            self._empty[:, :1],
            state_dim=self.state_dim,
            max_length=self.space.max_length,
            success_lengthscale=s.success_lengthscale,
            failure_lengthscale=s.failure_lengthscale,
            weighting=s.weighting,
        )

    # ------------------------------------------------------------ experience
    def features(self, obs: Any) -> Tensor:
        """The model's state features of an observation, a ``d_s`` tensor."""
        state = torch.as_tensor(np.asarray(obs, dtype=np.float64)).reshape(-1)
        if self._offset is not None:
            state = state - self._offset
        if self._scaled:
            state = state * self.state_factors
        return state

    def _input(self, state: Tensor, seq: ActionSequence) -> Tensor:
        return torch.cat([state, self.space.encode(seq)[0]]).unsqueeze(0)

    def record(self, state: Tensor, seq: ActionSequence, reward: float) -> None:
        """Add one experience ``(state, seq, reward)`` to the value model."""
        t0 = time.perf_counter()
        self._add(state, seq, reward)
        self.timings["model"] += time.perf_counter() - t0

    def _add(self, state: Tensor, seq: ActionSequence, reward: float) -> None:
        Y = torch.tensor([[float(reward)]], dtype=torch.float64)
        X = self._input(state, seq)
        self.model.add_observations(X, Y)
        for part in self.parts:
            part.observe(X, Y)

    def replay(self, episodes: Iterable[Episode]) -> None:
        """Rebuild the model from stored episodes (for ``--resume``).

        Episodes must be consecutive from the first; the next episode run is
        the one after the last replayed. The experiences are added one at a
        time in the order the episodes recorded them (a rejected proposal
        before the executed sequence), so the model is bit-for-bit the one an
        uninterrupted run would hold, and the episodes that follow are the
        same. A teacher that counts its demonstrations
        (:class:`~ilrl.teaching.CountingTeacher`, as the tabletop's scripted
        teacher does to draw each demonstration's noise) is advanced by the
        replayed demonstrations.
        """
        demonstrations = 0
        for ep in episodes:
            if ep.episode != self.next_episode:
                raise ValueError(
                    f"stored episodes must be consecutive from {self.next_episode}: expected "
                    f"{self.next_episode}, got {ep.episode}"
                )
            state = self.features(ep.state)
            if ep.rejected_proposal is not None:
                self._add(state, ep.rejected_proposal, -1.0)
            self._add(state, ep.executed, ep.reward)
            for part in self.parts:
                part.record(ep, state)
            self._remember(ep)
            demonstrations += ep.demonstrated
            self.next_episode += 1
        if demonstrations and isinstance(self.teacher, CountingTeacher):
            self.teacher.n_demonstrations += demonstrations

    def value_moments(self, X: Tensor) -> tuple[Tensor, Tensor]:
        """The value model's posterior mean and variance at inputs ``X`` (``k x d``), each ``k``."""
        with torch.no_grad():
            posterior = self.model.posterior(X.unsqueeze(-2))
        return posterior.mean.reshape(-1), posterior.variance.reshape(-1)

    @property
    def positives(self) -> Tensor:
        """The experiences with positive reward, ``n+ x d``."""
        return self.model.success_gp.train_X

    # ---------------------------------------------------------------- choice
    def decide(self, state: Tensor) -> Assessment:
        """Eq. (4) for ``state`` (model features), with the parts' distance weights."""
        s = self.settings
        t0 = time.perf_counter()
        weights = None
        for part in self.parts:
            w = part.decision_weights(self.positives)
            if w is not None:
                weights = w if weights is None else weights * w
        decision = decide(
            self.model,
            self.space,
            state,
            self.positives,
            theta=s.theta,
            alpha=s.alpha,
            q_max=s.q_max,
            state_weights=weights,
        )
        self.timings["model"] += time.perf_counter() - t0
        return decision

    def choose_autonomously(self, state: Tensor, start: ActionSequence) -> ActionSequence | None:
        """Maximise expected deviation (eq. 5) over the neighbourhood of ``start``.

        The candidates are ``start`` and its one-edit neighbourhood, plus what
        the parts' candidate sources add; the parts' filters say which may be
        executed. ``None`` is returned when they admit none.
        """
        t0 = time.perf_counter()
        with torch.no_grad():
            best_f = float(self.model.posterior(self._input(state, start).unsqueeze(0)).mean)
        acq = ExpectedDeviation(self.model, best_f=best_f, q_max=self.settings.q_max)
        extra = [seq for part in self.parts for seq in part.candidates(state)]

        def admit(X: Tensor, mean: Tensor, variance: Tensor) -> Tensor:
            admitted = torch.ones(X.shape[0], dtype=torch.bool, device=X.device)
            for part in self.parts:
                admitted = part.admit(state, X, mean, variance, admitted)
            return admitted

        found = optimize_neighborhood(
            acq, self.space, state, start, extra=extra, admit=admit if self.parts else None
        )
        self.timings["model"] += time.perf_counter() - t0
        return None if found is None else found[0]

    def in_new_task_class(self, state: Tensor) -> bool:
        """Whether no success shares the context features of ``state`` (model features).

        The context group of the env's :class:`~ilrl.tasks.layout.StateLayout`
        names the task class; without one every state is of one class.
        """
        context = list(self.layout.context) if self.layout is not None else []
        if not context:
            return False
        positives = self.positives[:, context]
        return not bool((positives == state[context]).all(-1).any())

    def context_names(self) -> str:
        """The names of the context features, for people (``"context features"`` if unnamed)."""
        if self.layout is None or not self.layout.context:
            return "context features"
        names = self.layout.feature_names
        return "context features " + ", ".join(names[i] for i in self.layout.context)

    def best_known_sequence(self, state: Tensor) -> ActionSequence:
        """Of the distinct positive sequences, the one predicted best at ``state``."""
        return best_known_sequence(self.model, self.space, state, self.positives)

    # --------------------------------------------------------------- episode
    def _execute(self, seq: ActionSequence) -> tuple[float, dict[str, Any]]:
        t0 = time.perf_counter()
        _, reward, _, _, info = self.env.step(seq)
        self.timings["simulation"] += time.perf_counter() - t0
        problem = step_problem(info, reward)
        if problem is not None:
            raise ContractError(f"{env_name(self.env)}.step({seq}): {problem}")
        return float(reward), info

    def _demonstration(self) -> tuple[ActionSequence, DemonstrationRecord]:
        t0 = time.perf_counter()
        demo = self.teacher.demonstrate(self.env)
        problem = demonstration_problem(demo)
        if problem is not None:  # name the teacher, not the attribute the learner lacked
            raise ContractError(f"the teacher {type(self.teacher).__name__}: {problem}")
        if getattr(demo, "exact", False) and demo.intended is not None:
            # The teacher gave the sequence itself (typed, built, or chosen over
            # a segmentation): it is executed as given, never re-read.
            segmented = self.space.validate(demo.intended)
        else:
            segmented = self.segmenter.segment(demo.trajectory)
        self.timings["teacher"] += time.perf_counter() - t0
        return segmented, DemonstrationRecord.from_demonstration(demo, segmented)

    def _tell(self, question: Question) -> None:
        """Tell the teacher what it is asked and why, if it listens (``on_question``)."""
        listener = getattr(self.teacher, "on_question", None)
        if callable(listener):
            listener(question)

    def plan(self, state: Tensor) -> Plan:
        """What to do in an episode at ``state``: the planning policy's choice."""
        return self.policy.plan(self, state)

    def _remember(self, ep: Episode) -> None:
        """Keep an autonomous episode that the teacher may mark wrong later."""
        if ep.corrects is not None:  # a replayed correction: its episode is corrected
            self._markable.pop(ep.corrects, None)
        if ep.outcome == "autonomous" and callable(getattr(self.teacher, "marked_wrong", None)):
            self._markable[ep.episode] = ep

    def _marked_wrong(self) -> Episode | None:
        """The autonomous episode the teacher marked wrong and wants corrected now, if any."""
        marked = getattr(self.teacher, "marked_wrong", None)
        number = marked() if callable(marked) else None
        if number is None:
            return None
        if number not in self._markable:
            raise ValueError(
                f"the teacher marked episode {number} wrong, but it is not an autonomous "
                f"episode of this run that is still uncorrected"
            )
        return self._markable.pop(number)

    def _permit(self, episode: int, plan: Plan) -> Permission:
        """Whether the teacher lets the autonomous sequence run (``RUN``: it was not asked)."""
        permit = getattr(self.teacher, "permit", None)
        if not callable(permit):
            return Permission.RUN
        assert plan.sequence is not None
        why = plan.reason or "its planning policy acts alone here"
        self._tell(
            Question(
                episode,
                ACT,
                why,
                plan.cause or "policy",
                plan.score,
                plan.threshold,
                plan.sequence,
                details=plan.details,
            )
        )
        t0 = time.perf_counter()
        answer = Permission(permit(self.env, plan.sequence))
        self.timings["teacher"] += time.perf_counter() - t0
        return answer

    def run_episode(self) -> EpisodeOutcome:
        """Run the next episode: observe, decide, act or ask, execute, record.

        A teacher with the ``marked_wrong`` hook may have marked an earlier
        autonomous episode wrong: this episode then corrects it instead
        (:meth:`_correct`). A teacher with the ``permit`` hook is asked
        before an autonomous sequence runs; stopped, it is a rejection: the
        learner records ``(state, sequence, -1)`` and asks for a
        demonstration, as for a rejected proposal.
        """
        episode = self.next_episode
        t_start = time.perf_counter()
        wrong = self._marked_wrong()
        if wrong is not None:
            return self._correct(episode, wrong, t_start)
        reset = self.env.reset(seed=int_seed(self.seed, episode, "env"))
        problem = reset_problem(reset)
        if problem is not None:
            raise ContractError(f"{env_name(self.env)}: {problem}")
        obs, _ = reset
        state = self.features(obs)
        plan = self.plan(state)
        demonstration: DemonstrationRecord | None = None
        proposal: ActionSequence | None = None
        approved: bool | None = None
        if plan.kind is ACT:
            assert plan.sequence is not None
            executed = plan.sequence
            permission = self._permit(episode, plan)
            while permission is Permission.LATER:
                # The person marked an earlier episode wrong while asked: that comes first.
                wrong = self._marked_wrong()
                if wrong is not None:
                    return self._correct(episode, wrong, t_start)
                permission = self._permit(episode, plan)
            if permission is Permission.GO:
                proposal, approved = executed, True
            elif permission is Permission.STOP:
                proposal, approved = executed, False
                self.record(state, proposal, -1.0)
                why = f"you stopped its sequence {proposal}: show how to do it"
                self._tell(Question(episode, DEMONSTRATE, why, "stopped", proposal=proposal))
                executed, demonstration = self._demonstration()
        elif plan.kind is DEMONSTRATE:
            self._tell(
                Question(
                    episode,
                    DEMONSTRATE,
                    plan.reason,
                    plan.cause,
                    plan.score,
                    plan.threshold,
                    details=plan.details,
                )
            )
            executed, demonstration = self._demonstration()
        else:
            proposal = plan.sequence
            assert proposal is not None
            self._tell(
                Question(
                    episode,
                    PROPOSE,
                    plan.reason,
                    plan.cause,
                    plan.score,
                    plan.threshold,
                    proposal,
                    details=plan.details,
                )
            )
            t0 = time.perf_counter()
            approved = judgement(self.teacher, self.teacher.judge(self.env, proposal))
            self.timings["teacher"] += time.perf_counter() - t0
            if approved:
                executed = proposal
            else:
                self.record(state, proposal, -1.0)
                why = f"you rejected its proposal {proposal}: show how to do it"
                self._tell(Question(episode, DEMONSTRATE, why, "rejected", proposal=proposal))
                executed, demonstration = self._demonstration()
        reward, info = self._execute(executed)
        self.record(state, executed, reward)
        record = Episode(
            episode=episode,
            state=tuple(float(v) for v in np.asarray(obs, dtype=np.float64).reshape(-1)),
            decision=plan.kind,
            approved=approved,
            proposal=proposal,
            executed=executed,
            reward=reward,
            success=bool(info["success"]),
            decision_score=plan.score,
            time_s=time.perf_counter() - t_start,
            metrics=metrics_from_info(info),
        )
        return self._commit(record, state, demonstration, info)

    def _commit(
        self,
        record: Episode,
        state: Tensor,
        demonstration: DemonstrationRecord | None,
        info: dict[str, Any],
    ) -> EpisodeOutcome:
        """Tell the parts, the store and the teacher of a finished episode."""
        for part in self.parts:
            part.record(record, state)
        self._remember(record)
        outcome = EpisodeOutcome(record, demonstration, info)
        self.next_episode += 1
        if self.on_episode is not None:
            self.on_episode(outcome)
        listener = getattr(self.teacher, "on_outcome", None)
        if callable(listener):  # after the commit: what the teacher is shown is kept
            listener(outcome)
        return outcome

    def _correct(self, episode: int, wrong: Episode, t_start: float) -> EpisodeOutcome:
        """Episode ``episode`` corrects ``wrong``, an autonomous episode marked wrong.

        In ``wrong``'s state (the env reset with its seed) the learner records
        ``(state, sequence, -1)`` and asks for a demonstration, which is
        executed: what a rejected proposal gets (the paper's rule).
        """
        reset = self.env.reset(seed=int_seed(self.seed, wrong.episode, "env"))
        problem = reset_problem(reset)
        if problem is not None:
            raise ContractError(f"{env_name(self.env)}: {problem}")
        obs, _ = reset
        drawn = tuple(float(v) for v in np.asarray(obs, dtype=np.float64).reshape(-1))
        if drawn != wrong.state:
            raise ContractError(
                f"{env_name(self.env)}.reset(seed=...) drew another state for episode "
                f"{wrong.episode} than it did in that episode; reset must depend on the seed alone"
            )
        state = self.features(obs)
        self.record(state, wrong.executed, -1.0)
        why = (
            f"you marked episode {wrong.episode} wrong (it executed {wrong.executed}): show "
            f"how to do it in that episode's situation"
        )
        self._tell(Question(episode, DEMONSTRATE, why, "marked_wrong", proposal=wrong.executed))
        executed, demonstration = self._demonstration()
        reward, info = self._execute(executed)
        self.record(state, executed, reward)
        record = Episode(
            episode=episode,
            state=drawn,
            decision=ACT,
            approved=False,
            proposal=wrong.executed,
            executed=executed,
            reward=reward,
            success=bool(info["success"]),
            decision_score=None,
            time_s=time.perf_counter() - t_start,
            metrics=metrics_from_info(info),
            corrects=wrong.episode,
        )
        return self._commit(record, state, demonstration, info)

    def run(self, episodes: int) -> Iterable[EpisodeOutcome]:
        """Run ``episodes`` more episodes, yielding each outcome as it completes."""
        for _ in range(episodes):
            yield self.run_episode()
