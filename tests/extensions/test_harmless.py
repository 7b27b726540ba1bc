"""Harmless blamed steps: what marks them, and the bound their candidates meet.

A blamed step runs alone only once its failures are known to be harmless,
and then on the strict bound (docs: concepts, "Broad reach"). The records
are built by hand; the bounds are given as the learner passes them, so each
edge is hit exactly.
"""

from __future__ import annotations

import pytest
import torch
from vetting_episodes import record

from ilrl.actions import ActionSequence
from ilrl.extensions.vetting import Vetting
from ilrl.records import Episode

LIFT = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")
PUSH = ActionSequence.parse("grasp:start_0 push:target_0 retract:rest")
PUSH_A = ActionSequence.parse("grasp:start_0 push:store_a_0 retract:rest")
LIFT_A = ActionSequence.parse("grasp:start_0 displace:store_a_0 retract:rest")


def feed(v: Vetting, *episodes: Episode) -> None:
    for ep in episodes:
        v.observe(ep, torch.tensor(ep.state, dtype=torch.float64))


def test_the_steps_of_failures_accumulate_by_their_kind():
    v = Vetting(context=(4, 5), required=1)
    feed(v, record(1, PUSH, success=False), record(2, LIFT_A, success=False))
    assert v.failed_safely == {str(s) for s in PUSH} | {str(s) for s in LIFT_A}
    feed(v, record(3, PUSH_A, success=False, collision=True))
    feed(v, record(4, LIFT, success=False, collision=True))
    assert v.collided == {str(s) for s in PUSH_A} | {str(s) for s in LIFT}
    assert v.failed_safely == {str(s) for s in PUSH} | {str(s) for s in LIFT_A}


def test_a_step_blamed_by_an_earlier_guess_explains_a_later_failure():
    v = Vetting(context=(4, 5), required=1, proven=100)
    # push:target_0 is the least proven step of the push: the first failure's guess.
    feed(v, record(1, LIFT, "demonstrate"), record(2, LIFT, "demonstrate"))
    feed(v, record(3, PUSH, "demonstrate"), record(4, PUSH, success=False))
    assert v.blamed == v.failed_steps == {"push:target_0"}
    # A sequence with that push and a step shown only once fails: the push,
    # already blamed, explains it; displace:store_a_0 (fewer successes) is not blamed.
    odd = ActionSequence.parse("grasp:start_0 displace:store_a_0 push:target_0 retract:rest")
    feed(v, record(5, odd, "demonstrate"), record(6, odd, success=False))
    assert v.step_successes["displace:store_a_0"] < v.step_successes["push:target_0"]
    assert v.blamed == v.failed_steps == {"push:target_0"}


pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)

from ilrl.learner import InteractiveLearner, LearnerSettings  # noqa: E402
from ilrl.tasks.tabletop.plugin import EnvTable, make_env  # noqa: E402


@pytest.fixture(scope="module")
def env():
    env = make_env(EnvTable(max_boxes=1))
    yield env
    env.close()


def test_a_harmless_blamed_step_meets_the_strict_bound_even_where_nothing_is_tainted(env):
    obs, _ = env.reset(seed=0)
    learner = InteractiveLearner(env, None, None, LearnerSettings())
    # In another class (two boxes) the push worked, was rejected for the lift
    # (blamed), and failed without a collision (harmless).
    here = tuple(float(v) for v in obs)
    other = (*here[:4], 0.5, 0.0)
    learner.replay(
        [
            record(1, PUSH, "demonstrate", state=other),
            record(2, LIFT, "propose", proposal=PUSH, state=other),
            record(3, PUSH, success=False, state=other),
        ]
    )
    (part,) = [p for p in learner.parts if p.name == "broad_reach"]
    assert part.vetting.harmless == {"push:target_0"}
    s = learner.features(obs)  # the one-box class: nothing tainted here
    assert part.vetting.tainted_in(s) == []
    A = learner.space.encode([PUSH, LIFT], dtype=s.dtype)
    X = torch.cat([s.expand(2, -1), A], -1).unsqueeze(1)
    part.candidates(s)
    # 4 - 2 * 1 > 0 (the safe set's bound), 4 - 5 * 1 < 0 (the strict one).
    mean = torch.tensor([4.0, 4.0], dtype=torch.float64)
    variance = torch.ones(2, dtype=torch.float64)
    everything = torch.ones(2, dtype=torch.bool)
    assert part.admit(s, X, mean, variance, everything).tolist() == [False, True]
    # With a tainted sequence in the class too, the push still meets the strict bound.
    learner.replay([record(4, LIFT_A, success=False, state=here)])
    assert part.vetting.tainted_in(s) == [LIFT_A]
    part.candidates(s)
    assert part.admit(s, X, mean, variance, everything).tolist() == [False, True]
