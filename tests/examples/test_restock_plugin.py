"""The example task plugin ``examples/ilrl-restock``: its env against closed forms and brute
force, its teacher and segmenter, its plugin metadata, and the learner on it with no settings
of its own.

The package is imported from its source directory when it is not installed (conftest.py).
"""

from __future__ import annotations

import itertools
import warnings
from pathlib import Path

import gymnasium as gym
import ilrl_restock
import numpy as np
import pydantic
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence
from ilrl_restock import (
    TASK,
    RestockEnv,
    RestockGeometry,
    RestockSegmenter,
    RestockTable,
    RestockTeacher,
    hoist_plan,
    lift_plan,
    make_env,
    make_room_plan,
    slide_plan,
)
from ilrl_restock.env import LEVEL_Z, TROLLEY_X

from ilrl.actions import ActionSequence, Step
from ilrl.learner import InteractiveLearner
from ilrl.motion import Trajectory
from ilrl.tasks import StateLayout
from ilrl.tasks.base import Task, TeacherRequest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "examples" / "ilrl-restock"

BOOK, PARCEL, CRATE = 0, 1, 2
#: The items' widths along the shelf (m), and the box's.
WIDTH = {BOOK: 0.05, PARCEL: 0.30, CRATE: 0.40}
BOX = 0.15
#: What ``lift`` carries to each level (kg), written out: 10 kg at level 0, 4 at level 2.
LIFT_LIMIT = {0: 10.0, 1: 7.0, 2: 4.0}


@pytest.fixture
def env():
    return make_env(RestockTable())


def all_sequences(env: RestockEnv, up_to: int, first: str | None = None) -> list[ActionSequence]:
    steps = env.action_sequence_space.steps
    heads = [s for s in steps if first is None or str(s) == first]
    return [
        ActionSequence((head, *rest))
        for n in range(1, up_to + 1)
        for head in heads
        for rest in itertools.product(steps, repeat=n - 1)
    ]


def sampled_states(env: RestockEnv, n: int, seed: int = 0) -> list[np.ndarray]:
    states = []
    for i in range(n):
        env.reset(seed=seed + i)
        states.append(env.state)
    return states


def reset_to(env: RestockEnv, state: np.ndarray) -> None:
    kind, level, slot, box, mass = state
    env.reset(
        seed=0,
        options={"kind": int(kind), "level": int(level), "slot": slot, "box": box, "mass": mass},
    )


def task(kind: int, level: int, slot: float, box: float, mass: float) -> dict:
    return {"kind": kind, "level": level, "slot": slot, "box": box, "mass": mass}


def ok(info: dict) -> bool:
    return bool(info["success"] and not info["collision"])


# ------------------------------------------------------------------ the env
def test_check_env_passes():
    env = gym.make(ilrl_restock.ENV_ID)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


def test_the_state_layout_and_the_true_bounds(env):
    layout = env.state_layout
    assert isinstance(layout, StateLayout)
    assert layout.continuous == (2, 3, 4) and layout.context == (0, 1)
    assert layout.feature_names == ("kind", "level", "slot_x", "box_x", "mass")
    assert layout.local == ("slide",)  # dragged along a board, past the box or into it
    box = env.observation_space
    np.testing.assert_allclose(box.low, [0, 0, 0.35, 0.1, 0.3])
    np.testing.assert_allclose(box.high, [2, 2, 1.0, 1.15, 25])
    classes, masses = set(), {k: [] for k in (BOOK, PARCEL, CRATE)}
    for state in sampled_states(env, 600):
        assert box.contains(state)
        classes.add((int(state[0]), int(state[1])))
        masses[int(state[0])].append(state[4])
        assert abs(state[2] - state[3]) >= 0.5 * (0.40 + BOX) + 0.03  # the slot is free
    # Seven task classes: books and parcels to any level, crates to level 0.
    assert classes == {(k, lv) for k in (BOOK, PARCEL) for lv in range(3)} | {(CRATE, 0)}
    assert 0.3 <= min(masses[BOOK]) and max(masses[BOOK]) <= 1.5
    assert 1.0 <= min(masses[PARCEL]) and max(masses[PARCEL]) <= 9.0
    assert 15.0 <= min(masses[CRATE]) and max(masses[CRATE]) <= 25.0


