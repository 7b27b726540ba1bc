"""The refusal of a local primitive the action space lacks lists the space's primitives."""

from __future__ import annotations

import dataclasses
import re

import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)

from ilrl.learner import InteractiveLearner, LearnerSettings
from ilrl.tasks.tabletop.plugin import EnvTable, make_env


def test_the_refusal_names_every_primitive_of_the_space():
    env = make_env(EnvTable(max_boxes=1))
    try:
        space = env.unwrapped.action_sequence_space
        env.unwrapped.state_layout = dataclasses.replace(env.unwrapped.state_layout, local=("fly",))
        listed = ", ".join(space.primitives)
        assert listed.count(", ") == len(space.primitives) - 1 >= 1
        message = (
            "the state layout declares local primitives ['fly'] that the action space does "
            f"not have (its primitives: {listed}); fix StateLayout.local"
        )
        with pytest.raises(ValueError, match="^" + re.escape(message) + "$"):
            InteractiveLearner(env, None, None, LearnerSettings())
    finally:
        env.close()
