"""The example task plugin ``examples/ilrl-sorting``: its env against brute force, its
teacher and segmenter, its plugin metadata, and the learner on it with no settings of its own.

The package is imported from its source directory when it is not installed (conftest.py).
"""

from __future__ import annotations

import itertools
import warnings
from pathlib import Path

import gymnasium as gym
import ilrl_sorting
import numpy as np
import pydantic
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence
from ilrl_sorting import (
    TASK,
    SortingEnv,
    SortingGeometry,
    SortingSegmenter,
    SortingTable,
    SortingTeacher,
    lift_plan,
    make_env,
    slide_plan,
)

from ilrl.actions import ActionSequence
from ilrl.experiments.summary import summarize
from ilrl.learner import InteractiveLearner, LearnerSettings
from ilrl.tasks import StateLayout
from ilrl.tasks.base import Task, TeacherRequest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "examples" / "ilrl-sorting"


@pytest.fixture
def env():
    return make_env(SortingTable())


def all_sequences(env: SortingEnv, up_to: int) -> list[ActionSequence]:
    steps = env.action_sequence_space.steps
    return [
        ActionSequence(combo)
        for n in range(1, up_to + 1)
        for combo in itertools.product(steps, repeat=n)
    ]


def sampled_states(env: SortingEnv, n: int, seed: int = 0) -> list[np.ndarray]:
    states = []
    for i in range(n):
        env.reset(seed=seed + i)
        states.append(env.state)
    return states


def reset_to(env: SortingEnv, state: np.ndarray) -> None:
    kind, item, tote, fragile = state
    env.reset(
        seed=0, options={"kind": int(kind), "item": item, "tote": tote, "fragile": bool(fragile)}
    )


# ------------------------------------------------------------------ the env
def test_check_env_passes():
    env = gym.make(ilrl_sorting.ENV_ID)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


def test_the_state_layout_and_the_true_bounds(env):
    layout = env.state_layout
    assert isinstance(layout, StateLayout)
    assert layout.continuous == (1, 2) and layout.context == (0, 3)
    assert layout.feature_names == ("kind", "item_x", "tote_x", "fragile")
    assert layout.local == ("slide",)  # dragged along the belt, past the tote or into it
    box = env.observation_space
    np.testing.assert_array_equal(box.low, [0, 0, 0, 0])
    np.testing.assert_array_equal(box.high, [2, 1.2, 1.2, 1])
    seen = {f: set() for f in (0, 3)}
    for state in sampled_states(env, 300):
        assert box.contains(state)
        for f in seen:
            seen[f].add(float(state[f]))
        assert abs(state[1] - state[2]) >= 0.5 * (0.06 + 0.10) + 0.02  # item and tote apart
    assert seen == {0: {0.0, 1.0, 2.0}, 3: {0.0, 1.0}}


def test_same_seed_same_episode_and_one_step_per_episode(env):
    def episode(seed):
        obs, _ = env.reset(seed=seed)
        return obs, *env.step(slide_plan(int(obs[0])))

    first = episode(11)
    episode(3)
    second = episode(11)
    assert data_equivalence(first[:5], second[:5], exact=True)
    assert first[3] is True and first[4] is False
    with pytest.raises(RuntimeError, match="reset"):
        env.step(lift_plan(0))


def test_actions_by_array_text_and_sequence_agree(env):
    env.reset(seed=5)
    seq = lift_plan(env.kind)
    array = env.action_space.to_array(seq)
    assert env.action_space.contains(array)
    by = [env.simulate(a)["reward"] for a in (seq, str(seq), array)]
    assert by[0] == by[1] == by[2]
    for _ in range(50):
        assert isinstance(env.action_space.to_sequence(env.action_space.sample()), ActionSequence)
    bad = array.copy()
    bad[1] = 0  # padding before a step
    with pytest.raises(ValueError, match="padding"):
        env.simulate(bad)
    with pytest.raises(ValueError, match="unknown reference"):
        env.simulate("grasp:bin_7")
    with pytest.raises(ValueError, match="max_length"):
        env.simulate(" ".join(["retract:rest"] * 13))


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"colour": 1}, "unknown reset option"),
        ({"kind": 3}, "kind"),
        ({"kind": 1.0}, "must be an int"),
        ({"item": 1.3}, "item must lie"),
        ({"item": 0.5, "tote": 0.55}, "apart"),
    ],
)
def test_reset_options_are_validated(env, options, match):
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=options)


