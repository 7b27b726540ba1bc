from __future__ import annotations

import io

import numpy as np
import pytest

pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

from ilrl.actions import ActionSequence
from ilrl.demonstrations import Demonstration, save_demonstration
from ilrl.tasks.tabletop import (
    Footprint,
    ScriptedTeacher,
    SymbolicTabletop,
    TabletopGeometry,
    TaskState,
    TerminalTeacher,
    plan_sequence,
    workspace_map,
)
from ilrl.tasks.tabletop.vocabulary import action_space
from ilrl.teaching import Teacher, TeacherQuit

S = ActionSequence.parse


def env_with(start, target, n_boxes, box_index, geometry=None) -> SymbolicTabletop:
    return SymbolicTabletop(geometry, TaskState(start, target, n_boxes, box_index))


# Start and target on the same side of the obstacle (clear path) or across it (blocked).
CLEAR = ((-0.25, -0.2), (0.25, -0.2))
BLOCKED = ((-0.25, 0.0), (0.25, 0.0))


@pytest.mark.parametrize(
    ("positions", "n", "b", "expected"),
    [
        (CLEAR, 1, 0, "grasp:start_0 push:target_0 retract:rest"),
        (BLOCKED, 1, 0, "grasp:start_0 displace:target_0 retract:rest"),
        (CLEAR, 2, 0, "grasp:start_0 push:target_0 retract:rest"),
        (BLOCKED, 2, 0, "grasp:start_0 displace:target_0 retract:rest"),
        (CLEAR, 2, 1, "grasp:start_1 displace:target_0 retract:rest"),
        (CLEAR, 3, 1, "grasp:start_1 displace:target_0 retract:rest"),
        (CLEAR, 3, 2, "grasp:start_2 displace:target_0 retract:rest"),
        (
            CLEAR,
            3,
            0,
            "grasp:start_1 displace:store_a_0 grasp:start_0 push:target_0 "
            "grasp:store_a_0 displace:target_1 retract:rest",
        ),
        (
            BLOCKED,
            3,
            0,
            "grasp:start_1 displace:store_a_0 grasp:start_0 displace:target_0 "
            "grasp:store_a_0 displace:target_1 retract:rest",
        ),
    ],
)
def test_plan_families(positions, n, b, expected):
    env = env_with(*positions, n, b)
    plan = ScriptedTeacher(seed=0).plan(env)
    assert plan == S(expected)
    info = env.simulate(plan)
    assert info["success"] and not info["collision"], info


def test_store_choice_and_less_than_optimal_teachers():
    # The stack on the right: store_b is the shorter detour.
    env = env_with((0.25, -0.05), (0.1, -0.25), 3, 0)
    assert "store_b_0" in ScriptedTeacher().plan(env).references
    assert "store_a_0" in ScriptedTeacher(store="store_a").plan(env).references
    lifting = ScriptedTeacher(prefer_lift=True).plan(env_with(*CLEAR, 1, 0))
    assert lifting == S("grasp:start_0 displace:target_0 retract:rest")
    with pytest.raises(ValueError, match="store must be"):
        plan_sequence(env.task, env.reference_positions(), None, store="store_c")


def test_a_store_next_to_the_target_is_avoided():
    geometry = TabletopGeometry()
    near_a = (geometry.store_a[0] + 0.06, geometry.store_a[1])
    env = env_with((-0.1, -0.25), near_a, 3, 0)
    assert "store_b_0" in ScriptedTeacher().plan(env).references


def test_push_margin_comes_from_the_env_or_the_teacher():
    geometry = TabletopGeometry()
    y = geometry.obstacle.half_extents[1] + geometry.box_size / 2 + 0.02  # a 2 cm gap
    env = env_with((-0.25, y), (0.25, y), 1, 0)
    assert ScriptedTeacher().plan(env).primitives[1] == "push"
    assert ScriptedTeacher(push_margin=0.03).plan(env).primitives[1] == "displace"
    env.keep_out = 0.03  # type: ignore[attr-defined]
    assert ScriptedTeacher().plan(env).primitives[1] == "displace"


def test_a_push_whose_box_would_graze_the_obstacle_is_not_planned():
    # The straight path passes 2 cm beside the obstacle: the box (2.5 cm half) would hit it.
    geometry = TabletopGeometry()
    y = geometry.obstacle.half_extents[1] + 0.02
    env = env_with((-0.25, y), (0.25, y), 1, 0)
    assert ScriptedTeacher().plan(env).primitives[1] == "displace"
    assert not env.simulate(S("grasp:start_0 push:target_0 retract:rest"))["success"]


