"""The learner's view of experience: model features, task classes, candidate codes, replay.

Every check has a second computation beside it: the features of an
observation against the same observation declared in other units (a
Gymnasium wrapper), the task class against the stored episodes' context
features, the candidate codes against the decoded sequences, the replayed
demonstrations against the episodes' own count.
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np
import pytest
import torch

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)

from ilrl.acquisition import neighborhood_inputs
from ilrl.actions import ActionSequence
from ilrl.extensions import EvidenceSettings, PartView
from ilrl.learner import InteractiveLearner, LearnerSettings
from ilrl.records import Episode
from ilrl.tasks import StateLayout
from ilrl.tasks.tabletop.plugin import EnvTable, make_env

LIFT = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")
PUSH = ActionSequence.parse("grasp:start_0 push:target_0 retract:rest")
STORE = ActionSequence.parse("grasp:start_1 displace:store_a_0 retract:rest")
CONTINUOUS = [0, 1, 2, 3]


@pytest.fixture(scope="module")
def env():
    env = make_env(EnvTable(max_boxes=3), max_length=3)
    yield env
    env.close()


@pytest.fixture(scope="module")
def states(env):
    """Observed states by task class ``(n_boxes, box)``: seeds 0–39 of the table."""
    by_class: dict[tuple[float, float], list[tuple[float, ...]]] = {}
    for seed in range(40):
        obs, _ = env.reset(seed=seed)
        by_class.setdefault((float(obs[4]), float(obs[5])), []).append(tuple(map(float, obs)))
    assert len(by_class) >= 3
    return by_class


def episode(n, state, seq, reward, demonstrated=True):
    return Episode(
        episode=n,
        state=state,
        decision="demonstrate" if demonstrated else "act",
        approved=None,
        proposal=None,
        executed=seq,
        reward=reward,
        success=reward > 0,
        decision_score=None,
        time_s=0.0,
    )


class Affine(gym.ObservationWrapper):
    """The table's observation with the continuous features in ``[-1, 3]`` instead of ``[0, 1]``."""

    def __init__(self, env, low=-1.0, high=3.0):
        super().__init__(env)
        self.lo, self.hi = low, high
        lows = np.array([low] * 4 + [0.0, 0.0])
        highs = np.array([high] * 4 + [1.0, 1.0])
        self.observation_space = gym.spaces.Box(lows, highs, dtype=np.float64)

    def observation(self, obs):
        out = np.array(obs, dtype=np.float64)
        out[CONTINUOUS] = self.lo + (self.hi - self.lo) * out[CONTINUOUS]
        return out


# ----------------------------------------------------------------- features
@pytest.mark.parametrize("scale", [0.5, 0.2])
def test_the_features_do_not_depend_on_the_units_the_space_declares(env, scale):
    settings = LearnerSettings(state_scale=scale)
    plain = InteractiveLearner(env, None, None, settings)
    wrapped_env = Affine(env)
    wrapped = InteractiveLearner(wrapped_env, None, None, settings)
    for seed in (0, 7):
        obs, _ = env.reset(seed=seed)
        other = wrapped_env.observation(obs)
        assert not np.allclose(other, obs)
        expected = torch.tensor(
            [scale * v for v in obs[:4]] + [float(obs[4]), float(obs[5])], dtype=torch.float64
        )
        assert torch.allclose(plain.features(obs), expected, rtol=0, atol=1e-15)
        assert torch.allclose(wrapped.features(other), expected, rtol=0, atol=1e-12)
    assert wrapped.features(other).dtype == torch.float64


def test_unbounded_and_empty_ranges_are_not_rescaled(env):
    # Feature 0 unbounded above, feature 1 unbounded below, feature 2 a point: only the
    # group's factor applies to them; feature 3 is measured in its range [2, 6].
    lows = np.array([0.0, -np.inf, 0.5, 2.0, 0.0, 0.0])
    highs = np.array([np.inf, 1.0, 0.5, 6.0, 1.0, 1.0])
    wrapper = gym.ObservationWrapper(env)
    wrapper.observation_space = gym.spaces.Box(lows, highs, dtype=np.float64)
    # The learner says which continuous features it cannot measure in a range.
    stated = r"features start_x, start_y, target_x: they are measured as they are, times"
    with pytest.warns(UserWarning, match=stated):
        learner = InteractiveLearner(wrapper, None, None, LearnerSettings())
    assert learner.unranged == ("start_x", "start_y", "target_x")
    obs = [0.4, 0.8, 0.5, 3.0, 1.0, 0.5]
    expected = torch.tensor([0.2, 0.4, 0.25, 0.125, 1.0, 0.5], dtype=torch.float64)
    assert torch.allclose(learner.features(obs), expected, rtol=0, atol=1e-15)


