"""What the learner needs of a teacher and of a segmenter: one protocol each.

A teacher answers two calls, both about the task the env was last reset to:

- ``demonstrate(env)``: show how to do it, as a
  :class:`~ilrl.demonstrations.Demonstration` (a trajectory and, where the
  teacher knows it, the sequence it meant);
- ``judge(env, sequence)``: approve (``True``) or reject a proposed sequence.

A segmenter turns a demonstration's trajectory into an
:class:`~ilrl.actions.ActionSequence` (for the tabletop, the HMM
:class:`~ilrl.tasks.tabletop.PrimitiveLibrary`). A teacher that is gone (a
person who quits, input that ends) raises :class:`TeacherQuit`.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

from ilrl.actions import ActionSequence

__all__ = ["Segmenter", "Teacher", "TeacherQuit"]


class TeacherQuit(EOFError):
    """The teacher is gone: end of input, or the person typed ``quit``."""


@runtime_checkable
class Teacher(Protocol):
    """Demonstrations and approvals for the env's current task."""

    def demonstrate(self, env: Any) -> Any:
        """A demonstration of the env's current task (with ``trajectory`` and ``intended``)."""
        ...

    def judge(self, env: Any, sequence: ActionSequence) -> bool:
        """Whether the teacher approves ``sequence`` for the env's current task."""
        ...


@runtime_checkable
class Segmenter(Protocol):
    """Turns a demonstrated trajectory into an action sequence."""

    def segment(self, trajectory: Any) -> ActionSequence:
        """The action sequence ``trajectory`` performs."""
        ...
