"""ilrl: learn sequences of motion primitives interactively.

From a teacher's demonstrations where the robot knows too little, and from its
own experience where it knows enough (Gräve & Behnke, IROS 2013).
"""

from __future__ import annotations

from ilrl.actions import ActionSequence, ActionSpace, Step

__all__ = ["ActionSequence", "ActionSpace", "Step", "__version__"]

__version__ = "0.1.0"
