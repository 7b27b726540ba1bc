"""The task's physical facts, produced by the simulation (docs: The method, the tabletop task).

Each fact is checked over 20 random start/target pairs with the default
motion profile; nothing in the code forces these outcomes.
"""

from __future__ import annotations

import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)
from _env_helpers import LIFT, PUSH, SPLIT, tasks

N = 20
CLEAR = 0.03  # m between the pushed box's path and the obstacle


def clear_path(env):
    return lambda task: env.config.path_gap(task.start_world, task.target_world) > CLEAR


def blocked_path(env):
    return lambda task: env.config.path_gap(task.start_world, task.target_world) < -0.02


pytestmark = pytest.mark.slow


@pytest.mark.parametrize("sequence", [LIFT, PUSH], ids=["displaced", "pushed"])
def test_three_stacked_boxes_moved_at_once_collapse(env, sequence):
    for _ in tasks(env, N, n_boxes=3, where=clear_path(env)):
        info = env.simulate(sequence)
        assert info["collapsed"] and not info["success"], info["reason"]


@pytest.mark.parametrize("sequence", [LIFT, PUSH], ids=["displaced", "pushed"])
def test_two_stacked_boxes_arrive_intact(env, sequence):
    for _ in tasks(env, N, n_boxes=2, where=clear_path(env), first_seed=100):
        info = env.simulate(sequence)
        assert info["success"] and not info["collapsed"] and not info["collision"], info["reason"]


def test_split_strategy_relocates_three_boxes(env):
    for _ in tasks(env, N, n_boxes=3, first_seed=200):
        info = env.simulate(SPLIT)
        assert info["success"] and not info["collapsed"] and 0 < info["reward"] < 1, info


def test_one_box_pushed_on_a_clear_path_succeeds_with_less_work_than_lifted(env):
    for _ in tasks(env, N, n_boxes=1, where=clear_path(env), first_seed=300):
        pushed = env.simulate(PUSH)
        lifted = env.simulate(LIFT)
        assert pushed["success"] and lifted["success"]
        assert pushed["work"] < lifted["work"] and pushed["reward"] > lifted["reward"]


def test_one_box_pushed_through_the_obstacle_collides_lifted_over_succeeds(env):
    for _ in tasks(env, N, n_boxes=1, where=blocked_path(env), first_seed=400):
        pushed = env.simulate(PUSH)
        assert pushed["collision"] and pushed["reward"] == -1.0
        assert pushed["steps_run"] == 2 and pushed["collision_step"] == 1
        lifted = env.simulate(LIFT)
        assert lifted["success"] and not lifted["collision"], lifted["reason"]


def test_upper_boxes_only_leave_the_stub(env):
    # Move the top two of three boxes; the base stays at the start.
    for _ in tasks(env, N // 2, n_boxes=3, box_index=1, first_seed=500):
        info = env.simulate("grasp:start_1 displace:target_0 retract:rest")
        assert info["success"], info["reason"]
        assert env.simulate(SPLIT)["success"] is False  # base moved too


def test_carrying_below_the_obstacle_height_collides():
    from ilrl.tasks.tabletop import ScriptedMotion, TabletopStackEnv

    low = TabletopStackEnv(motion_model=ScriptedMotion(travel_margin=-0.1))
    for _ in tasks(low, N // 2, n_boxes=1, where=blocked_path(low), first_seed=600):
        info = low.simulate(LIFT)
        assert info["collision"] and info["reward"] == -1.0
    low.close()
