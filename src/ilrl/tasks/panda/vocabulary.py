"""The Panda shelf task's primitives and reference points, and its action space.

Five primitives, each aimed at a reference point:

- ``grasp``: the hand comes down vertically onto the point and closes;
- ``reach``: the hand leans 30° forward and comes in along its tilted axis,
  which reaches further from the base than a vertical hand;
- ``place``: the held item is set down gently with its centre at the point;
- ``drop``: the hand opens above the point at the travel height, and the item falls;
- ``retract``: the hand opens where it is and goes to the point.

Five reference points: ``item`` (where the item lies at the start), ``pad``
(a hand-over pad on the table, reachable both ways), ``bin``, ``shelf`` (a
slot on a shelf behind a low wall) and ``rest`` (the arm's resting pose).
"""

from __future__ import annotations

from ilrl.actions import ActionSpace

__all__ = ["PRIMITIVES", "REFERENCES", "action_space"]

#: The five primitives.
PRIMITIVES: tuple[str, ...] = ("grasp", "reach", "place", "drop", "retract")

#: The five reference points.
REFERENCES: tuple[str, ...] = ("item", "pad", "bin", "shelf", "rest")


def action_space(max_length: int = 8) -> ActionSpace:
    """The task's :class:`~ilrl.actions.ActionSpace`: 5 primitives, 5 reference points."""
    return ActionSpace(PRIMITIVES, REFERENCES, max_length)
