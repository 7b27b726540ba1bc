"""Broad reach at a sharp boundary: a push approved just clear of a wall, then a start past it.

The case of the random workspaces (docs: results, "Random workspaces"): a
straight push that just clears the end of a long, low wall succeeds and is
approved; a start a little further along sends the same push's path through
the wall. One success near a sharp boundary says little about the state next
to it, so the learner must not run the push alone there.
"""

from __future__ import annotations

import dataclasses

import pytest
import torch

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)

from ilrl.actions import ActionSequence
from ilrl.decision import ACT, DEMONSTRATE, PROPOSE
from ilrl.extensions import BroadReachSettings
from ilrl.learner import InteractiveLearner, LearnerSettings
from ilrl.records import Episode
from ilrl.tasks.tabletop.plugin import EnvTable, make_env

# A wall 0.5 wide and 3 cm high across the middle, off-centre to the left:
# it spans x in [0.2, 0.7], y in [0.47, 0.53] (normalised).
WALL = dict(
    obstacle_center=(0.45, 0.5),
    obstacle_size=(0.5, 0.06),
    obstacle_height=0.03,
    store_a=(0.1, 0.9),
    store_b=(0.9, 0.9),
    max_boxes=1,
)
PUSH = ActionSequence.parse("grasp:start_0 push:target_0 retract:rest")
TARGET = (0.70, 0.80)
CLEAR = (0.80, 0.25)  # the push's path passes the wall's end with 1 cm to spare
PAST = (0.66, 0.25)  # 0.14 further along, as in the issue: the path crosses the wall
FAR = (0.9, 0.1, 0.85, 0.7)  # a start and target well clear of the wall


@pytest.fixture(scope="module")
def env():
    env = make_env(EnvTable(**WALL))
    yield env
    env.close()


def outcome(env, start, target=TARGET):
    obs, _ = env.reset(seed=0, options={"start": start, "target": target})
    return obs, env.unwrapped.simulate(PUSH)


def episode(n, obs, info, decision, approved=None):
    return Episode(
        episode=n,
        state=tuple(float(v) for v in obs),
        decision=decision,
        approved=approved,
        proposal=PUSH if decision == PROPOSE else None,
        executed=PUSH,
        reward=float(info["reward"]),
        success=bool(info["success"]),
        decision_score=None,
        time_s=0.0,
    )


def history(env) -> list[Episode]:
    """The push shown well clear of the wall, then proposed and approved just clear of it."""
    obs, info = outcome(env, FAR[:2], FAR[2:])
    assert info["success"]
    shown = episode(1, obs, info, DEMONSTRATE)
    obs, info = outcome(env, CLEAR)
    assert info["success"] and not info["collision"]
    return [shown, episode(2, obs, info, PROPOSE, approved=True)]


def test_the_physics_of_the_case(env):
    _, clear = outcome(env, CLEAR)
    _, past = outcome(env, PAST)
    assert clear["success"] and not clear["collision"]
    assert past["collision"] and not past["success"]
    # Only the wall tells them apart: a lift succeeds from both starts.
    lift = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")
    for start in (CLEAR, PAST):
        env.reset(seed=0, options={"start": start, "target": TARGET})
        assert env.unwrapped.simulate(lift)["success"]


def learner_on(env, settings: LearnerSettings) -> InteractiveLearner:
    learner = InteractiveLearner(env, None, None, settings)  # plans only: no teacher asked
    learner.replay(history(env))
    return learner


def test_the_recommended_learner_asks_before_pushing_past_the_wall(env):
    obs, _ = outcome(env, PAST)
    learner = learner_on(env, LearnerSettings())
    state = learner.features(obs)
    assert learner.choose_autonomously(state, PUSH) is None
    plan = learner.plan(state)
    assert plan.kind is not ACT
    # Right where it was approved, the push may run alone.
    here, _ = outcome(env, CLEAR)
    assert learner.choose_autonomously(learner.features(here), PUSH) == PUSH


