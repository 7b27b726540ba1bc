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

A task that a person teaches through a console (a terminal, the browser)
supplies a :class:`TeachingView`: the task in words, its vocabulary with
meanings, a picture of the scene with labelled reference points, a dry run
that says what each step of a sequence will do (:class:`DryRun`), and the
demonstrations made from a typed sequence or read from a file. The console
itself stays generic: it never names the task's words.

Envs that show their episodes give :class:`Frame` s: one image of the world
at a simulated time, during a step; :class:`EpisodeFrames` are the frames of
one simulated sequence with its ``info``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ilrl.actions import ActionSequence
from ilrl.decision import Decision

__all__ = [
    "DryRun",
    "EpisodeFrames",
    "Frame",
    "Question",
    "ScenePicture",
    "Segmenter",
    "StepReport",
    "Teacher",
    "TeacherQuit",
    "TeachingView",
    "Vocabulary",
]


class TeacherQuit(EOFError):
    """The teacher is gone: end of input, or the person typed ``quit``."""


@runtime_checkable
class Teacher(Protocol):
    """Demonstrations and approvals for the env's current task."""

    def demonstrate(self, env: Any) -> Any:
        """A demonstration of the env's current task (with ``trajectory`` and ``intended``)."""
        ...

    def judge(self, env: Any, sequence: ActionSequence) -> bool:
        """Whether the teacher approves ``sequence`` for the env's current task."""
        ...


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
        kind: :attr:`~ilrl.decision.Decision.PROPOSE` (judge ``proposal``) or
            :attr:`~ilrl.decision.Decision.DEMONSTRATE` (show how).
        reason: Why the learner asks, in words for the teacher.
        cause: The reason as a key: ``"score"`` (the eq. 4 score is not below
            ``theta``), ``"no_safe_candidate"`` (eq. 4 would act, but no
            candidate is sure enough to run alone), ``"new_task_class"`` (no success yet
            in the current task class), ``"no_success"`` (no success at all
            yet), ``"rejected"`` (the teacher rejected the proposal) or
            ``"policy"`` (the learner always asks; a baseline).
        score: The eq. 4 score (``None`` without one).
        theta: The threshold it is compared with (``None``: not used).
        proposal: The proposed sequence (for ``propose``), or the rejected one.
    """

    episode: int
    kind: Decision
    reason: str
    cause: str
    score: float | None = None
    theta: float | None = None
    proposal: ActionSequence | None = None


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
        image: ``height x width x 3`` ``uint8`` RGB.
        points: Reference-point name to its (column, row) in the image, in
            pixels from the top left (points outside the image are left out).
        alt: A text description of the picture, starting with ``"Scene"``.
    """

    image: np.ndarray
    points: Mapping[str, tuple[float, float]]
    alt: str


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
    """

    sequence: str
    steps: tuple[StepReport, ...]
    success: bool
    outcome: str
    reward: float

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
    (a dry run simulates on a copy of the scene).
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
