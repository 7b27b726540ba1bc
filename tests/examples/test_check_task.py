"""``ilrl.tasks.check_task`` and ``ilrl check-task``: the built-in tasks and the example pass,
and a copy of the sorting example broken at one point is reported at exactly that point.

Each broken copy changes one thing of the sorting plugin (its env, teacher, segmenter or
``[env]`` table) and leaves the rest as the example has it, so a check that reported
anything else, or nothing, would be wrong.
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pytest
from ilrl_sorting import TASK, SortingEnv, SortingSegmenter, SortingTable, SortingTeacher
from ilrl_sorting import make_env as sorting_env

from ilrl.actions import ActionSequence
from ilrl.cli import main
from ilrl.tasks import StateLayout, check_task
from ilrl.tasks.base import Experiment
from ilrl.tasks.check import CHECKS
from ilrl.tasks.registry import installed_tasks


def broken(env_class=None, teacher=None, segmenter=None, **changes):
    """The sorting task with its first experiment only, and the parts given instead."""

    def make_env(table, max_length=12, **kwargs):
        if env_class is None:
            return sorting_env(table, max_length=max_length, **kwargs)
        geometry = SortingTable(**table.model_dump(include=set(SortingTable.model_fields)))
        return env_class(geometry.geometry(), max_length=max_length, **kwargs)

    fields = {
        "experiments": (TASK.experiments[0],),
        "make_env": make_env,
        "make_teacher": (lambda request: teacher()) if teacher else TASK.make_teacher,
        "make_segmenter": segmenter or TASK.make_segmenter,
    }
    return dataclasses.replace(TASK, **{**fields, **changes})


# --------------------------------------------------------------- the copies
class NoSpace(SortingEnv):
    """Declares no ``action_sequence_space``."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        del self.action_sequence_space


class ShortLayout(SortingEnv):
    """Its layout names three of the four features."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.state_layout = StateLayout(continuous=(1, 2), context=(0,))


class Unbounded(SortingEnv):
    """The tote's position has no upper bound."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        high = self.observation_space.high.copy()
        high[2] = np.inf
        self.observation_space = type(self.observation_space)(
            self.observation_space.low, high, dtype=np.float64
        )


class CloseKinds(SortingEnv):
    """The item's kind encoded as 0, 0.1, 0.2: classes too close to keep apart."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        low, high = self.observation_space.low.copy(), self.observation_space.high.copy()
        high[0] *= 0.1
        self.observation_space = type(self.observation_space)(low, high, dtype=np.float64)

    def reset(self, *, seed=None, options=None):
        obs, info = super().reset(seed=seed, options=options)
        obs = obs.copy()
        obs[0] *= 0.1
        return obs, info


class Unseeded(SortingEnv):
    """Draws its task whatever the seed says."""

    def reset(self, *, seed=None, options=None):
        return super().reset(seed=None, options=options)


class NoCollisionKey(SortingEnv):
    """Its ``info`` leaves ``collision`` out."""

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        return (
            obs,
            reward,
            terminated,
            truncated,
            {k: v for k, v in info.items() if k != "collision"},
        )


class NumericSuccess(SortingEnv):
    """Its ``info`` says ``success`` as 1 or 0."""

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        return obs, reward, terminated, truncated, {**info, "success": int(info["success"])}


class ZeroReward(SortingEnv):
    """Rewards a success with 0."""

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        return obs, 0.0 if info["success"] else reward, terminated, truncated, info


class Grumpy(SortingTeacher):
    """Rejects every proposal, its own plan included."""

    def judge(self, env, sequence):
        return False


class Forgetful(SortingTeacher):
    """Does not count its demonstrations."""

    def perform(self, env, sequence):
        demo = super().perform(env, sequence)
        self.n_demonstrations -= 1
        return demo


class WrongBin(SortingTeacher):
    """Demonstrates the lift into the next kind's bin."""

    def plan(self, env):
        kind = int(env.unwrapped.state[0])
        k = (kind + 1) % env.unwrapped.geometry.kinds
        return ActionSequence.parse(f"grasp:item place:bin_{k} retract:rest")


class Clipped(SortingSegmenter):
    """Loses the last step of every trajectory."""

    def segment(self, trajectory):
        return ActionSequence(list(super().segment(trajectory))[:-1])


class PlainPair(SortingTable):
    """Declares a pair as a plain tuple, which TOML's arrays do not fill."""

    feeder: tuple[float, float] = (0.0, 0.5)

    def geometry(self):
        return SortingTable(**self.model_dump(exclude={"feeder"})).geometry()


