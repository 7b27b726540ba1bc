from __future__ import annotations

import pytest
import torch

from ilrl.extensions import SafeSet, SafeSetSettings


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_the_safe_set_admits_exactly_the_positive_lower_bounds(dtype):
    mean = torch.tensor([0.8, 0.5, 0.1, -0.3, 0.9], dtype=dtype)
    variance = torch.tensor([0.01, 0.04, 0.09, 0.01, 0.5], dtype=dtype)
    X = torch.zeros(5, 1, 3, dtype=dtype)
    everything = torch.ones(5, dtype=torch.bool)
    admitted = SafeSet(2.0).admit(torch.zeros(1), X, mean, variance, everything)
    # mu - 2 sigma: 0.6, 0.1, -0.5, -0.5, 0.9 - 2 * 0.707 < 0
    assert admitted.tolist() == [True, True, False, False, False]
    # It only narrows what the parts before it admitted.
    before = torch.tensor([False, True, True, True, True])
    assert SafeSet(2.0).admit(torch.zeros(1), X, mean, variance, before).tolist() == [
        False,
        True,
        False,
        False,
        False,
    ]
    # kappa = 0: a positive mean is enough.
    assert SafeSet(0.0).admit(torch.zeros(1), X, mean, variance, everything).tolist() == [
        True,
        True,
        True,
        False,
        True,
    ]


@pytest.mark.parametrize("value", [-1.0, float("nan"), True, "2"])
def test_safe_set_settings_are_checked(value):
    with pytest.raises(ValueError, match=r"safe_set\.confidence must be a number >= 0"):
        SafeSetSettings(value)


def test_the_settings_build_their_part():
    part = SafeSetSettings(3.0).build()
    assert isinstance(part, SafeSet) and part.confidence == 3.0 and part.name == "safe_set"
