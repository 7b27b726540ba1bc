from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)
import gymnasium as gym
from _env_helpers import LIFT, PUSH, SPLIT
from gymnasium.utils.env_checker import check_env, data_equivalence

import ilrl.tasks.tabletop
from ilrl.actions import ActionSequence, ActionSpace
from ilrl.motion import MotionModel, Trajectory
from ilrl.tasks.spaces import SequenceSpace
from ilrl.tasks.tabletop import TabletopStackEnv
from ilrl.tasks.tabletop.vocabulary import REFERENCES


def test_check_env_passes_for_both_registered_envs():
    for env_id in ("ilrl/TabletopStack-v0", "ilrl/TabletopSingleBox-v0"):
        env = gym.make(env_id, render_mode="rgb_array")
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env.unwrapped)
        env.close()


def test_registration_and_single_box_variant():
    assert "ilrl/TabletopStack-v0" in gym.registry
    env = gym.make("ilrl/TabletopSingleBox-v0")
    obs, info = env.reset(seed=0)
    assert info["task"].n_boxes == 1 and obs[4] == 0.0 and obs[5] == 0.0
    assert isinstance(env.unwrapped.action_sequence_space, ActionSpace)
    env.close()
    assert ilrl.tasks.tabletop.TabletopStackEnv is TabletopStackEnv


def test_same_seed_same_episode_to_the_last_float(env):
    def episode(seed, seq):
        obs, _ = env.reset(seed=seed)
        obs2, reward, terminated, truncated, info = env.step(seq)
        return obs, obs2, reward, terminated, truncated, info

    first = episode(11, SPLIT)
    env.reset(seed=3)
    env.step(PUSH)  # something different in between
    second = episode(11, SPLIT)
    assert data_equivalence(first, second, exact=True)
    assert first[5]["work"] == second[5]["work"]
    assert first[3] is True and first[4] is False


def test_simulate_leaves_the_episode_alone_and_predicts_step(env):
    obs, _ = env.reset(seed=4, options={"n_boxes": 3, "box_index": 0})
    task = env.task
    first = env.simulate(SPLIT)
    env.simulate("grasp:start_0 push:store_b_0")
    again = env.simulate(SPLIT)
    assert data_equivalence(first, again, exact=True)
    assert np.array_equal(env.state, obs) and env.task == task
    _, reward, *_, info = env.step(SPLIT)
    assert data_equivalence(first, info, exact=True) and reward == first["reward"]
    # After the step, simulate still runs from the task's initial scene and
    # leaves the final poses of the episode as they were.
    poses = env.sim.client.getBasePositionAndOrientation(env.boxes[0])
    assert data_equivalence(env.simulate(SPLIT), first, exact=True)
    assert env.sim.client.getBasePositionAndOrientation(env.boxes[0]) == poses
    with pytest.raises(RuntimeError, match="reset"):
        env.step(SPLIT)


def test_close_twice_is_safe_and_closed_env_refuses():
    env = TabletopStackEnv()
    env.reset(seed=0)
    env.close()
    env.close()
    with pytest.raises(RuntimeError, match="closed"):
        env.reset(seed=0)


def test_observation_scaling_task_and_references(env):
    obs, info = env.reset(
        seed=0, options={"start": (0.2, 0.3), "target": (0.8, 0.2), "n_boxes": 3, "box_index": 1}
    )
    assert env.observation_space.contains(obs)
    np.testing.assert_array_equal(obs, [0.2, 0.3, 0.8, 0.2, 1.0, 0.5])
    task = env.task
    assert task == info["task"] and task.n_boxes == 3 and task.box_index == 1
    np.testing.assert_allclose(task.start_world, env.config.to_world((0.2, 0.3)))
    refs = env.reference_positions()
    assert tuple(refs) == REFERENCES
    w = env.config.box_size
    np.testing.assert_allclose(refs["start_2"], [*task.start_world, 2.5 * w])
    np.testing.assert_allclose(refs["target_0"][:2], task.target_world)
    refs["start_0"][0] = 99.0  # a copy
    assert env.reference_positions()["start_0"][0] != 99.0


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"colour": 1}, "unknown reset option"),
        ({"n_boxes": 4}, "n_boxes"),
        ({"n_boxes": 0}, "n_boxes"),
        ({"n_boxes": 2, "box_index": 2}, "box_index"),
        ({"n_boxes": 1.5}, "must be an int"),
        ({"start": (0.5, 0.5)}, "obstacle"),
        ({"start": (1.2, 0.5)}, r"\[0, 1\]"),
        ({"start": (0.1, 0.2, 0.3)}, "two finite numbers"),
        ({"target": (0.1, 0.9)}, "storage"),
        ({"start": (0.2, 0.2), "target": (0.21, 0.2)}, "overlaps the start"),
    ],
)
def test_reset_options_are_validated(env, options, match):
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=options)