def test_a_local_push_needs_the_local_models_bound(env):
    # What keeps it from the wall: the push is local (the tabletop's layout),
    # so its candidate needs mu - 2 sigma > 0 under the local model too, whose
    # positions are scaled by local_scale = 2.0 instead of 0.5: the approval
    # 0.14 away speaks for a quarter as far. The ordinary model's bound is
    # positive past the wall.
    settings = LearnerSettings()
    learner = learner_on(env, settings)
    (reach,) = [p for p in learner.parts if p.name == "broad_reach"]
    kappa = settings.safe_set.confidence
    d = learner.state_dim

    def lower(model, obs, factor=1.0):
        state = learner.features(obs) * factor
        x = torch.cat([state, learner.space.encode(PUSH)[0]]).reshape(1, 1, -1)
        posterior = model.posterior(x)
        return float(posterior.mean) - kappa * float(posterior.variance.sqrt())

    assert torch.equal(reach.local_factor[:d], torch.tensor([4.0, 4.0, 4.0, 4.0, 1.0, 1.0]))
    for start, admitted in ((PAST, False), (CLEAR, True)):
        obs, _ = outcome(env, start)
        assert lower(learner.model, obs) > 0
        assert (lower(reach.local_model, obs, reach.local_factor) > 0) is admitted


def test_once_the_push_is_blamed_it_never_runs_alone_past_the_wall(env):
    # The teacher rejected the push somewhere the wall blocks it, after it had
    # worked in this class, and showed a lift: the push's step is blamed.
    blocked, info = outcome(env, (0.5, 0.25))
    assert info["collision"]
    lift = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")
    env.reset(seed=0, options={"start": (0.5, 0.25), "target": TARGET})
    lifted = env.unwrapped.simulate(lift)
    assert lifted["success"]
    rejected = dataclasses.replace(
        episode(3, blocked, lifted, PROPOSE, approved=False),
        executed=lift,
        reward=float(lifted["reward"]),
        success=True,
    )
    learner = InteractiveLearner(env, None, None, LearnerSettings())
    learner.replay([*history(env), rejected])
    (reach,) = [p for p in learner.parts if p.name == "broad_reach"]
    assert reach.vetting.blamed == {"push:target_0"}
    obs, info = outcome(env, PAST)
    assert info["collision"]
    assert learner.choose_autonomously(learner.features(obs), PUSH) != PUSH
    # Not even right where it was approved: where the boundary lies is unknown,
    # and nothing says that a failure of the push would be harmless.
    assert reach.vetting.harmless == set()
    here, _ = outcome(env, CLEAR)
    assert learner.choose_autonomously(learner.features(here), PUSH) != PUSH


def test_the_safe_sets_bound_alone_would_push_into_the_wall(env):
    # The rule that the case needs: with the local model as wide as the
    # ordinary one, the learner runs the push alone, and the push collides.
    settings = LearnerSettings()
    lenient = dataclasses.replace(
        settings,
        broad_reach=dataclasses.replace(settings.broad_reach, local_scale=settings.state_scale),
    )
    learner = learner_on(env, lenient)
    obs, info = outcome(env, PAST)
    assert learner.choose_autonomously(learner.features(obs), PUSH) == PUSH
    assert info["collision"]
    # And so does the learner without broad reach, the safe set alone.
    plain = learner_on(env, dataclasses.replace(settings, broad_reach=None))
    assert plain.choose_autonomously(plain.features(obs), PUSH) == PUSH


def test_the_strict_bound_setting_is_checked():
    with pytest.raises(ValueError, match="strict_confidence must be a number > 0"):
        BroadReachSettings(strict_confidence=0.0)
    with pytest.raises(ValueError, match="can only tighten the safe set"):
        LearnerSettings(broad_reach=BroadReachSettings(strict_confidence=1.0))
