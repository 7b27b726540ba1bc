"""The safe set (ours): act alone only on candidates confidently worth it.

The paper's autonomous search executes the candidate of highest expected
deviation (eq. 5), whatever its value. With the safe set, only candidates
whose lower confidence bound ``mu - kappa * sigma`` at the current state is
above zero take part; when none qualifies, the learner proposes its best known
sequence to the teacher instead of acting (docs: concepts, "The safe set").
"""

from __future__ import annotations

from dataclasses import dataclass

from torch import Tensor

from ilrl.extensions.base import LearnerPart

__all__ = ["SafeSet", "SafeSetSettings"]


@dataclass(frozen=True)
class SafeSetSettings:
    """Settings of the safe set (``[learner.safe_set]``).

    Attributes:
        confidence: ``kappa``: a candidate needs ``mu - kappa * sigma > 0``.
    """

    confidence: float = 2.0

    def __post_init__(self) -> None:
        c = self.confidence
        if isinstance(c, bool) or not isinstance(c, (int, float)) or not c >= 0:
            raise ValueError(f"safe_set.confidence must be a number >= 0, got {c!r}")

    def build(self) -> SafeSet:
        """The learner part these settings describe."""
        return SafeSet(self.confidence)


class SafeSet(LearnerPart):
    """Admit only the candidates with ``mu - confidence * sigma > 0``.

    Args:
        confidence: ``kappa``.
    """

    name = "safe_set"

    def __init__(self, confidence: float = 2.0) -> None:
        self.confidence = float(confidence)

    def admit(
        self, state: Tensor, X: Tensor, mean: Tensor, variance: Tensor, admitted: Tensor
    ) -> Tensor:
        """``admitted`` and a positive lower bound (see :meth:`LearnerPart.admit`)."""
        return admitted & (mean - self.confidence * variance.clamp_min(0).sqrt() > 0)