def test_same_seed_same_episode_and_one_step_per_episode(env):
    def episode(seed):
        obs, _ = env.reset(seed=seed)
        return obs, *env.step(RestockTeacher().plan(env))

    first = episode(11)
    episode(3)
    second = episode(11)
    assert data_equivalence(first[:5], second[:5], exact=True)
    assert first[3] is True and first[4] is False
    with pytest.raises(RuntimeError, match="reset"):
        env.step(lift_plan(0))
    # Different seeds give different tasks.
    assert len({tuple(s) for s in sampled_states(env, 20)}) == 20


def test_actions_by_array_text_and_sequence_agree(env):
    env.reset(seed=5)
    seq = lift_plan(env.level)
    array = env.action_space.to_array(seq)
    assert env.action_space.contains(array)
    by = [env.simulate(a)["reward"] for a in (seq, str(seq), array)]
    assert by[0] == by[1] == by[2]
    for _ in range(50):
        assert isinstance(env.action_space.to_sequence(env.action_space.sample()), ActionSequence)
    with pytest.raises(ValueError, match="unknown reference"):
        env.simulate("grasp:slot_3")
    with pytest.raises(ValueError, match="max_length"):
        env.simulate(" ".join(["retract:rest"] * 13))


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"colour": 1}, "unknown reset option"),
        ({"kind": 3}, "kind"),
        ({"kind": 1.0}, "must be an int"),
        ({"kind": 2, "level": 1}, "crate goes to level 0"),
        ({"level": 3}, "level"),
        ({"kind": 0, "mass": 5.0}, "mass must lie"),
        ({"slot": 1.2}, "slot must lie"),
        ({"box": 0.05}, "box must lie"),
        ({"slot": 0.5, "box": 0.7}, "apart"),
    ],
)
def test_reset_options_are_validated(env, options, match):
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=options)


def _flight(a, b) -> float:
    return 0.5 + 2.0 * float(np.hypot(b[0] - a[0], b[1] - a[1]))


def test_rewards_follow_eq_7_and_the_work_written_out(env):
    env.reset(seed=0, options=task(BOOK, 2, 0.5, 1.0, 1.0))
    info = env.simulate(lift_plan(2))
    assert ok(info) and info["item"] == "slot"
    rest, item, slot = (0.7, 1.0), (TROLLEY_X, 0.3), (0.5, 1.3)
    carry = 1.0 * 9.81 * (1.3 - 0.3 + 0.05) + 0.5 * 1.0 * np.hypot(0.75, 1.0)
    work = _flight(rest, item) + _flight(item, slot) + carry + _flight(slot, rest)
    assert info["work"] == pytest.approx(work)
    assert info["reward"] == pytest.approx(30.0 / (30.0 + work))
    # Hoisting costs more, sliding a crate along the board costs friction.
    hoist = env.simulate(hoist_plan(2))
    assert ok(hoist) and hoist["reward"] < info["reward"]
    env.reset(seed=0, options=task(CRATE, 0, 0.5, 1.0, 20.0))
    slid = env.simulate(slide_plan())
    drag = 1.5 + (0.75) * (1.0 + 0.3 * 20.0 * 9.81)
    work = _flight(rest, item) + drag + _flight((0.5, 0.3), rest)
    assert ok(slid) and slid["work"] == pytest.approx(work)
    wrong = env.simulate("grasp:item slide:slot_0 retract:slot_1")  # not back at rest
    assert not wrong["success"] and not wrong["collision"] and wrong["reward"] == 0.0


