"""Random tabletop workspaces (``plugin.random_workspace``): valid, reproducible, solvable."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)

from ilrl.actions import ActionSequence
from ilrl.tasks.tabletop.plugin import TASK, EnvTable, make_env, random_workspace
from ilrl.tasks.tabletop.teachers import ScriptedTeacher

GEOMETRY = ("obstacle_center", "obstacle_size", "obstacle_height", "store_a", "store_b")


def test_a_seed_gives_one_workspace_and_seeds_differ():
    assert random_workspace(7) == random_workspace(7)
    drawn = {tuple(sorted(random_workspace(s).items())) for s in range(50)}
    assert len(drawn) == 50


def test_every_workspace_passes_the_env_tables_validation_and_spreads_out():
    heights, widths, depths, centres = [], [], [], []
    for seed in range(300):
        ws = random_workspace(seed)
        assert set(ws) == set(GEOMETRY)
        table = EnvTable(**ws, max_boxes=3)  # raises for an invalid workspace
        (cx, cy), (w, d) = table.obstacle_center, table.obstacle_size
        assert 0.1 - 1e-3 <= cx - w / 2 and cx + w / 2 <= 0.9 + 1e-3
        assert 0.1 - 1e-3 <= cy - d / 2 and cy + d / 2 <= 0.9 + 1e-3
        assert w * d <= 0.16 + 1e-3
        heights.append(table.obstacle_height)
        widths.append(w)
        depths.append(d)
        centres.append((cx, cy))
    # Not one workspace in disguise: blocks and walls, low and tall, everywhere.
    assert min(heights) < 0.06 and max(heights) > 0.18
    aspect = np.array(widths) / np.array(depths)
    assert aspect.max() > 4 and aspect.min() < 0.25
    centres = np.array(centres)
    assert centres.min(0).max() < 0.25 and centres.max(0).min() > 0.75


@pytest.mark.parametrize("seed", [-1, 1.5, True, "3"])
def test_a_bad_seed_is_refused(seed):
    with pytest.raises(ValueError, match="workspace seed must be an integer >= 0"):
        random_workspace(seed)


def test_the_plugin_offers_the_generator_for_its_box_count():
    one = EnvTable(max_boxes=1)
    ws = TASK.random_workspace(3, one)
    assert ws == random_workspace(3, one)
    EnvTable(**ws, max_boxes=1)


def _teacher_plan_works(ws: dict, task_seeds) -> list[str]:
    env = make_env(EnvTable(**ws, max_boxes=3))
    teacher, problems = ScriptedTeacher(), []
    try:
        for seed in task_seeds:
            env.reset(seed=seed)
            plan = teacher.plan(env)
            info = env.unwrapped.simulate(plan)
            if not info["success"] or info["collision"] or info.get("collapsed"):
                problems.append(f"task {seed}: {plan}: {info['reason']}")
    finally:
        env.close()
    return problems


@pytest.mark.slow
def test_the_scripted_teachers_plan_solves_tasks_of_random_workspaces():
    # Physics, not the planner's model: every plan runs in PyBullet.
    for seed in range(8):
        assert _teacher_plan_works(random_workspace(seed), range(100 * seed, 100 * seed + 12)) == []


def test_a_push_does_not_run_through_the_boxes_in_storage():
    # Workspace 0: the straight path from this start to this target crosses
    # store_b, where the plan puts the top two boxes.
    ws = random_workspace(0)
    env = make_env(EnvTable(**ws, max_boxes=3))
    try:
        env.reset(seed=3)
        u = env.unwrapped
        assert (u.task.n_boxes, u.task.box_index) == (3, 0)
        plan = ScriptedTeacher().plan(env)
        assert "push:target_0" not in str(plan) and "displace:target_0" in str(plan)
        pushed = str(plan).replace("displace:target_0", "push:target_0")
        info = u.simulate(ActionSequence.parse(pushed))
        assert not info["success"]  # the pushed base sweeps the stored boxes away
        assert u.simulate(plan)["success"]
    finally:
        env.close()


def test_a_carried_box_passes_over_the_stored_stack_above_a_low_obstacle():
    # A 4.8 cm obstacle, lower than two stored boxes (10 cm): the carry height
    # clears the stored stack, so carrying the base past storage works.
    ws = random_workspace(17)
    assert ws["obstacle_height"] < 0.1
    assert _teacher_plan_works(ws, [17 * 1000 + 19]) == []
