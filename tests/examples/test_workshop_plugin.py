"""The example task plugin ``examples/ilrl-workshop``: its env against closed forms and brute
force, its teacher, alternatives and segmenter, its plugin metadata, and the learner on it with
no settings of its own.

The package is imported from its source directory when it is not installed (conftest.py).
"""

from __future__ import annotations

import itertools
import math
import warnings
from pathlib import Path

import gymnasium as gym
import ilrl_workshop
import numpy as np
import pydantic
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence
from ilrl_workshop import (
    TASK,
    WorkshopEnv,
    WorkshopGeometry,
    WorkshopSegmenter,
    WorkshopTable,
    WorkshopTeacher,
    candidate_plans,
    make_env,
)

from ilrl.actions import ActionSequence, Step
from ilrl.demonstrations import Demonstration
from ilrl.learner import InteractiveLearner
from ilrl.motion import Trajectory
from ilrl.tasks import StateLayout
from ilrl.tasks.base import Task, TeacherRequest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "examples" / "ilrl-workshop"
SCREWDRIVER, HAMMER, DRILL = 0, 1, 2
RACK, BIN = 0, 1
#: Shoulder of the default workshop (m): in front of the bench's middle.
SHOULDER = (0.8, -0.1)


@pytest.fixture
def env():
    return make_env(WorkshopTable())


@pytest.fixture(scope="module")
def states() -> list[np.ndarray]:
    """The states of seeds 0..299 (the draws the tests count over)."""
    env = make_env(WorkshopTable())
    out = []
    for seed in range(300):
        env.reset(seed=seed)
        out.append(env.state)
    return out


@pytest.fixture(scope="module")
def plans(states) -> list[ActionSequence]:
    env, teacher = make_env(WorkshopTable()), WorkshopTeacher()
    out = []
    for state in states:
        reset_to(env, state)
        out.append(teacher.plan(env))
    return out


def reset_to(env: WorkshopEnv, state: np.ndarray) -> None:
    tool, target, tx, ty, gx, gy = state
    options = {"tool": int(tool), "target": int(target)}
    env.reset(seed=0, options={**options, "tool_xy": (tx, ty), "grinder_xy": (gx, gy)})


def sequences(env: WorkshopEnv, up_to: int) -> list[ActionSequence]:
    steps = env.action_sequence_space.steps
    return [
        ActionSequence(combo)
        for n in range(1, up_to + 1)
        for combo in itertools.product(steps, repeat=n)
    ]


def framed(env: WorkshopEnv, inner: int, steps=None) -> list[ActionSequence]:
    """Every ``grasp:tool`` + ``inner`` steps + ``retract:rest``."""
    steps = env.action_sequence_space.steps if steps is None else steps
    return [
        ActionSequence([Step("grasp", "tool"), *combo, Step("retract", "rest")])
        for combo in itertools.product(steps, repeat=inner)
    ]


def outcome(env: WorkshopEnv, seq) -> dict:
    return env.simulate(seq, trajectory=False)


# ------------------------------------------------------------------ the env
def test_check_env_passes():
    env = gym.make(ilrl_workshop.ENV_ID)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


