"""Segmentation accuracy: demonstrations must read back as the sequence meant.

The rates are printed (run with ``-s``) and asserted; the issue asks for at
least 98% of 200 scripted-teacher demonstrations over random 1-3 box tasks.
"""

from __future__ import annotations

import collections

import numpy as np
import pytest

pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

from ilrl.actions import ActionSequence
from ilrl.motion import Trajectory
from ilrl.tasks.tabletop import (
    HumanMotion,
    HumanStyle,
    ScriptedTeacher,
    SymbolicTabletop,
    TabletopGeometry,
    ViaPointMotion,
    perform,
    plan_sequence,
)


def confusions(pairs: list[tuple[ActionSequence, ActionSequence]]) -> collections.Counter:
    """Step-level confusions (intended -> read) of the misread sequences."""
    out: collections.Counter = collections.Counter()
    for intended, read in pairs:
        if intended == read:
            continue
        if len(intended) != len(read):
            out[f"length {len(intended)} -> {len(read)}"] += 1
            continue
        for a, b in zip(intended, read, strict=True):
            if a != b:
                out[f"{a} -> {b}"] += 1
    return out


def teacher_rate(
    library, n: int, seed: int, **teacher_options
) -> tuple[float, collections.Counter]:
    teacher = ScriptedTeacher(seed=seed, **teacher_options)
    pairs = []
    for i in range(n):
        env = SymbolicTabletop(seed=seed * 100_000 + i)
        # Every kind of task equally often: 1, 2, 3 boxes; base or upper box.
        env.reset(n_boxes=1 + i % 3, box_index=0 if i % 2 == 0 else None)
        demo = teacher.demonstrate(env)
        pairs.append((demo.intended, library.segment(demo.trajectory)))
    rate = sum(a == b for a, b in pairs) / n
    return rate, confusions(pairs)


def test_scripted_teacher_demonstrations_segment_back(library):
    rate, confused = teacher_rate(library, 200, seed=1)
    print(f"\nscripted teacher, 200 demonstrations: {rate:.1%} exact; confusions: {dict(confused)}")
    assert rate >= 0.98, confused


def test_less_than_optimal_teacher_segments_back(library):
    rate, confused = teacher_rate(library, 60, seed=2, prefer_lift=True, store="store_b")
    print(f"\nlifting teacher, 60 demonstrations: {rate:.1%} exact; confusions: {dict(confused)}")
    assert rate >= 0.98, confused


def test_robot_style_trajectories_segment_back(library, geometry):
    rng = np.random.default_rng(3)
    pairs = []
    for i in range(60):
        env = SymbolicTabletop(geometry, seed=3000 + i)
        env.reset(n_boxes=1 + i % 3, box_index=0 if i % 2 == 0 else None)
        plan = plan_sequence(env.task, env.reference_positions(), geometry.obstacle)
        trajectory, _ = perform(plan, geometry.scene(env.task), library, rng)
        pairs.append((plan, library.segment(trajectory)))
    rate = sum(a == b for a, b in pairs) / len(pairs)
    print(f"\nlibrary-generated (robot style), 60: {rate:.1%} exact; {dict(confusions(pairs))}")
    assert rate >= 0.95


def test_stop_and_go_robot_trajectories_segment_back(library, geometry):
    # A scripted controller that stops at every via point (approach height, lift height).
    pairs = []
    for i in range(45):
        env = SymbolicTabletop(geometry, seed=4000 + i)
        env.reset(n_boxes=1 + i % 3, box_index=0 if i % 2 == 0 else None)
        plan = plan_sequence(env.task, env.reference_positions(), geometry.obstacle)
        motion = ViaPointMotion(rate=240.0, speed=0.2 + 0.01 * (i % 10), approach=0.1)
        trajectory, _ = perform(plan, geometry.scene(env.task), motion, np.random.default_rng(i))
        pairs.append((plan, library.segment(trajectory)))
    rate = sum(a == b for a, b in pairs) / len(pairs)
    print(f"\nvia-point robot, 45: {rate:.1%} exact; {dict(confusions(pairs))}")
    assert rate >= 0.95


