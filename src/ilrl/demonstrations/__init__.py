"""Demonstrations: what a teacher hands the robot, in a file format of its own
(:ref:`method-demonstrations`).

A :class:`Demonstration` is a hand :class:`~ilrl.motion.Trajectory` with,
where the teacher knows it, the action sequence the teacher meant. Files are
written atomically and read strictly (:mod:`ilrl.demonstrations.trajectory`).
A task's segmenter (for the tabletop, the HMM
:class:`~ilrl.tasks.tabletop.PrimitiveLibrary`) turns a trajectory into an
action sequence.
"""

from __future__ import annotations

from ilrl.demonstrations.trajectory import (
    FORMAT_VERSION,
    Demonstration,
    TrajectoryFileError,
    load_demonstration,
    load_trajectory,
    save_demonstration,
    save_trajectory,
)

__all__ = [
    "FORMAT_VERSION",
    "Demonstration",
    "TrajectoryFileError",
    "load_demonstration",
    "load_trajectory",
    "save_demonstration",
    "save_trajectory",
]