@pytest.mark.parametrize(("n", "b"), [(1, 0), (2, 0), (2, 1), (3, 0), (3, 1), (3, 2)])
def test_plans_succeed_on_random_tasks_of_every_kind(n, b):
    env = SymbolicTabletop(seed=n * 10 + b)
    teacher = ScriptedTeacher()
    pushes = 0
    for _ in range(50):
        env.reset(n_boxes=n, box_index=b)
        plan = teacher.plan(env)
        assert teacher.judge(env, plan), (env.task, plan)
        pushes += "push" in plan.primitives
        assert len(plan) == (7 if n - b == 3 else 3)
    if b == 0:
        assert 0 < pushes < 50  # both cases occur over random tasks


def test_without_an_obstacle_footprint_the_teacher_tries_in_simulation():
    class Hidden(SymbolicTabletop):
        obstacle = None  # type: ignore[assignment]

    for positions, primitive in ((CLEAR, "push"), (BLOCKED, "displace")):
        env = Hidden(None, TaskState(*positions, 3, 0))
        assert ScriptedTeacher().plan(env).primitives[3] == primitive


def test_judge_approves_the_plan_and_rejects_failures():
    teacher = ScriptedTeacher()
    env = env_with(*BLOCKED, 1, 0)
    assert teacher.judge(env, teacher.plan(env))
    # A push into the obstacle is a collision.
    info = env.simulate(S("grasp:start_0 push:target_0 retract:rest"))
    assert info["collision"] and not info["success"]
    assert not teacher.judge(env, S("grasp:start_0 push:target_0 retract:rest"))
    three = env_with(*CLEAR, 3, 0)
    # Three boxes at once collapse.
    assert three.simulate(S("grasp:start_0 push:target_0 retract:rest"))["collapsed"]
    assert not teacher.judge(three, S("grasp:start_0 push:target_0 retract:rest"))
    # Wrong box, nothing held, unknown names: rejected, never an exception.
    assert not teacher.judge(three, S("grasp:start_2 displace:target_0 retract:rest"))
    assert not teacher.judge(three, S("displace:target_0 retract:rest"))
    assert not teacher.judge(three, S("grasp:start_0 fly:moon"))


def test_judge_rejects_pointless_steps_unless_allowed():
    one = env_with(*CLEAR, 1, 0)
    teacher = ScriptedTeacher()
    plan = teacher.plan(one)
    # Wandering about first still solves the task, but no person approves it.
    detour = S("retract:rest retract:store_a_0 " + str(plan))
    assert one.simulate(detour)["success"]
    assert teacher.judge(one, plan) and not teacher.judge(one, detour)
    assert ScriptedTeacher(max_extra_steps=2).judge(one, detour)
    assert ScriptedTeacher(max_extra_steps=None).judge(one, detour)
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="max_extra_steps must be a non-negative int"):
            ScriptedTeacher(max_extra_steps=bad)


def test_simulate_leaves_the_task_unchanged():
    env = env_with(*CLEAR, 3, 0)
    before = env.task
    env.simulate(S("grasp:start_1 displace:store_a_0 retract:rest"))
    assert env.task == before


def test_demonstrations_are_deterministic_and_describe_the_task(geometry):
    env = SymbolicTabletop(seed=5)
    a = ScriptedTeacher(seed=9).demonstrate(env)
    b = ScriptedTeacher(seed=9).demonstrate(env)
    c = ScriptedTeacher(seed=10).demonstrate(env)
    assert isinstance(a, Demonstration)
    assert np.array_equal(a.trajectory.hand, b.trajectory.hand)
    assert np.array_equal(a.trajectory.t, b.trajectory.t)
    assert not (
        len(a.trajectory) == len(c.trajectory) and np.allclose(a.trajectory.hand, c.trajectory.hand)
    )
    assert a.intended == ScriptedTeacher().plan(env)
    assert a.metadata["task"] == env.task.as_dict()
    assert a.metadata["source"] == "performed"
    refs = env.reference_positions()
    assert np.allclose(a.trajectory.hand[0], refs["rest"])
    assert np.linalg.norm(a.trajectory.hand[-1] - refs["rest"]) < 0.01
    assert sorted(a.trajectory.references) == sorted(refs)
    # Successive demonstrations of one teacher differ (a person never moves the same twice).
    teacher = ScriptedTeacher(seed=9)
    first, second = teacher.demonstrate(env), teacher.demonstrate(env)
    assert first.metadata["index"] == 0 and second.metadata["index"] == 1
    assert len(first.trajectory) != len(second.trajectory) or not np.allclose(
        first.trajectory.hand, second.trajectory.hand
    )


def test_the_human_style_differs_from_the_robot(library, geometry):
    env = SymbolicTabletop(geometry, seed=6)
    env.reset(n_boxes=1)
    demo = ScriptedTeacher(seed=1).demonstrate(env)
    from ilrl.tasks.tabletop import perform

    robot, _ = perform(demo.intended, geometry.scene(env.task), library, np.random.default_rng(0))

    def roughness(traj):
        dt = np.median(np.diff(traj.t))
        return np.median(np.abs(np.diff(traj.hand, 3, axis=0))) / dt**3

    assert roughness(demo.trajectory) > 5 * roughness(robot)  # tremor: a person is not smooth


