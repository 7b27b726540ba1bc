"""Local primitives: those a task declares in its state layout never reach across a class.

A push that slides a box along the table works where its straight path is
clear of the obstacle and collides a few centimetres away; ten clear pushes
say nothing about the eleventh, and a push the teacher showed in one state
says nothing about the next. Neither a count of successes nor a cleared step
carries such a primitive across a task class.
"""

from __future__ import annotations

import dataclasses

import pytest
import torch
from vetting_episodes import STATE, record

from ilrl.actions import ActionSequence
from ilrl.extensions.vetting import Vetting
from ilrl.records import Episode
from ilrl.tasks import StateLayout

LIFT = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")
PUSH = ActionSequence.parse("grasp:start_0 push:target_0 retract:rest")


def shown(n: int, executed: ActionSequence) -> Episode:
    return record(n, executed, "demonstrate")


def fed(vetting: Vetting, episodes) -> Vetting:
    for ep in episodes:
        vetting.observe(ep, torch.tensor(ep.state, dtype=torch.float64))
    return vetting


@pytest.mark.parametrize("local", [(), ("push",)])
def test_a_local_primitive_is_never_proven_by_count(local):
    episodes = [shown(n, seq) for n, seq in enumerate([LIFT, PUSH] * 5, start=1)]
    v = fed(Vetting(context=(4, 5), required=1, proven=3, local=local), episodes)
    state = torch.tensor(STATE, dtype=torch.float64)
    assert (v.primitive_successes["push"], v.primitive_successes["grasp"]) == (5, 10)
    assert v.is_proven("grasp") and v.is_proven("displace") and v.is_proven("retract")
    assert v.is_proven("push") is (local == ())
    assert v.reaches(state, LIFT)
    assert v.reaches(state, PUSH) is (local == ())
    assert v.reaching(state) == ([LIFT] if local else [LIFT, PUSH])


@pytest.mark.parametrize("local", [(), ("push",)])
def test_a_cleared_step_reaches_unless_its_primitive_is_local(local):
    # The teacher rejected a lift and showed the push instead: the shown steps
    # are cleared (they worked where the blamed one did not). That carries an
    # ordinary primitive across the class, but a local one worked in that one
    # state only.
    v = Vetting(context=(4, 5), required=1, proven=100, local=local)
    fed(v, [shown(1, LIFT)])
    answer = dataclasses.replace(shown(2, PUSH), decision="propose", approved=False, proposal=LIFT)
    fed(v, [answer])
    state = torch.tensor(STATE, dtype=torch.float64)
    assert {"grasp:start_0", "push:target_0", "retract:rest"} <= v.cleared
    assert not v.is_proven("push")
    assert v.reaches(state, PUSH) is (local == ())
    assert v.reaching(state) == ([] if local else [PUSH])


@pytest.mark.parametrize(
    ("local", "error", "message"),
    [
        ("push", TypeError, "local must be a sequence of primitive names, got 'push'"),
        (3, TypeError, "local must be a sequence of primitive names, got 3"),
        ((1,), TypeError, "local must hold primitive names, got (1,)"),
    ],
)
def test_vetting_refuses_local_names_that_are_not_names(local, error, message):
    with pytest.raises(error, match="^" + message.replace("(", r"\(").replace(")", r"\)") + "$"):
        Vetting(context=(4, 5), required=1, local=local)


def test_a_layout_declares_local_primitives_by_name():
    assert StateLayout(continuous=(0,)).local == ()
    assert StateLayout(continuous=(0,), local=["push", "slide"]).local == ("push", "slide")
    with pytest.raises(
        TypeError, match=r"^StateLayout.local must be a sequence of primitive names, got 'push'$"
    ):
        StateLayout(continuous=(0,), local="push")
    with pytest.raises(
        TypeError, match=r"^StateLayout.local must hold non-empty primitive names, got \(''\,\)$"
    ):
        StateLayout(continuous=(0,), local=("",))


def test_the_tabletop_declares_its_push_local():
    pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
    from ilrl.tasks.tabletop.env import STATE_LAYOUT

    assert STATE_LAYOUT.local == ("push",)


def test_broad_reach_refuses_a_local_primitive_the_action_space_lacks():
    pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
    from ilrl.learner import InteractiveLearner, LearnerSettings
    from ilrl.tasks.tabletop.plugin import EnvTable, make_env

    env = make_env(EnvTable(max_boxes=1))
    try:
        env.unwrapped.state_layout = dataclasses.replace(
            env.unwrapped.state_layout, local=("push", "fly")
        )
        with pytest.raises(
            ValueError,
            match=r"^the state layout declares local primitives \['fly'\] that the action space "
            r"does not have \(its primitives: .*push.*\); fix StateLayout.local$",
        ):
            InteractiveLearner(env, None, None, LearnerSettings())
    finally:
        env.close()
