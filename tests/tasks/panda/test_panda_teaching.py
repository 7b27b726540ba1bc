"""The shelf task's scripted teacher and HMM library: best safe plans, demos, segmentation."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)
pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)
from ilrl.actions import ActionSequence, Step
from ilrl.demonstrations.trajectory import load_demonstration, save_demonstration
from ilrl.tasks.panda import PandaLibrary, ScriptedTeacher, candidate_plans
from ilrl.tasks.panda.library import build_examples

S = ActionSequence.parse


def at(env, distance, bearing=0.0, fragile=False):
    env.reset(seed=0, options={"fragile": fragile, "distance": distance, "bearing": bearing})


@pytest.mark.parametrize(
    ("distance", "fragile", "plan"),
    [
        (0.5, False, "grasp:item drop:bin retract:rest"),
        (0.82, False, "reach:item drop:bin retract:rest"),
        (0.5, True, "grasp:item place:shelf retract:rest"),
        (0.82, True, "reach:item place:pad grasp:pad place:shelf retract:rest"),
    ],
)
def test_the_plan_in_each_part_of_the_state(shared_env, distance, fragile, plan):
    at(shared_env, distance, 0.1, fragile)
    assert ScriptedTeacher().plan(shared_env) == S(plan)


@pytest.mark.slow
@pytest.mark.parametrize(("distance", "fragile"), [(0.72, False), (0.82, True)])
def test_no_short_sequence_beats_the_plan(shared_env, distance, fragile):
    # Brute force over every sequence of two steps and a retract: none that
    # succeeds without a collision earns more than the teacher's plan.
    at(shared_env, distance, -0.2, fragile)
    teacher = ScriptedTeacher()
    best = shared_env.simulate(teacher.plan(shared_env))["reward"]
    steps = shared_env.action_sequence_space.steps
    good = 0
    for a, b in itertools.product(steps, steps):
        seq = ActionSequence([a, b, Step("retract", "rest")])
        info = shared_env.simulate(seq)
        if info["success"] and not info["collision"]:
            good += 1
            assert info["reward"] <= best + 1e-12, seq
        assert teacher.judge(shared_env, seq) == (info["success"] and not info["collision"])
    assert good >= (0 if fragile else 1)


def test_judge_approves_what_works_and_rejects_the_rest(shared_env):
    teacher = ScriptedTeacher()
    at(shared_env, 0.82, 0.0, True)
    assert teacher.judge(shared_env, S("reach:item place:pad grasp:pad place:shelf retract:rest"))
    assert not teacher.judge(shared_env, S("reach:item place:shelf retract:rest"))  # the wall
    assert not teacher.judge(shared_env, S("grasp:item place:shelf retract:rest"))  # too far
    longer = S("reach:item place:pad grasp:pad place:pad grasp:pad place:shelf retract:rest")
    assert shared_env.simulate(longer)["success"]
    assert not teacher.judge(shared_env, longer)  # longer than the plan
    assert ScriptedTeacher(max_extra_steps=None).judge(shared_env, longer)
    with pytest.raises(ValueError, match="max_extra_steps"):
        ScriptedTeacher(max_extra_steps=-1)


def test_the_candidates_are_the_direct_and_the_pad_plans():
    plans = candidate_plans(True)
    assert len(plans) == 12 and len(set(plans)) == 12
    assert all(str(p[-1]) == "retract:rest" for p in plans)
    assert {str(p[-2]).split(":")[1] for p in plans} == {"shelf"}
    assert {str(p[-2]).split(":")[1] for p in candidate_plans(False)} == {"bin"}


def test_a_demonstration_is_the_plan_performed_and_saved_like_the_tabletops(shared_env, tmp_path):
    at(shared_env, 0.82, 0.2, True)
    teacher = ScriptedTeacher(seed=3)
    demo = teacher.demonstrate(shared_env)
    assert demo.intended == teacher.plan(shared_env)
    assert demo.metadata["task"] == shared_env.task.as_dict()
    traj = demo.trajectory
    np.testing.assert_allclose(traj.hand[0], shared_env.rest, atol=1e-9)
    assert set(traj.references) == set(shared_env.reference_positions())
    # The gripper closes and opens twice each: two takes, two puts.
    changes = np.flatnonzero(traj.gripper[1:] != traj.gripper[:-1])
    assert len(changes) == 4
    path = save_demonstration(tmp_path / "demo.npz", demo)
    back = load_demonstration(path)
    assert back.intended == demo.intended and back.metadata == demo.metadata
    np.testing.assert_array_equal(back.trajectory.hand, traj.hand)
    # The same seed and index: the same performance.
    again = ScriptedTeacher(seed=3).demonstrate(shared_env)
    np.testing.assert_array_equal(again.trajectory.hand, traj.hand)
    assert teacher.n_demonstrations == 1


def test_the_hooks_give_the_candidates_and_perform_any_of_them(shared_env):
    at(shared_env, 0.5, 0.1, False)
    teacher = ScriptedTeacher(seed=3)
    assert teacher.alternatives(shared_env) == candidate_plans(False)
    shown = ScriptedTeacher(seed=3).demonstrate(shared_env)
    performed = teacher.perform(shared_env, teacher.plan(shared_env))
    np.testing.assert_array_equal(shown.trajectory.hand, performed.trajectory.hand)
    assert shown.metadata == performed.metadata and teacher.n_demonstrations == 1


def test_a_careless_demonstration_on_the_arm(shared_env, library):
    from ilrl.teaching import Fallible

    at(shared_env, 0.82, 0.0, True)
    teacher = Fallible(ScriptedTeacher(seed=1), 1.0, kinds=("careless",))
    demo = teacher.demonstrate(shared_env)
    assert demo.metadata["mistake"] == "careless"
    assert demo.intended in candidate_plans(True)
    assert not ScriptedTeacher().judge(shared_env, demo.intended)
    # What the arm ran (up to a collision, if any) is what the library reads.
    assert len(library.segment(demo.trajectory)) >= 1


@pytest.fixture(scope="module")
def library():
    return PandaLibrary.default()


def test_the_default_library_knows_the_five_primitives(library):
    assert set(library.primitives) == {"grasp", "reach", "place", "drop", "retract"}


@pytest.mark.slow
def test_segmentation_of_held_out_demonstrations(shared_env, library):
    """At least 98% of held-out demonstrations read back exactly (seed 1; the library's is 0).

    The teacher's own demonstrations (its best plans) for random tasks; and
    every candidate plan the arm completes, performed by random people. Of
    those, a leaning re-grasp at the pad right after setting the item down
    there (``place:pad reach:pad``, never a best plan) is the one step the
    library confuses (with ``grasp:pad``): it is counted apart.
    """
    teacher = ScriptedTeacher(seed=1)
    rng = np.random.default_rng(1)
    exact, n = 0, 50
    for _ in range(n):
        shared_env.reset(seed=int(rng.integers(2**31)))
        demo = teacher.demonstrate(shared_env)
        exact += library.segment(demo.trajectory) == demo.intended
    assert exact >= 0.98 * n, f"{exact} of {n}"
    _, demos = build_examples(seed=1, n_tasks=15, env=shared_env)
    regrasp = [d for d in demos if "place:pad reach:pad" in str(d[1])]
    others = [d for d in demos if d not in regrasp]
    exact = sum(library.segment(traj) == seq for traj, seq in others)
    assert len(others) >= 40 and exact >= 0.98 * len(others), f"{exact} of {len(others)}"
    for traj, seq in regrasp:
        got = library.segment(traj)
        assert [s for s, g in zip(seq, got, strict=True) if s != g] in ([], [Step("reach", "pad")])


def test_a_segment_that_ends_above_a_point_names_the_point(shared_env, library):
    at(shared_env, 0.5, 0.1, False)
    demo = ScriptedTeacher(seed=0).demonstrate(shared_env)
    segments = library.segment_detailed(demo.trajectory).segments
    assert [str(s.step) for s in segments] == ["grasp:item", "drop:bin", "retract:rest"]
    drop = segments[1]
    assert drop.end_point[2] == pytest.approx(shared_env.layout.travel_height, abs=0.01)


def test_a_trajectory_without_references_is_refused(shared_env, library):
    from ilrl.motion import Trajectory

    at(shared_env, 0.5)
    traj = ScriptedTeacher().demonstrate(shared_env).trajectory
    bare = Trajectory(traj.t, traj.hand, traj.gripper, {})
    with pytest.raises(ValueError, match="no reference points"):
        library.segment(bare)
