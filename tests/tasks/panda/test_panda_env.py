"""PandaShelfEnv's Gymnasium side: the env checker, spaces, options, determinism, rendering."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)
import gymnasium as gym
from gymnasium.utils.env_checker import check_env, data_equivalence

import ilrl.tasks.panda
from ilrl.actions import ActionSequence
from ilrl.tasks import StateLayout
from ilrl.tasks.panda import FEATURES, PRIMITIVES, REFERENCES, PandaShelfEnv
from ilrl.tasks.tabletop.env import STATE_LAYOUT as TABLETOP_LAYOUT
from ilrl.tasks.tabletop.vocabulary import PRIMITIVES as TABLETOP_PRIMITIVES


def test_check_env_passes():
    env = gym.make("ilrl/PandaShelf-v0", render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


def test_the_vocabulary_and_the_layout_are_its_own():
    assert len(PRIMITIVES) >= 5 and set(PRIMITIVES) - set(TABLETOP_PRIMITIVES) >= {
        "reach",
        "place",
        "drop",
    }
    assert REFERENCES == ("item", "pad", "bin", "shelf", "rest")
    env = PandaShelfEnv()
    layout = env.state_layout
    assert isinstance(layout, StateLayout)
    assert layout.feature_names == FEATURES == ("fragile", "distance", "bearing")
    assert layout.context == (0,) and layout.continuous == (1, 2)  # context first
    assert layout.feature_names != TABLETOP_LAYOUT.feature_names
    box = env.observation_space
    np.testing.assert_allclose(box.low, [0, 0.46, -0.45])
    np.testing.assert_allclose(box.high, [1, 0.84, 0.45])
    fragile = set()
    for seed in range(200):
        obs, info = env.reset(seed=seed)
        assert box.contains(obs)
        fragile.add(obs[0])
        task = info["task"]
        assert np.hypot(*task.xy) == pytest.approx(task.distance)
        # Items lie off the pad (the bearings do not meet): a segment's end tells them apart.
        assert np.linalg.norm(task.xy - np.asarray(env.layout.pad)) > 0.12
    assert fragile == {0.0, 1.0}
    env.close()


def test_reference_points_follow_the_item_and_the_layout(env):
    env.reset(seed=0, options={"fragile": False, "distance": 0.6, "bearing": 0.3})
    refs = env.reference_positions()
    assert set(refs) == set(REFERENCES)
    np.testing.assert_allclose(refs["item"][:2], [0.6 * np.cos(0.3), 0.6 * np.sin(0.3)])
    np.testing.assert_allclose(refs["rest"], env.rest)
    g = env.layout
    assert refs["shelf"][2] == pytest.approx(g.shelf_height + 0.5 * g.item_size)
    assert refs["shelf"][1] == pytest.approx(g.wall_y + g.slot_depth)


def test_same_seed_same_episode_and_one_step_per_episode(env):
    def episode(seed):
        obs, _ = env.reset(seed=seed)
        return obs, *env.step("reach:item place:pad grasp:pad drop:bin retract:rest")

    first = episode(11)
    episode(3)
    second = episode(11)
    assert data_equivalence(first[:5], second[:5], exact=True)
    assert first[3] is True and first[4] is False
    with pytest.raises(RuntimeError, match="reset"):
        env.step("grasp:item")


def test_simulate_leaves_the_episode_and_repeats_exactly(env):
    env.reset(seed=4, options={"fragile": True, "distance": 0.55, "bearing": 0.1})
    a = env.simulate("grasp:item place:shelf retract:rest")
    b = env.simulate("grasp:item drop:shelf retract:rest")
    c = env.simulate("grasp:item place:shelf retract:rest")
    np.testing.assert_array_equal(a["item_position"], c["item_position"])
    assert a["reward"] == c["reward"] and a["success"] and not b["success"]
    _, reward, *_ = env.step("grasp:item place:shelf retract:rest")
    assert reward == a["reward"]


def test_actions_by_array_text_and_sequence_agree(env):
    env.reset(seed=5, options={"fragile": False, "distance": 0.5, "bearing": 0.0})
    seq = ActionSequence.parse("grasp:item drop:bin retract:rest")
    array = env.action_space.to_array(seq)
    assert env.action_space.contains(array)
    rewards = [env.simulate(a)["reward"] for a in (seq, str(seq), array)]
    assert rewards[0] == rewards[1] == rewards[2] > 0
    with pytest.raises(ValueError, match="unknown reference"):
        env.simulate("grasp:table")
    with pytest.raises(ValueError, match="unknown primitive"):
        env.simulate("push:item")


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"colour": 1}, "unknown reset option"),
        ({"fragile": 1}, "must be a bool"),
        ({"distance": 0.2}, "must lie in"),
        ({"bearing": "left"}, "must be a number"),
        ({"distance": float("nan")}, "must lie in"),
        ({"distance": 0.684, "bearing": -0.6}, "must lie in"),
    ],
)
def test_reset_options_are_validated(env, options, match):
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=options)


def test_bad_construction_arguments_are_named():
    with pytest.raises(ValueError, match="render_mode"):
        PandaShelfEnv(render_mode="human")
    with pytest.raises(ValueError, match="render_size"):
        PandaShelfEnv(render_size=(0, 10))
    with pytest.raises(ValueError, match="travel_height"):
        PandaShelfEnv(travel_height=0.2)


def test_render_shows_the_arm_and_the_item_from_a_perspective_camera():
    env = PandaShelfEnv(render_mode="rgb_array", render_size=(160, 120))
    env.reset(seed=0, options={"fragile": True, "distance": 0.6, "bearing": 0.2})
    start = env.render()
    assert start.shape == (120, 160, 3) and start.dtype == np.uint8
    assert start.std() > 10  # a scene, not a blank
    # The fragile item is pink: some pixels are, where nothing else is.
    r, g, b = (start[..., k].astype(int) for k in range(3))
    assert ((r > 180) & (g < 120) & (b > 100)).sum() > 5
    _, _, _, _, info = env.step("grasp:item place:shelf retract:rest")
    frames = env.frames(info, every=4)
    assert len(frames) >= 5
    # The arm moves between frames: images differ.
    assert max(np.abs(f.astype(int) - start.astype(int)).mean() for f in frames) > 1.0
    assert PandaShelfEnv().render() is None  # no render mode, no image
    env.close()


def test_closed_env_refuses_and_close_is_idempotent():
    env = PandaShelfEnv()
    env.close()
    env.close()
    with pytest.raises(RuntimeError, match="closed"):
        env.reset(seed=0)


def test_the_package_is_lazy():
    assert "ilrl/PandaShelf-v0" in gym.registry
    assert "TASK" in dir(ilrl.tasks.panda)
    with pytest.raises(AttributeError):
        ilrl.tasks.panda.nothing  # noqa: B018