def _swept_hits(start: float, end: float, width: float, other: float, size: float) -> bool:
    """The geometry, written out: an object ``width`` wide sweeps from start to end."""
    low, high = min(start, end) - width / 2, max(start, end) + width / 2
    return low <= other + size / 2 and other - size / 2 <= high


GRID = np.round(np.arange(0.35, 1.0001, 0.05), 6)
BOXES = np.round(np.arange(0.1, 1.1501, 0.05), 6)


def test_a_slide_collides_exactly_where_the_box_is_in_its_way(env):
    hits = misses = 0
    for kind, slot, box in itertools.product((BOOK, PARCEL, CRATE), GRID, BOXES):
        if abs(slot - box) < 0.305:
            continue
        mass = {BOOK: 1.0, PARCEL: 3.0, CRATE: 20.0}[kind]
        env.reset(seed=0, options=task(kind, 0, slot, box, mass))
        info = env.simulate(slide_plan())
        expected = _swept_hits(TROLLEY_X, slot, WIDTH[kind], box, BOX)
        assert info["collision"] == expected, (kind, slot, box)
        assert info["success"] == (not expected)
        if kind == CRATE:
            assert expected == (box < slot)  # the box stands between the trolley and the slot
            hits, misses = hits + expected, misses + (not expected)
        # Moving the box to the far end first always makes room.
        assert ok(env.simulate(make_room_plan("lift")))
        assert ok(env.simulate(make_room_plan("slide")))
    # Both outcomes are common: the learner has to learn where.
    assert hits > 0.3 * (hits + misses) and misses > 0.3 * (hits + misses)


def test_lift_slips_exactly_above_its_payload_and_hoist_carries_parcels_anywhere(env):
    slipped = 0
    for level, slot, mass in itertools.product(range(3), (0.4, 0.9), np.arange(1.0, 9.01, 0.25)):
        env.reset(seed=0, options=task(PARCEL, level, slot, 0.1 if slot > 0.6 else 1.1, mass))
        lift, hoist = env.simulate(lift_plan(level)), env.simulate(hoist_plan(level))
        heavy = mass > LIFT_LIMIT[level]
        assert lift["slipped"] == heavy and lift["success"] == (not heavy), (level, mass)
        assert not lift["collision"] and not hoist["collision"]  # harmless either way
        if heavy:
            assert lift["reward"] == 0.0 and lift["item"] == "floor"
        assert ok(hoist) and not hoist["slipped"]
        if not heavy:
            assert hoist["reward"] < lift["reward"]  # the hoist is slower and costs more
        slipped += heavy
    assert slipped > 0
    for level, mass in itertools.product(range(3), (0.3, 1.5)):  # books: lifted anywhere
        env.reset(seed=0, options=task(BOOK, level, 0.5, 1.0, mass))
        assert ok(env.simulate(lift_plan(level)))
    for mass in (15.0, 25.0):  # crates: carried by neither
        env.reset(seed=0, options=task(CRATE, 0, 0.5, 1.0, mass))
        for seq in (lift_plan(0), hoist_plan(0)):
            info = env.simulate(seq)
            assert info["slipped"] and info["reward"] == 0.0 and not info["collision"]


def test_setting_down_onto_the_box_or_on_the_wrong_level(env):
    env.reset(seed=0, options=task(PARCEL, 1, 0.5, 1.0, 3.0))
    onto = env.simulate("grasp:item lift:box retract:rest")
    assert onto["collision"] and onto["collision_step"] == 1 and onto["reward"] == -1.0
    wrong = env.simulate(lift_plan(2))  # the slot's place, one level too high
    assert not wrong["success"] and not wrong["collision"] and wrong["item"] == "level_2"
    dropped = env.simulate("grasp:item lift:rest")  # let go in the air
    assert dropped["item"] == "floor" and dropped["reward"] == 0.0
    env.reset(seed=0, options=task(CRATE, 0, 0.9, 0.3, 20.0))
    # The box thrown to the floor makes room, but leaves a mess: a failure.
    mess = env.simulate("grasp:box lift:rest grasp:item slide:slot_0 retract:rest")
    assert not mess["success"] and not mess["collision"]


