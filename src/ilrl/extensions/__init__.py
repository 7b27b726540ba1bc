"""ilrl's own additions to the paper's loop, as parts (:class:`LearnerPart`).

- :class:`Evidence`: the learner's evidence in models: which sequences may run
  alone where, and how far a success carries (needs a state layout).

:class:`~ilrl.learner.LearnerSettings` builds it from its ``evidence``
settings; with ``evidence=None`` the loop is the paper's method.
"""

from __future__ import annotations

from ilrl.extensions.base import LearnerPart, PartView
from ilrl.extensions.evidence import Evidence, EvidenceSettings

__all__ = ["Evidence", "EvidenceSettings", "LearnerPart", "PartView"]
