"""Tasks: what a task tells the learner, and the task plugins that are installed.

- :class:`StateLayout`: which state features are continuous and which name a
  task class; an env declares it as ``state_layout``.
- :mod:`ilrl.tasks.tabletop`: the paper's task, the first plugin.
"""

from __future__ import annotations

from ilrl.tasks.layout import StateLayout, state_layout_of

__all__ = ["StateLayout", "state_layout_of"]
