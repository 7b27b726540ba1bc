"""The outcome a replay states: in the words of the task's view, called as the contract says.

Written against the mutants that ``scripts/mutate.py experiments-replay`` left
alive: :class:`~ilrl.tasks.Task` documents ``view(segmenter, seed)``, and the
tabletop's own view gives both arguments defaults, so only a view that takes
exactly those two tells a call without them from the right one. A replayed
metric must equal the stored one in value and type, a NaN matching a NaN.
"""

from __future__ import annotations

import dataclasses

import pytest

from ilrl.actions import ActionSequence
from ilrl.experiments import run as R
from ilrl.experiments.config import default_config
from ilrl.experiments.replay import _outcome
from ilrl.tasks.registry import installed_tasks
from ilrl.tasks.tabletop.plugin import make_view

DEMO = "grasp:start_0 displace:target_0 retract:rest"


@pytest.fixture(scope="module")
def info():
    env = R.make_env(default_config("single-box"))
    try:
        env.reset(seed=0)
        return env.step(ActionSequence.parse(DEMO))[4]
    finally:
        env.close()


def test_the_view_is_built_with_a_segmenter_and_a_seed(info):
    calls = []

    def strict_view(segmenter, seed):  # no defaults: both must be given
        calls.append((segmenter, seed))
        return make_view(segmenter, seed)

    task = dataclasses.replace(installed_tasks()["tabletop"], view=strict_view)
    words = _outcome(task, info)
    assert words == str(make_view().outcome(info))
    assert calls == [(None, 0)]
    assert words == _outcome(installed_tasks()["tabletop"], info)


def test_a_replayed_value_is_the_stored_one_bit_for_bit_nan_included():
    from ilrl.experiments.replay import _same

    nan = float("nan")
    assert _same(nan, nan) and _same(0.25, 0.25) and _same("a", "a")
    assert not _same(nan, 0.25) and not _same(0.25, nan)
    assert not _same(1, 1.0) and not _same(True, 1)  # another type is another value
    assert not _same(0.25, 0.25 + 1e-12)