# ---------------------------------------------------------- brute force
STATES = [
    task(BOOK, 2, 0.5, 1.0, 1.0),
    task(PARCEL, 2, 0.5, 0.1, 8.0),
    task(PARCEL, 1, 0.9, 0.2, 3.0),
    task(CRATE, 0, 0.5, 1.0, 20.0),
    task(CRATE, 0, 0.9, 0.3, 20.0),
    task(BOOK, 0, 0.9, 0.3, 0.3),
]


def _check_plan_against(env: RestockEnv, sequences: list[ActionSequence]) -> int:
    teacher = RestockTeacher()
    plan = teacher.plan(env)
    best = env.simulate(plan)
    assert ok(best)
    approved = 0
    for i, seq in enumerate(sequences):
        info = env.simulate(seq)
        if ok(info) or i % 10 == 0:  # judge simulates too: every success, and a sample
            assert teacher.judge(env, seq) == ok(info)
        approved += ok(info)
        assert info["reward"] <= best["reward"] + 1e-12, (seq, plan)
        if info["success"]:
            assert 0.0 < info["reward"] < 1.0
        assert info["collision"] == (info["reward"] == -1.0)
    return approved


@pytest.mark.parametrize("options", STATES)
def test_the_teachers_plan_beats_every_short_sequence_that_grasps_the_item_first(env, options):
    env.reset(seed=0, options=options)
    _check_plan_against(env, all_sequences(env, 3, first="grasp:item"))


@pytest.mark.slow
@pytest.mark.parametrize("options", STATES)
def test_the_teachers_plan_beats_every_sequence_of_up_to_three_steps(env, options):
    env.reset(seed=0, options=options)
    approved = _check_plan_against(env, all_sequences(env, 3))
    # A crate with the box in the way has no solution of three steps.
    assert (approved == 0) == (options["kind"] == CRATE and options["box"] < options["slot"])


@pytest.mark.parametrize(
    ("width", "slot", "box", "plan"),
    [
        (1.4, 0.9, 0.3, make_room_plan("lift")),
        (1.4, 0.5, 0.1, make_room_plan("lift")),
        # On a long shelf the box's nearest free place is the slot's place a level up.
        (2.0, 0.5, 0.1, make_room_plan("lift", "slot_1")),
        (2.0, 1.6, 1.2, make_room_plan("lift")),
    ],
)
def test_a_crate_behind_the_box_needs_the_box_moved_first(width, slot, box, plan):
    # Every five-step sequence that moves something in two steps, then slides the
    # crate: the plan is the best of them.
    env = make_env(RestockTable(width=width))
    env.reset(seed=0, options=task(CRATE, 0, slot, box, 20.0))
    steps = env.action_sequence_space.steps
    tail = [Step.parse("grasp:item"), Step.parse("slide:slot_0"), Step.parse("retract:rest")]
    family = [ActionSequence((a, b, *tail)) for a, b in itertools.product(steps, repeat=2)]
    assert RestockTeacher().plan(env) == plan
    assert _check_plan_against(env, family) >= 4  # at least the four ways of ROOM


def test_the_plan_succeeds_in_every_sampled_state_and_uses_every_way(env):
    teacher = RestockTeacher()
    plans = set()
    for state in sampled_states(env, 600):
        reset_to(env, state)
        plan = teacher.plan(env)
        info = env.simulate(plan)
        assert ok(info), (state, plan, info["reason"])
        assert plan in teacher.alternatives(env)
        # The plan is the best of the alternatives a person might show.
        for other in teacher.alternatives(env):
            assert env.simulate(other)["reward"] <= info["reward"] + 1e-12
        plans.add(str(plan) if int(state[0]) == CRATE else plan[1].primitive)
    assert plans == {"lift", "hoist", str(slide_plan()), str(make_room_plan("lift"))}