def test_an_unbounded_space_only_scales(env):
    wrapper = gym.ObservationWrapper(env)
    wrapper.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(6,), dtype=np.float64)
    with pytest.warns(UserWarning, match="no finite range"):
        learner = InteractiveLearner(wrapper, None, None, LearnerSettings())
    obs = [-3.0, 0.8, 10.0, 3.0, 1.0, 0.5]
    expected = torch.tensor([-1.5, 0.4, 5.0, 1.5, 1.0, 0.5], dtype=torch.float64)
    assert torch.equal(learner.features(obs), expected)


def test_a_space_without_bounds_only_scales(env):
    wrapper = gym.ObservationWrapper(env)
    wrapper.observation_space = gym.spaces.Space(shape=(6,))
    with pytest.warns(UserWarning, match="no finite range"):
        learner = InteractiveLearner(wrapper, None, None, LearnerSettings())
    obs = [-3.0, 0.8, 10.0, 3.0, 1.0, 0.5]
    expected = torch.tensor([-1.5, 0.4, 5.0, 1.5, 1.0, 0.5], dtype=torch.float64)
    assert torch.equal(learner.features(obs), expected)


def test_the_papers_features_are_the_observation(env):
    wrapped_env = Affine(env)
    learner = InteractiveLearner(wrapped_env, None, None, LearnerSettings.paper())
    obs = wrapped_env.observation(env.reset(seed=3)[0])
    assert torch.equal(learner.features(obs), torch.as_tensor(obs, dtype=torch.float64))
    assert torch.equal(learner.state_factors, torch.ones(6, dtype=torch.float64))
    # A nested observation is flattened in C order.
    nested = np.arange(6.0).reshape(2, 3)
    assert torch.equal(learner.features(nested), torch.arange(6.0, dtype=torch.float64))


def test_the_factors_are_the_groups_scale_over_the_range(env):
    learner = InteractiveLearner(Affine(env, 1.0, 5.0), None, None, LearnerSettings())
    assert torch.equal(
        learner.state_factors, torch.tensor([0.125] * 4 + [1.0, 1.0], dtype=torch.float64)
    )


def test_a_learner_builds_its_model_and_parts_from_its_settings(env):
    settings = LearnerSettings(
        success_lengthscale=0.3,
        failure_lengthscale=0.07,
        weighting="reduction",
        evidence=EvidenceSettings(confidence=1.5, lengthscale=0.3),
    )
    learner = InteractiveLearner(env, None, None, settings, seed=11)
    assert learner.settings is settings and learner.seed == 11
    assert learner.state_dim == 6 and learner.next_episode == 1
    assert learner.layout is env.unwrapped.state_layout
    assert learner.timings == {"simulation": 0.0, "model": 0.0, "teacher": 0.0}
    assert [p.name for p in learner.parts] == ["evidence"]
    assert learner.parts[0].settings == settings.evidence
    # A part sees a view of the learner, not the learner itself.
    view = PartView(
        learner.space, learner.layout, learner.state_dim, settings.q_max, learner.value_moments
    )
    assert all(p.learner == view for p in learner.parts)
    model = learner.model
    assert model.num_train == 0 and learner.positives.shape == (0, 6 + 2 * 3)
    fresh = learner.new_model()
    assert fresh is not model and fresh.num_train == 0
    assert fresh.weighting == "reduction"
    # Default settings when none are given.
    assert InteractiveLearner(env, None, None).settings == LearnerSettings()


# --------------------------------------------------------------- task class
def test_a_class_is_new_until_a_success_shares_its_context(env, states):
    (a, b, c, *_) = sorted(states)
    learner = InteractiveLearner(env, None, None, LearnerSettings())
    assert learner.context_names() == "context features n_boxes, box"
    first = learner.features(states[a][0])
    assert learner.in_new_task_class(first)  # no success at all yet
    learner.replay(
        [
            episode(1, states[a][0], LIFT, 0.8),
            episode(2, states[b][0], PUSH, -1.0),
            episode(3, states[c][0], LIFT, 0.7),
        ]
    )
    # Reference: the stored successes' context features.
    successes = {(s[4], s[5]) for s in (states[a][0], states[c][0])}
    for cls, group in states.items():
        for obs in group[:2]:
            assert learner.in_new_task_class(learner.features(obs)) is (cls not in successes)
    assert learner.in_new_task_class(learner.features(states[b][1]))  # only a failure there


def test_every_state_is_of_one_class_without_context_features(env, states):
    flat = gym.ObservationWrapper(env)
    flat.state_layout = StateLayout(continuous=tuple(range(6)))
    env_layout = env.unwrapped.state_layout
    try:
        env.unwrapped.state_layout = flat.state_layout
        learner = InteractiveLearner(flat, None, None, LearnerSettings())
    finally:
        env.unwrapped.state_layout = env_layout
    assert learner.layout.context == ()
    assert learner.context_names() == "context features"
    some = next(iter(states.values()))[0]
    assert not learner.in_new_task_class(learner.features(some))  # not even with no success


