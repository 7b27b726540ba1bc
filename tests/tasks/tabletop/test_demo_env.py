"""Teachers and the library against the real PyBullet environment (``ilrl.tasks.tabletop``).

Skipped where the environment is not installed (it needs the ``sim`` extra).
"""

from __future__ import annotations

import io

import numpy as np
import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)
pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)
from ilrl.actions import ActionSequence
from ilrl.tasks import tabletop as envs
from ilrl.tasks.tabletop import PrimitiveLibrary, ScriptedTeacher, TerminalTeacher

KINDS = [(1, 0), (2, 0), (2, 1), (3, 0), (3, 1), (3, 2)]
S = ActionSequence.parse
# Normalised workspace positions: a path along the front edge, and one across the obstacle.
CLEAR = {"start": (0.15, 0.12), "target": (0.85, 0.12)}
BLOCKED = {"start": (0.15, 0.5), "target": (0.85, 0.5)}


@pytest.fixture(scope="module")
def env():
    e = envs.TabletopStackEnv()
    yield e
    e.close()


@pytest.fixture(scope="module")
def library_env(library):
    e = envs.TabletopStackEnv(motion_model=library)
    yield e
    e.close()


def outcomes(env, teacher, kind, n, seed):
    out = []
    for i in range(n):
        env.reset(seed=seed + i, options={"n_boxes": kind[0], "box_index": kind[1]})
        plan = teacher.plan(env)
        out.append((plan, env.unwrapped.simulate(plan)))
    return out


@pytest.mark.parametrize("kind", KINDS)
def test_plans_succeed_in_the_real_env(env, kind):
    teacher = ScriptedTeacher()
    results = outcomes(env, teacher, kind, 20, seed=1000 * kind[0] + 100 * kind[1])
    failures = [(str(p), i["reason"]) for p, i in results if not i["success"] or i["collision"]]
    assert not failures
    if kind[1] == 0:
        # Both pushing and lifting plans occur over random tasks, and they work.
        assert {("push" in p.primitives) for p, _ in results} == {True, False}


def test_plans_succeed_when_the_library_moves_the_robot(library_env):
    teacher = ScriptedTeacher()
    for kind in KINDS:
        for plan, info in outcomes(library_env, teacher, kind, 3, seed=77):
            assert info["success"] and not info["collision"], (kind, str(plan), info["reason"])


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_many_plans_succeed_when_the_library_moves_the_robot(library_env, kind):
    teacher = ScriptedTeacher()
    for plan, info in outcomes(library_env, teacher, kind, 20, seed=500):
        assert info["success"] and not info["collision"], (kind, str(plan), info["reason"])


def test_judge_in_the_real_env(env):
    teacher = ScriptedTeacher()
    env.reset(seed=1, options={"n_boxes": 1, "box_index": 0, **BLOCKED})
    plan = teacher.plan(env)
    assert plan == S("grasp:start_0 displace:target_0 retract:rest")
    assert teacher.judge(env, plan)
    push = S("grasp:start_0 push:target_0 retract:rest")
    assert env.unwrapped.simulate(push)["collision"]
    assert not teacher.judge(env, push)
    env.reset(seed=2, options={"n_boxes": 1, "box_index": 0, **CLEAR})
    assert teacher.plan(env) == push and teacher.judge(env, push)
    env.reset(seed=3, options={"n_boxes": 3, "box_index": 0, **CLEAR})
    assert not teacher.judge(env, push)  # three boxes at once collapse
    assert teacher.judge(env, teacher.plan(env))


def test_demonstrations_of_real_tasks_segment_back(env, library):
    teacher = ScriptedTeacher(seed=4)
    for i in range(24):
        kind = KINDS[i % len(KINDS)]
        env.reset(seed=4000 + i, options={"n_boxes": kind[0], "box_index": kind[1]})
        demo = teacher.demonstrate(env)
        assert demo.metadata["task"]["n_boxes"] == kind[0]
        refs = env.unwrapped.reference_positions()
        assert np.allclose(demo.trajectory.hand[0], refs["rest"])
        assert library.segment(demo.trajectory) == demo.intended


def test_executed_trajectories_segment_back(env, library_env, library):
    # What the simulated hand actually did, for both motion models, reads as what it ran.
    teacher = ScriptedTeacher()
    for e in (env, library_env):
        for kind in ((1, 0), (3, 0), (3, 2)):
            for plan, info in outcomes(e, teacher, kind, 2, seed=60):
                assert library.segment(info["trajectory"]) == plan


def test_terminal_teacher_shows_the_real_task(env, library):
    env.reset(seed=5, options={"n_boxes": 2, "box_index": 1, **CLEAR})
    out = io.StringIO()
    teacher = TerminalTeacher(io.StringIO("junk\ny\n"), out, library=library, picture="text")
    assert teacher.judge(env, S("grasp:start_1 displace:target_0 retract:rest"))
    text = out.getvalue()
    start = env.unwrapped.task.start_world
    assert f"({start[0]:+.3f}, {start[1]:+.3f}) m" in text
    assert "#" in text and "S start" in text


def test_default_library_is_a_valid_env_motion_model():
    e = envs.TabletopStackEnv(motion_model=PrimitiveLibrary.default())
    try:
        e.reset(seed=0, options={"n_boxes": 1, "box_index": 0, **CLEAR})
        _, reward, terminated, _, info = e.step("grasp:start_0 push:target_0 retract:rest")
        assert info["success"] and terminated and 0 < reward < 1
    finally:
        e.close()
