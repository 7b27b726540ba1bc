"""The shelf task's primitive library: one HMM per primitive, trained on its own demonstrations.

:class:`PandaLibrary` is the tabletop's HMM machinery
(:class:`~ilrl.tasks.tabletop.library.PrimitiveLibrary`: goal-directed,
scale-free features of the tool's path, left-to-right Gaussian HMMs from
``hmmlearn``, a dynamic programme over candidate boundaries) with this
task's own primitives, their gripper patterns (:data:`GRIPPER_PATTERN`) and
its reference points, and trained on this task's own generated
demonstrations (:func:`build_examples`: the scripted teacher's candidate
plans for random tasks, performed on the arm by random people).

A ``drop`` ends above its reference point, at the travel height: a
segment's end is matched to the reference points and to the same points
raised to the travel height, and a raised match names the point itself.

The default library (:meth:`PandaLibrary.default`) is read from
``ilrl/data/panda_library.npz`` (written by
``python -m ilrl.tasks.panda.library``), or trained afresh when that file is
missing.
"""

from __future__ import annotations

import dataclasses
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np

from ilrl.actions import ActionSequence, Step
from ilrl.motion import Trajectory
from ilrl.tasks.panda.task import ShelfLayout
from ilrl.tasks.tabletop.library import PrimitiveLibrary, Segmentation, cut_examples

__all__ = ["GRIPPER_PATTERN", "PandaLibrary", "build_examples"]

#: The gripper during each primitive: (state throughout, state at the last frame).
GRIPPER_PATTERN: dict[str, tuple[bool, bool]] = {
    "grasp": (False, True),
    "reach": (False, True),
    "place": (True, False),
    "drop": (True, False),
    "retract": (False, False),
}
_RAISED = "@travel"
_DEFAULT_FILE = "panda_library.npz"


class PandaLibrary(PrimitiveLibrary):
    """The HMM library of the shelf task's five primitives (see the module docs).

    Its arguments are those of
    :class:`~ilrl.tasks.tabletop.library.PrimitiveLibrary`; ``travel_height``
    is the height a ``drop`` ends at (the layout's travel height).
    """

    travel_height = ShelfLayout.travel_height

    def _allowed(self, first: bool, last: bool) -> list[str]:
        return [
            name
            for name in self.models
            if GRIPPER_PATTERN.get(name, (bool(first), bool(last))) == (bool(first), bool(last))
        ]

    def segment_detailed(self, trajectory: Trajectory) -> Segmentation:
        """Segment a demonstration; a segment may end at a reference point or above it (a drop)."""
        if not trajectory.references:
            raise ValueError(
                "the trajectory carries no reference points, so segment ends cannot be "
                "assigned to any; record it with the env's reference_positions()"
            )
        refs = dict(trajectory.references)
        floor = min(float(p[2]) for p in refs.values())
        raised = {}
        for name, p in refs.items():
            if p[2] < self.travel_height - 0.05:
                raised[name + _RAISED] = np.array([p[0], p[1], self.travel_height])
        # The lowest point stays the floor of the height feature.
        augmented = Trajectory(
            trajectory.t, trajectory.hand, trajectory.gripper, {**refs, **raised}
        )
        result = super().segment_detailed(augmented)
        assert min(float(p[2]) for p in augmented.references.values()) == floor
        segments = tuple(
            dataclasses.replace(
                s, step=Step(s.step.primitive, s.step.reference.removesuffix(_RAISED))
            )
            for s in result.segments
        )
        return Segmentation(segments, result.candidates, result.score)

    def segment(self, trajectory: Trajectory) -> ActionSequence:
        """The action sequence a demonstration shows."""
        return self.segment_detailed(trajectory).sequence

    @classmethod
    def build_default(cls, seed: int = 0, n_tasks: int = 120) -> PandaLibrary:
        """Train the library on :func:`build_examples` (deterministic in ``seed``)."""
        examples, _ = build_examples(seed, n_tasks)
        return cls.train(examples)  # type: ignore[return-value]

    @classmethod
    def default(cls) -> PandaLibrary:
        """The library the task uses out of the box (shipped in ``ilrl/data``, cached)."""
        return _default_library()


def build_examples(
    seed: int, n_tasks: int, env: object | None = None
) -> tuple[list[tuple[str, np.ndarray, float, float]], list[tuple[Trajectory, ActionSequence]]]:
    """Training examples from generated demonstrations of the shelf task.

    For ``n_tasks`` random tasks, every candidate plan that the arm completes
    without a collision (whether or not it is the best) is performed by a
    random :class:`~ilrl.tasks.panda.teachers.PersonStyle` and cut at its
    true step ends.

    Args:
        seed: Seed of the tasks and the people.
        n_tasks: How many tasks.
        env: A :class:`~ilrl.tasks.panda.env.PandaShelfEnv` to use (a new one if ``None``).

    Returns:
        The examples (``(primitive, features, duration, path length)``) and
        the demonstrations (trajectory, true sequence) they came from.
    """
    from ilrl.tasks.panda.env import PandaShelfEnv
    from ilrl.tasks.panda.teachers import PersonStyle, candidate_plans, perform

    own = env is None
    shelf: PandaShelfEnv = PandaShelfEnv() if env is None else env  # type: ignore[assignment]
    rng = np.random.default_rng(seed)
    examples = []
    demos = []
    try:
        for _ in range(n_tasks):
            shelf.reset(seed=int(rng.integers(2**31)))
            for plan in candidate_plans(bool(shelf.task.fragile)):
                info = shelf.simulate(plan)
                if info["collision"] or len(info["step_ends"]) != len(plan):
                    continue
                if rng.uniform() < 0.5:
                    continue  # about half of them: enough, and quicker
                style = PersonStyle.sample(rng)
                trajectory, ends = perform(info["trajectory"], info["step_ends"], style, rng)
                examples += cut_examples(trajectory, plan, ends)
                demos.append((trajectory, plan))
    finally:
        if own:
            shelf.close()
    return examples, demos


@lru_cache(maxsize=1)
def _default_library() -> PandaLibrary:
    data = resources.files("ilrl") / "data" / _DEFAULT_FILE
    try:
        with resources.as_file(data) as path:
            if Path(path).is_file():
                return PandaLibrary.load(path)  # type: ignore[return-value]
    except (FileNotFoundError, ModuleNotFoundError):
        pass
    return PandaLibrary.build_default()


if __name__ == "__main__":  # pragma: no cover - writes the shipped file
    target = Path(__file__).resolve().parents[2] / "data" / _DEFAULT_FILE
    PandaLibrary.build_default().save(target)
    print(f"wrote {target}")