BROKEN = {
    "an out-of-range experiment": (
        dataclasses.replace(
            TASK,
            experiments=(TASK.experiments[0], Experiment("long-belt", 10, {"belt_length": 5.0})),
        ),
        "experiments",
        "experiment 'long-belt': [env] belt_length: must be in [0.5, 2], got 5",
    ),
    "a longest plan over 32 steps": (
        broken(
            experiments=(TASK.experiments[0], Experiment("many-kinds", 10, {"kinds": 6})),
            longest_plan=lambda table: 40 if table.kinds == 6 else 3,
        ),
        "experiments",
        "longest_plan is 40 steps, more than the 32",
    ),
    "a plain tuple in [env]": (
        broken(env_table=PlainPair),
        "toml",
        "[env] feeder: expected (x, y), two numbers like [0.5, 0.5], got [0.0, 0.5] (list); "
        "TOML gives an array: declare a pair with ilrl.tables.Point()",
    ),
    "no action_sequence_space": (
        broken(NoSpace),
        "spaces",
        "NoSpace declares no action_sequence_space; declare it in the env's __init__",
    ),
    "a max_length not passed on": (
        broken(make_env=lambda table, max_length=12, **kw: sorting_env(table, max_length=5)),
        "spaces",
        "make_env(table, max_length=12) gave an action_sequence_space with max_length 5",
    ),
    "a layout of the wrong size": (
        broken(ShortLayout),
        "layout",
        "the state layout describes 3 features but the env's observation has 4",
    ),
    "an unbounded continuous feature": (
        broken(Unbounded),
        "layout",
        "continuous feature 'tote_x' (index 2) has the bounds [0, inf] in observation_space; "
        "give it its finite range",
    ),
    "context classes 0.1 apart": (
        broken(CloseKinds),
        "context",
        "context feature 'kind' takes the values 0 and 0.1, closer than 0.5",
    ),
    "a reset that ignores its seed": (
        broken(Unseeded),
        "reset",
        "gave two different states; draw the task from self.np_random",
    ),
    "no collision in info": (
        broken(NoCollisionKey),
        "info",
        "info has no 'collision': add it as a bool",
    ),
    "success as an int": (
        broken(NumericSuccess),
        "info",
        "info['success'] must be a bool (whether the sequence did the task), got 1 (int)",
    ),
    "no reward for a success": (
        broken(ZeroReward),
        "reward",
        "the reward 0 disagrees with info['success'] (success)",
    ),
    "a teacher who rejects its own plan": (
        broken(teacher=Grumpy),
        "teacher",
        "judge rejects grasp:item",
    ),
    "a teacher who does not count": (
        broken(teacher=Forgetful),
        "teacher",
        "n_demonstrations went from 0 to 0 in one demonstrate; add 1 per demonstration",
    ),
    "a teacher whose demonstrations fail": (
        broken(teacher=WrongBin),
        "teacher",
        "does not succeed (the item went into bin_",
    ),
    "a segmenter that loses a step": (
        broken(segmenter=Clipped),
        "segmenter",
        "but the segmenter reads grasp:item",
    ),
}


def test_every_check_has_a_broken_copy():
    assert {check for _, check, _ in BROKEN.values()} == set(CHECKS)


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_a_broken_copy_is_reported_at_exactly_the_broken_point(case):
    task, check, message = BROKEN[case]
    report = check_task(task)
    assert not report.ok
    assert [p.check for p in report.problems] == [check], report.problems
    (problem,) = report.problems
    assert message in problem.message
    assert "\n" not in problem.message
    assert str(problem) == f"{check}: {problem.message}"
    # What did not run needs what failed; everything else passed.
    needs = {
        "spaces": set(CHECKS[CHECKS.index("layout") :]),
        "layout": {"context"},
        "info": {"reward"},
    }
    assert set(report.skipped) <= needs.get(check, set())
    assert set(report.passed) == set(CHECKS) - {check} - set(report.skipped)


def test_the_copies_are_the_example_but_for_the_broken_part():
    """The helper itself builds a task that passes, so each copy breaks only its part."""
    assert check_task(broken()).ok
    assert check_task(broken(SortingEnv, teacher=SortingTeacher, segmenter=SortingSegmenter)).ok


def test_something_that_is_no_task_is_named():
    report = check_task(object())
    assert [str(p) for p in report.problems] == [
        "experiments: object is no ilrl.tasks.base.Task; bundle the plugin's parts in a Task and "
        "point the entry point at it"
    ]


@pytest.mark.parametrize("name", ["sorting", "tabletop", "panda"])
def test_the_installed_tasks_pass(name, capsys):
    if name != "sorting":
        pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
    report = check_task(installed_tasks()[name])
    assert report.ok, report.problems
    assert report.passed == list(CHECKS)
    assert main(["check-task", name]) == 0
    out = capsys.readouterr().out
    assert out == f"{name}: passes the {len(CHECKS)} checks ({', '.join(CHECKS)})\n"


def test_the_command_names_each_problem_and_fails(monkeypatch, capsys):
    import ilrl.tasks.registry as registry

    task = dataclasses.replace(BROKEN["no collision in info"][0], name="broken-sorting")
    real = registry.installed_tasks
    monkeypatch.setattr(registry, "installed_tasks", lambda: {**real(), task.name: task})
    assert main(["check-task", "broken-sorting"]) == 1
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    assert lines[0].startswith("broken-sorting: info: NoCollisionKey.step(") or lines[0].startswith(
        "broken-sorting: info: step("
    )
    assert "info has no 'collision'" in lines[0]
    assert lines[1] == "broken-sorting: not checked, as they need what failed: reward"
    assert captured.err == "broken-sorting: 1 problem\n"
    assert main(["check-task", "sortin"]) == 2
    assert "no task or experiment 'sortin'" in capsys.readouterr().err
    # An experiment's name stands for its task.
    assert main(["check-task", "sorting-sturdy"]) == 0
    assert capsys.readouterr().out.startswith("sorting: passes")


def test_the_check_is_fast():
    """A few seconds for the example (here: well under one), as the docs promise."""
    import time

    t0 = time.perf_counter()
    check_task(TASK)
    assert time.perf_counter() - t0 < 5.0
    assert sys.modules["ilrl_sorting"].TASK is TASK


@pytest.mark.parametrize("package", ["ilrl_restock", "ilrl_workshop"])
def test_the_held_out_example_plugins_pass(package):
    import importlib

    report = check_task(importlib.import_module(package).TASK)
    assert report.ok, report.problems
