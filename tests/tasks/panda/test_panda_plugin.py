"""The Panda task as an installed plugin: the registry finds it, its [env] table, and the learner.

The learner runs with its recommended settings (``LearnerSettings()``) and
nothing of this task's own.
"""

from __future__ import annotations

import pydantic
import pytest

from ilrl.tasks.base import Task, TeacherRequest
from ilrl.tasks.registry import broken_tasks, find_experiment, installed_tasks


def test_the_registry_finds_the_panda_task():
    task, experiment = find_experiment("panda-shelf")
    assert isinstance(task, Task) and task.name == "panda"
    assert installed_tasks()["panda"] is task and "panda" not in broken_tasks()
    assert experiment.episodes == 150
    sturdy = task.experiment("panda-sturdy")
    assert task.env_table(**sturdy.env).fragile_fraction == 0.0
    assert task.longest_plan(task.env_table()) == 5
    assert task.teachers == ("scripted",)


def test_the_env_table_is_strict_and_checked():
    task, _ = find_experiment("panda-shelf")
    table = task.env_table(shelf_wall=0.1)
    assert table.slot_depth == 0.11
    for bad in ({"shelf_wall": "0.1"}, {"shelf_wall": 0.5}, {"colour": 1}, {"break_speed": 0}):
        with pytest.raises(pydantic.ValidationError):
            task.env_table(**bad)
    with pytest.raises(pydantic.ValidationError, match="slot_depth"):
        task.env_table(slot_depth=0.26)


def test_the_plugin_builds_its_parts():
    pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
    pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)
    task, _ = find_experiment("panda-shelf")
    env = task.make_env(task.env_table(shelf_wall=0.1), max_length=6)
    assert env.action_sequence_space.max_length == 6 and env.layout.shelf_wall == 0.1
    segmenter = task.make_segmenter()
    teacher = task.make_teacher(TeacherRequest("scripted", env, segmenter, seed=4))
    assert teacher.seed == 4
    with pytest.raises(ValueError, match="scripted"):
        task.make_teacher(TeacherRequest("terminal", env, segmenter, seed=4))
    env.close()


@pytest.mark.slow
def test_the_learner_on_its_recommended_settings_learns_without_collisions():
    pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
    pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)
    from ilrl.experiments.summary import summarize
    from ilrl.learner import InteractiveLearner, LearnerSettings

    task, _ = find_experiment("panda-shelf")
    env = task.make_env(task.env_table(), max_length=12)
    segmenter = task.make_segmenter()
    teacher = task.make_teacher(TeacherRequest("scripted", env, segmenter, seed=0))
    learner = InteractiveLearner(env, teacher, segmenter, LearnerSettings(), seed=0)
    summary = summarize(outcome.episode for outcome in learner.run(40))
    assert summary["collisions"] == 0
    assert summary["demonstrations"] >= 1
    env.close()
