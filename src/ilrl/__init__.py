"""ilrl: learn sequences of motion primitives interactively.

From a teacher's demonstrations where the robot knows too little, and from its
own experience where it knows enough (Gräve & Behnke, IROS 2013).

Importing ``ilrl`` is cheap: :class:`ActionSequence`, :class:`ActionSpace` and
:class:`Step` (which need torch) are imported from :mod:`ilrl.actions` when
first used, so that the ``ilrl`` command answers Ctrl-C and ``--help`` at once.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["ActionSequence", "ActionSpace", "Step", "__version__"]

__version__ = "0.1.0"


def __getattr__(name: str) -> Any:
    # PEP 562: the sequence types are torch's; import them on first use.
    if name in ("ActionSequence", "ActionSpace", "Step"):
        value = getattr(importlib.import_module("ilrl.actions"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'ilrl' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
