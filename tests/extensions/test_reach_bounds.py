"""Broad reach's bounds at their edges, on a real learner of the tabletop.

A bound must be *above* zero: at exactly zero a tainted candidate (strict
bound) or a reaching one (the reach model's bound) is not admitted. The means
and variances are given, as the learner passes them, or come from BoTorch's
``MockModel``, so the edge is hit exactly.
"""

from __future__ import annotations

import dataclasses

import pytest
import torch
from botorch.utils.testing import MockModel, MockPosterior

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)

from vetting_episodes import candidate_rows as candidates
from vetting_episodes import learner_after as learner_with
from vetting_episodes import record

from ilrl.actions import ActionSequence
from ilrl.learner import InteractiveLearner, LearnerSettings
from ilrl.tasks.tabletop.plugin import EnvTable, make_env

LIFT = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")
PUSH = ActionSequence.parse("grasp:start_0 push:target_0 retract:rest")
STORE = ActionSequence.parse("grasp:start_0 displace:store_a_0 retract:rest")


@pytest.fixture(scope="module")
def env():
    env = make_env(EnvTable(max_boxes=1))
    yield env
    env.close()


@pytest.fixture
def nonlocal_env(env):
    """The tabletop with a layout that declares no local primitive (the push judged as any)."""
    layout = env.unwrapped.state_layout
    env.unwrapped.state_layout = dataclasses.replace(layout, local=())
    yield env
    env.unwrapped.state_layout = layout


def test_the_part_is_built_from_its_settings(env):
    learner, part, _ = learner_with(env, [], proven=3, vetting=2, scale=0.1)
    assert part.vetting.proven == 3 and part.vetting.required == 2
    assert part.vetting.context == learner.layout.context
    # The reach factor, exactly in float64: scale / state_scale on the continuous
    # features (their bounds' mapping cancels), 1 on the context features.
    layout = learner.layout
    expected = torch.tensor(layout.factors(0.1), dtype=torch.float64) / torch.tensor(
        layout.factors(0.5), dtype=torch.float64
    )
    assert part.factor.dtype == torch.float64
    assert torch.equal(part.factor, expected)
    assert part.factor[list(layout.continuous)].tolist() == pytest.approx([0.2] * 4, abs=1e-15)
    # Before any episode, nothing reaches and nothing is admitted by reach.
    assert part.candidates(learner.features(env.reset(seed=0)[0])) == []


def test_the_strict_bound_of_a_tainted_sequence_must_be_above_zero(env):
    learner, part, state = learner_with(env, [(LIFT, "act", False)])
    assert part.vetting.tainted_in(state) == [LIFT]
    X = candidates(learner, state, [LIFT, LIFT, STORE])
    mean = torch.tensor([5.0, 5.5, 5.0], dtype=torch.float64)
    variance = torch.ones(3, dtype=torch.float64)
    admitted = part.admit(state, X, mean, variance, torch.ones(3, dtype=torch.bool))
    # kappa = 5: 5 - 5 * 1 = 0 is not above zero; the other lift is not tainted.
    assert admitted.tolist() == [False, True, True]


def test_reaching_candidates_meet_the_reach_models_bound(env):
    # Both lifts shown once, with every primitive proven at one success: both
    # reach. The push, shown too, does not: the tabletop declares it local.
    episodes = [
        (LIFT, "demonstrate", True),
        (PUSH, "demonstrate", True),
        (STORE, "demonstrate", True),
    ]
    learner, part, state = learner_with(env, episodes, proven=1)
    assert part.candidates(state) == [LIFT, STORE]
    X = candidates(learner, state, [LIFT, STORE])
    bad = torch.full((2,), -1.0, dtype=torch.float64)  # the ordinary model says no
    variance = torch.ones(2, dtype=torch.float64)
    none = torch.zeros(2, dtype=torch.bool)
    # Shown right here: the reach model's bound admits both.
    assert part.admit(state, X, bad, variance, none).tolist() == [True, True]
    # With kappa so large that no bound is positive, neither.
    strict, _, _ = learner_with(env, episodes, proven=1)
    (wary,) = [p for p in strict.parts if p.name == "broad_reach"]
    wary.confidence = 1e6
    wary.candidates(state)
    assert wary.admit(state, X, bad, variance, none).tolist() == [False, False]


