"""What a person teaching the tabletop sees: :class:`TabletopView`.

The terminal teacher and the web console (:mod:`ilrl.web.teacher`) both show the
tabletop through this :class:`~ilrl.teaching.TeachingView`:

- the task in words and a perspective picture of the scene with the 13
  reference points labelled;
- the four primitives and the reference points, each with its meaning;
- a *dry run* of a typed sequence on a copy of the scene, which says what
  every step will do, flags the steps that do nothing (a displace or push
  with an empty hand only moves it; a grasp may close on nothing) and gives
  the outcome;
- a typed sequence as an exact demonstration: the robot performs it and the
  learner executes it as given, never a segmentation of it;
- a recorded trajectory file, read and segmented, so that the teacher can
  compare what it reads as with what they meant.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from ilrl.actions import ActionSequence
from ilrl.demonstrations.trajectory import Demonstration, TrajectoryFileError, load_demonstration
from ilrl.scene_labels import label_scene
from ilrl.tasks.tabletop.vocabulary import PRIMITIVE_MEANINGS, reference_meaning
from ilrl.teaching import DryRun, EpisodeFrames, ScenePicture, StepReport, Vocabulary

__all__ = ["EXAMPLE", "MAX_TYPED", "TabletopView"]

#: The longest typed sequence accepted, in characters (a paste of a book is refused).
MAX_TYPED = 2000
#: A valid sequence, shown in help and prompts.
EXAMPLE = "grasp:start_0 displace:target_0 retract:rest"
#: A box moving more than this (m) during a step was moved by it.
_MOVED = 0.01


def _unwrapped(env: Any) -> Any:
    return getattr(env, "unwrapped", env)


class TabletopView:
    """The tabletop as a person teaching it sees it (see the module docs).

    Args:
        library: The primitive library: it performs typed sequences and
            segments trajectory files (default: the task's default library).
        seed: Seed of the performance of typed sequences.
        scene_size: (width, height) of the scene's picture in pixels.
        frame_size: (width, height) of the frames of episodes and previews
            (the env's own ``frame_size`` is for recordings, and small).
    """

    def __init__(
        self,
        library: Any = None,
        seed: int = 0,
        scene_size: tuple[int, int] = (640, 480),
        frame_size: tuple[int, int] = (400, 300),
    ) -> None:
        self._library = library
        self.seed = int(seed)
        self.scene_size = scene_size
        self.frame_size = frame_size

    @property
    def library(self) -> Any:
        """The library used for files and typed sequences."""
        if self._library is None:
            from ilrl.tasks.tabletop.library import PrimitiveLibrary

            self._library = PrimitiveLibrary.default()
        return self._library

    # ----------------------------------------------------------- the task
    def describe(self, env: Any) -> str:
        """The current task in words."""
        from ilrl.tasks.tabletop.sceneinfo import describe_task

        text = describe_task(env)
        return text[0].upper() + text[1:] + "."

    def vocabulary(self, env: Any) -> Vocabulary:
        """The four primitives and the reference points of the env's action space."""
        space = _unwrapped(env).action_sequence_space
        return Vocabulary(
            {p: PRIMITIVE_MEANINGS.get(p, p) for p in space.primitives},
            {r: reference_meaning(r) for r in space.references},
            EXAMPLE,
        )

    def scene(self, env: Any) -> ScenePicture:
        """The task's initial scene from the front right, its reference points labelled in it.

        The labels sit at the end of leader lines, placed so that none covers
        the box to move, its target, the rest of the stack, the hand or
        another label (:func:`ilrl.scene_labels.place_labels`).
        """
        u = _unwrapped(env)
        layers = u.render_scene_layers(self.scene_size)
        h, w = layers.image.shape[:2]
        task = u.task
        points = {
            n: p
            for n, p in layers.points.items()
            if 0 <= p[0] < w and 0 <= p[1] < h and self._shown(n, task)
        }
        layers = dataclasses.replace(layers, points=points, texts={"rest": "rest (the hand)"})
        image, labels = label_scene(layers)
        n = int(task.n_boxes)
        boxes = "one box" if n == 1 else f"a stack of {n} boxes"
        alt = (
            f"Scene seen from the front right: {boxes} at the start (the red one, outlined in "
            f"white, is to be moved), the grey obstacle in the middle, the target as a green "
            f"square with a green wire cube where the box goes, the two yellow storage squares "
            f"and the dark gripper at rest; labelled points: {', '.join(points)}"
        )
        return ScenePicture(image, points, alt, labels=labels)

    @staticmethod
    def _shown(name: str, task: Any) -> bool:
        # Levels above the stack's height are clutter in the picture.
        if name == "rest":
            return True
        level = int(name.rpartition("_")[2])
        return level < max(int(task.n_boxes), 1)

    # ---------------------------------------------------------- sequences
    def parse(self, env: Any, text: str) -> ActionSequence:
        """A typed sequence, checked against the env's action space.

        Raises:
            ValueError: For empty or over-long text, an unknown primitive or
                reference point, a malformed step or too many steps; the
                message says what is wrong and gives an example.
        """
        if not isinstance(text, str):
            raise ValueError(f"a sequence must be text, got {type(text).__name__}")
        text = text.strip()
        if not text:
            raise ValueError(f"an empty sequence: give at least one step, e.g. '{EXAMPLE}'")
        if len(text) > MAX_TYPED:
            raise ValueError(
                f"a sequence of {len(text)} characters is too long (at most {MAX_TYPED}); "
                f"give at most {_unwrapped(env).action_sequence_space.max_length} steps"
            )
        return _unwrapped(env).action_sequence_space.parse(text)

    def dry_run(self, env: Any, sequence: ActionSequence) -> DryRun:
        """Simulate ``sequence`` on a copy of the scene and say what each step does."""
        u = _unwrapped(env)
        info = u.simulate(sequence)
        return self.report(sequence, info)

    def report(self, sequence: ActionSequence, info: Mapping[str, Any]) -> DryRun:
        """The :class:`~ilrl.teaching.DryRun` of the ``info`` of ``simulate`` or ``step``."""
        events = [str(e) for e in info.get("events", ())]
        starts = [np.asarray(p) for p in info.get("step_box_positions", ())]
        hands = [np.asarray(p) for p in info.get("step_hand_positions", ())]
        steps_run = int(info.get("steps_run", len(sequence)))
        collision_step = info.get("collision_step")
        n_boxes = starts[0].shape[0] if starts else 0
        reports = []
        for i, step in enumerate(sequence):
            text = str(step)
            mine = [e for e in events if e.startswith(f"step {i} (")]
            if i >= steps_run:
                reports.append(StepReport(text, "not run: the robot stopped before it", ran=False))
                continue
            if collision_step == i:
                reports.append(
                    StepReport(text, "hits the obstacle during this step; the robot stops")
                )
                continue
            if any("holds nothing" in e for e in mine):
                reports.append(
                    StepReport(
                        text,
                        f"the hand holds nothing here, so it only moves to {step.reference}",
                        does_nothing=True,
                    )
                )
                continue
            if any("closed on nothing" in e for e in mine):
                reports.append(
                    StepReport(
                        text,
                        f"the gripper closes on nothing: no box is within reach at "
                        f"{step.reference}",
                        does_nothing=True,
                    )
                )
                continue
            moved: list[int] = []
            if i + 1 < len(starts):
                shift = np.linalg.norm(starts[i + 1] - starts[i], axis=1)
                moved = [int(b) for b in np.flatnonzero(shift > _MOVED)]
            if i + 1 < len(hands) and not moved:
                if float(np.linalg.norm(hands[i + 1] - hands[i])) < _MOVED:
                    reports.append(
                        StepReport(
                            text,
                            f"nothing moves: the hand is already at {step.reference}",
                            does_nothing=True,
                        )
                    )
                    continue
            reports.append(StepReport(text, self._does(step, moved, n_boxes)))
        return DryRun(
            str(sequence),
            tuple(reports),
            bool(info.get("success", False)),
            self.outcome(info),
            float(info.get("reward", 0.0)),
        )

    @staticmethod
    def _does(step: Any, moved: list[int], n_boxes: int) -> str:
        def boxes(ids: list[int]) -> str:
            if n_boxes == 1:
                return "the box"
            names = [f"box {b}" + (" (bottom)" if b == 0 else "") for b in ids]
            return ", ".join(names)

        p, r = step.primitive, step.reference
        if p == "grasp":
            return f"grasps the box at {r}"
        if p in ("displace", "push"):
            how = "lifts and carries" if p == "displace" else "slides"
            if moved:
                return f"{how} {boxes(moved)} to {r}"
            return f"{how} what it holds to {r} (no box moved)"
        if p == "retract":
            return f"opens the gripper and moves the hand to {r}"
        return f"{p} at {r}"

    def outcome(self, info: Mapping[str, Any]) -> str:
        """The outcome in words: success, or what went wrong and where."""
        sequence = info.get("sequence")
        k = info.get("collision_step")
        if info.get("collision"):
            where = ""
            if isinstance(k, int) and sequence is not None and 0 <= k < len(sequence):
                where = f" at step {k + 1} ({sequence[k]})"
            return f"collided with the obstacle{where}; the robot stopped there"
        reward = info.get("reward")
        earned = f" (reward {float(reward):+.3f})" if isinstance(reward, (int, float)) else ""
        if info.get("success"):
            return f"success: the task is solved{earned}"
        reason = str(info.get("reason", "the task is not solved"))
        if info.get("collapsed"):
            return f"failed: the stack collapsed ({reason}){earned}"
        return f"failed: {reason}{earned}"

    def render_episode(self, env: Any, sequence: ActionSequence) -> EpisodeFrames:
        """The frames of ``sequence`` simulated on the current task (the episode is unchanged)."""
        u = _unwrapped(env)
        kept = u.frame_size
        u.frame_size = self.frame_size
        try:
            return u.render_episode(sequence)
        finally:
            u.frame_size = kept

    # ------------------------------------------------------ demonstrations
    def perform(self, env: Any, sequence: ActionSequence) -> Demonstration:
        """The robot's performance of a typed ``sequence``, given exactly (``exact=True``)."""
        from ilrl.tasks.tabletop.sceneinfo import _scene, _task_dict
        from ilrl.tasks.tabletop.synthetic import perform

        u = _unwrapped(env)
        sequence = u.action_sequence_space.validate(sequence)
        refs = {k: np.asarray(v, dtype=float) for k, v in u.reference_positions().items()}
        trajectory, _ = perform(
            sequence, _scene(u, refs), self.library, np.random.default_rng(self.seed)
        )
        metadata = {"task": _task_dict(u.task), "source": "typed"}
        return Demonstration(trajectory, sequence, metadata, exact=True)

    def read_file(self, env: Any, path: str) -> tuple[Demonstration, ActionSequence]:
        """A trajectory or demonstration file and its segmentation.

        Raises:
            ValueError: If the file is no trajectory (the message names it and
                what is wrong), or its motion reads as no valid sequence.
        """
        u = _unwrapped(env)
        try:
            demo = load_demonstration(path)
        except TrajectoryFileError as error:
            raise ValueError(str(error)) from None
        try:
            sequence = u.action_sequence_space.validate(self.library.segment(demo.trajectory))
        except ValueError as error:
            raise ValueError(
                f"{os.path.basename(path)}: its motion reads as no sequence of this task ({error})"
            ) from None
        metadata = {**demo.metadata, "source": "file", "segmented": str(sequence)}
        return Demonstration(demo.trajectory, demo.intended, metadata), sequence
