"""The tabletop's primitives and reference points, and its action space.

Four primitives (``grasp``, ``displace``, ``push``, ``retract``) and 13
reference points: ``start``, ``target``, ``store_a`` and ``store_b`` at stack
levels 0 to 2, and ``rest``, the hand's resting pose (docs: the method,
"The tabletop task").
"""

from __future__ import annotations

from ilrl.actions import ActionSpace

__all__ = ["LEVELS", "PLACES", "PRIMITIVES", "REFERENCES", "action_space"]

#: The four primitives of the stacked-boxes task (:ref:`method-vocabulary`).
PRIMITIVES: tuple[str, ...] = ("grasp", "displace", "push", "retract")

#: The places a reference point names; only ``start`` and ``target`` move between episodes.
PLACES: tuple[str, ...] = ("start", "target", "store_a", "store_b")

#: Stack levels per place that the reference points name.
LEVELS = 3

#: The 13 reference points: four places at three stack levels, plus ``rest``.
REFERENCES: tuple[str, ...] = (*(f"{p}_{level}" for p in PLACES for level in range(LEVELS)), "rest")


def action_space(max_length: int = 12) -> ActionSpace:
    """The tabletop's :class:`~ilrl.actions.ActionSpace`: 4 primitives, 13 reference points."""
    return ActionSpace(PRIMITIVES, REFERENCES, max_length)
