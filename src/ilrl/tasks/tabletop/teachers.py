"""Teachers: who the learner asks for demonstrations and approvals.

The teacher protocol (:class:`ilrl.teaching.Teacher`) has two calls, both about the task
the environment was last reset to:

- ``demonstrate(env) -> Demonstration``: show how to do it;
- ``judge(env, sequence) -> bool``: approve or reject a proposed sequence.

:class:`ScriptedTeacher` also has the optional hooks of :mod:`ilrl.teaching`
(``plan``, ``alternatives``, ``perform``), so that
:class:`~ilrl.teaching.OwnPlan` and :class:`~ilrl.teaching.Fallible` can wrap it.

The environment interface a teacher relies on (:class:`TeachingEnv`) is
small: on ``env.unwrapped`` (or the env itself) a ``task`` with ``start``
and ``target`` positions (x, y first), ``n_boxes`` and ``box_index``;
``reference_positions()`` mapping the 13 reference-point names to world
positions; ``simulate(sequence) -> info`` running a sequence on a copy of the
current scene, with ``info["success"]`` and ``info["collision"]`` (and
optionally ``info["collapsed"]``); and ``action_sequence_space``, the
:class:`~ilrl.actions.ActionSpace`. Optional, used when present (on the env
or its ``config``): ``start_world``/``target_world`` on the task (world
positions where ``start``/``target`` are normalised), ``obstacle`` (a
footprint with ``center`` and ``half_extents``) or ``config.obstacle_bounds``
(its lower and upper corner), ``box_size``, ``table_height``,
``clearance_height`` and ``keep_out`` (the gap a pushed box keeps from the
obstacle). ``ilrl.tasks.tabletop.TabletopStackEnv`` and
:class:`~ilrl.tasks.tabletop.synthetic.SymbolicTabletop` both provide it.

:class:`ScriptedTeacher` plays the human of the paper with a symbolic plan
and a human-like performance; :class:`TerminalTeacher` asks a real person.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Mapping
from dataclasses import asdict
from typing import IO, Any, Protocol, runtime_checkable

import numpy as np

from ilrl.actions import ActionSequence, ActionSpace
from ilrl.demonstrations.trajectory import Demonstration
from ilrl.tasks.tabletop.library import PrimitiveLibrary
from ilrl.tasks.tabletop.planning import _xy, plan_sequence
from ilrl.tasks.tabletop.sceneinfo import (
    _box_size,
    _footprint,
    _option,
    _scene,
    _space,
    _task_dict,
    _unwrapped,
    describe_task,
)
from ilrl.tasks.tabletop.synthetic import Footprint, HumanMotion, HumanStyle, perform
from ilrl.teaching import TeacherQuit

__all__ = [
    "ScriptedTeacher",
    "TeachingEnv",
    "TerminalTeacher",
    "describe_task",
    "workspace_map",
]


@runtime_checkable
class TeachingEnv(Protocol):
    """What a teacher needs of an environment (see the module docs)."""

    task: Any
    action_sequence_space: ActionSpace

    def reference_positions(self) -> Mapping[str, np.ndarray]:
        """Reference-point name to world position."""
        ...

    def simulate(self, sequence: ActionSequence) -> Mapping[str, Any]:
        """Run ``sequence`` on a copy of the current scene."""
        ...


# --------------------------------------------------------- scripted teacher
#: A footprint nowhere near the table: plans made with it push as if there were no obstacle.
_NOWHERE = Footprint((1e9, 1e9), (0.0, 0.0))


class ScriptedTeacher:
    """The simulated human teacher: plans symbolically, performs like a person.

    Args:
        library: Optional primitive library; with ``verify=True`` the teacher
            watches how the library reads its demonstration and performs it
            again (up to ``max_attempts`` times) if it is misread.
        seed: Seed of everything random; the ``i``-th call of
            :meth:`demonstrate` with a given seed and task is always the same.
        prefer_lift: Lift where pushing would do (a less than optimal teacher).
        store: Always use this storage place (else the nearer clear one).
        style: A fixed :class:`HumanStyle`; ``None`` draws a new person-like
            style for every demonstration (people are not consistent either).
        obstacle: The obstacle's footprint; ``None`` reads ``env.obstacle``,
            and without one decides between push and lift by simulating.
        verify: See ``library``.
        max_attempts: See ``library``.
        push_margin: Gap (m) a pushed box keeps from the obstacle; ``None``
            reads ``env.keep_out`` or ``env.config.keep_out`` (else 1 cm).
        max_extra_steps: :meth:`judge` rejects a sequence with more than this
            many steps beyond the teacher's own plan, as a person rejects
            pointless motions (grasping at an empty place, a detour through
            storage) even when the task ends solved; ``None`` approves any
            sequence that succeeds.
    """

    def __init__(
        self,
        library: PrimitiveLibrary | None = None,
        seed: int = 0,
        prefer_lift: bool = False,
        store: str | None = None,
        style: HumanStyle | None = None,
        obstacle: Footprint | None = None,
        verify: bool = False,
        max_attempts: int = 3,
        push_margin: float | None = None,
        max_extra_steps: int | None = 0,
    ) -> None:
        if max_extra_steps is not None and (
            isinstance(max_extra_steps, bool)
            or not isinstance(max_extra_steps, int)
            or max_extra_steps < 0
        ):
            raise ValueError(
                f"max_extra_steps must be a non-negative int or None, got {max_extra_steps!r}"
            )
        if verify and library is None:
            raise ValueError("verify=True needs a library to check the demonstrations with")
        self.library = library
        self.seed = int(seed)
        self.prefer_lift = prefer_lift
        self.store = store
        self.style = style
        self.obstacle = obstacle
        self.verify = verify
        self.max_attempts = max_attempts
        self.push_margin = push_margin
        self.max_extra_steps = max_extra_steps
        self.n_demonstrations = 0

    def plan(self, env: Any) -> ActionSequence:
        """The sequence this teacher would demonstrate for the env's current task."""
        u = _unwrapped(env)
        refs = u.reference_positions()
        size = _box_size(u, refs)
        obstacle = self.obstacle if self.obstacle is not None else _footprint(u)
        margin = self.push_margin if self.push_margin is not None else _option(u, "keep_out")
        margin = 0.01 if margin is None else float(margin)
        if obstacle is not None or self.prefer_lift:
            return plan_sequence(
                u.task, refs, obstacle, size, margin, prefer_lift=self.prefer_lift, store=self.store
            )
        # No footprint known: try the pushing plan in simulation, as a person
        # would look at the table before pushing.
        lift = plan_sequence(u.task, refs, None, size, store=self.store)
        push = plan_sequence(u.task, refs, _NOWHERE, size, store=self.store)
        if push != lift and self._succeeds(u, push):
            return push
        return lift

    def alternatives(self, env: Any) -> list[ActionSequence]:
        """The sequences a person might show for the env's current task, working or not.

        The push that ignores the obstacle (straight through it where it is
        in the way) and the lift, each by way of either storage place where
        boxes must be stored; the plan is among them.
        """
        u = _unwrapped(env)
        refs = u.reference_positions()
        size = _box_size(u, refs)
        stores = [place for place in ("store_a", "store_b") if f"{place}_0" in refs] or [None]
        plans = [
            plan_sequence(u.task, refs, _NOWHERE, size, prefer_lift=lift, store=place)
            for place in stores
            for lift in (False, True)
        ]
        return list(dict.fromkeys(plans))

    def demonstrate(self, env: Any) -> Demonstration:
        """Plan the env's current task and perform the plan as a noisy human trajectory.

        The trajectory starts with the hand at ``rest`` and carries the
        scene's reference points; ``intended`` is the plan.
        """
        return self.perform(env, self.plan(env))

    def perform(self, env: Any, sequence: ActionSequence) -> Demonstration:
        """Perform ``sequence`` in the env's current task as a noisy human trajectory.

        The ``i``-th demonstration of a seed (this or :meth:`demonstrate`)
        draws from ``(seed, i)``; ``intended`` is ``sequence``.
        """
        u = _unwrapped(env)
        refs = {k: np.asarray(v, dtype=float) for k, v in u.reference_positions().items()}
        scene = _scene(u, refs)
        index = self.n_demonstrations
        self.n_demonstrations += 1
        for attempt in range(self.max_attempts if self.verify else 1):
            rng = np.random.default_rng([self.seed, index, attempt])
            style = self.style if self.style is not None else HumanStyle.sample(rng)
            trajectory, _ = perform(sequence, scene, HumanMotion(style), rng)
            if not self.verify or self.library.segment(trajectory) == sequence:  # type: ignore[union-attr]
                break
        metadata = {
            "task": _task_dict(u.task),
            "teacher": "ScriptedTeacher",
            "seed": self.seed,
            "index": index,
            "attempt": attempt,
            "style": asdict(style),
            "source": "performed",
        }
        return Demonstration(trajectory, sequence, metadata)

    def judge(self, env: Any, sequence: ActionSequence) -> bool:
        """Approve iff ``sequence`` is valid, succeeds in simulation without collision,
        and is no more than ``max_extra_steps`` longer than the teacher's own plan."""
        u = _unwrapped(env)
        try:
            _space(u).validate(sequence)
        except (TypeError, ValueError):
            return False
        if (
            self.max_extra_steps is not None
            and len(sequence) > len(self.plan(env)) + self.max_extra_steps
        ):
            return False
        return self._succeeds(u, sequence)

    @staticmethod
    def _succeeds(u: Any, sequence: ActionSequence) -> bool:
        info = u.simulate(sequence)
        return (
            bool(info["success"])
            and not info.get("collision", False)
            and not info.get("collapsed", False)
        )


