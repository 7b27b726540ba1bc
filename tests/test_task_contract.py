"""The task contract the learner enforces (:mod:`ilrl.tasks.contract`): what it reads
through Gymnasium's wrappers, and its one-line refusals of an env that breaks the contract.
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

from ilrl.learner import InteractiveLearner, LearnerSettings
from ilrl.tasks import StateLayout
from ilrl.tasks.contract import (
    ContractError,
    action_space_of,
    demonstration_problem,
    env_attribute,
    info_problem,
    reset_problem,
    reward_problem,
    step_problem,
)
from ilrl.tasks.tabletop import PrimitiveLibrary, ScriptedTeacher
from ilrl.tasks.tabletop.plugin import EnvTable, make_env

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)


@pytest.fixture(scope="module")
def library():
    return PrimitiveLibrary.default()


@pytest.fixture
def env():
    env = make_env(EnvTable(max_boxes=1), max_length=6)
    yield env
    env.close()


def strip_time(ep):
    return dataclasses.replace(ep, time_s=0.0)


# ---------------------------------------------------------------- wrappers
def test_a_wrapped_tabletop_runs_through_the_learner_as_the_bare_one(env, library):
    """``RecordEpisodeStatistics`` around the tabletop: the same episodes, and its statistics."""
    bare = InteractiveLearner(env, ScriptedTeacher(library, seed=2), library, seed=5)
    expected = [strip_time(o.episode) for o in bare.run(4)]
    other = make_env(EnvTable(max_boxes=1), max_length=6)
    try:
        wrapped = gym.wrappers.RecordEpisodeStatistics(other)
        learner = InteractiveLearner(wrapped, ScriptedTeacher(library, seed=2), library, seed=5)
        assert learner.space is other.action_sequence_space
        assert learner.layout is other.state_layout
        outcomes = list(learner.run(4))
    finally:
        other.close()
    assert [strip_time(o.episode) for o in outcomes] == expected
    # Every episode is one step: the wrapper saw four episodes of length 1, with their rewards.
    assert list(wrapped.length_queue) == [1, 1, 1, 1]
    assert np.allclose(list(wrapped.return_queue), [e.reward for e in expected], rtol=0, atol=1e-12)
    assert all(o.info["episode"]["l"] == 1 for o in outcomes)
    assert "episode" not in outcomes[0].episode.metrics  # a dict is no metric


class Relabelled(gym.Wrapper):
    """Declares its own layout: the box's index as continuous, the rest as the env's."""

    def __init__(self, env):
        super().__init__(env)
        self.state_layout = StateLayout(continuous=(0, 1, 2, 3, 5), context=(4,))


def test_an_attribute_a_wrapper_declares_is_the_one_read(env):
    wrapped = Relabelled(env)
    assert env_attribute(wrapped, "state_layout") is wrapped.state_layout
    assert env_attribute(wrapped, "action_sequence_space") is env.action_sequence_space
    assert env_attribute(wrapped, "no_such_attribute") is None
    learner = InteractiveLearner(wrapped, None, None, LearnerSettings())
    assert learner.layout is wrapped.state_layout
    assert learner.state_factors.tolist() == [0.5] * 4 + [1.0, 0.5]


def test_a_missing_action_space_is_named_with_the_fix(env):
    class Bare(gym.Env):
        observation_space = env.observation_space
        action_space = env.action_space

    for candidate in (Bare(), gym.wrappers.RecordEpisodeStatistics(Bare())):
        with pytest.raises(TypeError) as caught:
            InteractiveLearner(candidate, None, None, LearnerSettings.paper())
        message = str(caught.value)
        assert message.startswith("Bare declares no action_sequence_space; declare it in the env's")
        assert "ActionSpace(primitives, references, max_length=max_length)" in message
        assert "\n" not in message
    wrong = Bare()
    wrong.action_sequence_space = ["grasp", "push"]
    with pytest.raises(TypeError, match="action_sequence_space must be an ilrl ActionSpace, got"):
        action_space_of(wrong)


# ---------------------------------------------------------- info and reward
OK = {"success": True, "collision": False, "work": 1.0}


@pytest.mark.parametrize(
    ("info", "problem"),
    [
        (OK, None),
        ({"success": np.bool_(False), "collision": np.bool_(False)}, None),
        ([("success", True)], "step must return info as a dict, got list"),
        ({"collision": False}, "info has no 'success': add it as a bool, whether the sequence"),
        ({"success": True}, "info has no 'collision': add it as a bool, whether it was unsafe"),
        ({"success": 1, "collision": False}, "info['success'] must be a bool (whether the"),
        ({"success": True, "collision": "no"}, "info['collision'] must be a bool (whether it"),
        ({"success": True, "collision": True}, "info says both success and collision"),
    ],
)
def test_the_info_contract(info, problem):
    found = info_problem(info)
    assert found == problem if problem is None else found.startswith(problem)


@pytest.mark.parametrize(
    ("success", "reward", "problem"),
    [
        (True, 0.4, None),
        (False, 0.0, None),
        (False, -1.0, None),
        (True, 0.0, "the reward 0 disagrees with info['success'] (success)"),
        (False, 0.2, "the reward 0.2 disagrees with info['success'] (no success)"),
        (True, float("inf"), "the reward must be finite, got inf"),
        (True, "0.5", "the reward must be a number, got '0.5' (str)"),
        (True, True, "the reward must be a number, got True (bool)"),
    ],
)
def test_the_reward_contract(success, reward, problem):
    found = reward_problem({"success": success, "collision": False}, reward)
    assert found == problem if problem is None else found.startswith(problem)
    assert step_problem({"success": success, "collision": False}, reward) == found


class Breaking(gym.Wrapper):
    """Changes the info or reward of every step."""

    def __init__(self, env, change):
        super().__init__(env)
        self.change = change

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        reward, info = self.change(reward, dict(info))
        return obs, reward, terminated, truncated, info


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda r, i: (r, {k: v for k, v in i.items() if k != "collision"}), "no 'collision'"),
        (lambda r, i: (r, {**i, "success": int(i["success"])}), "info['success'] must be a bool"),
        (lambda r, i: (-r, i), "disagrees with info['success'] (success)"),
    ],
)
def test_the_learner_stops_at_a_step_that_breaks_the_contract(env, library, change, message):
    learner = InteractiveLearner(
        Breaking(env, change), ScriptedTeacher(library, seed=0), library, seed=1
    )
    with pytest.raises(ContractError) as caught:
        learner.run_episode()
    text = str(caught.value)
    assert text.startswith("TabletopStackEnv.step(grasp:") and message in text
    assert text.endswith("(docs: the task contract)") and "\n" not in text
    assert learner.next_episode == 1  # nothing of the broken episode was kept


# ------------------------------------------------- teachers and resets (issue 29)
class Resetting(gym.Wrapper):
    """Returns ``result`` from every reset."""

    def __init__(self, env, result):
        super().__init__(env)
        self.result = result

    def reset(self, **kwargs):
        self.env.reset(**kwargs)
        return self.result


class Garbage:
    """A custom teacher whose answers are ``demonstration`` and ``answer``."""

    def __init__(self, demonstration, answer):
        self.demonstration, self.answer = demonstration, answer

    def demonstrate(self, env):
        return self.demonstration

    def judge(self, env, sequence):
        return self.answer


@pytest.mark.parametrize(
    ("demonstration", "problem"),
    [
        (None, "got NoneType None"),
        ("grasp:start_0", "got str 'grasp:start_0'"),
        (dataclasses.make_dataclass("D", ["trajectory"])([1, 2]), "got D"),
    ],
)
def test_a_teacher_that_demonstrates_garbage_is_named(env, library, demonstration, problem):
    learner = InteractiveLearner(env, Garbage(demonstration, True), library, seed=1)
    with pytest.raises(ContractError) as caught:
        learner.run_episode()  # the first episode has no experience: a demonstration
    text = str(caught.value)
    assert text.startswith("the teacher Garbage: demonstrate(env) must return a demonstration")
    assert problem in text and "\n" not in text and "'NoneType' object" not in text


@pytest.mark.parametrize(
    ("result", "problem"),
    [
        (None, "must return (observation, info), got NoneType None"),
        ((np.zeros(3),), "must return (observation, info)"),
        ((None, {}), "an observation of finite numbers"),
        ((np.array([np.nan]), {}), "an observation of finite numbers"),
        ((np.array([]), {}), "an observation of finite numbers"),
    ],
)
def test_an_env_whose_reset_returns_garbage_is_named(env, library, result, problem):
    found = reset_problem(result)
    assert found.startswith("reset(seed=...) must return") and problem in found
    learner = InteractiveLearner(
        Resetting(env, result), ScriptedTeacher(library, seed=0), library, seed=1
    )
    with pytest.raises(ContractError) as caught:
        learner.run_episode()
    text = str(caught.value)
    assert text.startswith("TabletopStackEnv: reset(seed=...) must return") and problem in text


def test_a_good_demonstration_passes(library):
    from ilrl.demonstrations import Demonstration
    from ilrl.motion import Trajectory

    traj = Trajectory(t=np.arange(3.0), hand=np.zeros((3, 3)), gripper=np.zeros(3, bool))
    assert demonstration_problem(Demonstration(traj)) is None
