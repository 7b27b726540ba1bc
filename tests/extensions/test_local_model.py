"""Broad reach's local model: a local primitive's success speaks for a quarter as far.

A candidate with a step of a primitive the layout declares local needs the
safe set's bound under a third value model whose positions are scaled by
``local_scale`` (2.0) instead of the learner's ``state_scale`` (0.5). These
tests check the part on a real tabletop learner: what the model learns, which
rows it judges, its bound's edge, and that a task without local primitives
builds none.
"""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch
from botorch.utils.testing import MockModel, MockPosterior

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)

from vetting_episodes import candidate_rows as rows
from vetting_episodes import learner_after

from ilrl.actions import ActionSequence
from ilrl.tasks.tabletop.plugin import EnvTable, make_env

LIFT = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")
PUSH = ActionSequence.parse("grasp:start_0 push:target_0 retract:rest")
#: A two-push split: local wherever the push stands.
TWICE = ActionSequence.parse(
    "grasp:start_0 push:store_a_0 grasp:store_a_0 push:target_0 retract:rest"
)


@pytest.fixture(scope="module")
def env():
    env = make_env(EnvTable(max_boxes=1))
    yield env
    env.close()


def test_the_local_model_learns_every_experience_at_its_own_scale(env):
    learner, part, _ = learner_after(
        env, [(PUSH, "demonstrate", True), (PUSH, "act", False), (LIFT, "act", True)]
    )
    local = part.local_model
    assert local is not None and local is not learner.model and local is not part.model
    # Successes and failures both, unlike the reach model (successes only).
    assert local.success_gp.train_X.shape[0] == 2 and local.failure_gp.train_X.shape[0] == 1
    assert part.model.failure_gp.train_X.shape[0] == 0
    # The same experiences as the ordinary model, with the positions times
    # local_scale / state_scale = 4 and the rest as it was.
    d = learner.state_dim
    ordinary = learner.model.success_gp.train_X
    expected = torch.cat([ordinary[:, :d] * part.local_factor, ordinary[:, d:]], -1)
    assert torch.equal(local.success_gp.train_X, expected)
    continuous = list(learner.layout.continuous)
    context = list(learner.layout.context)
    assert part.local_factor[continuous].tolist() == [4.0] * len(continuous)
    assert part.local_factor[context].tolist() == [1.0] * len(context)
    # Another scale, another factor: local_scale / state_scale.
    _, wider, _ = learner_after(env, [], local_scale=0.75)
    assert wider.local_factor[continuous].tolist() == pytest.approx([1.5] * len(continuous))


def test_only_candidates_with_a_local_step_meet_the_local_model(env):
    learner, part, state = learner_after(env, [(LIFT, "demonstrate", True)])
    X = rows(learner, state, [LIFT, PUSH, TWICE])
    sure = torch.full((3,), 100.0, dtype=torch.float64)
    variance = torch.ones(3, dtype=torch.float64)
    everything = torch.ones(3, dtype=torch.bool)
    part.candidates(state)
    # The local model has seen no push: whatever the ordinary model says, the
    # pushes wait; the lift is not the local model's to judge.
    assert part.admit(state, X, sure, variance, everything).tolist() == [True, False, False]
    # A row the parts before it refused stays refused, and is not re-judged.
    refused = torch.tensor([False, True, False])
    assert part.admit(state, X, sure, variance, refused).tolist() == [False, False, False]


def test_a_local_bound_of_exactly_zero_is_not_admitted(env):
    learner, part, state = learner_after(env, [(PUSH, "demonstrate", True)])
    X = rows(learner, state, [PUSH])
    sure = torch.full((1,), 100.0, dtype=torch.float64)
    variance = torch.ones(1, dtype=torch.float64)
    everything = torch.ones(1, dtype=torch.bool)
    part.candidates(state)
    # Shown right here: the real local model admits the push.
    assert part.admit(state, X, sure, variance, everything).tolist() == [True]
    kappa = part.confidence
    for mean, admitted in ((2.0 * kappa, False), (2.0 * kappa + 1e-6, True)):
        # mean - kappa * sqrt(4) is exactly 0, then just above.
        part.local_model = MockModel(
            MockPosterior(
                mean=torch.full((1, 1, 1), mean, dtype=torch.float64),
                variance=torch.full((1, 1, 1), 4.0, dtype=torch.float64),
            )
        )
        assert part.admit(state, X, sure, variance, everything).tolist() == [admitted]


def test_the_local_model_is_bounded_by_the_safe_sets_kappa(env):
    learner, part, state = learner_after(env, [(PUSH, "demonstrate", True)])
    X = rows(learner, state, [PUSH])
    ones = torch.ones(1, dtype=torch.float64)
    part.candidates(state)
    posterior = part.local_model.posterior(
        torch.cat(
            [X[..., : learner.state_dim] * part.local_factor, X[..., learner.state_dim :]], -1
        )
    )
    m, s = float(posterior.mean), math.sqrt(float(posterior.variance))
    assert m - 2.0 * s > 0  # admitted at the safe set's kappa = 2 ...
    part.confidence = m / s + 1e-9  # ... and not once kappa puts the bound below zero
    assert part.admit(state, X, 100 * ones, ones, ones.bool()).tolist() == [False]


def test_a_layout_without_local_primitives_builds_no_local_model(env):
    layout = env.unwrapped.state_layout
    env.unwrapped.state_layout = dataclasses.replace(layout, local=())
    try:
        learner, part, state = learner_after(env, [(LIFT, "demonstrate", True)])
    finally:
        env.unwrapped.state_layout = layout
    assert part.local_model is None
    X = rows(learner, state, [PUSH])
    ones = torch.ones(1, dtype=torch.float64)
    part.candidates(state)
    # The push is then judged as any sequence: the ordinary bound alone.
    assert part.admit(state, X, 100 * ones, ones, ones.bool()).tolist() == [True]
