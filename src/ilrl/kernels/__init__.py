"""Kernels over action sequences and (state, action sequence) pairs (paper eqs. 1-3).

- :class:`SubsequenceStringKernel`: Lodhi's string subsequence kernel, exact.
- :class:`SplitSequenceKernel`: primitive-id kernel times reference-id kernel (paper eq. 3).
- :class:`StateActionKernel`: RBF over the state times the split kernel.
"""

from __future__ import annotations

from ilrl.kernels.split import SplitSequenceKernel
from ilrl.kernels.state_action import StateActionKernel
from ilrl.kernels.subsequence import (
    DecayInterval,
    SubsequenceStringKernel,
    sequence_covariance,
    validate_ids,
)

__all__ = [
    "DecayInterval",
    "SplitSequenceKernel",
    "StateActionKernel",
    "SubsequenceStringKernel",
    "sequence_covariance",
    "validate_ids",
]