def test_rewards_follow_eq_7(env):
    env.reset(seed=0, options={"kind": 1, "item": 0.3, "tote": 0.9, "fragile": False})
    good = env.simulate(slide_plan(1))
    assert good["success"] and not good["collision"]
    assert good["reward"] == pytest.approx(12.0 / (12.0 + good["work"]))
    blocked = env.simulate(slide_plan(2))  # bin_2 lies at 1.0, beyond the tote
    assert blocked["collision"] and blocked["reward"] == -1.0 and blocked["collision_step"] == 1
    wrong = env.simulate(lift_plan(0))
    assert not wrong["success"] and not wrong["collision"] and wrong["reward"] == 0.0
    assert wrong["item"] == "bin_0"
    env.reset(seed=0, options={"kind": 1, "item": 0.3, "tote": 0.9, "fragile": True})
    broken = env.simulate(slide_plan(1))
    assert broken["broken"] and broken["reward"] == 0.0 and not broken["collision"]
    # A slide is cheaper than a lift where both work.
    env.reset(seed=0, options={"kind": 1, "item": 0.3, "tote": 0.9, "fragile": False})
    assert env.simulate(slide_plan(1))["work"] < env.simulate(lift_plan(1))["work"]


def _slide_hits_tote(item: float, tote: float, bin_x: float) -> bool:
    """The geometry, written out: the item (6 cm) sweeps from its place to its bin."""
    swept = (min(item, bin_x) - 0.03, max(item, bin_x) + 0.03)
    return swept[0] <= tote + 0.05 and tote - 0.05 <= swept[1]


def test_the_slide_collides_exactly_where_the_tote_is_in_its_way(env):
    positions = np.round(np.arange(0.05, 1.1501, 0.025), 6)
    bins = (0.2, 0.6, 1.0)
    hits = misses = 0
    for kind, item, tote in itertools.product(range(3), positions, positions):
        if abs(item - tote) < 0.1:
            continue
        env.reset(seed=0, options={"kind": kind, "item": item, "tote": tote, "fragile": False})
        slide, lift = env.simulate(slide_plan(kind)), env.simulate(lift_plan(kind))
        expected = _slide_hits_tote(item, tote, bins[kind])
        assert slide["collision"] == expected, (kind, item, tote)
        assert slide["success"] == (not expected)
        assert lift["success"] and not lift["collision"]  # flying over always works
        hits, misses = hits + expected, misses + (not expected)
    # Both outcomes are common: the learner has to learn where.
    assert hits > 0.2 * (hits + misses) and misses > 0.4 * (hits + misses)


# ---------------------------------------------------------- brute force
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_the_teachers_plan_is_the_best_sequence_and_judge_approves_exactly_the_good_ones(env, seed):
    teacher = SortingTeacher()
    env.reset(seed=seed)
    plan = teacher.plan(env)
    best = env.simulate(plan)
    assert best["success"] and not best["collision"]
    approved = 0
    for seq in all_sequences(env, 3):
        info = env.simulate(seq)
        assert teacher.judge(env, seq) == (info["success"] and not info["collision"])
        approved += teacher.judge(env, seq)
        assert info["reward"] <= best["reward"] + 1e-12, (seq, plan)
        if info["success"]:
            assert 0.0 < info["reward"] < 1.0
        assert info["collision"] == (info["reward"] == -1.0)
    assert approved >= 1


@pytest.mark.slow
def test_no_longer_sequence_beats_the_plan(env):
    # Four steps: every extra step costs work, so nothing beats the plan.
    teacher = SortingTeacher()
    for state in sampled_states(env, 2, seed=20):
        reset_to(env, state)
        best = env.simulate(teacher.plan(env))["reward"]
        for seq in all_sequences(env, 4)[-(20**4) :]:
            assert env.simulate(seq)["reward"] <= best + 1e-12, (state, seq)


def test_the_plan_succeeds_in_every_sampled_state(env):
    teacher = SortingTeacher()
    kinds = set()
    for state in sampled_states(env, 500):
        reset_to(env, state)
        plan = teacher.plan(env)
        info = env.simulate(plan)
        assert info["success"] and not info["collision"], (state, plan, info["reason"])
        kinds.add(plan[1].primitive)
    assert kinds == {"slide", "place"}


# ----------------------------------------------- teacher and segmenter
def test_demonstrations_segment_back_into_the_plan(env):
    teacher, segmenter = SortingTeacher(seed=7), SortingSegmenter()
    for i in range(200):
        env.reset(seed=i)
        demo = teacher.demonstrate(env)
        assert demo.intended == teacher.plan(env)
        assert segmenter.segment(demo.trajectory) == demo.intended
        assert demo.metadata["task"]["kind"] == env.kind and demo.metadata["seed"] == 7
    assert teacher.n_demonstrations == 200


def test_the_segmenter_reads_other_sequences_too(env):
    env.reset(seed=0, options={"kind": 0, "item": 0.9, "tote": 0.3, "fragile": False})
    segmenter = SortingSegmenter()
    for text in (
        "grasp:item slide:item place:bin_2 retract:rest",
        "grasp:item retract:bin_1",
        "grasp:item place:item grasp:item place:bin_0 retract:rest",
    ):
        trajectory = env.simulate(text)["trajectory"]
        assert segmenter.segment(trajectory) == ActionSequence.parse(text)


