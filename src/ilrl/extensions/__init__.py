"""ilrl's own additions to the paper's loop, as parts (:class:`LearnerPart`).

- :class:`SafeSet`: act alone only on candidates with a positive lower bound;
- :class:`BroadReach`: let the teacher's vetting carry a success across its
  task class (needs the safe set and a state layout with context features).

:class:`~ilrl.learner.LearnerSettings` builds them from its ``safe_set`` and
``broad_reach`` settings; with both ``None`` the loop is the paper's method.
"""

from __future__ import annotations

from ilrl.extensions.base import LearnerPart
from ilrl.extensions.broad_reach import BroadReach, BroadReachSettings
from ilrl.extensions.safe_set import SafeSet, SafeSetSettings
from ilrl.extensions.vetting import Vetting

__all__ = [
    "BroadReach",
    "BroadReachSettings",
    "LearnerPart",
    "SafeSet",
    "SafeSetSettings",
    "Vetting",
]