def _outcomes(env: RestockEnv, n: int) -> dict:
    """Over ``n`` seeds: how often each harmless failure and each collision occurs."""
    counts = dict.fromkeys(
        ("parcels", "lift_slips", "crates", "crate_slide_hits", "crate_slide_works"), 0
    )
    for state in sampled_states(env, n):
        reset_to(env, state)
        kind, level = int(state[0]), int(state[1])
        if kind == PARCEL:
            counts["parcels"] += 1
            lift = env.simulate(lift_plan(level))
            if lift["slipped"]:
                assert not lift["collision"] and lift["reward"] == 0.0
                assert RestockTeacher().plan(env) == hoist_plan(level)  # another primitive
                counts["lift_slips"] += 1
        elif kind == CRATE:
            counts["crates"] += 1
            slide = env.simulate(slide_plan())
            counts["crate_slide_hits"] += slide["collision"]
            counts["crate_slide_works"] += ok(slide)
    return counts


def test_the_harmless_failure_and_the_local_only_class_really_occur(env):
    counts = _outcomes(env, 600)
    # About a third of the parcels are too heavy to lift to their level.
    assert 0.2 < counts["lift_slips"] / counts["parcels"] < 0.5, counts
    # The straight slide of a crate collides in a good part of the states and works in the rest.
    assert counts["crate_slide_hits"] + counts["crate_slide_works"] == counts["crates"]
    assert 0.3 < counts["crate_slide_hits"] / counts["crates"] < 0.8, counts
    assert counts["crates"] > 150


@pytest.mark.slow
def test_every_way_of_stocking_a_crate_slides_it(env):
    # Exhaustively up to three steps, and for the five-step plans: no sequence that
    # stocks a crate does without the local primitive.
    for options in (task(CRATE, 0, 0.5, 1.0, 15.0), task(CRATE, 0, 0.7, 0.2, 25.0)):
        env.reset(seed=0, options=options)
        for seq in all_sequences(env, 3):
            if ok(env.simulate(seq)):
                assert "slide" in seq.primitives, seq


# ----------------------------------------------- teacher and segmenter
def test_demonstrations_segment_back_into_the_plan(env):
    teacher, segmenter = RestockTeacher(seed=7), RestockSegmenter()
    for i in range(200):
        env.reset(seed=i)
        demo = teacher.demonstrate(env)
        assert demo.intended == teacher.plan(env)
        assert segmenter.segment(demo.trajectory) == demo.intended
        assert demo.metadata["task"]["kind"] == int(env.state[0]) and demo.metadata["seed"] == 7
    assert teacher.n_demonstrations == 200


def test_performed_alternatives_segment_back_and_count(env):
    teacher, segmenter = RestockTeacher(seed=1), RestockSegmenter()
    n = 0
    for i in range(100):
        env.reset(seed=i)
        for seq in teacher.alternatives(env):
            demo = teacher.perform(env, seq)
            n += 1
            assert demo.intended == seq and not demo.exact
            if not env.simulate(seq)["collision"]:
                assert segmenter.segment(demo.trajectory) == seq
    assert teacher.n_demonstrations == n


def test_the_segmenter_reads_other_sequences_too(env):
    env.reset(seed=0, options=task(PARCEL, 1, 0.9, 0.3, 3.0))
    segmenter = RestockSegmenter()
    for text in (
        "grasp:item hoist:slot_2 grasp:slot_2 lift:slot_1 retract:rest",
        "grasp:box slide:end retract:item",
        "lift:end grasp:item slide:slot_0 hoist:rest",
        "retract:box grasp:end",
    ):
        trajectory = env.simulate(text)["trajectory"]
        assert segmenter.segment(trajectory) == ActionSequence.parse(text)