def test_verify_repeats_misread_demonstrations(library):
    env = SymbolicTabletop(seed=7)
    teacher = ScriptedTeacher(library, seed=7, verify=True)
    demo = teacher.demonstrate(env)
    assert library.segment(demo.trajectory) == demo.intended
    with pytest.raises(ValueError, match="needs a library"):
        ScriptedTeacher(verify=True)


@pytest.mark.parametrize(
    ("positions", "n", "b", "expected"),
    [
        (CLEAR, 1, 0, {"push:target_0", "displace:target_0"}),
        (BLOCKED, 1, 0, {"push:target_0", "displace:target_0"}),
        (CLEAR, 2, 1, {"displace:target_0"}),  # the base stands on a box: no push
    ],
)
def test_the_alternatives_are_the_push_ignoring_the_obstacle_and_the_lift(
    positions, n, b, expected
):
    env = env_with(*positions, n, b)
    teacher = ScriptedTeacher()
    alternatives = teacher.alternatives(env)
    assert teacher.plan(env) in alternatives and len(set(alternatives)) == len(alternatives)
    assert {str(a[1]) for a in alternatives} == expected
    works = {str(a[1]): teacher.judge(env, a) for a in alternatives}
    # Across the obstacle the push collides: the careless demonstration a person makes.
    assert works.get("push:target_0", True) is (positions is CLEAR)
    assert works["displace:target_0"]


def test_three_boxes_have_both_storage_places_as_alternatives():
    alternatives = ScriptedTeacher().alternatives(env_with(*CLEAR, 3, 0))
    assert len(alternatives) == 4
    assert {a.references[1] for a in alternatives} == {"store_a_0", "store_b_0"}


def test_perform_is_demonstrate_of_any_sequence(geometry):
    env = SymbolicTabletop(seed=5)
    a, b = ScriptedTeacher(seed=9), ScriptedTeacher(seed=9)
    shown = a.demonstrate(env)
    performed = b.perform(env, a.plan(env))
    np.testing.assert_array_equal(shown.trajectory.hand, performed.trajectory.hand)
    assert shown.metadata == performed.metadata and b.n_demonstrations == 1
    other = S("grasp:start_0 push:target_0 retract:rest")
    assert b.perform(env, other).intended == other and b.n_demonstrations == 2


def test_a_careless_teacher_pushes_through_the_obstacle():
    from ilrl.teaching import Fallible

    env = env_with(*BLOCKED, 1, 0)
    demo = Fallible(ScriptedTeacher(), 1.0, kinds=("careless",)).demonstrate(env)
    assert demo.metadata["mistake"] == "careless"
    assert demo.intended == S("grasp:start_0 push:target_0 retract:rest")
    assert env.simulate(demo.intended)["collision"]
    # In the clear, the preferred other sequence is the lift.
    clear = env_with(*CLEAR, 1, 0)
    demo = Fallible(ScriptedTeacher(), 1.0, kinds=("prefer",)).demonstrate(clear)
    assert demo.intended == S("grasp:start_0 displace:target_0 retract:rest")


def test_teachers_follow_the_protocol():
    assert isinstance(ScriptedTeacher(), Teacher)
    assert isinstance(TerminalTeacher(io.StringIO(), io.StringIO()), Teacher)


# ------------------------------------------------------------ terminal teacher
def terminal(text: str, **kwargs) -> tuple[TerminalTeacher, io.StringIO]:
    out = io.StringIO()
    return TerminalTeacher(io.StringIO(text), out, picture="text", **kwargs), out


def test_terminal_approval_rejection_and_junk():
    env = env_with(*CLEAR, 1, 0)
    proposal = S("grasp:start_0 push:target_0 retract:rest")
    teacher, out = terminal("y\n")
    assert teacher.judge(env, proposal) is True
    text = out.getvalue()
    assert "Task: move the box from (-0.250, -0.200) m" in text
    assert f"Proposed sequence: {proposal}" in text
    assert "S start" in text and "#" in text  # the workspace picture
    teacher, out = terminal("maybe\n\n  NO \n")
    assert teacher.judge(env, proposal) is False
    assert out.getvalue().count("Approve it? [y/n, ? for help]") == 3
    assert "Please answer y or n (or quit), not 'maybe'" in out.getvalue()