# --------------------------------------------------------- terminal teacher
_EXAMPLE = "grasp:start_0 displace:target_0 retract:rest"


class TerminalTeacher:
    """A person at a terminal as the teacher.

    It writes the task and the proposal to ``output`` (with a top-down text
    picture of the workspace, and the rendered scene in a window when
    ``picture`` allows and a display is available) and reads answers from
    ``input``. Before every question it says why the learner asks (the
    eq. 4 score against θ, no safe candidate, a new task class); after every
    episode it prints the outcome and its reason.

    - ``help`` or ``?`` at any prompt lists the primitives and the reference
      points with their meanings;
    - approvals take ``y``/``n`` (anything else is asked again);
    - a demonstration is a typed sequence in
      :meth:`~ilrl.actions.ActionSequence.parse` syntax, or the path of a
      trajectory file (:mod:`ilrl.demonstrations.trajectory`). A typed
      sequence is dry-run on a copy of the scene first and what each step
      will do is printed; when a step does nothing the person confirms; the
      sequence is then executed exactly as typed. A file is segmented; when
      its segmentation differs from the sequence the file says it shows, the
      person chooses which one is executed.

    Invalid input is answered with the error and asked again. ``quit`` or
    the end of input raises :class:`TeacherQuit`.

    Args:
        input: Where answers are read from (default ``sys.stdin``).
        output: Where prompts go (default ``sys.stdout``).
        library: The library that segments trajectory files and performs
            typed sequences (default :meth:`PrimitiveLibrary.default`).
        picture: ``"auto"`` shows the env's rendering when a display exists,
            ``"text"`` only the text map, ``"none"`` neither.
        seed: Seed of the performance of typed sequences.
    """

    def __init__(
        self,
        input: IO[str] | None = None,
        output: IO[str] | None = None,
        library: PrimitiveLibrary | None = None,
        picture: str = "auto",
        seed: int = 0,
    ) -> None:
        from ilrl.tasks.tabletop.console import TabletopView

        if picture not in ("auto", "text", "none"):
            raise ValueError(f"picture must be 'auto', 'text' or 'none', got {picture!r}")
        self.input = input if input is not None else sys.stdin
        self.output = output if output is not None else sys.stdout
        self.view = TabletopView(library, seed)
        self.picture = picture
        self.seed = seed

    @property
    def library(self) -> PrimitiveLibrary:
        """The library used for files and typed sequences."""
        return self.view.library

    # ---------------------------------------------------------------- I/O
    def _say(self, text: str) -> None:
        self.output.write(text + "\n")
        self.output.flush()

    def _ask(self, prompt: str, env: Any = None) -> str:
        while True:
            self.output.write(prompt)
            self.output.flush()
            line = self.input.readline()
            if not line:
                self._say("")
                raise TeacherQuit("the teacher's input ended")
            answer = line.strip()
            if answer.lower() in ("q", "quit", "exit"):
                raise TeacherQuit("the teacher quit")
            if answer.lower() in ("help", "?", "h") and env is not None:
                self._say(self.view.vocabulary(env).help())
                self._say("Type quit to stop (the run is kept and can be resumed).")
                continue
            return answer

    def _show(self, env: Any) -> None:
        self._say(f"Task: {describe_task(env)}.")
        if self.picture == "none":
            return
        art = workspace_map(env)
        if art:
            self._say(art)
        if self.picture == "auto":
            _show_rendering(env)

    def _confirm(self, prompt: str, env: Any) -> bool:
        while True:
            answer = self._ask(prompt, env).lower()
            if answer in ("y", "yes"):
                return True
            if answer in ("n", "no"):
                return False
            self._say(f"Please answer y or n (or quit), not {answer!r}.")

    # ----------------------------------------------------------- protocol
    def on_question(self, question: Any) -> None:
        """Say which episode asks and why (called by the learner before each question)."""
        self._say(f"--- Episode {question.episode}: the robot asks because {question.reason}.")
        if question.details:
            self._say(f"    (the numbers: {question.details})")

    def on_outcome(self, outcome: Any) -> None:
        """Print an episode's outcome and its reason (called once it is committed)."""
        ep = outcome.episode
        self._say(
            f"--- Episode {ep.episode} ({ep.outcome.replace('_', ' ')}): executed {ep.executed}: "
            f"{self.view.outcome(outcome.info)}."
        )

    def judge(self, env: Any, sequence: ActionSequence) -> bool:
        """Show the task and ``sequence`` step by step; ``True`` iff the person answers yes."""
        self._show(env)
        self._say(f"Proposed sequence: {sequence}")
        with contextlib.suppress(Exception):  # the dry run is a courtesy, never a failure
            self._say(self.view.dry_run(env, sequence).text())
        return self._confirm("Approve it? [y/n, ? for help] ", env)

    def demonstrate(self, env: Any) -> Demonstration:
        """Ask for a typed sequence or a trajectory file, re-asking until one is valid."""
        self._show(env)
        while True:
            answer = self._ask(
                f"Demonstrate: type a sequence (e.g. '{_EXAMPLE}'), the path of a trajectory "
                f"file, or ? for help: ",
                env,
            )
            if not answer:
                self._say("Nothing typed; please give a sequence or a file path (? for help).")
                continue
            path = os.path.expanduser(answer)
            demo = self._from_file(env, path) if os.path.isfile(path) else self._typed(env, answer)
            if demo is not None:
                return demo

    def _from_file(self, env: Any, path: str) -> Demonstration | None:
        try:
            demo, sequence = self.view.read_file(env, path)
        except ValueError as error:
            self._say(f"Cannot use {path}: {error}")
            return None
        self._say(f"The trajectory reads as: {sequence}")
        said = demo.intended
        metadata = {**demo.metadata, "path": os.path.abspath(path)}
        if said is None or said == sequence:
            return Demonstration(demo.trajectory, said, metadata)
        self._say(
            f"It differs from what the file says it shows: {said}\n"
            f"  1. execute the segmentation: {sequence}\n"
            f"  2. execute what the file says: {said}"
        )
        while True:
            answer = self._ask("Which one? [1/2] ", env)
            if answer in ("1", "2"):
                break
            self._say(f"Please answer 1 or 2 (or quit), not {answer!r}.")
        if answer == "1":
            return Demonstration(demo.trajectory, said, {**metadata, "chosen": "segmented"})
        return Demonstration(demo.trajectory, said, {**metadata, "chosen": "said"}, exact=True)

    def _typed(self, env: Any, text: str) -> Demonstration | None:
        """Dry-run a typed sequence, confirm idle steps, and perform it exactly as typed."""
        try:
            sequence = self.view.parse(env, text)
        except ValueError as error:
            self._say(f"Not a valid sequence: {error}")
            return None
        dry = self.view.dry_run(env, sequence)
        self._say(f"On a copy of the scene, {sequence} will do:\n{dry.text()}")
        if dry.idle_steps and not self._confirm(
            f"{len(dry.idle_steps)} step(s) do nothing. Use this sequence anyway? [y/n] ", env
        ):
            return None
        demo = self.view.perform(env, sequence)
        metadata = {**demo.metadata, "teacher": "TerminalTeacher"}
        return Demonstration(demo.trajectory, sequence, metadata, exact=True)


