"""What the learner needs of a teacher and of a segmenter: one protocol each.

A teacher answers two calls, both about the task the env was last reset to:

- ``demonstrate(env)``: show how to do it, as a
  :class:`~ilrl.demonstrations.Demonstration` (a trajectory and, where the
  teacher knows it, the sequence it meant);
- ``judge(env, sequence)``: approve (``True``) or reject a proposed sequence.

A segmenter turns a demonstration's trajectory into an
:class:`~ilrl.actions.ActionSequence` (for the tabletop, the HMM
:class:`~ilrl.tasks.tabletop.PrimitiveLibrary`). A teacher that is gone (a
person who quits, input that ends) raises :class:`TeacherQuit`.

A teacher may also want to know *why* it is asked and *what happened*; the
learner tells it when it defines these (both optional):

- ``on_question(question)``: a :class:`Question`, right before ``judge`` or
  ``demonstrate``: the episode, what is asked, and the learner's reason
  (the eq. 4 score against ``theta``, no safe candidate, a new task class,
  no success yet, a rejected proposal);
- ``on_outcome(outcome)``: the :class:`~ilrl.learner.EpisodeOutcome` of every
  episode once it is committed (what was executed, the reward, the env's
  ``info`` with its reason).

A person may also have a say over the autonomous episodes; a teacher that
lets them defines either hook (both optional; no scripted teacher has them,
so a scripted run is the same without them):

- ``permit(env, sequence) -> Permission``: right before an autonomous
  sequence runs (after an ``on_question`` of kind ``act``):
  :attr:`Permission.RUN` (not asked: it runs, as without the hook),
  :attr:`Permission.GO` (the person let it run), :attr:`Permission.STOP`
  (the person stopped it: the learner records ``(state, sequence, -1)`` and
  asks for a demonstration, as for a rejected proposal), or
  :attr:`Permission.LATER` (the person marked an earlier episode wrong
  meanwhile: the learner corrects that one first);
- ``marked_wrong() -> int | None``: at the start of each episode, an earlier
  autonomous episode the person marked "that was wrong" (``None``: none).
  The episode then corrects it: in that episode's state the learner
  records ``(state, its sequence, -1)`` and asks for a demonstration.

The web console's teacher has both; a :class:`TeacherWrapper` passes
neither on (the wrappers make a scripted teacher fallible, and a run refuses
them around any other teacher).

A task that a person teaches through a console (a terminal, the browser)
supplies a :class:`TeachingView`: the task in words, its vocabulary with
meanings, a picture of the scene with labelled reference points, a dry run
that says what each step of a sequence will do (:class:`DryRun`), and the
demonstrations made from a typed sequence or read from a file. The console
itself stays generic: it never names the task's words.

Envs that show their episodes give :class:`Frame` s: one image of the world
at a simulated time, during a step; :class:`EpisodeFrames` are the frames of
one simulated sequence with its ``info``.

Teachers that are not perfect
    A scripted teacher may offer three more hooks (all optional; the
    tabletop's, the Panda's and the sorting example's scripted teachers have
    them), which let generic wrappers change how it answers:

    - ``plan(env) -> ActionSequence``: the sequence it would demonstrate;
    - ``alternatives(env) -> list[ActionSequence]``: other sequences a person
      might show for this task, which may or may not work in this state (the
      tabletop: the push that ignores the obstacle, and the lift);
    - ``perform(env, sequence) -> Demonstration``: a demonstration of a
      given sequence, performed as the teacher performs its own plans (and
      counted in ``n_demonstrations`` as they are); ``ValueError`` if it
      cannot be performed at all (the Panda: its first point is out of reach).

    :class:`OwnPlan` approves only the teacher's own plan (always right,
    never unsafe, but with a preference); :class:`Fallible` errs with a
    given probability per answer: it flips a judgement, shows another
    sequence that works (a preference) or a careless one that fails or
    collides. Both are :class:`TeacherWrapper` s, which pass every call and
    hook through to the teacher they wrap.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ilrl.actions import ActionSequence
from ilrl.decision import Decision
from ilrl.seeding import episode_rng

__all__ = [
    "MISTAKES",
    "CountingTeacher",
    "DryRun",
    "EpisodeFrames",
    "Fallible",
    "Frame",
    "Mistake",
    "OwnPlan",
    "Permission",
    "Question",
    "ScenePicture",
    "Segmenter",
    "StepReport",
    "Teacher",
    "TeacherQuit",
    "TeacherWrapper",
    "TeachingView",
    "Vocabulary",
]


class TeacherQuit(EOFError):
    """The teacher is gone: end of input, or the person typed ``quit``."""


@runtime_checkable
class Teacher(Protocol):
    """Demonstrations and approvals for the env's current task.

    Optional, used when present: ``on_question(question)`` and
    ``on_outcome(outcome)`` (what the learner asks and what happened), and
    the hooks that :class:`OwnPlan` and :class:`Fallible` need (see the
    module docs): ``plan(env)``, the sequence it would show;
    ``alternatives(env)``, other sequences a person might show for the task
    (which may or may not work); ``perform(env, sequence)``, a demonstration
    of a given sequence. A teacher whose demonstrations draw noise keeps
    their count as :class:`CountingTeacher` says.
    """

    def demonstrate(self, env: Any) -> Any:
        """A demonstration of the env's current task (with ``trajectory`` and ``intended``)."""
        ...

    def judge(self, env: Any, sequence: ActionSequence) -> bool:
        """Whether the teacher approves ``sequence`` for the env's current task."""
        ...