def test_the_state_layout_and_the_true_bounds(env, states):
    layout = env.state_layout
    assert isinstance(layout, StateLayout)
    assert layout.continuous == (2, 3, 4, 5) and layout.context == (0, 1)
    assert layout.feature_names == ("tool", "target", "tool_x", "tool_y", "grinder_x", "grinder_y")
    assert layout.local == ("slide",)  # dragged along the bench, past the grinder or into it
    box = env.observation_space
    np.testing.assert_array_equal(box.low, [0, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(box.high, [2, 1, 1.6, 0.7, 1.6, 0.7])
    classes = set()
    spots = [np.array(p[:2]) for p in env.geometry.spots.values()]
    for state in states:
        assert box.contains(state)
        classes.add((int(state[0]), int(state[1])))
        tool, grinder = state[2:4], state[4:6]
        assert np.linalg.norm(tool - grinder) >= 0.1 + 0.08  # apart
        assert min(np.linalg.norm(tool - s) for s in spots) >= 0.08  # off the marked spots
        assert 0.06 <= tool[0] <= 1.54 and 0.06 <= tool[1] <= 0.64  # on the bench
    assert classes == set(itertools.product(range(3), range(2)))


def test_same_seed_same_episode_and_one_step_per_episode(env):
    def episode(seed):
        obs, _ = env.reset(seed=seed)
        return obs, *env.step("grasp:tool slide:bin retract:rest")

    first = episode(11)
    episode(3)
    second = episode(11)
    assert data_equivalence(first[:5], second[:5], exact=True)
    assert first[3] is True and first[4] is False
    with pytest.raises(RuntimeError, match="reset"):
        env.step("grasp:tool lift:bin retract:rest")
    # The class and both positions vary with the seed.
    drawn = {tuple(env.reset(seed=s)[0].round(6)) for s in range(20)}
    assert len(drawn) == 20


def test_actions_by_array_text_and_sequence_agree(env):
    env.reset(seed=5)
    seq = ActionSequence.parse("grasp:tool slide:back lift:bin retract:rest")
    array = env.action_space.to_array(seq)
    assert env.action_space.contains(array)
    by = [env.simulate(a)["reward"] for a in (seq, str(seq), array)]
    assert by[0] == by[1] == by[2]
    assert outcome(env, seq)["reward"] == by[0]
    assert outcome(env, seq)["trajectory"] is None
    for _ in range(50):
        assert isinstance(env.action_space.to_sequence(env.action_space.sample()), ActionSequence)
    bad = array.copy()
    bad[1] = 0  # padding before a step
    with pytest.raises(ValueError, match="padding"):
        env.simulate(bad)
    with pytest.raises(ValueError, match="unknown reference"):
        env.simulate("grasp:hook_7")
    with pytest.raises(ValueError, match="max_length"):
        env.simulate(" ".join(["retract:rest"] * 13))


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"colour": 1}, "unknown reset option"),
        ({"tool": 3}, "tool must lie"),
        ({"target": 2}, "target must lie"),
        ({"tool": 1.0}, "must be an int"),
        ({"tool_xy": (1.59, 0.3)}, "tool_xy must lie"),
        ({"grinder_xy": (0.5,)}, "pair"),
        ({"tool_xy": (0.5, 0.3), "grinder_xy": (0.55, 0.3)}, "overlap"),
        ({"tool_xy": (0.8, 0.14), "grinder_xy": (0.3, 0.3)}, "marked spot"),
        ({"tool_xy": (1.2, 0.3), "grinder_xy": (0.8, 0.2)}, "grinder stands on a marked spot"),
    ],
)
def test_reset_options_are_validated(env, options, match):
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=options)


def test_rewards_follow_eq_7(env):
    env.reset(
        seed=0,
        options={"tool": HAMMER, "target": RACK, "tool_xy": (0.9, 0.3), "grinder_xy": (1.25, 0.33)},
    )
    good = env.simulate("grasp:tool lift:hook_1 retract:rest")
    assert good["success"] and not good["collision"] and good["place"] == "hook_1"
    assert good["reward"] == pytest.approx(10.0 / (10.0 + good["work"]))
    blocked = env.simulate("grasp:tool slide:bin retract:rest")  # the grinder is in the way
    assert blocked["collision"] and blocked["reward"] == -1.0 and blocked["collision_step"] == 1
    assert blocked["steps_run"] == 2
    wrong = env.simulate("grasp:tool lift:bin retract:rest")  # the bin, not the rack
    assert not wrong["success"] and not wrong["collision"] and wrong["reward"] == 0.0
    assert wrong["place"] == "bin"
    far = env.simulate("grasp:tool lift:hook_0 retract:rest")  # beyond the hammer's reach
    assert far["stalled"] == 1 and far["place"] == "bench" and far["reward"] == 0.0
    away = env.simulate("grasp:tool lift:hook_1")  # the hand did not go back to rest
    assert away["place"] == "hook_1" and away["reward"] == 0.0
    assert "rest" in away["reason"]
    dropped = env.simulate("grasp:tool lift:rest")  # let go above the floor
    assert dropped["place"] == "floor" and dropped["reward"] == 0.0
    # A slide is cheaper than a lift where both work.
    env.reset(
        seed=0,
        options={"tool": HAMMER, "target": BIN, "tool_xy": (0.9, 0.3), "grinder_xy": (0.4, 0.4)},
    )
    slide, lift = (env.simulate(f"grasp:tool {p}:bin retract:rest") for p in ("slide", "lift"))
    assert slide["success"] and lift["success"] and slide["work"] < lift["work"]
    assert 0 < lift["reward"] < slide["reward"] < 1


