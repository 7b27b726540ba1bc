"""Answers replayed through envs that differ from the tabletop's: a faulty step, a 2-D state.

Written against the mutants that ``scripts/mutate.py experiments-replay`` left
alive. Each env is the real single-box env seen through a gymnasium wrapper
that changes one thing, as a task plugin might: a step whose info contradicts
its reward must be refused naming the episode and the step, and an
observation that is not flat must be stored flattened, as the learner stores it.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from ilrl.experiments import run as R
from ilrl.experiments.answers import AnswersError, episodes_from_answers
from ilrl.experiments.config import default_config

DEMO = "grasp:start_0 displace:target_0 retract:rest"
ROWS = [
    {"episode": "1", "decision": "demonstrate", "approved": "", "proposal": "", "executed": DEMO}
]


class SaysTheOpposite(gym.Wrapper):
    """Reports success where the reward says failure, and the other way round."""

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, {**info, "success": not info["success"]}


class Grid(gym.ObservationWrapper):
    """The same state as a 1 x n array."""

    def __init__(self, env):
        super().__init__(env)
        low, high = env.observation_space.low, env.observation_space.high
        self.observation_space = gym.spaces.Box(low[None, :], high[None, :], dtype=np.float64)

    def observation(self, observation):
        return np.asarray(observation, dtype=np.float64)[None, :]


@pytest.fixture
def env():
    env = R.make_env(default_config("single-box"))
    yield env
    env.close()


def test_a_step_whose_info_contradicts_its_reward_is_refused_naming_the_episode(env):
    with pytest.raises(AnswersError) as caught:
        episodes_from_answers(SaysTheOpposite(env), ROWS, seed=0)
    message = str(caught.value)
    assert message.startswith(f"episode 1: the env's step({DEMO}): the reward ")
    assert "disagrees with info['success']" in message and "\n" not in message


def test_a_state_that_is_not_flat_is_stored_flat(env):
    (flat,) = episodes_from_answers(env, ROWS, seed=0)
    (grid,) = episodes_from_answers(Grid(env), ROWS, seed=0)
    assert grid.state == flat.state and len(flat.state) == env.observation_space.shape[0]
    assert (grid.reward, grid.executed) == (flat.reward, flat.executed)
