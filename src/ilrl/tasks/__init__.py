"""Tasks: what a task tells the learner, and the task plugins that are installed.

- :class:`StateLayout`: which state features are continuous and which name a
  task class; an env declares it as ``state_layout``.
- :mod:`ilrl.tasks.contract`: what the learner reads of an env, and its
  one-line refusals where something is missing.
- :func:`check_task`: whether a task plugin keeps that contract
  (``ilrl check-task NAME``, :mod:`ilrl.tasks.check`).
- :mod:`ilrl.tasks.tabletop`: the paper's task, the first plugin.
"""

from __future__ import annotations

from ilrl.tasks.check import TaskReport, check_task
from ilrl.tasks.layout import StateLayout, state_layout_of

__all__ = ["StateLayout", "TaskReport", "check_task", "state_layout_of"]