@runtime_checkable
class CountingTeacher(Protocol):
    """A teacher that counts the demonstrations it gives, in ``n_demonstrations``.

    A teacher that draws the noise of demonstration ``k`` from ``k`` (as the
    tabletop's and the Panda's scripted teachers do) keeps ``k`` here: an
    ``int``, 0 when built, one more after each ``demonstrate`` and
    ``perform``. A resumed run does not ask again for the demonstrations its
    store holds; the learner adds their number to ``n_demonstrations``
    (:meth:`~ilrl.learner.InteractiveLearner.replay`), so that the next
    demonstration is the one an uninterrupted run would get. A teacher that
    draws nothing need not count.
    """

    n_demonstrations: int


class Permission(str, Enum):
    """A teacher's answer before an autonomous sequence runs (the ``permit`` hook)."""

    #: Not asked: the sequence runs, as it does for a teacher without the hook.
    RUN = "run"
    #: The person let it run.
    GO = "go"
    #: The person stopped it: a rejection, then a demonstration.
    STOP = "stop"
    #: The person marked an earlier episode wrong meanwhile: correct that one first.
    LATER = "later"


@runtime_checkable
class Segmenter(Protocol):
    """Turns a demonstrated trajectory into an action sequence."""

    def segment(self, trajectory: Any) -> ActionSequence:
        """The action sequence ``trajectory`` performs."""
        ...


