"""The sorting station's scripted teacher and its segmenter.

:class:`SortingTeacher` plans from the station's geometry, as a person
looking at the belt would: slide a sturdy item into its bin when the tote is
not in the way, lift it over otherwise (and always when it is fragile). It
demonstrates by running its plan, so the demonstration's trajectory is the
hand's waypoints, and it approves exactly the proposals that sort the item
without a collision.

:class:`SortingSegmenter` reads a trajectory back into a sequence from the
hand's heights and the gripper, as the HMM library does for the tabletop's
recorded motion.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ilrl.actions import ActionSequence, Step
from ilrl.demonstrations import Demonstration
from ilrl.motion import Trajectory
from ilrl_sorting.env import AIR_Z, BELT_Z, FEATURES, SortingEnv

__all__ = ["SortingSegmenter", "SortingTeacher", "lift_plan", "slide_plan"]


def slide_plan(kind: int) -> ActionSequence:
    """Grasp the item, slide it along the belt into bin ``kind``, go back to rest."""
    return ActionSequence.parse(f"grasp:item slide:bin_{kind} retract:rest")


def lift_plan(kind: int) -> ActionSequence:
    """Grasp the item, lift it over into bin ``kind``, go back to rest."""
    return ActionSequence.parse(f"grasp:item place:bin_{kind} retract:rest")


def _station(env: Any) -> SortingEnv:
    station = getattr(env, "unwrapped", env)
    if not isinstance(station, SortingEnv):
        raise TypeError(f"the sorting teacher teaches a SortingEnv, got {type(station).__name__}")
    return station


class SortingTeacher:
    """Plans the cheapest safe sequence; approves what sorts without a collision.

    Args:
        seed: The run's seed (kept in the demonstrations' metadata; the
            teacher itself draws nothing).
    """

    def __init__(self, seed: int = 0) -> None:
        self.seed = int(seed)
        #: Demonstrations given so far (:class:`~ilrl.teaching.CountingTeacher`;
        #: the learner advances it on ``--resume``).
        self.n_demonstrations = 0

    def plan(self, env: Any) -> ActionSequence:
        """The sequence this teacher demonstrates for the env's current task.

        A slide costs less work than a lift on any belt up to 2 m, so it is
        chosen wherever it is safe: the item is sturdy and the tote lies
        outside the path the item sweeps from its place to its bin.
        """
        station = _station(env)
        g = station.geometry
        kind, item_x, tote_x, fragile = station.state
        k = int(kind)
        clear = not g.blocked(item_x, g.bins[k], g.item_width, tote_x, g.tote_width)
        return slide_plan(k) if clear and not fragile else lift_plan(k)

    def alternatives(self, env: Any) -> list[ActionSequence]:
        """The sequences a person might show for the item, working or not: the slide, the lift."""
        k = int(_station(env).state[0])
        return [slide_plan(k), lift_plan(k)]

    def demonstrate(self, env: Any) -> Demonstration:
        """Perform the plan: its trajectory, with the plan as the intended sequence."""
        return self.perform(env, self.plan(env))

    def perform(self, env: Any, sequence: ActionSequence) -> Demonstration:
        """Run ``sequence``: its trajectory (up to a collision), with it as the intended one."""
        station = _station(env)
        trajectory = station.simulate(sequence)["trajectory"]
        self.n_demonstrations += 1
        metadata = {
            "task": dict(zip(FEATURES, station.state.tolist(), strict=True)),
            "teacher": type(self).__name__,
            "seed": self.seed,
        }
        return Demonstration(trajectory, sequence, metadata)

    def judge(self, env: Any, sequence: ActionSequence) -> bool:
        """Approve exactly the sequences that sort the item without a collision."""
        info = _station(env).simulate(sequence)
        return bool(info["success"] and not info["collision"])


class SortingSegmenter:
    """Reads the station's hand trajectories back into action sequences.

    A trajectory holds the start and, per step, the middle and the end of the
    hand's move (:meth:`SortingEnv.simulate`). A step whose middle lies at
    the belt's height is a ``slide``; of the flights, one that ends with the
    gripper closed is a ``grasp``, one that opens it at the end a ``place``,
    and one that flies open a ``retract``. The reference point is the one
    nearest the step's end. ``place`` and ``retract`` look alike when nothing
    is held; such a step is read as ``retract``.
    """

    #: Heights below this are on the belt.
    belt_height = 0.5 * (BELT_Z + AIR_Z)

    def segment(self, trajectory: Trajectory) -> ActionSequence:
        """The action sequence ``trajectory`` performs.

        Raises:
            ValueError: If the trajectory is not a start and pairs of waypoints,
                or carries no reference points.
        """
        n = len(trajectory.t)
        if n < 3 or n % 2 == 0:
            raise ValueError(
                f"a sorting trajectory holds a start and two waypoints per step, got {n} samples"
            )
        if not trajectory.references:
            raise ValueError("the trajectory carries no reference points to segment against")
        names = sorted(trajectory.references)
        points = np.stack([trajectory.references[name] for name in names])
        hand, grip = trajectory.hand, trajectory.gripper
        steps = []
        for i in range(1, n, 2):
            middle, end = hand[i], hand[i + 1]
            if middle[2] < self.belt_height:
                primitive = "slide"
            elif grip[i + 1]:
                primitive = "grasp"
            elif grip[i]:
                primitive = "place"
            else:
                primitive = "retract"
            reference = names[int(np.argmin(np.linalg.norm(points - end, axis=1)))]
            steps.append(Step(primitive, reference))
        return ActionSequence(steps)