def workspace_map(env: Any, width: int = 36, height: int = 14) -> str:
    """A top-down text picture of the workspace: ``S`` start, ``T`` target, ``#`` obstacle.

    ``a``/``b`` are the storage places and ``r`` the rest pose; returns ``""``
    when the reference points are not available.
    """
    u = _unwrapped(env)
    try:
        refs = u.reference_positions()
    except Exception:  # a picture is a courtesy: never fail a question over it
        return ""
    marks = {"S": "start_0", "T": "target_0", "a": "store_a_0", "b": "store_b_0", "r": "rest"}
    points = {m: _xy(refs[name]) for m, name in marks.items() if name in refs}
    obstacle = _footprint(u)
    xs = [p[0] for p in points.values()]
    ys = [p[1] for p in points.values()]
    if obstacle is not None:
        c, h = np.asarray(obstacle.center), np.asarray(obstacle.half_extents)
        xs += [c[0] - h[0], c[0] + h[0]]
        ys += [c[1] - h[1], c[1] + h[1]]
    if not xs:
        return ""
    x0, x1 = min(xs) - 0.05, max(xs) + 0.05
    y0, y1 = min(ys) - 0.05, max(ys) + 0.05
    grid = [[" "] * width for _ in range(height)]

    def cell(x: float, y: float) -> tuple[int, int]:
        col = round((x - x0) / (x1 - x0) * (width - 1))
        row = round((y1 - y) / (y1 - y0) * (height - 1))
        return min(max(row, 0), height - 1), min(max(col, 0), width - 1)

    if obstacle is not None:
        for row in range(height):
            for col in range(width):
                x = x0 + col / (width - 1) * (x1 - x0)
                y = y1 - row / (height - 1) * (y1 - y0)
                if obstacle.contains(np.array([x, y])):
                    grid[row][col] = "#"
    for mark, p in points.items():
        r, c = cell(p[0], p[1])
        grid[r][c] = mark
    border = "+" + "-" * width + "+"
    lines = [border, *("|" + "".join(row) + "|" for row in grid), border]
    lines.append("S start  T target  a/b storage  r rest  # obstacle (top view, +y up)")
    return "\n".join(lines)


def _show_rendering(env: Any) -> None:
    """Show ``env.render()`` in a window when there is a display; silently skip otherwise."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return
    try:
        import matplotlib.pyplot as plt

        image = env.render()
        if image is None:
            return
        plt.figure("ilrl workspace")
        plt.imshow(np.asarray(image))
        plt.axis("off")
        plt.show(block=False)
        plt.pause(0.001)
    except Exception:  # a picture is a courtesy: never fail a question over it
        return
