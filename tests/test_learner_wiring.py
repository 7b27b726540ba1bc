"""The learner's settings reach the value model and eq. (4).

References built without the learner: a :class:`MixtureQModel` made directly
with the same settings and data, and eq. (4)'s score by brute force over the
positives, with the parts' distance weights multiplied.
"""

from __future__ import annotations

import pytest
import torch

from _numerics import EPS64, mean_rounding

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)

from ilrl.actions import ActionSequence
from ilrl.learner import InteractiveLearner, LearnerSettings
from ilrl.models import MixtureQModel
from ilrl.records import Episode
from ilrl.tasks.tabletop.plugin import EnvTable, make_env

LIFT = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")
PUSH = ActionSequence.parse("grasp:start_0 push:target_0 retract:rest")


@pytest.fixture(scope="module")
def env():
    env = make_env(EnvTable(max_boxes=1))
    yield env
    env.close()


def history(env, n=6):
    """Shown lifts and pushes at the env's first states, a failed push among them."""
    episodes = []
    for i in range(n):
        obs, _ = env.reset(seed=100 + i)
        seq = LIFT if i % 2 else PUSH
        success = i != 2
        episodes.append(
            Episode(
                episode=i + 1,
                state=tuple(float(v) for v in obs),
                decision="demonstrate",
                approved=None,
                proposal=None,
                executed=seq,
                reward=0.7 + 0.02 * i if success else -1.0,
                success=success,
                decision_score=None,
                time_s=0.0,
            )
        )
    return episodes


SETTINGS = LearnerSettings(
    success_lengthscale=0.3,
    failure_lengthscale=0.07,
    weighting="precision",
    alpha=0.6,
    q_max=1.5,
)


def test_the_value_model_is_built_with_the_learners_settings(env):
    learner = InteractiveLearner(env, None, None, SETTINGS)
    learner.replay(history(env))
    model = learner.model
    X = torch.cat([model.success_gp.train_X, model.failure_gp.train_X])
    Y = torch.cat([model.success_gp.train_Y, model.failure_gp.train_Y]).unsqueeze(-1)
    reference = MixtureQModel(
        X,
        Y,
        state_dim=learner.state_dim,
        max_length=learner.space.max_length,
        success_lengthscale=0.3,
        failure_lengthscale=0.07,
        weighting="precision",
    )
    g = torch.Generator().manual_seed(0)
    queries = X[torch.randint(X.shape[0], (8,), generator=g)].clone()
    queries[:, : learner.state_dim - 2] += 0.05 * torch.rand(
        8, learner.state_dim - 2, generator=g, dtype=X.dtype
    )
    with torch.no_grad():
        ours = model.posterior(queries.unsqueeze(-2))
        ref = reference.posterior(queries.unsqueeze(-2))
    # The learner's factor grew by rank updates, the reference's is one Cholesky: they
    # agree to ~cond(K) n eps |alpha|_1 ~ 130 * 5 * 2.2e-16 * 3.3 ~ 5e-13 (6 experiences).
    assert torch.allclose(ours.mean, ref.mean, atol=1e-10)
    assert torch.allclose(ours.variance, ref.variance, atol=1e-10)
    # Each setting matters here: the defaults give other predictions.
    for changed in (
        {"success_lengthscale": 0.25},
        {"failure_lengthscale": 0.055},
        {"weighting": "reduction"},
    ):
        kw = dict(success_lengthscale=0.3, failure_lengthscale=0.07, weighting="precision")
        kw.update(changed)
        other = MixtureQModel(
            X, Y, state_dim=learner.state_dim, max_length=learner.space.max_length, **kw
        )
        with torch.no_grad():
            other_mean = other.posterior(queries.unsqueeze(-2)).mean
        assert not torch.allclose(ours.mean, other_mean, atol=1e-6), changed


def test_eq4_uses_the_settings_alpha_q_max_and_the_parts_weights(env):
    learner = InteractiveLearner(env, None, None, SETTINGS)
    learner.replay(history(env))
    positives = learner.positives
    d = learner.state_dim
    # Per positive and feature: a part may weigh each positive's distance its own way.
    weights = torch.ones(positives.shape[0], d, dtype=torch.float64)
    for part in learner.parts:
        w = part.decision_weights(positives)
        if w is not None:
            weights = weights * w
    assert learner.parts  # the evidence part gives weights
    assert not torch.equal(weights, torch.ones_like(weights))
    with torch.no_grad():
        mu = learner.model.posterior(positives.unsqueeze(-2)).mean.reshape(-1)
    tol = 0.6 * mean_rounding(learner.model) + 8 * EPS64
    for seed in (7, 8, 9):
        obs, _ = env.reset(seed=seed)
        state = learner.features(obs)
        distance = torch.linalg.vector_norm((positives[:, :d] - state) * weights, dim=-1)
        scores = 0.6 * (1.5 - mu) + distance
        assessment = learner.decide(state)
        # decide sums the means of its chunks in another order than the whole batch's.
        assert assessment.score == pytest.approx(float(scores.min()), abs=tol)
        assert assessment.example_index == int(scores.argmin())


def test_the_defaults_of_a_learner(env):
    learner = InteractiveLearner(env, None, None)
    assert learner.seed == 0
    assert learner.layout is env.unwrapped.state_layout
    assert learner.state_factors.dtype == torch.float64


def test_the_papers_learner_still_reads_the_layout_and_keeps_float64(env):
    import numpy as np

    paper = InteractiveLearner(env, None, None, LearnerSettings.paper())
    # It needs no layout, but it names the task classes from the env's.
    assert paper.layout is env.unwrapped.state_layout
    assert paper.state_factors.dtype == torch.float64
    obs = np.zeros(env.observation_space.shape, dtype=np.float32)
    assert paper.features(obs).dtype == torch.float64
