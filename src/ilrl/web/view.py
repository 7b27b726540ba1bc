"""The teaching view every task gets: :class:`GenericView`, built from the task contract alone.

A task that supplies no :class:`~ilrl.teaching.TeachingView` of its own
(``Task.view`` is ``None``) is taught through this one, so ``--teacher web``
works for every installed task. It reads only what the contract and the
env's own optional methods give, and says on the page what it cannot know:

- **the vocabulary**: the primitives and reference points of the env's
  ``action_sequence_space``; a reference point's meaning is its position
  where the env has ``reference_positions()``;
- **the task in words**: the env's ``state`` by the feature names of its
  ``state_layout`` (``state_0``, ... without names), with the task class
  (the context features) named apart;
- **the scene**: where the env renders (``render_mode="rgb_array"``) and
  has ``render_scene_layers(size)`` (a
  :class:`~ilrl.scene_labels.SceneLayers`: its picture, the reference
  points' pixels and masks of what labels must not hide, as the Panda's
  does), the picture with every reference point labelled beside it on a
  leader line; else ``env.render()``, unlabelled (the contract gives no projection
  into it); and always a table of the state's named features;
- **a dry run**: ``env.simulate(sequence)`` where the env has it (a run on
  the current task that leaves the episode unchanged, as the Panda's and the
  sorting example's do), read through the contract's ``info`` keys
  (``success``, ``collision``, ``reason``, ``reward``) and the optional
  ``steps_run`` and ``collision_step``; without ``simulate`` the dry run says
  that the sequence cannot be tried beforehand, and warns of nothing;
- **typed demonstrations**: given exactly (``exact=True``), with the
  trajectory of ``simulate``'s ``info`` as their performance where there is
  one;
- **trajectory files**: read and segmented by the task's segmenter;
- **episodes' frames**: ``env.render_episode(sequence)`` where the env has it;
  without, :meth:`GenericView.previews` is ``False`` and the page says there
  is no preview.

A task refines any part by subclassing and overriding that method, and
hands its view to ilrl as ``Task.view``.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from ilrl.actions import ActionSequence
from ilrl.demonstrations.trajectory import Demonstration, TrajectoryFileError, load_demonstration
from ilrl.motion import Trajectory
from ilrl.scene_labels import SceneLayers, label_scene
from ilrl.tasks.contract import action_space_of, env_attribute, env_name
from ilrl.teaching import DryRun, EpisodeFrames, ScenePicture, StepReport, Vocabulary

__all__ = ["MAX_TYPED", "GenericView"]

#: The longest typed sequence accepted, in characters (a paste of a book is refused).
MAX_TYPED = 2000


def _unwrapped(env: Any) -> Any:
    return getattr(env, "unwrapped", env)


def _number(value: float) -> str:
    value = float(value)
    return f"{value:.0f}" if value == round(value) and abs(value) < 1e6 else f"{value:.3f}"


class GenericView:
    """A task as a person teaching it sees it, from the task contract (see the module docs).

    Args:
        segmenter: The task's segmenter, which reads trajectory files
            (``None``: files are refused with a message saying so).
        seed: Kept in typed demonstrations' metadata (this view draws nothing).
        scene_size: (width, height) asked of an env's ``render_scene_layers``.
    """

    def __init__(
        self, segmenter: Any = None, seed: int = 0, scene_size: tuple[int, int] = (512, 384)
    ) -> None:
        self.segmenter = segmenter
        self.seed = int(seed)
        self.scene_size = (int(scene_size[0]), int(scene_size[1]))

    # ----------------------------------------------------------- the task
    def features(self, env: Any) -> dict[str, str]:
        """The current state by feature name, each value as text (empty if the env shows none)."""
        state = getattr(_unwrapped(env), "state", None) if env is not None else None
        if state is None:
            return {}
        try:
            values = np.asarray(state, dtype=float).ravel()
        except (TypeError, ValueError):
            return {}
        layout = env_attribute(env, "state_layout")
        names = tuple(getattr(layout, "feature_names", ()) or ())
        if len(names) != values.size:
            names = tuple(f"state_{i}" for i in range(values.size))
        return {n: _number(v) for n, v in zip(names, values, strict=True)}

    def _task_class(self, env: Any) -> tuple[str, ...]:
        layout = env_attribute(env, "state_layout")
        names = tuple(getattr(layout, "feature_names", ()) or ())
        return tuple(names[i] for i in getattr(layout, "context", ()) if i < len(names))

    def describe(self, env: Any) -> str:
        """The current task in words: its state by feature name, its task class named apart."""
        features = self.features(env)
        if not features:
            return (
                f"The task of {env_name(env)}: the env shows no state (it has no `state`), "
                f"so only the scene and the vocabulary describe it."
            )
        context = [n for n in self._task_class(env) if n in features]
        state = ", ".join(f"{n} = {v}" for n, v in features.items())
        text = f"The task of {env_name(env)}, by its state: {state}."
        if context:
            text += " Task class: " + ", ".join(f"{n} = {features[n]}" for n in context) + "."
        return text

    def vocabulary(self, env: Any) -> Vocabulary:
        """The primitives and reference points of the env's action space.

        A reference point's meaning is its position in the current task
        where the env gives ``reference_positions()``; a primitive's is that
        it is one of the task's motion primitives (the contract gives no
        meaning of its own).
        """
        space = action_space_of(env)
        positions = self._positions(env)
        primitives = {
            p: "a motion primitive of this task, aimed at a reference point"
            for p in space.primitives
        }
        references = {}
        for r in space.references:
            where = positions.get(r)
            references[r] = (
                "a reference point of this task"
                if where is None
                else "a reference point, now at (" + ", ".join(f"{c:+.3f}" for c in where) + ") m"
            )
        first = (space.primitives[0], space.references[0])
        last = (space.primitives[-1], space.references[-1])
        steps = [first] if first == last or space.max_length < 2 else [first, last]
        return Vocabulary(primitives, references, " ".join(f"{p}:{r}" for p, r in steps))

    @staticmethod
    def _positions(env: Any) -> dict[str, tuple[float, ...]]:
        if env is None:
            return {}
        positions = getattr(_unwrapped(env), "reference_positions", None)
        if not callable(positions):
            return {}
        try:
            found = positions()
        except (RuntimeError, ValueError):  # no task yet
            return {}
        return {str(k): tuple(float(c) for c in np.asarray(v).ravel()) for k, v in found.items()}

    def scene(self, env: Any) -> ScenePicture:
        """The env's own picture of the scene, labelled where it can be, and the state's table.

        An env made with ``render_mode="rgb_array"`` that has
        ``render_scene_layers(size)`` (returning
        :class:`~ilrl.scene_labels.SceneLayers`) gets its reference points
        labelled in the picture with leader lines, placed clear of what the
        env says must stay visible; otherwise ``env.render()`` is shown as it is.
        """
        features = self.features(env)
        table = ", ".join(f"{n} {v}" for n, v in features.items())
        layers = self._layers(env)
        if layers is not None:
            h, w = layers.image.shape[:2]
            points = {n: p for n, p in layers.points.items() if 0 <= p[0] < w and 0 <= p[1] < h}
            image, labels = label_scene(dataclasses.replace(layers, points=points))
            clear = ", ".join(layers.keep_clear)
            alt = (
                f"Scene as {env_name(env)} renders it at the start of the episode, "
                + (f"with {clear} outlined, " if clear else "")
                + f"its reference points labelled: {', '.join(points)}"
                + (f"; the state: {table}" if table else "")
            )
            return ScenePicture(image, points, alt, features, labels)
        image = None
        if getattr(env, "render_mode", None) == "rgb_array":
            frame = env.render()
            if isinstance(frame, np.ndarray) and frame.ndim == 3 and frame.shape[2] >= 3:
                image = np.ascontiguousarray(frame[..., :3], dtype=np.uint8)
        if image is not None:
            alt = (
                f"Scene as {env_name(env)} renders it at the start of the episode; its reference "
                f"points are not marked on it" + (f"; the state: {table}" if table else "")
            )
        else:
            alt = (
                f"Scene: {env_name(env)} draws no picture (it renders no rgb_array), so the "
                f"state's features are shown as a table" + (f": {table}" if table else "")
            )
        return ScenePicture(image, {}, alt, features)

    def _layers(self, env: Any) -> SceneLayers | None:
        # An env made to draw no picture shows none, labelled or not.
        if env is None or getattr(env, "render_mode", None) != "rgb_array":
            return None
        render = getattr(_unwrapped(env), "render_scene_layers", None)
        if not callable(render):
            return None
        try:
            layers = render(self.scene_size)
        except (RuntimeError, ValueError):  # no task yet, or a size the env refuses
            return None
        return layers if isinstance(layers, SceneLayers) else None

    # ---------------------------------------------------------- sequences
    def parse(self, env: Any, text: str) -> ActionSequence:
        """A typed sequence, checked against the env's action space.

        Raises:
            ValueError: For text that is not a string, empty or over-long
                text, or a sequence the action space refuses (the message
                says what is wrong).
        """
        space = action_space_of(env)
        if not isinstance(text, str):
            raise ValueError(f"a sequence must be text, got {type(text).__name__}")
        text = text.strip()
        if not text:
            example = self.vocabulary(env).example
            raise ValueError(f"an empty sequence: give at least one step, e.g. '{example}'")
        if len(text) > MAX_TYPED:
            raise ValueError(
                f"a sequence of {len(text)} characters is too long (at most {MAX_TYPED}); "
                f"give at most {space.max_length} steps"
            )
        return space.parse(text)

    def can_dry_run(self, env: Any) -> bool:
        """Whether the env can try a sequence on its current task: it has ``simulate``."""
        return callable(getattr(_unwrapped(env), "simulate", None))

    def dry_run(self, env: Any, sequence: ActionSequence) -> DryRun:
        """``sequence`` run by the env's ``simulate``; without it, a dry run that says so."""
        if not self.can_dry_run(env):
            why = (
                f"not tried beforehand: {env_name(env)} has no simulate(sequence), so what it "
                f"does is known only once the robot runs it"
            )
            steps = tuple(StepReport(str(s), "not tried beforehand") for s in sequence)
            return DryRun(str(sequence), steps, False, why, 0.0, simulated=False)
        info = dict(_unwrapped(env).simulate(sequence))
        info.setdefault("sequence", sequence)
        return self.report(sequence, info)

    def report(self, sequence: ActionSequence, info: Mapping[str, Any]) -> DryRun:
        """The :class:`~ilrl.teaching.DryRun` of a ``simulate`` or ``step`` ``info``.

        A step after ``steps_run`` did not run; the step at ``collision_step``
        is where the robot stopped, and so is the last one run when later
        ones did not (for another reason, which ``reason`` gives); every other
        step ran (the contract says no more of what each one did).
        """
        n = len(sequence)
        steps_run = info.get("steps_run", n)
        steps_run = int(steps_run) if isinstance(steps_run, (int, np.integer)) else n
        k = info.get("collision_step")
        k = int(k) if isinstance(k, (int, np.integer)) and not isinstance(k, bool) else None
        collided = bool(info.get("collision"))
        if k is None and 0 < steps_run < n:
            k = steps_run - 1
        reason = info.get("reason")
        reports = []
        for i, step in enumerate(sequence):
            if k is not None and i == k:
                does = (
                    "collides during this step; the robot stops"
                    if collided
                    else "the robot stops during this step" + (f" ({reason})" if reason else "")
                )
                reports.append(StepReport(str(step), does))
            elif i >= steps_run or (k is not None and i > k):
                reports.append(
                    StepReport(str(step), "not run: the robot stopped before it", ran=False)
                )
            else:
                reports.append(StepReport(str(step), "runs"))
        reward = info.get("reward", 0.0)
        return DryRun(
            str(sequence),
            tuple(reports),
            bool(info.get("success", False)) and not bool(info.get("collision", False)),
            self.outcome(info),
            float(reward) if isinstance(reward, (int, float, np.floating)) else 0.0,
        )

    def outcome(self, info: Mapping[str, Any]) -> str:
        """The outcome in words, from the contract's ``info`` keys."""
        reason = info.get("reason")
        reason = str(reason) if reason not in (None, "") else None
        reward = info.get("reward")
        earned = (
            f" (reward {float(reward):+.3f})"
            if isinstance(reward, (int, float, np.floating)) and not isinstance(reward, bool)
            else ""
        )
        if info.get("collision"):
            where = ""
            k, sequence = info.get("collision_step"), info.get("sequence")
            if isinstance(k, int) and sequence is not None:
                steps = str(sequence).split()
                if 0 <= k < len(steps):
                    where = f" at step {k + 1} ({steps[k]})"
            return f"collided{where}" + (f": {reason}" if reason else "") + "; the robot stopped"
        if info.get("success"):
            return f"success: the task is solved{earned}"
        return f"failed: {reason or 'the task is not solved'}{earned}"

    def previews(self, env: Any) -> bool:
        """Whether episodes can be drawn: the env has ``render_episode(sequence)``."""
        return callable(getattr(_unwrapped(env), "render_episode", None))

    def render_episode(self, env: Any, sequence: ActionSequence) -> EpisodeFrames:
        """The env's frames of ``sequence`` simulated on the current task.

        Raises:
            ValueError: If the env draws no episodes (no ``render_episode``).
        """
        if not self.previews(env):
            raise ValueError(
                f"{env_name(env)} draws no episodes (it has no render_episode(sequence)), so "
                f"there is no preview; Check lists what each step will do"
            )
        return _unwrapped(env).render_episode(sequence)

    # ------------------------------------------------------ demonstrations
    def perform(self, env: Any, sequence: ActionSequence) -> Demonstration:
        """A typed ``sequence`` as an exact demonstration, with the env's performance of it.

        The trajectory is ``simulate``'s where the env gives one; otherwise
        one sample at the origin stands in, and the metadata says that the
        sequence was not performed (the learner executes the sequence as
        given either way).
        """
        u = _unwrapped(env)
        sequence = action_space_of(env).validate(sequence)
        metadata: dict[str, Any] = {"source": "typed", "seed": self.seed}
        features = self.features(env)
        if features:
            metadata["task"] = features
        trajectory = None
        if self.can_dry_run(env):
            trajectory = u.simulate(sequence).get("trajectory")
        if not isinstance(trajectory, Trajectory):
            metadata["performed"] = False
            refs = {k: np.asarray(v, dtype=float) for k, v in self._positions(env).items()}
            trajectory = Trajectory(np.zeros(1), np.zeros((1, 3)), np.zeros(1, dtype=bool), refs)
        return Demonstration(trajectory, sequence, metadata, exact=True)

    def read_file(self, env: Any, path: str) -> tuple[Demonstration, ActionSequence]:
        """A trajectory or demonstration file and its segmentation by the task's segmenter.

        Raises:
            ValueError: If there is no segmenter, the file is no trajectory,
                or its motion reads as no sequence of the task.
        """
        if self.segmenter is None:
            raise ValueError("this console has no segmenter to read a file with; type the steps")
        try:
            demo = load_demonstration(path)
        except TrajectoryFileError as error:
            raise ValueError(str(error)) from None
        try:
            sequence = action_space_of(env).validate(self.segmenter.segment(demo.trajectory))
        except (TypeError, ValueError) as error:
            raise ValueError(
                f"{os.path.basename(path)}: its motion reads as no sequence of this task ({error})"
            ) from None
        metadata = {**demo.metadata, "source": "file", "segmented": str(sequence)}
        return Demonstration(demo.trajectory, demo.intended, metadata), sequence