def test_the_drill_charges_only_when_pressed_in(env):
    env.reset(
        seed=0,
        options={"tool": DRILL, "target": RACK, "tool_xy": (0.9, 0.3), "grinder_xy": (1.25, 0.33)},
    )
    pressed = env.simulate("grasp:tool slide:charger press:charger retract:rest")
    assert pressed["success"] and pressed["seated"]
    unpressed = env.simulate("grasp:tool slide:charger retract:rest")
    assert not unpressed["success"] and not unpressed["collision"] and unpressed["reward"] == 0.0
    assert unpressed["reason"] == "the drill lies on its charger but is not pressed in"
    # Nothing but a slide moves the drill: the arm cannot lift it anywhere.
    lifted = env.simulate("grasp:tool lift:charger press:charger retract:rest")
    assert lifted["stalled"] == 1 and not lifted["success"] and not lifted["collision"]
    assert lifted["place"] == "bench"


def _slide_hits(start, end, centre, reach: float) -> bool:
    """The geometry, written out: sample the path densely and measure."""
    u = np.linspace(0.0, 1.0, 4001)[:, None]
    path = np.asarray(start) + u * (np.asarray(end) - np.asarray(start))
    return bool(np.min(np.linalg.norm(path - np.asarray(centre), axis=1)) <= reach)


def test_the_slide_collides_exactly_where_the_grinder_is_in_its_way(env):
    xs, ys = np.arange(0.1, 1.51, 0.1), np.arange(0.1, 0.61, 0.1)
    refs = env.geometry.spots
    hits = misses = 0
    rng = np.random.default_rng(0)
    for tool, goal in ((SCREWDRIVER, "bin"), (HAMMER, "back"), (DRILL, "charger")):
        width = (0.04, 0.06, 0.12)[tool]
        for tx, ty, gx, gy in itertools.product(xs, ys, xs, ys):
            if rng.random() > 0.15:
                continue
            options = {"tool": tool, "target": RACK, "tool_xy": (tx, ty), "grinder_xy": (gx, gy)}
            try:
                env.reset(seed=0, options=options)
            except ValueError:
                continue  # overlapping, or on a marked spot
            start, end = (tx, ty), refs[goal][:2]
            margin = math.dist(start, (gx, gy)), math.dist(end, (gx, gy))
            expected = _slide_hits(start, end, (gx, gy), 0.1 + 0.5 * width)
            if not expected and _slide_hits(start, end, (gx, gy), 0.1 + 0.5 * width + 2e-3):
                continue  # within the sampling's resolution of touching
            info = outcome(env, f"grasp:tool slide:{goal}")
            assert info["collision"] == expected, (tool, tx, ty, gx, gy, margin)
            hits, misses = hits + expected, misses + (not expected)
    # Both outcomes are common: the learner has to learn where.
    assert hits > 0.1 * (hits + misses) and misses > 0.5 * (hits + misses)


def test_an_empty_hand_sliding_into_the_tool_collides(env):
    env.reset(
        seed=0,
        options={"tool": HAMMER, "target": BIN, "tool_xy": (1.2, 0.16), "grinder_xy": (0.4, 0.4)},
    )
    info = env.simulate("grasp:front slide:bin")  # the hand drags through the hammer
    assert info["collision"] and info["collision_step"] == 1


