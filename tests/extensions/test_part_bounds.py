"""The parts' settings and the safe set's bound at its edge.

A bound ``mu - kappa * sigma`` must be *above* zero: at exactly zero a
candidate is not admitted (the broad-reach bounds: ``test_reach_bounds.py``).
"""

from __future__ import annotations

from types import SimpleNamespace

import pytest
import torch

from ilrl.extensions import BroadReachSettings, SafeSet, SafeSetSettings
from ilrl.tasks.layout import StateLayout


# --------------------------------------------------------------------- safe set
@pytest.mark.parametrize("confidence", [0, 0.0, 0.5])
def test_any_confidence_from_zero_is_taken(confidence):
    assert SafeSetSettings(confidence).confidence == confidence
    assert SafeSetSettings(confidence).build().confidence == confidence


def test_the_default_confidence_is_two():
    assert SafeSet().confidence == 2.0 == SafeSetSettings().confidence


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_a_lower_bound_of_exactly_zero_is_not_admitted(dtype):
    mean = torch.tensor([2.0, 2.0], dtype=dtype)
    variance = torch.tensor([1.0, 0.25], dtype=dtype)
    X = torch.zeros(2, 1, 3, dtype=dtype)
    everything = torch.ones(2, dtype=torch.bool)
    # 2 - 2 * 1 = 0 is not above zero; 2 - 2 * 0.5 = 1 is.
    assert SafeSet(2.0).admit(torch.zeros(1), X, mean, variance, everything).tolist() == [
        False,
        True,
    ]


# ----------------------------------------------------------------- broad reach
@pytest.mark.parametrize("name", ["scale", "strict_confidence", "local_scale"])
def test_a_bool_is_not_a_number_of_broad_reach(name):
    with pytest.raises(ValueError, match=rf"broad_reach\.{name} must be a number > 0, got True"):
        BroadReachSettings(**{name: True})


NO_CONTEXT = (
    "broad reach keeps its evidence per task class, so it needs a state layout with context "
    "features; declare them in the env's state_layout, or turn broad reach off "
    "(broad_reach=None)"
)


@pytest.mark.parametrize(
    "layout", [None, StateLayout(continuous=(0, 1), context=())], ids=["none", "no-context"]
)
def test_broad_reach_without_task_classes_says_what_to_declare(layout):
    part = BroadReachSettings().build(2.0)
    with pytest.raises(ValueError) as err:
        part.attach(SimpleNamespace(layout=layout))
    assert str(err.value) == NO_CONTEXT