@dataclass(frozen=True)
class Question:
    """What the learner asks a teacher in an episode, and why.

    Attributes:
        episode: The episode (from 1).
        kind: :attr:`~ilrl.decision.Decision.PROPOSE` (judge ``proposal``),
            :attr:`~ilrl.decision.Decision.DEMONSTRATE` (show how), or
            :attr:`~ilrl.decision.Decision.ACT` (``proposal`` is about to run
            alone; only for a teacher with the ``permit`` hook).
        reason: Why the learner asks, in words for the teacher.
        cause: The reason as a key: ``"score"`` (the eq. 4 score is not below
            ``theta``), ``"no_safe_candidate"`` (eq. 4 would act, but no
            candidate is sure enough to run alone), ``"new_task_class"`` (no success yet
            in the current task class), ``"no_success"`` (no success at all
            yet), ``"rejected"`` (the teacher rejected the proposal) or
            ``"policy"`` (the learner always asks; a baseline); for a
            demonstration also ``"stopped"`` (the person stopped the
            autonomous sequence ``proposal``) or ``"marked_wrong"`` (the
            person marked an earlier autonomous episode, which executed
            ``proposal``, wrong).
        score: The eq. 4 score (``None`` without one).
        theta: The threshold it is compared with (``None``: not used).
        proposal: The proposed sequence (for ``propose``), the autonomous one
            (for ``act``), or the rejected, stopped or marked one.
        details: The numbers behind ``reason``, in the method's terms (the
            eq. (4) score against ``theta``, what its models say of the
            proposal), for a teacher who asks for them.
    """

    episode: int
    kind: Decision
    reason: str
    cause: str
    score: float | None = None
    theta: float | None = None
    proposal: ActionSequence | None = None
    details: str = ""


@dataclass(frozen=True)
class Frame:
    """One image of the world while a sequence runs.

    Attributes:
        image: ``height x width x 3`` ``uint8`` RGB.
        time: Simulated seconds since the sequence started.
        step: Index of the step being run (the sequence's length while the
            world settles after its last step).
    """

    image: np.ndarray
    time: float
    step: int


@dataclass(frozen=True)
class EpisodeFrames:
    """The frames of one simulated sequence and what it gave.

    Attributes:
        frames: The frames, in time order.
        info: The env's ``info`` of the run (as ``step`` returns it).
        fps: Frames per simulated second.
    """

    frames: tuple[Frame, ...]
    info: Mapping[str, Any] = field(default_factory=dict)
    fps: float = 6.0


@dataclass(frozen=True)
class Vocabulary:
    """A task's words, with their meanings for a teacher.

    Attributes:
        primitives: Primitive name to what it does.
        references: Reference-point name to what it is.
        example: A valid sequence in :meth:`~ilrl.actions.ActionSequence.parse` syntax.
    """

    primitives: Mapping[str, str]
    references: Mapping[str, str]
    example: str

    def help(self) -> str:
        """The vocabulary as text: one line per primitive and per reference point."""
        width = max(len(n) for n in (*self.primitives, *self.references))
        lines = ["Primitives (a step is primitive:reference, steps separated by spaces):"]
        lines += [f"  {n:<{width}}  {m}" for n, m in self.primitives.items()]
        lines.append("Reference points:")
        lines += [f"  {n:<{width}}  {m}" for n, m in self.references.items()]
        lines.append(f"Example: {self.example}")
        return "\n".join(lines)


@dataclass(frozen=True)
class ScenePicture:
    """A rendered picture of the current task's scene.

    Attributes:
        image: ``height x width x 3`` ``uint8`` RGB, or ``None`` where the
            task draws no picture (``features`` then describes the scene).
        points: Reference-point name to its (column, row) in the image, in
            pixels from the top left (points outside the image are left out).
        alt: A text description of the picture, starting with ``"Scene"``.
        features: The state's features by name, each value as text, shown
            as a table beside (or instead of) the picture; empty: none.
        labels: The labels already drawn into ``image`` (with leader lines),
            as :class:`ilrl.scene_labels.Label` (name, point and box in
            pixels); a page draws no label of its own for these points.
    """

    image: np.ndarray | None
    points: Mapping[str, tuple[float, float]]
    alt: str
    features: Mapping[str, str] = field(default_factory=dict)
    labels: tuple[Any, ...] = ()


@dataclass(frozen=True)
class StepReport:
    """What one step of a sequence will do, from a dry run.

    Attributes:
        step: The step, as text (``primitive:reference``).
        does: What it does, in words.
        does_nothing: Whether it has no effect on the task (the teacher is
            asked to confirm such a sequence).
        ran: Whether the step ran at all (a collision stops the robot).
    """

    step: str
    does: str
    does_nothing: bool = False
    ran: bool = True