def test_the_arm_lifts_what_its_torque_holds(env):
    g = env.geometry
    assert g.reach(SCREWDRIVER) == pytest.approx(0.85 / 0.3) and g.reach(DRILL) == 0.0
    xs, ys = np.arange(0.06, 1.545, 0.04), np.arange(0.06, 0.645, 0.04)
    far = near = 0
    for tx, ty in itertools.product(xs, ys):
        options = {"tool": HAMMER, "target": RACK, "tool_xy": (tx, ty), "grinder_xy": (0.8, 0.35)}
        try:
            env.reset(seed=0, options=options)
        except ValueError:
            continue
        d = math.dist((tx, ty), SHOULDER)
        if abs(d - 0.85) < 1e-6:
            continue
        info = outcome(env, "grasp:tool lift:hook_1 retract:rest")
        # 1 kg held at d metres: 1 * d <= 0.85 kg m, and the hook itself is within reach.
        assert info["success"] == (d <= 0.85), (tx, ty, d)
        assert info["stalled"] == (d > 0.85) and not info["collision"]
        far, near = far + (d > 0.85), near + (d <= 0.85)
    assert math.dist(g.spots["hook_1"][:2], SHOULDER) < 0.85
    assert math.dist(g.spots["bin"][:2], SHOULDER) < 0.85
    assert 0.05 < far / (far + near) < 0.2  # the back corners


# ---------------------------------------------------------- brute force
@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4, 5])
def test_judge_agrees_with_the_simulation(env, seed):
    teacher = WorkshopTeacher()
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    steps = env.action_sequence_space.steps
    short = sequences(env, 2)
    drawn = [
        ActionSequence([steps[i] for i in rng.integers(len(steps), size=rng.integers(3, 7))])
        for _ in range(1500)
    ]
    for seq in [*short, *drawn, *teacher.alternatives(env)]:
        info = outcome(env, seq)
        assert teacher.judge(env, seq) == (info["success"] and not info["collision"])
        assert info["collision"] == (info["reward"] == -1.0)
        if info["success"]:
            assert 0.0 < info["reward"] < 1.0
        else:
            assert info["reward"] <= 0.0


@pytest.mark.parametrize("seed", [0, 3, 7, 9])
def test_no_sequence_of_up_to_four_steps_beats_the_plan(env, seed):
    teacher = WorkshopTeacher()
    env.reset(seed=seed)
    plan = teacher.plan(env)
    best = outcome(env, plan)
    assert best["success"] and not best["collision"]
    for seq in [*sequences(env, 2), *framed(env, 1), *framed(env, 2)]:
        assert outcome(env, seq)["reward"] <= best["reward"] + 1e-12, (seq, plan)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_no_sequence_of_up_to_three_or_framed_five_beats_the_plan(env, seed):
    teacher = WorkshopTeacher()
    env.reset(seed=seed)
    best = outcome(env, teacher.plan(env))["reward"]
    for seq in [*sequences(env, 3), *framed(env, 3)]:
        assert outcome(env, seq)["reward"] <= best + 1e-12, (seed, seq)


def test_the_plan_succeeds_in_every_sampled_state(env, states, plans):
    shapes = set()
    for state, plan in zip(states, plans, strict=True):
        reset_to(env, state)
        info = outcome(env, plan)
        assert info["success"] and not info["collision"], (state, plan, info["reason"])
        shapes.add(tuple(plan.primitives))
    assert {
        ("grasp", "lift", "retract"),
        ("grasp", "slide", "retract"),
        ("grasp", "slide", "slide", "retract"),  # the slide, used twice: around the grinder
        ("grasp", "slide", "lift", "retract"),  # the hammer, dragged within reach first
        ("grasp", "slide", "press", "retract"),
        ("grasp", "slide", "slide", "press", "retract"),
    } <= shapes
    assert {len(p) for p in plans} >= {3, 4, 5}


def test_the_screwdriver_on_its_hook_needs_one_sequence_everywhere(states, plans):
    # A class whose one position-independent sequence always works.
    same = {str(p) for s, p in zip(states, plans, strict=True) if s[0] == SCREWDRIVER and s[1] == 0}
    assert same == {"grasp:tool lift:hook_0 retract:rest"}


def test_redrawn_states_are_rare_and_fixed_ones_are_kept(env):
    redrawn = 0
    for seed in range(200):
        env.reset(seed=seed)
        redrawn += env.redrawn
        assert env.solvable()
    assert redrawn <= 10
    # Taken as given: the grinder beside the charger, in every way the drill could come.
    options = {"tool": DRILL, "target": RACK, "tool_xy": (0.3, 0.18), "grinder_xy": (0.34, 0.5)}
    env.reset(seed=0, options=options)
    assert env.redrawn == 0 and not env.solvable()
    with pytest.raises(ValueError, match="no plan"):
        WorkshopTeacher().plan(env)


