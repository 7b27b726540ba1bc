"""The scripted teacher judges by the env's own action space; trained models keep their names."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

from ilrl.actions import ActionSequence
from ilrl.tasks.tabletop import ScriptedTeacher, SymbolicTabletop, TaskState
from ilrl.tasks.tabletop.library import FEATURES, PrimitiveLibrary
from ilrl.tasks.tabletop.vocabulary import action_space

CLEAR = ((-0.25, -0.2), (0.25, -0.2))
LIFT = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")


def test_a_plan_longer_than_the_envs_space_is_not_approved():
    env = SymbolicTabletop(None, TaskState(*CLEAR, 1, 0))
    teacher = ScriptedTeacher(seed=0)
    assert teacher.judge(env, LIFT) is True
    env.action_sequence_space = action_space(max_length=2)
    assert teacher.judge(env, LIFT) is False


def test_each_trained_model_is_named_after_its_primitive():
    rng = np.random.default_rng(0)
    examples = [
        (name, rng.normal(size=(6, len(FEATURES))), 1.0, 0.1)
        for name in ("push", "grasp", "push", "grasp")
    ]
    lib = PrimitiveLibrary.train(examples, n_states=2, n_iter=3)
    assert {name: m.primitive for name, m in lib.models.items()} == {
        "grasp": "grasp",
        "push": "push",
    }