@dataclass(frozen=True)
class DryRun:
    """A sequence tried on a copy of the env: each step's effect and the outcome.

    Attributes:
        sequence: The sequence, as text.
        steps: One :class:`StepReport` per step.
        success: Whether the task would be solved.
        outcome: The outcome and its reason, in words.
        reward: The reward it would earn.
        simulated: Whether the sequence was tried at all; ``False`` where the
            env cannot try a sequence beforehand (``success`` and ``reward``
            then say nothing, and ``outcome`` says so).
    """

    sequence: str
    steps: tuple[StepReport, ...]
    success: bool
    outcome: str
    reward: float
    simulated: bool = True

    @property
    def idle_steps(self) -> tuple[StepReport, ...]:
        """The steps that do nothing."""
        return tuple(s for s in self.steps if s.does_nothing)

    def text(self) -> str:
        """The dry run as text: a numbered line per step, then the outcome."""
        lines = [
            f"  {i}. {s.step}: {s.does}" + (" [does nothing]" if s.does_nothing else "")
            for i, s in enumerate(self.steps, start=1)
        ]
        return "\n".join([*lines, f"  Outcome: {self.outcome}"])


@runtime_checkable
class TeachingView(Protocol):
    """What a console needs of a task to let a person teach it (see the module docs).

    Every method is about the env's current task; none changes the episode
    (a dry run simulates on a copy of the scene). A task without a view of
    its own is taught through :class:`~ilrl.web.view.GenericView`, built
    from the task contract. Optional, used when present: ``previews(env)``,
    whether :meth:`render_episode` can draw (``False``: the console offers
    no preview and says why).
    """

    def describe(self, env: Any) -> str:
        """The current task in words."""
        ...

    def vocabulary(self, env: Any) -> Vocabulary:
        """The primitives and reference points with their meanings."""
        ...

    def scene(self, env: Any) -> ScenePicture:
        """A picture of the task's initial scene with its reference points."""
        ...

    def parse(self, env: Any, text: str) -> ActionSequence:
        """A typed sequence; raises ``ValueError`` naming what is wrong and how to fix it."""
        ...

    def dry_run(self, env: Any, sequence: ActionSequence) -> DryRun:
        """What each step of ``sequence`` will do, and the outcome."""
        ...

    def perform(self, env: Any, sequence: ActionSequence) -> Any:
        """A demonstration that gives ``sequence`` exactly (``exact=True``)."""
        ...

    def read_file(self, env: Any, path: str) -> tuple[Any, ActionSequence]:
        """A trajectory file's demonstration and its segmentation; ``ValueError`` if unusable."""
        ...

    def outcome(self, info: Mapping[str, Any]) -> str:
        """An episode's outcome and its reason, from the env's ``info``."""
        ...

    def render_episode(self, env: Any, sequence: ActionSequence) -> EpisodeFrames:
        """The frames of ``sequence`` run on a copy of the current task."""
        ...


# ------------------------------------------------------ imperfect teachers
#: The kinds of mistake :class:`Fallible` makes: a flipped judgement, a
#: preferred other sequence that works, a careless sequence that does not.
MISTAKES = ("flip", "prefer", "careless")

#: The hooks each kind of mistake needs of the wrapped teacher.
_HOOKS = {
    "flip": (),
    "prefer": ("plan", "alternatives", "perform"),
    "careless": ("plan", "alternatives", "perform"),
}


def _hook(teacher: Any, name: str, needed_by: str) -> Any:
    """``teacher``'s hook ``name``, or a one-line ``TypeError`` saying who needs it."""
    hook, owner = getattr(teacher, name, None), teacher
    # A wrapper only passes a hook on: the teacher it wraps must have it.
    while isinstance(owner, TeacherWrapper) and getattr(type(owner), name, None) is getattr(
        TeacherWrapper, name
    ):
        owner = owner.teacher
    if not callable(hook) or not callable(getattr(owner, name, None)):
        raise TypeError(
            f"{type(owner).__name__} has no {name}() hook, which {needed_by} needs "
            f"(see ilrl.teaching: plan, alternatives and perform)"
        )
    return hook


