"""The restocking station's scripted teacher and its segmenter.

:class:`RestockTeacher` plans from the station's geometry, as a person
looking at the shelf would: a book is lifted into its slot; so is a parcel
that the arm can carry that high, and a heavier one is hoisted; a crate is
slid off the trolley along the bottom board, after moving the box out of the
way if it stands between the trolley and the slot. It demonstrates by
running its plan, so the demonstration's trajectory is the hand's waypoints,
and it approves exactly the proposals that stock the item without a
collision.

:class:`RestockSegmenter` reads a trajectory back into a sequence from the
hand's path and the gripper, as the HMM library does for the tabletop's
recorded motion.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from ilrl.actions import ActionSequence, Step
from ilrl.demonstrations import Demonstration
from ilrl.motion import Trajectory
from ilrl_restock.env import FEATURES, LEVEL_Z, PATH_Y, RestockEnv

__all__ = [
    "ROOM",
    "RestockSegmenter",
    "RestockTeacher",
    "hoist_plan",
    "lift_plan",
    "make_room_plan",
    "slide_plan",
]


def lift_plan(level: int) -> ActionSequence:
    """Grasp the item, lift it into the slot on ``level``, go back to rest."""
    return ActionSequence.parse(f"grasp:item lift:slot_{level} retract:rest")


def hoist_plan(level: int) -> ActionSequence:
    """Grasp the item, hoist it into the slot on ``level`` with both arms, go back to rest."""
    return ActionSequence.parse(f"grasp:item hoist:slot_{level} retract:rest")


def slide_plan() -> ActionSequence:
    """Grasp the item, slide it off the trolley into the slot on level 0, go back to rest."""
    return ActionSequence.parse("grasp:item slide:slot_0 retract:rest")


def make_room_plan(how: str = "lift", to: str = "end") -> ActionSequence:
    """Move the box (by ``how``: ``lift``, ``slide`` or ``hoist``) to ``to``, then slide the item.

    ``to`` is where the box goes: the far end of its level (``end``), or the
    slot's place on another level (``slot_1``, ``slot_2``).
    """
    if how not in ("lift", "slide", "hoist"):
        raise ValueError(f"the box is moved by lift, slide or hoist, not {how!r}")
    if to not in ("end", "slot_1", "slot_2"):
        raise ValueError(f"the box goes to end, slot_1 or slot_2, not {to!r}")
    return ActionSequence.parse(f"grasp:box {how}:{to} grasp:item slide:slot_0 retract:rest")


#: The ways of making room for a crate that a person would consider.
ROOM = (("lift", "end"), ("slide", "end"), ("lift", "slot_1"), ("lift", "slot_2"))


def _station(env: Any) -> RestockEnv:
    station = getattr(env, "unwrapped", env)
    if not isinstance(station, RestockEnv):
        raise TypeError(f"the restock teacher teaches a RestockEnv, got {type(station).__name__}")
    return station


class RestockTeacher:
    """Plans the cheapest safe sequence; approves what stocks the item without a collision.

    Args:
        seed: The run's seed (kept in the demonstrations' metadata; the
            teacher itself draws nothing).
    """

    def __init__(self, seed: int = 0) -> None:
        self.seed = int(seed)
        #: Demonstrations given so far (the learner advances it on ``--resume``).
        self.n_demonstrations = 0

    def plan(self, env: Any) -> ActionSequence:
        """The sequence this teacher demonstrates for the env's current task.

        Lifting costs less work than hoisting or sliding wherever the arm can
        carry the item that high; a crate can only be slid, straight in where
        the box stands beyond the slot. Where the box stands between the
        trolley and the slot, it is first moved out of the way, whichever of
        the ways in :data:`ROOM` costs least (on the default shelf: lifted
        to the level's far end).
        """
        station = _station(env)
        _, level, slot_x, box_x, mass = station.state
        k = int(level)
        if station.kind == "crate":
            if box_x > slot_x:
                return slide_plan()
            ways = [make_room_plan(how, to) for how, to in ROOM]
            return max(ways, key=lambda seq: station.simulate(seq)["reward"])
        if mass <= station.geometry.lift_limit(LEVEL_Z[k]):
            return lift_plan(k)
        return hoist_plan(k)

    def alternatives(self, env: Any) -> list[ActionSequence]:
        """The sequences a person might show for the item, working here or not.

        For a book or a parcel: the lift and the hoist into its slot, and on
        level 0 the slide off the trolley. For a crate: the straight slide,
        the slide after moving the box each way of :data:`ROOM`, and the lift
        and the hoist (too heavy for either).
        """
        station = _station(env)
        k = station.level
        if station.kind == "crate":
            rooms = [make_room_plan(how, to) for how, to in ROOM]
            return [slide_plan(), *rooms, lift_plan(0), hoist_plan(0)]
        return [lift_plan(k), hoist_plan(k), *([slide_plan()] if k == 0 else [])]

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
        """Approve exactly the sequences that stock the item without a collision."""
        info = _station(env).simulate(sequence)
        return bool(info["success"] and not info["collision"])


class RestockSegmenter:
    """Reads the station's hand trajectories back into action sequences.

    A trajectory holds the start and, per step, the middle and the end of the
    hand's move (:meth:`RestockEnv.simulate`). The middle's depth ``y`` tells
    the primitive: in the shelf for a ``slide``, just in front of it for a
    ``lift``, further out for a flight, furthest for a ``hoist`` (both arms
    under the load, close to the body). A flight that ends with the gripper
    closed is a ``grasp``, one that ends open a ``retract``. The reference
    point is the one nearest the step's end.
    """

    #: The primitive of each path depth (m).
    depths: ClassVar[dict[float, str]] = {
        y: name for name, y in PATH_Y.items() if name != "retract"
    }

    def segment(self, trajectory: Trajectory) -> ActionSequence:
        """The action sequence ``trajectory`` performs.

        Raises:
            ValueError: If the trajectory is not a start and pairs of waypoints,
                or carries no reference points.
        """
        n = len(trajectory.t)
        if n < 3 or n % 2 == 0:
            raise ValueError(
                f"a restock trajectory holds a start and two waypoints per step, got {n} samples"
            )
        if not trajectory.references:
            raise ValueError("the trajectory carries no reference points to segment against")
        names = sorted(trajectory.references)
        points = np.stack([trajectory.references[name] for name in names])
        depths = np.array(sorted(self.depths))
        hand, grip = trajectory.hand, trajectory.gripper
        steps = []
        for i in range(1, n, 2):
            middle, end = hand[i], hand[i + 1]
            primitive = self.depths[float(depths[np.argmin(np.abs(depths - middle[1]))])]
            if primitive == "grasp" and not grip[i + 1]:
                primitive = "retract"
            reference = names[int(np.argmin(np.linalg.norm(points - end, axis=1)))]
            steps.append(Step(primitive, reference))
        return ActionSequence(steps)