# ---------------------- the two things the issue asks of a new task, counted
def test_a_harmless_failure_is_answered_by_another_primitive(env, states, plans):
    # The hammer lifted straight from the bench's back corners: too heavy that far from
    # the shoulder, it is set down again (reward 0, no collision), and the teacher drags it
    # within reach first.
    direct = ActionSequence.parse("grasp:tool lift:hook_1 retract:rest")
    hammer_rack = answered = 0
    for state, plan in zip(states, plans, strict=True):
        if state[0] != HAMMER or state[1] != RACK:
            continue
        hammer_rack += 1
        reset_to(env, state)
        info = outcome(env, direct)
        if info["success"]:
            assert plan == direct
            continue
        assert info["reward"] == 0.0 and not info["collision"] and info["stalled"] == 1
        assert "slide" in plan.primitives and plan != direct
        answered += 1
    assert hammer_rack > 30 and 0.08 * hammer_rack <= answered <= 0.35 * hammer_rack


def test_a_class_that_only_the_local_slide_solves(env, states, plans):
    # The drill is too heavy to lift: nothing but a slide moves it. The direct slide
    # collides in some states, a detour (the slide used twice) works there.
    no_slide = [s for s in env.action_sequence_space.steps if s.primitive != "slide"]
    drill, blocked = 0, 0
    for i, (state, plan) in enumerate(zip(states, plans, strict=True)):
        if state[0] != DRILL:
            continue
        drill += 1
        assert "slide" in plan.primitives
        reset_to(env, state)
        goal = env.goal
        press = " press:charger" if goal == "charger" else ""
        if outcome(env, f"grasp:tool slide:{goal}{press} retract:rest")["collision"]:
            blocked += 1
            assert plan.primitives.count("slide") >= 2
        if i < 60:  # brute force on the first few: no sequence without a slide works
            for seq in [*framed(env, 1, no_slide), *framed(env, 2, no_slide)]:
                assert not outcome(env, seq)["success"], (state, seq)
    assert drill > 60 and blocked >= 0.05 * drill


# ----------------------------------------------- teacher and segmenter
def test_demonstrations_segment_back_into_the_plan(env):
    teacher, segmenter = WorkshopTeacher(seed=7), WorkshopSegmenter()
    for i in range(100):
        env.reset(seed=i)
        demo = teacher.demonstrate(env)
        assert isinstance(demo, Demonstration) and not demo.exact
        assert demo.intended == teacher.plan(env)
        assert segmenter.segment(demo.trajectory) == demo.intended
        assert demo.metadata["task"]["tool"] == env.tool and demo.metadata["seed"] == 7
    assert teacher.n_demonstrations == 100


def test_the_alternatives_work_in_some_states_and_not_in_others(env):
    teacher, segmenter = WorkshopTeacher(), WorkshopSegmenter()
    kinds = {"success": 0, "failure": 0, "collision": 0}
    for i in range(60):
        env.reset(seed=i)
        alternatives = teacher.alternatives(env)
        assert len(alternatives) == len(set(alternatives)) >= 4
        goal = env.goal
        press = " press:charger" if goal == "charger" else ""
        assert ActionSequence.parse(f"grasp:tool lift:{goal}{press} retract:rest") in alternatives
        for seq in alternatives:
            info = env.simulate(seq)
            kind = "collision" if info["collision"] else "success" if info["success"] else "failure"
            kinds[kind] += 1
            demo = teacher.perform(env, seq)
            assert demo.intended == seq
            read = segmenter.segment(demo.trajectory)
            if not info["collision"]:
                assert read == seq
            else:  # performed up to the collision: the steps before it read back
                assert len(read) == info["steps_run"]
                assert read[: info["collision_step"]] == seq[: info["collision_step"]]
    assert all(n > 0 for n in kinds.values()), kinds
    assert teacher.n_demonstrations > 0