def test_a_reach_bound_of_exactly_zero_is_not_admitted(env):
    learner, part, state = learner_with(env, [(LIFT, "demonstrate", True)], proven=1)
    assert part.candidates(state) == [LIFT]
    X = candidates(learner, state, [LIFT])
    zero = torch.zeros(1, 1, 1, dtype=torch.float64)
    part.model = MockModel(MockPosterior(mean=zero, variance=zero))
    none = torch.zeros(1, dtype=torch.bool)
    variance = torch.ones(1, dtype=torch.float64)
    assert part.admit(state, X, -variance, variance, none).tolist() == [False]
    part.model = MockModel(MockPosterior(mean=zero + 1e-9, variance=zero))
    assert part.admit(state, X, -variance, variance, none).tolist() == [True]


def test_only_successes_join_the_reach_model(env):
    learner, part, state = learner_with(env, [(LIFT, "demonstrate", True), (PUSH, "act", False)])
    assert part.model.success_gp.train_X.shape[0] == 1  # the lift, not the failed push
    X = candidates(learner, state, [PUSH])[0]
    part.observe(X, torch.tensor([[0.0]], dtype=torch.float64))  # no reward is no success
    assert part.model.success_gp.train_X.shape[0] == 1
    # Nor a failure of the reach model: it never learns failures.
    assert part.model.failure_gp.train_X.shape[0] == 0
    part.observe(X, torch.tensor([[0.3]], dtype=torch.float64))
    assert part.model.success_gp.train_X.shape[0] == 2


def test_a_blamed_step_runs_alone_only_once_its_failures_are_known_to_be_harmless(nonlocal_env):
    env = nonlocal_env
    obs, _ = env.reset(seed=0)
    state = tuple(float(v) for v in obs)

    def ep(n, executed, decision, **kw):
        return record(n, executed, decision, state=state, **kw)

    # The push worked here, then the teacher rejected it and showed the lift.
    history = [ep(1, PUSH, "demonstrate"), ep(2, LIFT, "propose", proposal=PUSH)]
    learner = InteractiveLearner(env, None, None, LearnerSettings())
    learner.replay(history)
    (part,) = [p for p in learner.parts if p.name == "broad_reach"]
    assert part.vetting.blamed == {"push:target_0"} and part.vetting.harmless == set()
    s = learner.features(obs)
    X = candidates(learner, s, [PUSH, LIFT])
    sure = torch.tensor([100.0, 100.0], dtype=torch.float64)
    variance = torch.ones(2, dtype=torch.float64)
    everything = torch.ones(2, dtype=torch.bool)
    part.candidates(s)
    # Whatever the model says, the push is not run alone: a failure of it may be a collision.
    assert part.admit(s, X, sure, variance, everything).tolist() == [False, True]
    # It failed here without a collision: its failures are harmless, and the
    # strict bound decides (kappa = 5: 5.5 - 5 > 0, 5 - 5 is not).
    learner.replay([ep(3, PUSH, "act", success=False)])
    assert part.vetting.harmless == {"push:target_0"}
    part.candidates(s)
    mean = torch.tensor([5.5, 5.0], dtype=torch.float64)
    assert part.admit(s, X[:1], mean[:1], variance[:1], everything[:1]).tolist() == [True]
    assert part.admit(s, X[:1], mean[1:], variance[:1], everything[:1]).tolist() == [False]
    # Once a sequence with it collides, it is not run alone again.
    learner.replay([ep(4, PUSH, "act", success=False, collision=True)])
    part.candidates(s)
    assert part.admit(s, X[:1], sure[:1], variance[:1], everything[:1]).tolist() == [False]