def test_action_forms_and_errors(env):
    space = env.action_space
    assert isinstance(space, SequenceSpace)
    seq = ActionSequence.parse(LIFT)
    array = space.to_array(seq)
    assert space.contains(array) and space.to_sequence(array) == seq
    # The space itself takes every action form the env does.
    assert space.to_sequence(LIFT) == space.to_sequence(seq) == seq
    with pytest.raises(ValueError, match="unknown primitive 'jump'"):
        space.to_sequence(ActionSequence.parse("jump:rest"))
    with pytest.raises(ValueError, match="malformed step"):
        space.to_sequence("grasp")
    assert list(array[:4]) == [1, 2, 4, 0] and array[12] == 1 and array[14] == 13
    for _ in range(50):
        assert isinstance(space.to_sequence(space.sample()), ActionSequence)
    for kwargs in ({"mask": np.ones(space.shape, dtype=np.int8)}, {"probability": 0.5}):
        with pytest.raises(ValueError, match="takes no mask or probability: masking"):
            space.sample(**kwargs)
    env.reset(seed=1, options={"n_boxes": 1})
    by_array = env.simulate(array)
    assert data_equivalence(by_array, env.simulate(LIFT), exact=True)
    with pytest.raises(ValueError, match="shape"):
        env.step(array[:-1])
    bad = array.copy()
    bad[0] = 7
    with pytest.raises(ValueError, match="not a valid primitive"):
        env.step(bad)
    bad = array.copy()
    bad[1] = 0  # padding before a step
    with pytest.raises(ValueError, match="padding"):
        env.step(bad)
    with pytest.raises(ValueError, match="unknown primitive"):
        env.step(ActionSequence.parse("jump:start_0"))
    with pytest.raises(ValueError, match="unknown reference"):
        env.step("grasp:moon_0")
    with pytest.raises(ValueError, match="integer"):
        env.step(array + 0.5)
    with pytest.raises(ValueError, match="max_length"):
        env.step(" ".join(["retract:rest"] * 13))
    with pytest.raises(ValueError, match="malformed step"):
        env.step("grasp start_0")


@pytest.mark.parametrize(
    ("sequence", "event"),
    [
        ("grasp:store_b_0 displace:target_0 retract:rest", "closed on nothing"),
        ("push:target_0 retract:rest", "holds nothing"),
        ("displace:target_2", "holds nothing"),
        ("retract:rest", None),
        ("grasp:start_0", None),
    ],
)
def test_senseless_sequences_fail_with_an_explanation(env, sequence, event):
    env.reset(seed=2, options={"n_boxes": 1, "start": (0.2, 0.2), "target": (0.25, 0.7)})
    _, reward, terminated, _, info = env.step(sequence)
    assert terminated and reward == 0.0 and not info["success"] and not info["collision"]
    assert info["reason"] != "success"
    if event is not None:
        assert any(event in e for e in info["events"])


def test_info_contents(env):
    env.reset(seed=0, options={"n_boxes": 2, "box_index": 0})
    info = env.simulate(LIFT)
    assert info["success"] and 0 < info["reward"] < 1 and info["work"] > 0
    assert info["box_positions"].shape == (2, 3) and info["box_orientations"].shape == (2, 4)
    traj = info["trajectory"]
    assert isinstance(traj, Trajectory) and tuple(traj.references) == REFERENCES
    assert traj.gripper.any() and not traj.gripper[0] and not traj.gripper[-1]
    assert info["sequence"] == ActionSequence.parse(LIFT) and info["steps_run"] == 3
    assert env.task_model.reward(True, False, info["work"]) == info["reward"]


def test_custom_motion_model_is_used(env):
    calls = []

    class Recording:
        def __init__(self, inner):
            self.inner = inner

        def generate(self, step, scene, rng):
            calls.append((step, scene.holding))
            return self.inner.generate(step, scene, rng)

    custom = TabletopStackEnv(motion_model=Recording(env.motion_model), max_boxes=2)
    assert isinstance(custom.motion_model, MotionModel)
    custom.reset(seed=0, options={"n_boxes": 2, "box_index": 0})
    custom.step(LIFT)
    assert [h for _, h in calls] == [0, 2, 0]
    custom.close()
    with pytest.raises(TypeError, match="MotionModel"):
        TabletopStackEnv(motion_model=object())


def test_render_top_down(env):
    assert env.render() is None
    e = TabletopStackEnv(render_mode="rgb_array", render_size=(64, 48))
    e.reset(seed=0)
    image = e.render()
    assert image.shape == (48, 64, 3) and image.dtype == np.uint8
    assert image.std() > 0
    e.close()


def test_scene_matches_what_the_executor_gives_the_motion_model(env):
    seen = []

    class First:
        def generate(self, step, scene, rng):
            seen.append(scene)
            return env.motion_model.generate(step, scene, rng)

    custom = TabletopStackEnv(motion_model=First())
    custom.reset(seed=3)
    custom.simulate("retract:rest")
    expected = custom.scene()
    got = seen[0]
    assert got.holding == 0 and got.clearance_height == expected.clearance_height
    np.testing.assert_allclose(got.hand, expected.hand, atol=2e-3)  # the hand settles a little
    assert all(np.array_equal(got.references[k], v) for k, v in expected.references.items())
    assert custom.task_model.path_clear(custom.task) == (
        custom.config.path_gap(custom.task.start_world, custom.task.target_world)
        > custom.config.keep_out
    )
    custom.close()
