from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)

from ilrl.tasks.tabletop import StackTask, TaskConfig


def test_world_and_normalised_coordinates_invert():
    c = TaskConfig()
    uv = np.array([[0.0, 0.0], [1.0, 1.0], [0.25, 0.7]])
    np.testing.assert_allclose(c.to_normalised(c.to_world(uv)), uv)
    np.testing.assert_allclose(c.to_world((0.0, 0.0)), c.workspace_origin)
    lo, hi = c.obstacle_bounds
    np.testing.assert_allclose(c.to_normalised(lo), [0.4, 0.4])
    np.testing.assert_allclose(c.to_normalised(hi), [0.6, 0.6])


def test_sampled_tasks_keep_clear_of_obstacle_storage_and_each_other():
    task = StackTask()
    c = task.config
    rng = np.random.default_rng(0)
    for _ in range(300):
        params = task.sample(rng)
        assert 1 <= params.n_boxes <= 3 and 0 <= params.box_index < params.n_boxes
        for xy in (params.start_world, params.target_world):
            assert c.obstacle_gap(xy) >= c.keep_out
            for store in task.storage_world.values():
                assert np.max(np.abs(xy - store)) >= c.box_size
        assert np.hypot(*(params.start - params.target)) >= c.min_distance


def test_configurable_obstacle_and_storage():
    c = TaskConfig(obstacle_center=(0.3, 0.6), obstacle_size=(0.1, 0.3), obstacle_height=0.05)
    lo, hi = c.obstacle_bounds
    np.testing.assert_allclose(c.to_normalised(lo), [0.25, 0.45])
    np.testing.assert_allclose(c.to_normalised(hi), [0.35, 0.75])
    # A carried box passes over the obstacle and over the two boxes a split of
    # three puts into storage (10 cm), whichever is taller.
    assert c.clearance_height == pytest.approx(0.1 + c.clearance_margin)
    one = TaskConfig(max_boxes=1, obstacle_height=0.05)
    assert one.clearance_height == pytest.approx(0.05 + one.clearance_margin)
    tall = TaskConfig(obstacle_height=0.2)
    assert tall.clearance_height == pytest.approx(0.2 + tall.clearance_margin)
    task = StackTask(TaskConfig(storage=((0.2, 0.1), (0.8, 0.1))))
    np.testing.assert_allclose(
        task.reference_positions(task.sample(np.random.default_rng(1)))["store_b_1"],
        [*task.config.to_world((0.8, 0.1)), 1.5 * task.config.box_size],
    )
    with pytest.raises(ValueError, match="max_boxes"):
        TaskConfig(max_boxes=4)


def test_reward_scale():
    task = StackTask()
    assert task.reward(True, True, 0.1) == -1.0
    assert task.reward(False, False, 0.1) == 0.0
    assert task.reward(True, False, 0.0) == 1.0
    assert task.reward(True, False, task.config.work_scale) == pytest.approx(0.5)
    rewards = [task.reward(True, False, w) for w in (0.1, 1.0, 10.0, 1e6)]
    assert all(0 < r < 1 for r in rewards) and rewards == sorted(rewards, reverse=True)


def test_evaluate_success_and_failures():
    task = StackTask()
    c = task.config
    params = task.sample(np.random.default_rng(2), {"n_boxes": 3, "box_index": 1})
    up = np.tile([0.0, 0.0, 0.0, 1.0], (3, 1))
    positions = np.array(
        [
            [*params.start_world, c.level_height(0)],
            [*params.target_world, c.level_height(0)],
            [*params.target_world, c.level_height(1)],
        ]
    )
    assert task.evaluate(params, positions, up).success
    assert not task.evaluate(params, positions, up, held={2}).success
    swapped = positions[[0, 2, 1]]  # order within the moved part does not matter
    assert task.evaluate(params, swapped, up).success
    floating = positions.copy()
    floating[2, 2] += 0.03
    assert "stack" in task.evaluate(params, floating, up).reason
    toppled = up.copy()
    toppled[2] = [np.sin(np.pi / 4), 0.0, 0.0, np.cos(np.pi / 4)]  # 90° about x
    out = task.evaluate(params, positions, toppled)
    assert out.collapsed and not out.success
    base_moved = positions.copy()
    base_moved[:, :2] = params.target_world
    base_moved[:, 2] = [c.level_height(i) for i in range(3)]
    assert "below" in task.evaluate(params, base_moved, up).reason


def test_path_gap_detects_crossings():
    c = TaskConfig()
    assert c.path_gap(c.to_world((0.1, 0.5)), c.to_world((0.9, 0.5))) < 0
    assert c.path_gap(c.to_world((0.1, 0.1)), c.to_world((0.9, 0.1))) > 0.1


def test_bullet_sim_bodies_state_and_close():
    from ilrl.tasks.tabletop import BulletSim

    sim = BulletSim()
    sim.add_box("floor", (1, 1, 0.01), (0, 0, -0.01))
    sim.add_box("cube", (0.02, 0.02, 0.02), (0, 0, 0.5), mass=0.1)
    with pytest.raises(ValueError, match="exists"):
        sim.add_box("cube", (0.02, 0.02, 0.02), (0, 0, 0.5))
    with pytest.raises(KeyError, match="no body named"):
        sim.body("sphere")
    state = sim.save_state()
    sim.step(60)
    assert sim.pose("cube")[0][2] < 0.5
    sim.restore_state(state)
    assert sim.pose("cube")[0][2] == pytest.approx(0.5)
    image = sim.render_top_down((0, 0, 0), 0.5, 32, 24)
    assert image.shape == (24, 32, 3)
    sim.close()
    sim.close()
    assert sim.closed
    with pytest.raises(RuntimeError, match="closed"):
        sim.step()


def test_inadmissible_explains():
    task = StackTask()
    assert task.inadmissible((0.2, 0.2)) is None
    assert "obstacle" in task.inadmissible((0.5, 0.5))
    assert "store_a" in task.inadmissible(task.config.storage[0])
    assert "start" in task.inadmissible((0.2, 0.2), start=(0.21, 0.2))
