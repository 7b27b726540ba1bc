from __future__ import annotations

import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)

import numpy as np
from _env_helpers import LIFT, tasks

from ilrl.motion import Trajectory
from ilrl.tasks.tabletop import ScriptedMotion, TabletopStackEnv


class NoisyMotion:
    """ScriptedMotion with a smooth random offset of a few millimetres, like a learned model."""

    def __init__(self, scale=0.004):
        self.inner = ScriptedMotion()
        self.scale = scale

    def generate(self, step, scene, rng):
        traj = self.inner.generate(step, scene, rng)
        n = len(traj)
        knots = rng.normal(0.0, self.scale, size=(4, 3))
        offset = np.stack(
            [np.interp(np.linspace(0, 3, n), np.arange(4), knots[:, j]) for j in range(3)], 1
        )
        offset -= offset[0]  # start where the hand is
        return Trajectory(traj.t, traj.hand + offset, traj.gripper, traj.references)


def test_a_noisy_motion_model_still_relocates_a_box():
    env = TabletopStackEnv(motion_model=NoisyMotion())
    for _ in tasks(env, 5, n_boxes=1, first_seed=50):
        info = env.simulate(LIFT)
        assert info["success"], info["reason"]
    env.close()


class Wild:
    """A broken model: it wanders far outside the workspace for a long time."""

    def generate(self, step, scene, rng):
        t = np.linspace(0.0, 100.0, 50)
        hand = scene.hand + np.outer(np.sin(t), [5.0, -5.0, 3.0])
        return Trajectory(t, hand, np.ones(50, dtype=bool), scene.references)


def test_a_broken_motion_model_fails_the_episode_without_hanging():
    env = TabletopStackEnv(motion_model=Wild())
    env.reset(seed=0, options={"n_boxes": 1})
    _, reward, terminated, _, info = env.step("grasp:start_0 displace:target_0")
    assert terminated and reward <= 0.0 and not info["success"]
    assert any("cut" in e for e in info["events"])
    # The hand was kept near the workspace.
    assert np.abs(info["trajectory"].hand[:, :2]).max() < 1.5
    env.close()


def test_trajectory_records_the_hand_and_gripper():
    env = TabletopStackEnv()
    env.reset(seed=1, options={"n_boxes": 1})
    info = env.simulate(LIFT)
    traj = info["trajectory"]
    assert np.all(np.diff(traj.t) > 0)
    refs = env.reference_positions()
    np.testing.assert_allclose(traj.hand[0], refs["rest"], atol=1e-3)
    np.testing.assert_allclose(traj.hand[-1], refs["rest"], atol=5e-3)
    # Closed while carrying: the closing happens at start_0, the opening at target_0.
    closed = np.flatnonzero(traj.gripper)
    np.testing.assert_allclose(traj.hand[closed[0]], refs["start_0"], atol=5e-3)
    np.testing.assert_allclose(traj.hand[closed[-1]], refs["target_0"], atol=5e-3)
    env.close()