class TeacherWrapper:
    """A teacher around another one: every call and hook passes through unchanged.

    Subclasses override what they change (as Gymnasium's ``Wrapper`` does for
    envs). What passes through: ``demonstrate``, ``judge``, ``on_question``,
    ``on_outcome``, ``close``, the hooks ``plan``, ``alternatives`` and
    ``perform``, and ``n_demonstrations`` (read and written on the wrapped
    teacher, so that the learner's resume advances the teacher that draws
    the noise). A hook the wrapped teacher lacks raises a one-line
    ``TypeError``; ``n_demonstrations`` is then missing here too.

    Args:
        teacher: The teacher to wrap.
    """

    def __init__(self, teacher: Any) -> None:
        if not callable(getattr(teacher, "judge", None)) or not callable(
            getattr(teacher, "demonstrate", None)
        ):
            raise TypeError(
                f"{type(self).__name__} wraps a teacher (with judge and demonstrate), "
                f"got {type(teacher).__name__}"
            )
        self.teacher = teacher

    @property
    def unwrapped(self) -> Any:
        """The innermost teacher: the task's own, whose ``judge`` simulates."""
        inner = self.teacher
        return inner.unwrapped if isinstance(inner, TeacherWrapper) else inner

    @property
    def n_demonstrations(self) -> int:
        """The wrapped teacher's count of demonstrations (``AttributeError`` if it keeps none)."""
        return self.teacher.n_demonstrations

    @n_demonstrations.setter
    def n_demonstrations(self, value: int) -> None:
        self.teacher.n_demonstrations = value

    def demonstrate(self, env: Any) -> Any:
        """The wrapped teacher's demonstration."""
        return self.teacher.demonstrate(env)

    def judge(self, env: Any, sequence: ActionSequence) -> bool:
        """The wrapped teacher's judgement."""
        return bool(self.teacher.judge(env, sequence))

    def plan(self, env: Any) -> ActionSequence:
        """The wrapped teacher's plan."""
        return _hook(self.teacher, "plan", type(self).__name__)(env)

    def alternatives(self, env: Any) -> list[ActionSequence]:
        """The wrapped teacher's alternatives."""
        return list(_hook(self.teacher, "alternatives", type(self).__name__)(env))

    def perform(self, env: Any, sequence: ActionSequence) -> Any:
        """The wrapped teacher's performance of ``sequence``."""
        return _hook(self.teacher, "perform", type(self).__name__)(env, sequence)

    def on_question(self, question: Question) -> None:
        """Passed on, if the wrapped teacher listens."""
        listener = getattr(self.teacher, "on_question", None)
        if callable(listener):
            listener(question)

    def on_outcome(self, outcome: Any) -> None:
        """Passed on, if the wrapped teacher listens."""
        listener = getattr(self.teacher, "on_outcome", None)
        if callable(listener):
            listener(outcome)

    def close(self, *args: Any) -> None:
        """Passed on, if the wrapped teacher has it (e.g. a web console)."""
        close = getattr(self.teacher, "close", None)
        if callable(close):
            close(*args)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.teacher!r})"


class OwnPlan(TeacherWrapper):
    """A teacher that approves only the sequence it would have shown itself.

    It is always right and never unsafe, but it has a preference: a proposal
    that works but is not its plan is rejected, and answered (by the learner
    asking) with a demonstration of the plan. ``judge(env, seq)`` is
    ``seq == teacher.plan(env)``; demonstrations are the wrapped teacher's.

    Args:
        teacher: A teacher with the ``plan`` hook.

    Raises:
        TypeError: If ``teacher`` has no ``plan`` hook.
    """

    def __init__(self, teacher: Any) -> None:
        super().__init__(teacher)
        _hook(teacher, "plan", "OwnPlan")

    def judge(self, env: Any, sequence: ActionSequence) -> bool:
        """Whether ``sequence`` is the teacher's own plan for the env's current task."""
        return sequence == self.teacher.plan(env)


