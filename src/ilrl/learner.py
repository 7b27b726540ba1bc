r"""The interactive learner: one episode at a time (SPEC sections 4 and 5).

In every episode the learner observes the task, decides with eq. (4) whether
it knows enough to act alone, and then

- **acts** (``autonomous``): maximises expected deviation over the one-edit
  neighbourhood of the chosen good sequence and executes the winner;
- **proposes** its best known sequence to the teacher: approved
  (``proposal_accepted``), it is executed; rejected, the learner records
  ``(state, proposal, -1)``, asks for a demonstration, segments it into a
  sequence and executes that (``demonstration``);
- **asks for a demonstration** directly when it has no positive experience.

With the safe set on (``act_confidence``, ours), acting considers only the
candidates whose lower confidence bound at the current state is above zero;
when there is none the learner proposes its best known sequence instead, so a
proposal may carry an eq. (4) score below ``theta``.
With ``reach_scale`` set (broad reach, ours), a sequence that the teacher has
vetted across a task class, and whose steps the teacher's rejections have
cleared or whose primitives the teacher's successes have proven, may also
enter the safe set by its bound under a second model that carries its
successes across the class, and joins the candidates of the search even when
it is more than one edit away (see :mod:`ilrl.vetting`).

Every executed sequence and every rejected proposal becomes an experience of
the value model, which is updated in place by rank-one Cholesky extensions.

The env must follow the stacked-boxes task interface: ``reset`` returns the
state vector, ``step`` accepts an :class:`~ilrl.actions.ActionSequence` and
returns ``info`` with ``success``, ``collision`` and ``work``, and
``env.unwrapped.action_sequence_space`` is the :class:`~ilrl.actions.ActionSpace`.
The teacher has ``judge(env, sequence) -> bool`` and ``demonstrate(env)``
returning an object with ``trajectory`` and ``intended``; the segmenter has
``segment(trajectory) -> ActionSequence``.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import numpy as np
import torch
from torch import Tensor

from ilrl.acquisition import (
    expected_deviation_and_posterior,
    neighborhood_inputs,
    safe_expected_deviation,
)
from ilrl.actions import ActionSequence, ActionSpace
from ilrl.decision import ACT, DEMONSTRATE, PROPOSE, Decision, best_known_sequence, decide
from ilrl.models import MixtureQModel
from ilrl.seeding import int_seed
from ilrl.store import DemonstrationRecord, Episode
from ilrl.teaching import Segmenter, Teacher
from ilrl.vetting import Vetting

__all__ = [
    "EpisodeOutcome",
    "InteractiveLearner",
    "LearnerSettings",
    "Plan",
]


@dataclass(frozen=True)
class LearnerSettings:
    """The learner's parameters (SPEC sections 3 to 5).

    The defaults are the paper's method as written; :meth:`tabletop` gives
    ilrl's tuned settings for the stacked-boxes task.

    Attributes:
        theta: Act alone when the eq. (4) score is below this.
        alpha: Weight of the value gap against the state distance in eq. (4).
        q_max: The best possible reward.
        success_lengthscale: RBF width of the success GP's state kernel.
        failure_lengthscale: RBF width of the failure GP's state kernel.
        state_scale: Per-feature factors from the observation to the model's
            state features (``None``: the observation as it is).
        decision_weights: Per-feature weights of the observation's distance
            in eq. (4) (``None``: the model's state features, unweighted).
        act_confidence: If set to ``kappa``, autonomous search considers only
            the candidates with ``mu - kappa * sigma > 0`` at the current state
            (a safe set); when none qualifies, the learner proposes its best
            known sequence to the teacher instead (ours; ``None``: the paper's
            rule, every candidate).
        weighting: The mixture's weighting rule (see :class:`MixtureQModel`).
        reach_scale: Per-feature factors from the observation to the state
            features of a second value model, for the sequences that
            :class:`~ilrl.vetting.Vetting` says reach across their task class
            (ours; ``None``: no such model, every sequence needs the local
            evidence of the first). The safe set admits such a sequence when
            its bound under this model is above zero.
        reach_vetting: Vetted successes a sequence needs in a task class to reach.
        context_features: Indices of the state features that name a task class
            (features of a few discrete values), for :class:`~ilrl.vetting.Vetting`.
        tainted_confidence: ``kappa`` of the safe set for a sequence that failed
            or was rejected in the current task class, and with
            ``primitive_vetting`` for one with a blamed step in any class
            (ours; ``None``: the same ``act_confidence`` as every other).
        primitive_vetting: Shown or approved successes that make a primitive
            proven, so that a vetted sequence of proven primitives reaches
            (ours; see :class:`~ilrl.vetting.Vetting`). ``None`` is broad
            reach's first rule: a sequence reaches only with an exonerated
            step, a failure blames nothing, and a blamed step tightens the
            bound only where its sequence was tainted.
        reach_candidates: Add the sequences that reach in the current class to
            the candidates of autonomous search, beyond the one-edit
            neighbourhood of the start (ours).
        reach_from_successes: Fit the reach model to the successes alone (ours).
            A sequence that reaches never failed in its class; the failures it
            would meet there are other sequences', which the squeezed positions
            would otherwise spread across the whole class.
        model_kwargs: Further keyword arguments of :class:`MixtureQModel`.
    """

    theta: float = 0.25
    alpha: float = 1.0
    q_max: float = 1.0
    success_lengthscale: float = 0.25
    failure_lengthscale: float = 0.055
    state_scale: tuple[float, ...] | None = None
    decision_weights: tuple[float, ...] | None = None
    act_confidence: float | None = None
    weighting: str = "reduction"
    reach_scale: tuple[float, ...] | None = None
    reach_vetting: int = 3
    context_features: tuple[int, ...] = ()
    tainted_confidence: float | None = None
    primitive_vetting: int | None = None
    reach_candidates: bool = False
    reach_from_successes: bool = False
    model_kwargs: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        problems = []
        if self.reach_scale is not None:
            if self.act_confidence is None:
                problems.append("reach_scale widens the safe set, so it needs act_confidence")
            if not self.context_features:
                problems.append(
                    "reach_scale needs context_features, the state features that name a task class"
                )
            if not all(f > 0 for f in self.reach_scale):
                problems.append(f"reach_scale factors must be > 0, got {self.reach_scale}")
            if self.state_scale is not None and not all(f > 0 for f in self.state_scale):
                problems.append(
                    f"with reach_scale, state_scale factors must be > 0, got {self.state_scale}"
                )
        if self.reach_scale is None:
            for name in ("primitive_vetting", "reach_candidates", "reach_from_successes"):
                if getattr(self, name) not in (None, False):
                    problems.append(f"{name} is part of broad reach; it needs reach_scale")
        for name in ("reach_candidates", "reach_from_successes"):
            if not isinstance(getattr(self, name), bool):
                problems.append(f"{name} must be True or False, got {getattr(self, name)!r}")
        p = self.primitive_vetting
        if p is not None and (isinstance(p, bool) or not isinstance(p, int) or p < 1):
            problems.append(f"primitive_vetting must be None or an integer >= 1, got {p!r}")
        if self.tainted_confidence is not None:
            if self.act_confidence is None:
                problems.append("tainted_confidence tightens the safe set; it needs act_confidence")
            elif not self.tainted_confidence >= self.act_confidence:
                problems.append(
                    f"tainted_confidence ({self.tainted_confidence}) can only tighten the safe "
                    f"set: give a value >= act_confidence ({self.act_confidence})"
                )
        if isinstance(self.reach_vetting, bool) or not isinstance(self.reach_vetting, int):
            problems.append(f"reach_vetting must be an integer >= 1, got {self.reach_vetting!r}")
        elif self.reach_vetting < 1:
            problems.append(f"reach_vetting must be an integer >= 1, got {self.reach_vetting}")
        indices = self.context_features
        if any(isinstance(i, bool) or not isinstance(i, int) or i < 0 for i in indices):
            problems.append(
                f"context_features must be feature indices (integers >= 0), got "
                f"{self.context_features}"
            )
        if problems:
            raise ValueError("invalid LearnerSettings: " + "; ".join(problems))

    def without_broad_reach(self) -> LearnerSettings:
        """These settings with broad reach off, as the baselines use them.

        Drops ``reach_scale``, ``tainted_confidence`` and the other settings of
        broad reach, and the eq. (4) weights that :meth:`from_config` derives
        from ``reach_scale``.
        """
        if self.reach_scale is None and self.tainted_confidence is None:
            return self
        weights = None if self.reach_scale is not None else self.decision_weights
        return dataclasses.replace(
            self,
            reach_scale=None,
            tainted_confidence=None,
            decision_weights=weights,
            primitive_vetting=None,
            reach_candidates=False,
            reach_from_successes=False,
        )

    @classmethod
    def tabletop(cls) -> LearnerSettings:
        """ilrl's tuned settings for the stacked-boxes task (what ``ilrl run`` uses).

        ``LearnerSettings()`` is the paper's method as written (no state
        scaling, no safe set); these are the defaults of
        :class:`~ilrl.experiments.config.LearnerConfig`, tuned on seeds of
        our own (docs: results).
        """
        from ilrl.experiments.config import LearnerConfig

        return cls.from_config(LearnerConfig())

    @classmethod
    def from_config(cls, config: Any) -> LearnerSettings:
        """From an :class:`ilrl.experiments.config.LearnerConfig`.

        Its ``position_scale`` and ``reach_scale`` apply to the first four
        observation features, the stacked-boxes task's start and target
        positions; the last two (box count, highlighted box) name the task class.
        With ``broad_reach`` on, eq. (4) measures positions with
        ``reach_scale`` too, so the safe set, not the distance, decides whether
        a known task class needs the teacher.
        """
        p, r = config.position_scale, config.reach_scale
        reach = config.broad_reach and config.safe_exploration
        return cls(
            theta=config.theta,
            alpha=config.alpha,
            q_max=config.q_max,
            success_lengthscale=config.success_lengthscale,
            failure_lengthscale=config.failure_lengthscale,
            state_scale=(p, p, p, p, 1.0, 1.0),
            decision_weights=(r, r, r, r, 1.0, 1.0) if reach else None,
            act_confidence=config.act_confidence if config.safe_exploration else None,
            weighting=config.weighting,
            reach_scale=(r, r, r, r, 1.0, 1.0) if reach else None,
            reach_vetting=config.reach_vetting,
            context_features=(4, 5),
            tainted_confidence=config.tainted_confidence if reach else None,
            primitive_vetting=(config.primitive_vetting or None) if reach else None,
            reach_candidates=config.reach_candidates and reach,
            reach_from_successes=config.reach_from_successes and reach,
        )


@dataclass(frozen=True)
class Plan:
    """A learner's choice for one episode, before the teacher is involved.

    Attributes:
        kind: ``"act"`` (execute ``sequence``), ``"propose"`` (show ``sequence``
            to the teacher) or ``"demonstrate"`` (ask for a demonstration).
        sequence: The sequence to execute or propose (``None`` for ``"demonstrate"``).
        score: The decision's score, recorded with the episode (``None``: none).
    """

    kind: Literal["act", "propose", "demonstrate"]
    sequence: ActionSequence | None = None
    score: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in (ACT, PROPOSE, DEMONSTRATE):
            raise ValueError(
                f"a plan's kind must be 'act', 'propose' or 'demonstrate', got {self.kind!r}"
            )
        if self.kind != DEMONSTRATE and self.sequence is None:
            raise ValueError(f"a plan to {self.kind} needs a sequence")


@dataclass(frozen=True)
class EpisodeOutcome:
    """What one episode produced: its record, and its demonstration if any."""

    episode: Episode
    demonstration: DemonstrationRecord | None
    info: dict[str, Any]


class InteractiveLearner:
    """Learns a task from a teacher and its own experience, episode by episode.

    Args:
        env: A Gymnasium env with the stacked-boxes task interface.
        teacher: Judges proposals and gives demonstrations.
        segmenter: Turns a demonstration's trajectory into a sequence (e.g. a
            :class:`~ilrl.tasks.tabletop.PrimitiveLibrary`).
        settings: The learner's parameters.
        seed: The run's seed; episode ``t``'s randomness derives from
            ``(seed, t)`` alone, so a resumed run repeats an uninterrupted one.
        on_episode: Called with each :class:`EpisodeOutcome` once it is
            complete (e.g. to commit it to an experience store).

    Example:
        >>> learner = InteractiveLearner(env, ScriptedTeacher(library, seed=0), library)
        >>> for outcome in learner.run(150):
        ...     print(outcome.episode.decision, outcome.episode.reward)
    """

    #: Whether this learner uses broad reach when its settings ask for it; the
    #: baselines of :mod:`ilrl.baselines` do not (their settings drop it).
    broad_reach: ClassVar[bool] = True

    def __init__(
        self,
        env: Any,
        teacher: Teacher,
        segmenter: Segmenter,
        settings: LearnerSettings | None = None,
        *,
        seed: int = 0,
        on_episode: Callable[[EpisodeOutcome], None] | None = None,
    ) -> None:
        self.env = env
        self.teacher = teacher
        self.segmenter = segmenter
        self.settings = settings or LearnerSettings()
        if not self.broad_reach:
            self.settings = self.settings.without_broad_reach()
        self.seed = int(seed)
        self.on_episode = on_episode
        self.space: ActionSpace = env.unwrapped.action_sequence_space
        self.state_dim = int(np.prod(env.observation_space.shape))
        self.next_episode = 1
        self.timings = {"simulation": 0.0, "model": 0.0, "teacher": 0.0}
        empty = torch.empty(0, self.state_dim + self.space.dim, dtype=torch.float64)
        self.model = self._new_model(empty, empty[:, :1])
        s = self.settings
        if any(i >= self.state_dim for i in s.context_features):
            raise ValueError(
                f"context_features {s.context_features} name features beyond the state's "
                f"{self.state_dim}; give indices below {self.state_dim}"
            )
        self.vetting = Vetting(s.context_features, s.reach_vetting, s.primitive_vetting)
        self.reach_model: MixtureQModel | None = None
        self._reach_factor: Tensor | None = None
        if s.reach_scale is not None:
            if len(s.reach_scale) != self.state_dim:
                raise ValueError(
                    f"reach_scale has {len(s.reach_scale)} factors for a state of "
                    f"{self.state_dim} features; give one per feature"
                )
            base = torch.ones(self.state_dim, dtype=torch.float64)
            if s.state_scale is not None:
                base = torch.as_tensor(s.state_scale, dtype=torch.float64)
            # From the model's state features to the reach model's.
            self._reach_factor = torch.as_tensor(s.reach_scale, dtype=torch.float64) / base
            self.reach_model = self._new_model(empty, empty[:, :1])

    def _new_model(self, X: Tensor, Y: Tensor) -> MixtureQModel:
        s = self.settings
        return MixtureQModel(
            X,
            Y,
            state_dim=self.state_dim,
            max_length=self.space.max_length,
            success_lengthscale=s.success_lengthscale,
            failure_lengthscale=s.failure_lengthscale,
            weighting=s.weighting,
            **s.model_kwargs,
        )

    # ------------------------------------------------------------ experience
    def features(self, obs: Any) -> Tensor:
        """The model's state features of an observation: scaled by ``state_scale``."""
        state = torch.as_tensor(np.asarray(obs, dtype=np.float64)).reshape(-1)
        if self.settings.state_scale is not None:
            state = state * torch.as_tensor(self.settings.state_scale, dtype=torch.float64)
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
        if self.reach_model is not None and (reward > 0 or not self.settings.reach_from_successes):
            self.reach_model.add_observations(self._reach_inputs(X), Y)

    def _reach_inputs(self, X: Tensor) -> Tensor:
        assert self._reach_factor is not None
        return torch.cat(
            [X[..., : self.state_dim] * self._reach_factor, X[..., self.state_dim :]], -1
        )

    def replay(self, episodes: Iterable[Episode]) -> None:
        """Rebuild the model from stored episodes (for ``--resume``).

        Episodes must be consecutive from the first; the next episode run is
        the one after the last replayed. The experiences are added one at a
        time in the order the episodes recorded them (a rejected proposal
        before the executed sequence), so the model is bit-for-bit the one an
        uninterrupted run would hold, and the episodes that follow are the
        same. A teacher that counts its demonstrations (``n_demonstrations``,
        as :class:`~ilrl.tasks.tabletop.ScriptedTeacher` does to draw each
        demonstration's noise) is advanced by the replayed demonstrations.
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
            self.vetting.observe(ep, state)
            demonstrations += ep.decision == "demonstration"
            self.next_episode += 1
        if demonstrations and hasattr(self.teacher, "n_demonstrations"):
            self.teacher.n_demonstrations += demonstrations

    @property
    def positives(self) -> Tensor:
        """The experiences with positive reward, ``n+ x d``."""
        return self.model.success_gp.train_X

    # ---------------------------------------------------------------- choice
    def decide(self, state: Tensor) -> Decision:
        """Eq. (4) for ``state``."""
        s = self.settings
        t0 = time.perf_counter()
        weights = None
        if s.decision_weights is not None:
            # The distance is taken on model features; undo their scaling.
            weights = torch.as_tensor(s.decision_weights, dtype=torch.float64)
            if s.state_scale is not None:
                weights = weights / torch.as_tensor(s.state_scale, dtype=torch.float64)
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
        """Maximise expected deviation over the neighbourhood of ``start`` (SPEC section 5).

        With ``act_confidence = kappa`` set, only the candidates whose lower
        confidence bound ``mu - kappa * sigma`` at ``state`` is above zero take
        part (a safe set, ours); ``None`` is returned when there is none. A
        candidate that failed or was rejected in this task class, or with
        ``primitive_vetting`` one with a blamed step, needs its bound with
        ``tainted_confidence`` instead; with ``reach_scale`` set, a candidate
        that :class:`~ilrl.vetting.Vetting` lets reach across the class also
        qualifies by its bound under the reach model, and with
        ``reach_candidates`` the sequences that reach join the candidates even
        when they are more than one edit from ``start``.
        """
        t0 = time.perf_counter()
        X = neighborhood_inputs(self.space, state, start)
        s = self.settings
        reaching = self.vetting.reaching(state) if self.reach_model is not None else []
        if reaching and s.reach_candidates:
            # A sequence that reaches is a candidate wherever its class comes
            # up, even when it is more than one edit from the start.
            codes = self.space.encode(reaching, dtype=X.dtype, device=X.device)
            known = (codes.unsqueeze(1) == X[:, 0, self.state_dim :]).all(-1).any(-1)
            extra = codes[~known]
            if extra.shape[0]:
                rows = torch.cat([state.expand(extra.shape[0], -1), extra], -1)
                X = torch.cat([X, rows.unsqueeze(-2)])
        with torch.no_grad():
            best_f = float(self.model.posterior(X[:1]).mean)
        if s.reach_scale is None and s.tainted_confidence is None:
            values = safe_expected_deviation(
                self.model, X, best_f, q_max=s.q_max, kappa=s.act_confidence
            )
        else:
            values = self._vetted_expected_deviation(state, X, best_f, reaching)
        self.timings["model"] += time.perf_counter() - t0
        if not torch.isfinite(values).any():
            return None
        best = int(values.argmax())
        return self.space.decode(X[best, 0, state.shape[0] :])[0]

    def _vetted_expected_deviation(
        self, state: Tensor, X: Tensor, best_f: float, reaching: list[ActionSequence]
    ) -> Tensor:
        s = self.settings
        ed, mean, variance = expected_deviation_and_posterior(self.model, X, best_f, q_max=s.q_max)
        if s.act_confidence is None:
            return ed
        std = variance.clamp_min(0).sqrt()
        safe = mean - s.act_confidence * std > 0
        if s.tainted_confidence is not None:
            tainted = self.vetting.tainted_in(state)
            suspect = torch.zeros_like(safe)
            if tainted:
                suspect |= self._rows_of(X, tainted)
            if s.primitive_vetting is not None and self.vetting.blamed:
                # A blamed step is known to depend on the positions, in any class.
                suspect |= self._rows_with_step(X, sorted(self.vetting.blamed))
            if suspect.any():
                strict = mean - s.tainted_confidence * std > 0
                safe &= strict | ~suspect
        if self.reach_model is not None and reaching:
            # Few candidates reach, so only they meet the reach model.
            idx = torch.nonzero(self._rows_of(X, reaching) & ~safe).reshape(-1)
            if idx.numel():
                _, mean, variance = expected_deviation_and_posterior(
                    self.reach_model, self._reach_inputs(X[idx]), best_f, q_max=s.q_max
                )
                lower = mean - s.act_confidence * variance.clamp_min(0).sqrt()
                safe[idx[lower > 0]] = True
        return ed.masked_fill(~safe, float("-inf"))

    def _rows_of(self, X: Tensor, sequences: list[ActionSequence]) -> Tensor:
        """Which candidate rows of ``X`` hold one of ``sequences``, a ``b`` bool tensor."""
        codes = self.space.encode(sequences, dtype=X.dtype, device=X.device)
        return (X[:, 0, self.state_dim :].unsqueeze(1) == codes).all(-1).any(-1)

    def _rows_with_step(self, X: Tensor, steps: list[str]) -> Tensor:
        """Which candidate rows of ``X`` hold one of ``steps`` anywhere, a ``b`` bool tensor."""
        L = self.space.max_length
        codes = self.space.encode(
            [ActionSequence.parse(step) for step in steps], dtype=X.dtype, device=X.device
        )
        A = X[:, 0, self.state_dim :]
        hit = (A[:, :L, None] == codes[:, 0]) & (A[:, L:, None] == codes[:, L])
        return hit.any(-1).any(-1)

    def best_known_sequence(self, state: Tensor) -> ActionSequence:
        """Of the distinct positive sequences, the one predicted best at ``state``."""
        return best_known_sequence(self.model, self.space, state, self.positives)

    # --------------------------------------------------------------- episode
    def _execute(self, seq: ActionSequence) -> tuple[float, dict[str, Any]]:
        t0 = time.perf_counter()
        _, reward, _, _, info = self.env.step(seq)
        self.timings["simulation"] += time.perf_counter() - t0
        return float(reward), info

    def _demonstration(self) -> tuple[ActionSequence, DemonstrationRecord]:
        t0 = time.perf_counter()
        demo = self.teacher.demonstrate(self.env)
        segmented = self.segmenter.segment(demo.trajectory)
        self.timings["teacher"] += time.perf_counter() - t0
        return segmented, DemonstrationRecord.from_demonstration(demo, segmented)

    def plan(self, state: Tensor) -> Plan:
        """What to do in an episode at ``state``: act, propose, or ask (eq. 4, section 5).

        Subclasses (the baselines of :mod:`ilrl.baselines`) override this; the
        rest of the episode (asking the teacher, executing, recording) is shared.
        """
        decision = self.decide(state)
        if decision.kind == ACT:
            choice = self.choose_autonomously(state, decision.proposal)
            if choice is not None:
                return Plan(ACT, choice, decision.score)
            # The safety net (ours): no candidate is confidently good, so the
            # learner proposes its best known sequence instead of acting.
            t0 = time.perf_counter()
            proposal = self.best_known_sequence(state)
            self.timings["model"] += time.perf_counter() - t0
            return Plan(PROPOSE, proposal, decision.score)
        return Plan(decision.kind, decision.proposal, decision.score)

    def run_episode(self) -> EpisodeOutcome:
        """Run the next episode: observe, decide, act or ask, execute, record."""
        episode = self.next_episode
        t_start = time.perf_counter()
        obs, _ = self.env.reset(seed=int_seed(self.seed, episode, "env"))
        state = self.features(obs)
        plan = self.plan(state)
        demonstration: DemonstrationRecord | None = None
        proposal: ActionSequence | None = None
        path = plan.kind
        if path == ACT:
            assert plan.sequence is not None
            executed, kind = plan.sequence, "autonomous"
        if path == DEMONSTRATE:
            executed, demonstration = self._demonstration()
            kind = "demonstration"
        elif path == PROPOSE:
            proposal = plan.sequence
            assert proposal is not None
            t0 = time.perf_counter()
            approved = bool(self.teacher.judge(self.env, proposal))
            self.timings["teacher"] += time.perf_counter() - t0
            if approved:
                executed, kind = proposal, "proposal_accepted"
            else:
                self.record(state, proposal, -1.0)
                executed, demonstration = self._demonstration()
                kind = "demonstration"
        reward, info = self._execute(executed)
        self.record(state, executed, reward)
        record = Episode(
            episode=episode,
            state=tuple(float(v) for v in np.asarray(obs, dtype=np.float64).reshape(-1)),
            decision=kind,
            proposal=proposal,
            executed=executed,
            reward=reward,
            success=bool(info.get("success", False)),
            collision=bool(info.get("collision", False)),
            work=float(info.get("work", 0.0)),
            decision_score=plan.score,
            time_s=time.perf_counter() - t_start,
            extras={"collapsed": bool(info.get("collapsed", False))},
        )
        self.vetting.observe(record, state)
        outcome = EpisodeOutcome(record, demonstration, info)
        self.next_episode += 1
        if self.on_episode is not None:
            self.on_episode(outcome)
        return outcome

    def run(self, episodes: int) -> Iterable[EpisodeOutcome]:
        """Run ``episodes`` more episodes, yielding each outcome as it completes."""
        for _ in range(episodes):
            yield self.run_episode()