def test_terminal_typed_demonstration_with_typo_then_correction(library):
    env = env_with(*BLOCKED, 1, 0)
    teacher, out = terminal(
        "grasp:start_0 displce:target_0 retract:rest\n"
        "grasp start_0\n"
        "grasp:start_0 displace:target_0 retract:rest\n",
        library=library,
    )
    demo = teacher.demonstrate(env)
    assert demo.intended == S("grasp:start_0 displace:target_0 retract:rest")
    assert demo.metadata["source"] == "typed"
    text = out.getvalue()
    assert "unknown primitive 'displce'" in text
    assert "malformed step 'grasp'" in text
    # The typed sequence is performed by the robot's models, reads back the same,
    # and is given exactly: the learner executes it as typed.
    assert library.segment(demo.trajectory) == demo.intended
    assert demo.exact
    assert "3. retract:rest: opens the gripper and moves the hand to rest" in text


@pytest.mark.parametrize(
    "typed",
    [
        "retract:rest",
        "grasp:rest",
        "retract:rest grasp:start_0 displace:target_0 retract:rest",
    ],
)
def test_terminal_typed_sequence_is_given_exactly_even_without_motion(library, typed):
    # Issue 16: each of these parses, but the hand starts at rest, so a step to
    # rest has no motion; the library crashed (IndexError) performing it. Issue
    # 17: what is executed is what the teacher typed, never a segmentation of it.
    env = env_with(*BLOCKED, 1, 0)
    teacher, out = terminal(f"{typed}\n", library=library)
    demo = teacher.demonstrate(env)
    assert demo.intended == S(typed) and demo.exact
    assert f"On a copy of the scene, {typed} will do:" in out.getvalue()


def test_library_generates_a_hold_when_the_hand_is_at_the_goal(library):
    from ilrl.actions import Step
    from ilrl.motion import Scene

    env = env_with(*CLEAR, 1, 0)
    refs = {k: np.asarray(v, dtype=float) for k, v in env.reference_positions().items()}
    scene = Scene(refs["rest"], refs, 0.0, 0.05, 0)
    piece = library.generate(Step("retract", "rest"), scene, np.random.default_rng(0))
    assert len(piece) >= 2
    assert np.allclose(piece.hand, refs["rest"])


def test_terminal_demonstration_from_a_file(library, tmp_path):
    env = env_with(*CLEAR, 3, 0)
    recorded = ScriptedTeacher(seed=3).demonstrate(env)
    path = save_demonstration(tmp_path / "demo.npz", recorded)
    (tmp_path / "broken.npz").write_bytes(b"PK\x03\x04 not really")
    teacher, out = terminal(f"{tmp_path / 'broken.npz'}\n{path}\n", library=library)
    demo = teacher.demonstrate(env)
    assert "Cannot use" in out.getvalue() and "truncated or corrupted" in out.getvalue()
    assert f"The trajectory reads as: {recorded.intended}" in out.getvalue()
    assert demo.metadata["source"] == "file"
    assert demo.metadata["segmented"] == str(recorded.intended)
    assert np.array_equal(demo.trajectory.hand, recorded.trajectory.hand)


def test_terminal_end_of_input_and_quit():
    env = env_with(*CLEAR, 1, 0)
    teacher, _ = terminal("")
    with pytest.raises(TeacherQuit, match="input ended"):
        teacher.judge(env, S("retract:rest"))
    teacher, _ = terminal("wrong\n")
    with pytest.raises(TeacherQuit):
        teacher.demonstrate(env)
    teacher, _ = terminal("quit\n")
    with pytest.raises(TeacherQuit, match="quit"):
        teacher.judge(env, S("retract:rest"))
    assert issubclass(TeacherQuit, EOFError)
    with pytest.raises(ValueError, match="picture"):
        TerminalTeacher(picture="3d")


def test_terminal_validates_against_the_env_action_space(library):
    env = env_with(*CLEAR, 1, 0)

    env.action_sequence_space = action_space(max_length=2)
    teacher, out = terminal(
        "grasp:start_0 push:target_0 retract:rest\ngrasp:start_0 push:target_0\n", library=library
    )
    assert teacher.demonstrate(env).intended == S("grasp:start_0 push:target_0")
    assert "more than max_length=2" in out.getvalue()


def test_workspace_map_marks_the_places():
    art = workspace_map(env_with(*CLEAR, 1, 0))
    for mark in "STabr#":
        assert mark in art
    assert Footprint((0, 0), (1, 1)).contains(np.array([0.5, -1.0]))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"time_step": 0}, "time_step must be"),
        ({"time_step": float("nan")}, "time_step must be"),
        ({"render_size": (0, 0)}, "render_size must be"),
        ({"render_size": (64.5, 64)}, "render_size must be"),
    ],
)
def test_env_settings_are_validated_early(kwargs, match):
    # Issue 16: time_step=0 and render_size=(0, 0) failed late (OverflowError, ZeroDivisionError).
    pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
    from ilrl.tasks.tabletop import TabletopStackEnv

    with pytest.raises(ValueError, match=match):
        TabletopStackEnv(**kwargs)