def test_the_segmenter_refuses_what_it_cannot_read(env):
    env.reset(seed=0)
    trajectory = env.simulate(lift_plan(0))["trajectory"]
    even = Trajectory(trajectory.t[:-1], trajectory.hand[:-1], trajectory.gripper[:-1], {})
    with pytest.raises(ValueError, match="two waypoints per step"):
        RestockSegmenter().segment(even)
    bare = Trajectory(trajectory.t, trajectory.hand, trajectory.gripper, {})
    with pytest.raises(ValueError, match="no reference points"):
        RestockSegmenter().segment(bare)


def test_the_teacher_refuses_another_env():
    with pytest.raises(TypeError, match="RestockEnv"):
        RestockTeacher().plan(object())
    with pytest.raises(ValueError, match="lift, slide or hoist"):
        make_room_plan("throw")
    with pytest.raises(ValueError, match="end, slot_1 or slot_2"):
        make_room_plan("lift", "slot_0")


# ------------------------------------------------------------ the plugin
def test_the_task_object():
    assert isinstance(TASK, Task) and TASK.name == "restock"
    assert [e.name for e in TASK.experiments] == ["restock", "restock-crates"]
    assert TASK.experiment("restock").episodes == 150
    assert TASK.teachers == ("scripted",) and TASK.make_env.__module__ == "ilrl_restock"
    table = TASK.env_table(**TASK.experiment("restock-crates").env)
    assert table.crate_fraction == 1.0 and TASK.longest_plan(table) == 5
    env = TASK.make_env(table, max_length=6)
    assert env.action_sequence_space.max_length == 6
    assert {int(s[0]) for s in sampled_states(env, 30)} == {CRATE}
    segmenter = TASK.make_segmenter()
    teacher = TASK.make_teacher(TeacherRequest("scripted", env, segmenter, seed=3))
    assert teacher.seed == 3
    with pytest.raises(ValueError, match="scripted"):
        TASK.make_teacher(TeacherRequest("terminal", env, segmenter, seed=3))


def test_the_env_table_is_strict_and_frozen():
    table = RestockTable(width=2, parcel_fraction=0.5)  # an int where a float goes is fine
    assert make_env(table).observation_space.high[2] == pytest.approx(1.6)
    assert RestockGeometry(**table.model_dump()).end_x == pytest.approx(1.9)
    for bad in (
        {"width": "1.4"},
        {"width": 1.0},
        {"colour": 1},
        {"crate_fraction": 1.5},
        {"lift_payload": 20.0},
    ):
        with pytest.raises(pydantic.ValidationError):
            RestockTable(**bad)
    with pytest.raises(pydantic.ValidationError, match="at most 1"):
        RestockTable(parcel_fraction=0.6, crate_fraction=0.6)
    with pytest.raises(pydantic.ValidationError, match="must not exceed"):
        RestockTable(lift_payload=5.0, lift_payload_top=6.0)
    with pytest.raises(pydantic.ValidationError):
        table.width = 1.5
    config = RestockTable.model_config
    assert config["strict"] and config["extra"] == "forbid" and config["frozen"]


# ------------------------------------------------------------ the learner
def test_the_learner_reads_the_layout_with_no_settings(env):
    learner = InteractiveLearner(env, RestockTeacher(), RestockSegmenter(), seed=0)
    assert learner.layout is env.state_layout
    # Positions and the mass are measured in units of their ranges, scaled by 0.5.
    np.testing.assert_allclose(
        learner.state_factors.numpy(), [1, 1, 0.5 / 0.65, 0.5 / 1.05, 0.5 / 24.7], rtol=1e-6
    )
    episodes = [outcome.episode for outcome in learner.run(6)]
    assert episodes[0].outcome == "demonstration" and episodes[0].success
    assert not any(ep.collision for ep in episodes)
    assert LEVEL_Z == (0.3, 0.8, 1.3)