def test_segmentation_is_invariant_to_table_height_and_sampling(library):
    # Another table height, a faster recorder: the same reading.
    geometry = TabletopGeometry(table_height=0.74)
    env = SymbolicTabletop(geometry, seed=4)
    env.reset(n_boxes=3, box_index=0)
    plan = plan_sequence(env.task, env.reference_positions(), geometry.obstacle)
    style = HumanStyle(rate=240.0)
    trajectory, _ = perform(
        plan, geometry.scene(env.task), HumanMotion(style), np.random.default_rng(5)
    )
    assert library.segment(trajectory) == plan


def test_unusual_sequences_segment_too(library, geometry):
    # Not only the planner's sequences: a retract in the middle, a grasp released where it was.
    rng = np.random.default_rng(6)
    task = geometry.sample_task(rng, n_boxes=2, box_index=0)
    for text in (
        "grasp:start_1 displace:store_a_0 retract:rest "
        "grasp:start_0 displace:target_0 retract:rest",
        "grasp:start_0 push:target_0 grasp:target_0 displace:store_b_0 retract:rest",
        "grasp:start_1 displace:store_b_2 grasp:store_b_2 displace:target_1 retract:rest",
    ):
        seq = ActionSequence.parse(text)
        trajectory, _ = perform(seq, geometry.scene(task), HumanMotion(HumanStyle.sample(rng)), rng)
        assert library.segment(trajectory) == seq, text


def test_gripper_glitches_are_not_primitives(library, geometry):
    env = SymbolicTabletop(geometry, seed=9)
    env.reset(n_boxes=3, box_index=0)
    demo = ScriptedTeacher(seed=9).demonstrate(env)
    traj = demo.trajectory
    gripper = traj.gripper.copy()
    rng = np.random.default_rng(9)
    rate = 1.0 / float(np.median(np.diff(traj.t)))
    # Flip the gripper for 50 ms at ten random places away from the real switches.
    switches = np.flatnonzero(gripper[1:] != gripper[:-1])
    width = max(int(0.05 * rate), 1)
    for k in rng.choice(len(gripper) - 2 * width, 10, replace=False) + width:
        if np.abs(switches - k).min() > 0.5 * rate:
            gripper[k : k + width] = ~gripper[k : k + width]
    noisy = Trajectory(traj.t, traj.hand, gripper, traj.references)
    assert library.segment(noisy) == demo.intended


def test_debounce():
    from ilrl.tasks.tabletop.library import debounce

    g = np.array([0, 0, 1, 0, 0, 0, 1, 1, 1, 1, 0, 1], dtype=bool)
    # The one-frame blips at 2 and 10 go; the long run and the final switch stay.
    assert debounce(g, 2).tolist() == [0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1]
    assert debounce(np.array([1, 1, 1, 0], dtype=bool), 5).tolist() == [1, 1, 1, 0]
    assert debounce(g, 1).tolist() == g.tolist()


def test_segmentation_details(library, geometry):
    env = SymbolicTabletop(geometry, seed=7)
    demo = ScriptedTeacher(seed=7).demonstrate(env)
    result = library.segment_detailed(demo.trajectory)
    assert result.sequence == demo.intended
    assert result.segments[0].start == 0
    for before, after in zip(result.segments[:-1], result.segments[1:], strict=True):
        assert before.end == after.start  # boundaries are shared frames
    for segment in result.segments:
        assert segment.reference_distance < 0.02
        scores = segment.log_likelihoods
        assert np.isfinite(scores[segment.step.primitive])
        if segment.step.primitive in ("displace", "push"):  # the same gripper pattern
            assert scores[segment.step.primitive] == max(scores["displace"], scores["push"])
    assert set(b.end for b in result.segments) <= set(result.candidates)


def test_segment_needs_reference_points_and_enough_motion(library):
    t = np.linspace(0.0, 2.0, 50)
    hand = np.zeros((50, 3))
    with pytest.raises(ValueError, match="no reference points"):
        library.segment(Trajectory(t, hand, np.zeros(50, bool)))
    short = Trajectory(t[:3], hand[:3], np.zeros(3, bool), {"rest": np.zeros(3)})
    with pytest.raises(ValueError, match="cannot be segmented"):
        library.segment(short)


@pytest.mark.slow
def test_many_teachers_many_tasks(library):
    rate, confused = teacher_rate(library, 600, seed=8)
    print(f"\nscripted teacher, 600 demonstrations: {rate:.1%} exact; confusions: {dict(confused)}")
    assert rate >= 0.98