def test_the_papers_learner_without_a_layout_knows_one_class(env, states):
    env_layout = env.unwrapped.state_layout
    try:
        del env.unwrapped.state_layout
        learner = InteractiveLearner(env, None, None, LearnerSettings.paper())
    finally:
        env.unwrapped.state_layout = env_layout
    assert learner.layout is None
    assert learner.context_names() == "context features"
    some = next(iter(states.values()))[0]
    assert not learner.in_new_task_class(learner.features(some))


def test_unnamed_context_features_are_named_by_index(env):
    env_layout = env.unwrapped.state_layout
    try:
        env.unwrapped.state_layout = StateLayout(continuous=(0, 1, 2, 3), context=(4, 5))
        learner = InteractiveLearner(env, None, None, LearnerSettings())
    finally:
        env.unwrapped.state_layout = env_layout
    assert learner.context_names() == "context features state_4, state_5"


# ------------------------------------------------------------ candidate rows
def decoded(learner, X):
    return learner.space.decode(X[:, 0, learner.state_dim :])


def test_holds_primitive_finds_a_primitive_at_any_position(env, states):
    learner = InteractiveLearner(env, None, None, LearnerSettings())
    state = learner.features(next(iter(states.values()))[0])
    X = neighborhood_inputs(learner.space, state, PUSH)
    codes = X[:, 0, learner.state_dim :]
    space = learner.space
    seqs = decoded(learner, X)
    for primitives in (["push"], ["retract", "displace"], ["grasp"]):
        got = space.holds_primitive(codes, primitives)
        expected = [any(p in primitives for p in s.primitives) for s in seqs]
        assert 0 < sum(expected) < len(seqs)
        assert got.dtype == torch.bool and got.shape == (X.shape[0],)
        assert got.tolist() == expected
        assert space.holds_primitive(codes.float(), primitives).tolist() == expected
        # Any leading shape: the candidates' ``b x 1 x 2L`` as well.
        assert space.holds_primitive(X[:, :, learner.state_dim :], primitives).shape == (
            X.shape[0],
            1,
        )
    # Only the primitive ids count: some rows without a push hold a reference
    # whose id is the push's.
    L, push = space.max_length, float(space.primitives.index("push"))
    refs = codes[:, L:]
    decoy = (refs == push).any(-1) & ~torch.tensor(["push" in s.primitives for s in seqs])
    assert decoy.any() and not space.holds_primitive(codes, ["push"])[decoy].any()
    assert space.holds_primitive(codes[:0], ["push"]).shape == (0,)
    with pytest.raises(
        ValueError, match=r"^primitives \['fly'\] are not of the action space \(its primitives: "
    ):
        space.holds_primitive(codes, ["push", "fly"])


# ------------------------------------------------------------------- replay
def history(states, demonstrated):
    group = sorted(states)[0]
    return [
        episode(n, states[group][n % len(states[group])], LIFT, 0.8, demonstrated=d)
        for n, d in enumerate(demonstrated, start=1)
    ]


def test_replay_adds_the_demonstrations_to_a_counting_teacher(env, states):
    class Counting:
        def __init__(self, n):
            self.n_demonstrations = n

    eps = history(states, [True, False, True, True, False])
    teacher = Counting(4)
    learner = InteractiveLearner(env, teacher, None, LearnerSettings())
    learner.replay(eps[:2])
    assert teacher.n_demonstrations == 4 + 1
    learner.replay(eps[2:])
    assert teacher.n_demonstrations == 4 + 3
    assert learner.next_episode == 6 and learner.model.num_train == 5


def test_replay_leaves_a_teacher_that_does_not_count_alone(env, states):
    # No teacher at all (a learner that only plans), and one without the counter.
    learner = InteractiveLearner(env, None, None, LearnerSettings())
    learner.replay(history(states, [True, True]))
    assert learner.model.num_train == 2

    class Plain:
        pass

    teacher = Plain()
    other = InteractiveLearner(env, teacher, None, LearnerSettings())
    other.replay(history(states, [True]))
    assert not hasattr(teacher, "n_demonstrations")


# ------------------------------------------------------------------ timings
def test_recording_charges_its_time_to_the_model(env, states):
    learner = InteractiveLearner(env, None, None, LearnerSettings())
    state = learner.features(next(iter(states.values()))[0])
    learner.timings["model"] = 2.0  # time already spent
    t0 = time.perf_counter()
    learner.record(state, LIFT, 0.8)
    window = time.perf_counter() - t0
    spent = learner.timings["model"] - 2.0
    assert 0 <= spent <= window
    assert learner.model.num_train == 1
    assert torch.equal(
        learner.model.train_targets.reshape(-1), torch.tensor([0.8], dtype=torch.float64)
    )