def test_the_segmenter_refuses_what_it_cannot_read(env):
    env.reset(seed=0)
    trajectory = env.simulate(lift_plan(0))["trajectory"]
    from ilrl.motion import Trajectory

    even = Trajectory(trajectory.t[:-1], trajectory.hand[:-1], trajectory.gripper[:-1], {})
    with pytest.raises(ValueError, match="two waypoints per step"):
        SortingSegmenter().segment(even)
    bare = Trajectory(trajectory.t, trajectory.hand, trajectory.gripper, {})
    with pytest.raises(ValueError, match="no reference points"):
        SortingSegmenter().segment(bare)


def test_the_teacher_refuses_another_env():
    with pytest.raises(TypeError, match="SortingEnv"):
        SortingTeacher().plan(object())


# ------------------------------------------------------------ the plugin
def test_the_task_object():
    assert isinstance(TASK, Task) and TASK.name == "sorting"
    assert [e.name for e in TASK.experiments] == ["sorting", "sorting-sturdy"]
    assert TASK.experiment("sorting").episodes == 100
    assert TASK.teachers == ("scripted",) and TASK.make_env.__module__ == "ilrl_sorting"
    table = TASK.env_table(**TASK.experiment("sorting-sturdy").env)
    assert table.fragile_fraction == 0.0 and TASK.longest_plan(table) == 3
    env = TASK.make_env(table, max_length=5)
    assert env.action_sequence_space.max_length == 5
    segmenter = TASK.make_segmenter()
    teacher = TASK.make_teacher(TeacherRequest("scripted", env, segmenter, seed=3))
    assert teacher.seed == 3
    with pytest.raises(ValueError, match="scripted"):
        TASK.make_teacher(TeacherRequest("terminal", env, segmenter, seed=3))


def test_the_env_table_is_strict_and_frozen():
    table = SortingTable(kinds=4, belt_length=2)  # an int where a float goes is fine
    assert make_env(table).observation_space.high[0] == 3
    assert SortingGeometry(**table.model_dump()).bins == (0.25, 0.75, 1.25, 1.75)
    for bad in ({"kinds": "3"}, {"kinds": 2.0}, {"kinds": 0}, {"colour": 1}, {"belt_length": 9}):
        with pytest.raises(pydantic.ValidationError):
            SortingTable(**bad)
    with pytest.raises(pydantic.ValidationError, match="do not fit"):
        SortingTable(belt_length=0.5, tote_width=0.3)
    with pytest.raises(pydantic.ValidationError):
        table.kinds = 2
    config = SortingTable.model_config
    assert config["strict"] and config["extra"] == "forbid" and config["frozen"]


# ------------------------------------------------------------ the learner
def test_the_learner_reads_the_layout_with_no_settings(env):
    learner = InteractiveLearner(env, SortingTeacher(), SortingSegmenter(), seed=0)
    assert learner.layout is env.state_layout
    # Positions are measured in units of the belt, scaled by the continuous group's 0.5.
    np.testing.assert_allclose(learner.state_factors.numpy(), [1, 0.5 / 1.2, 0.5 / 1.2, 1])
    episodes = [outcome.episode for outcome in learner.run(6)]
    assert episodes[0].outcome == "demonstration" and episodes[0].success
    assert all(ep.executed == ep.executed for ep in episodes)
    assert not any(ep.collision for ep in episodes)


def _run(seed: int, settings: LearnerSettings | None, episodes: int = 100) -> dict:
    env = make_env(SortingTable())
    learner = InteractiveLearner(env, SortingTeacher(seed), SortingSegmenter(), settings, seed=seed)
    return summarize(outcome.episode for outcome in learner.run(episodes))


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_the_recommended_settings_ask_far_less_than_the_papers(seed):
    ours = _run(seed, None)
    paper = _run(seed, LearnerSettings.paper())
    assert paper["teacher_requests"] >= 90
    # At most 30% of the paper's: a slide (a local primitive) runs alone only
    # on its own outcomes near the state, which costs a few proposals (docs:
    # results, "Random workspaces").
    assert ours["teacher_requests"] <= 0.3 * paper["teacher_requests"]
    assert ours["demonstrations"] <= 12
    assert paper["collisions"] == 0


SEEDS = range(6)


@pytest.fixture(scope="module")
def recommended_runs() -> list[dict]:
    return [_run(seed, None) for seed in SEEDS]


@pytest.mark.slow
def test_the_recommended_settings_learn_the_task(recommended_runs):
    for seed, run in zip(SEEDS, recommended_runs, strict=True):
        assert run["collisions"] <= 1, seed
        assert run["success_rate_after_50"] >= 0.98, seed
        assert run["teacher_requests"] <= 30, seed


@pytest.mark.slow
def test_the_recommended_settings_never_collide(recommended_runs):
    # Before the plugin declared its slide local, seeds 0, 2 and 5 collided
    # once each: a slide tried alone next to the tote's edge, before any slide
    # into that bin had failed (docs: results, "Any task").
    assert [run["collisions"] for run in recommended_runs] == [0] * len(SEEDS)
