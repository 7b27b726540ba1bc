"""Acquisition functions over (state, action sequence) and their optimisation."""

from __future__ import annotations

from ilrl.acquisition.expected_deviation import (
    ExpectedDegradation,
    ExpectedDeviation,
    expected_deviation,
    expected_deviation_and_posterior,
    expected_deviation_bounds,
    expected_deviation_terms,
)
from ilrl.acquisition.neighborhood import neighborhood_inputs, optimize_neighborhood

__all__ = [
    "ExpectedDegradation",
    "ExpectedDeviation",
    "expected_deviation",
    "expected_deviation_and_posterior",
    "expected_deviation_bounds",
    "expected_deviation_terms",
    "neighborhood_inputs",
    "optimize_neighborhood",
]
