"""A typed sequence's steps and a dry run's warnings, as the page shows them.

:func:`~ilrl.web.teacher.check_steps` names the first bad step by its
number from 1 with the task's own example; :func:`~ilrl.web.teacher.dry_run_warnings`
says, one sentence each, where the robot stops, that the task will not be
solved, and which steps do nothing.
"""

from __future__ import annotations

import pytest

from ilrl.teaching import DryRun, StepReport, Vocabulary
from ilrl.web.teacher import check_steps, dry_run_warnings

VOCABULARY = Vocabulary(
    {"grasp": "close", "push": "slide", "retract": "go back"},
    {"box": "the box", "goal": "the goal", "rest": "where the hand waits"},
    "grasp:box push:goal retract:rest",
)


def refused(text: str, vocabulary: Vocabulary = VOCABULARY) -> str:
    with pytest.raises(ValueError) as caught:
        check_steps(text, vocabulary)
    return str(caught.value)


def test_steps_of_the_vocabulary_pass_separated_by_spaces_or_commas():
    check_steps("grasp:box push:goal,retract:rest", VOCABULARY)
    check_steps(" grasp:box ,, push:goal ", VOCABULARY)
    check_steps("", VOCABULARY)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "grasp:box push",
            "step 2 (push) is malformed: write a step as primitive:reference, e.g. grasp:box",
        ),
        ("grasp:box,:goal", "step 2 (:goal) is malformed"),
        ("grasp:", "step 1 (grasp:) is malformed"),
        ("grasp:box:rest", "step 1 (grasp:box:rest) is malformed"),
        (
            "grasp:box jump:goal",
            "step 2 (jump:goal) has unknown primitive 'jump'; use one of grasp, push, retract",
        ),
        (
            "grasp:box,push:moon",
            "step 2 (push:moon) has unknown reference point 'moon'; use one of box, goal, rest",
        ),
        ("jump:moon", "step 1 (jump:moon) has unknown primitive 'jump'"),
    ],
)
def test_the_first_bad_step_is_named(text, message):
    assert refused(text).startswith(message)


def test_the_whole_message_of_a_malformed_step():
    assert refused("push") == (
        "step 1 (push) is malformed: write a step as primitive:reference, e.g. grasp:box"
    )


def test_the_example_step_is_the_first_valid_one_of_the_tasks_example():
    odd = Vocabulary(VOCABULARY.primitives, VOCABULARY.references, "jump:box, push:moon push:goal")
    assert refused("x", odd).endswith("e.g. push:goal")
    none = Vocabulary(VOCABULARY.primitives, VOCABULARY.references, "jump:moon")
    assert refused("x", none).endswith("e.g. grasp:box")  # the first primitive and reference


def step(text: str, does: str = "runs", *, ran: bool = True, idle: bool = False) -> StepReport:
    return StepReport(text, does, does_nothing=idle, ran=ran)


def dry(*steps: StepReport, success: bool = True, outcome: str = "success", simulated=True):
    return DryRun(" ".join(s.step for s in steps), steps, success, outcome, 0.0, simulated)


def test_a_safe_sequence_has_no_warnings():
    assert dry_run_warnings(dry(step("grasp:box"), step("push:goal"))) == []


def test_where_the_robot_stops_and_what_does_not_run():
    stops = step("push:goal", "hits the wall; the robot stops")
    later = step("retract:rest", "not run", ran=False)
    assert dry_run_warnings(dry(step("grasp:box"), stops, later, success=False, outcome="hit")) == [
        "step 2 push:goal hits the wall; the robot stops; step 3 will not run",
        "the task will not be solved: hit",
    ]
    assert dry_run_warnings(dry(stops, later, later, later))[0] == (
        "step 1 push:goal hits the wall; the robot stops; steps 2-4 will not run"
    )


def test_no_step_that_ran_is_no_stop():
    # Nothing ran at all: no step is where the robot stopped.
    nothing = dry(step("grasp:box", ran=False), step("push:goal", ran=False), success=False)
    assert dry_run_warnings(nothing) == ["the task will not be solved: success"]


def test_the_last_step_that_ran_is_where_it_stopped():
    steps = (step("grasp:box"), step("push:goal", "stops"), step("retract:rest", ran=False))
    assert dry_run_warnings(dry(*steps))[0].startswith("step 2 push:goal stops;")
    from ilrl.web.teacher import _dry

    assert [s["stops"] for s in _dry(dry(*steps))["steps"]] == [False, True, False]
    assert [s["stops"] for s in _dry(dry(step("grasp:box"), step("push:goal")))["steps"]] == [
        False,
        False,
    ]


def test_steps_that_do_nothing_are_each_named_from_1():
    idle = step("retract:rest", "nothing moves", idle=True)
    assert dry_run_warnings(dry(idle, step("grasp:box"), idle)) == [
        "step 1 retract:rest does nothing: nothing moves",
        "step 3 retract:rest does nothing: nothing moves",
    ]


def test_a_dry_run_that_could_not_try_warns_of_nothing():
    untried = dry(step("grasp:box", "not tried", ran=False), success=False, simulated=False)
    assert dry_run_warnings(untried) == []