def test_the_segmenter_reads_other_sequences_too(env):
    env.reset(
        seed=0,
        options={"tool": HAMMER, "target": BIN, "tool_xy": (0.5, 0.4), "grinder_xy": (1.3, 0.55)},
    )
    segmenter = WorkshopSegmenter()
    for text in (
        "grasp:tool slide:hook_1 lift:back grasp:back slide:front retract:rest",
        "grasp:tool retract:bin",
        "press:hook_0 grasp:charger slide:rest lift:rest",
        "grasp:tool lift:hook_1 grasp:hook_1 lift:bin retract:rest",
    ):
        trajectory = env.simulate(text)["trajectory"]
        assert segmenter.segment(trajectory) == ActionSequence.parse(text)


def test_the_segmenter_refuses_what_it_cannot_read(env):
    env.reset(seed=0)
    trajectory = env.simulate("grasp:tool slide:bin retract:rest")["trajectory"]
    even = Trajectory(trajectory.t[:-1], trajectory.hand[:-1], trajectory.gripper[:-1], {})
    with pytest.raises(ValueError, match="two waypoints per step"):
        WorkshopSegmenter().segment(even)
    bare = Trajectory(trajectory.t, trajectory.hand, trajectory.gripper, {})
    with pytest.raises(ValueError, match="no reference points"):
        WorkshopSegmenter().segment(bare)


def test_the_teacher_refuses_another_env():
    with pytest.raises(TypeError, match="WorkshopEnv"):
        WorkshopTeacher().plan(object())


def test_candidate_plans_cover_the_waypoints():
    g = WorkshopGeometry()
    plans = candidate_plans(DRILL, RACK, g)
    assert len(plans) == len(set(plans)) and all(p[-2] == Step("press", "charger") for p in plans)
    assert max(len(p) for p in plans) == TASK.longest_plan(WorkshopTable()) == 6
    assert all(len(p) <= 5 for p in candidate_plans(HAMMER, BIN, g))


# ------------------------------------------------------------ the plugin
def test_the_task_object():
    assert isinstance(TASK, Task) and TASK.name == "workshop"
    assert [e.name for e in TASK.experiments] == ["workshop", "workshop-rack"]
    assert TASK.experiment("workshop").episodes == 150
    assert TASK.teachers == ("scripted",) and TASK.make_env.__module__ == "ilrl_workshop"
    table = TASK.env_table(**TASK.experiment("workshop-rack").env)
    assert table.rack_fraction == 1.0
    env = TASK.make_env(table, max_length=6)
    assert env.action_sequence_space.max_length == 6
    assert {int(env.reset(seed=s)[0][1]) for s in range(30)} == {RACK}
    segmenter = TASK.make_segmenter()
    teacher = TASK.make_teacher(TeacherRequest("scripted", env, segmenter, seed=3))
    assert teacher.seed == 3
    with pytest.raises(ValueError, match="scripted"):
        TASK.make_teacher(TeacherRequest("terminal", env, segmenter, seed=3))


def test_the_env_table_is_strict_and_frozen():
    table = WorkshopTable(bench_length=2, torque_limit=1)  # an int where a float goes is fine
    assert make_env(table).observation_space.high[2] == 2.0
    assert WorkshopGeometry(**table.model_dump()).reach(HAMMER) == 1.0
    for bad in ({"bench_length": "2"}, {"rack_fraction": 2.0}, {"colour": 1}, {"bench_depth": 3}):
        with pytest.raises(pydantic.ValidationError):
            WorkshopTable(**bad)
    with pytest.raises(pydantic.ValidationError):
        table.torque_limit = 2.0
    config = WorkshopTable.model_config
    assert config["strict"] and config["extra"] == "forbid" and config["frozen"]
    with pytest.raises(ValueError, match="invalid WorkshopGeometry"):
        WorkshopGeometry(masses=(1.0, 2.0))


# ------------------------------------------------------------ the learner
def test_the_learner_reads_the_layout_with_no_settings(env):
    learner = InteractiveLearner(env, WorkshopTeacher(), WorkshopSegmenter(), seed=0)
    assert learner.layout is env.state_layout
    # Positions are measured in units of the bench, scaled by the continuous group's 0.5.
    np.testing.assert_allclose(
        learner.state_factors.numpy(), [1, 1, 0.5 / 1.6, 0.5 / 0.7, 0.5 / 1.6, 0.5 / 0.7]
    )
    episodes = [outcome.episode for outcome in learner.run(6)]
    assert episodes[0].outcome == "demonstration" and episodes[0].success
    assert not any(ep.collision for ep in episodes)
