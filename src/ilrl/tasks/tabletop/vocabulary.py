"""The tabletop's primitives and reference points, and its action space.

Four primitives (``grasp``, ``displace``, ``push``, ``retract``) and 13
reference points: ``start``, ``target``, ``store_a`` and ``store_b`` at stack
levels 0 to 2, and ``rest``, the hand's resting pose (docs: the method,
"The tabletop task").
"""

from __future__ import annotations

from ilrl.actions import ActionSpace

__all__ = [
    "LEVELS",
    "PLACES",
    "PRIMITIVES",
    "PRIMITIVE_MEANINGS",
    "REFERENCES",
    "action_space",
    "reference_meaning",
]

#: The four primitives of the stacked-boxes task (:ref:`method-vocabulary`).
PRIMITIVES: tuple[str, ...] = ("grasp", "displace", "push", "retract")

#: The places a reference point names; only ``start`` and ``target`` move between episodes.
PLACES: tuple[str, ...] = ("start", "target", "store_a", "store_b")

#: Stack levels per place that the reference points name.
LEVELS = 3

#: The 13 reference points: four places at three stack levels, plus ``rest``.
REFERENCES: tuple[str, ...] = (*(f"{p}_{level}" for p in PLACES for level in range(LEVELS)), "rest")


#: What each primitive does, for the teacher (see :mod:`ilrl.tasks.tabletop.motion_profiles`).
PRIMITIVE_MEANINGS: dict[str, str] = {
    "grasp": "move above the point, descend onto it and close the gripper on the box there",
    "displace": "lift what the hand holds over the obstacle, carry it to the point and set it "
    "down (with an empty hand: only a move)",
    "push": "slide what the hand holds along the table straight to the point, without lifting "
    "(it hits the obstacle if that is in the way; with an empty hand: only a move)",
    "retract": "open the gripper, rise and move the hand to the point (normally rest)",
}

_PLACE_MEANINGS = {
    "start": "where the stack stands at the start (red: the box to move)",
    "target": "the target (green square)",
    "store_a": "storage place a (yellow square)",
    "store_b": "storage place b (yellow square)",
}


def reference_meaning(name: str) -> str:
    """What a reference point of :data:`REFERENCES` is, for the teacher."""
    if name == "rest":
        return "the hand's resting pose above the front edge, where every episode starts"
    place, _, level = name.rpartition("_")
    where = {
        "0": "on the table (level 0)",
        "1": "one box up (level 1)",
        "2": "two boxes up (level 2)",
    }
    return f"{_PLACE_MEANINGS[place]}, {where[level]}"


def action_space(max_length: int = 12) -> ActionSpace:
    """The tabletop's :class:`~ilrl.actions.ActionSpace`: 4 primitives, 13 reference points."""
    return ActionSpace(PRIMITIVES, REFERENCES, max_length)