@dataclass(frozen=True)
class Mistake:
    """One answer of a :class:`Fallible` teacher that was drawn to be a mistake.

    Attributes:
        episode: The learner's episode (from its :class:`Question`), or
            ``None`` for an answer asked without one.
        call: The answer's index among its kind's unprompted answers
            (``None`` when ``episode`` is known).
        answer: ``"judge"`` or ``"demonstrate"``.
        kind: The mistake made, one of :data:`MISTAKES`; ``None`` when this
            state offered no sequence for any kind allowed (the answer was
            then the teacher's own).
        sequence: The proposal judged (``judge``) or the sequence shown
            instead of the plan (``demonstrate``; ``None`` if none was).
    """

    episode: int | None
    call: int | None
    answer: str
    kind: str | None
    sequence: ActionSequence | None = None


class Fallible(TeacherWrapper):
    """A teacher that errs: with probability ``mistakes``, an answer is wrong.

    Every answer is drawn to be a mistake with probability ``mistakes`` (ε).
    A mistaken judgement is flipped (``"flip"``). A mistaken demonstration
    shows, instead of the teacher's plan, with equal probability:

    - ``"prefer"``: another sequence that works (a preference): one of the
      teacher's ``alternatives`` other than its plan that the innermost
      teacher's ``judge`` approves;
    - ``"careless"``: a careless sequence: one of the alternatives that it
      rejects (it fails, collides, or is longer than the plan).

    The sequence is drawn uniformly among those of its kind that the
    teacher's ``perform`` hook can show; when the state offers none (every
    alternative works, or none does), the other demonstration kind is made
    if it can be, and otherwise the plan is shown. It is performed as a
    person would show it: where the task stops the motion at a collision
    (the Panda, the sorting example), the trajectory ends there, and the
    learner executes what it reads from it.
    ``kinds`` restricts the mistakes: without ``"flip"`` judgements are always
    right, without both others demonstrations are. Every drawn mistake is
    appended to :attr:`log`.

    Determinism: the draw of an answer comes from a generator derived from
    ``(seed, episode, answer)`` with :func:`ilrl.seeding.episode_rng`, the
    episode being the one the learner names in :meth:`on_question`, never
    from a stream advanced by earlier answers. A resumed run (the learner's
    ``replay``, which advances ``n_demonstrations`` on the wrapped teacher)
    therefore makes the same mistakes in the same episodes as an
    uninterrupted one. Answers asked without a question before them (a
    caller other than the learner) are numbered per answer kind instead.

    Args:
        teacher: The teacher that errs. ``"prefer"`` and ``"careless"`` need
            its ``plan``, ``alternatives`` and ``perform`` hooks.
        mistakes: ε, the probability that an answer is a mistake, in [0, 1].
        seed: The seed of the mistakes (the run's seed).
        kinds: The mistakes it may make, a subset of :data:`MISTAKES`.

    Raises:
        ValueError: For ε outside [0, 1] or an unknown or repeated kind.
        TypeError: If the teacher lacks a hook that an allowed kind needs
            (only when ε > 0).

    Example:
        >>> from ilrl_sorting import SortingEnv, SortingTeacher  # doctest: +SKIP
        >>> teacher = Fallible(SortingTeacher(), mistakes=0.1, seed=0)  # doctest: +SKIP
    """

    def __init__(
        self,
        teacher: Any,
        mistakes: float = 0.1,
        seed: int = 0,
        kinds: Sequence[str] = MISTAKES,
    ) -> None:
        super().__init__(teacher)
        if (
            isinstance(mistakes, bool)
            or not isinstance(mistakes, (int, float))
            or not 0.0 <= float(mistakes) <= 1.0
        ):
            raise ValueError(f"mistakes must be a probability in [0, 1], got {mistakes!r}")
        kinds = (kinds,) if isinstance(kinds, str) else tuple(kinds)
        unknown = [k for k in kinds if k not in MISTAKES]
        if unknown or not kinds or len(set(kinds)) != len(kinds):
            raise ValueError(
                f"kinds must be distinct names among {', '.join(MISTAKES)}, got {list(kinds)}"
            )
        if mistakes > 0:
            for kind in kinds:
                for name in _HOOKS[kind]:
                    _hook(teacher, name, f"Fallible's {kind!r} mistakes")
        episode_rng(seed, 0)  # a bad seed is refused now, not at the first answer
        self.mistakes = float(mistakes)
        self.seed = int(seed)
        self.kinds = kinds
        #: Every answer drawn to be a mistake, in order.
        self.log: list[Mistake] = []
        self._question: Question | None = None
        self._unprompted = {"judge": 0, "demonstrate": 0}

    def on_question(self, question: Question) -> None:
        """Note the episode the next answer belongs to, and pass the question on."""
        self._question = question
        super().on_question(question)

    def _draw(self, answer: str) -> tuple[np.random.Generator, int | None, int | None]:
        """The answer's own generator, and its episode or unprompted call index."""
        question, self._question = self._question, None
        kind = Decision.PROPOSE if answer == "judge" else Decision.DEMONSTRATE
        if question is not None and question.kind is kind:
            return (
                episode_rng(self.seed, question.episode, f"mistake:{answer}"),
                question.episode,
                None,
            )
        call = self._unprompted[answer]
        self._unprompted[answer] += 1
        return episode_rng(self.seed, call, f"mistake:unprompted:{answer}"), None, call

    def judge(self, env: Any, sequence: ActionSequence) -> bool:
        """The wrapped teacher's judgement, flipped with probability ε (with ``"flip"``)."""
        rng, episode, call = self._draw("judge")
        approved = bool(self.teacher.judge(env, sequence))
        if "flip" in self.kinds and rng.random() < self.mistakes:
            self.log.append(Mistake(episode, call, "judge", "flip", sequence))
            return not approved
        return approved

    def demonstrate(self, env: Any) -> Any:
        """The wrapped teacher's demonstration, or with probability ε a mistaken one."""
        rng, episode, call = self._draw("demonstrate")
        allowed = [k for k in ("prefer", "careless") if k in self.kinds]
        if not allowed or not rng.random() < self.mistakes:
            return self.teacher.demonstrate(env)
        first = allowed[int(rng.integers(len(allowed)))]
        options = self._options(env)
        for kind in (first, *(k for k in allowed if k != first)):
            for i in rng.permutation(len(options[kind])):
                sequence = options[kind][int(i)]
                try:
                    demo = self.teacher.perform(env, sequence)
                except ValueError:  # it cannot be shown at all: a person shows another
                    continue
                self.log.append(Mistake(episode, call, "demonstrate", kind, sequence))
                return dataclasses.replace(demo, metadata={**demo.metadata, "mistake": kind})
        self.log.append(Mistake(episode, call, "demonstrate", None))
        return self.teacher.demonstrate(env)

    def _options(self, env: Any) -> dict[str, list[ActionSequence]]:
        """The alternatives other than the plan, split by whether the task's judge approves them."""
        plan = self.teacher.plan(env)
        judge = self.unwrapped.judge
        others = [a for a in dict.fromkeys(self.teacher.alternatives(env)) if a != plan]
        works = [bool(judge(env, a)) for a in others]
        return {
            "prefer": [a for a, ok in zip(others, works, strict=True) if ok],
            "careless": [a for a, ok in zip(others, works, strict=True) if not ok],
        }

    def __repr__(self) -> str:
        return f"Fallible({self.teacher!r}, mistakes={self.mistakes}, seed={self.seed})"
