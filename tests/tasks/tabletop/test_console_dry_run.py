"""The dry run's words, step by step, from ``info`` dicts written out by hand.

``TabletopView.report`` reads only the ``info`` of ``simulate`` or ``step``:
where the boxes and the hand were as each step began and at the end, the
events, how many steps ran and where a collision stopped the robot. Each
case below sets those by hand and says, word for word, what every step does.
"""

from __future__ import annotations

import numpy as np
import pytest

from ilrl.actions import ActionSequence
from ilrl.tasks.tabletop.console import TabletopView
from ilrl.teaching import DryRun, StepReport

S = ActionSequence.parse
VIEW = TabletopView(seed=0)


def _boxes(*rows):
    return np.array(rows, dtype=float)


def test_each_step_says_which_boxes_it_moved():
    sequence = S(
        "grasp:start_1 displace:store_a_0 grasp:start_0 push:target_0 retract:rest "
        "push:store_b_0 displace:target_1"
    )
    # Three boxes at the start; box 0 is the bottom one.
    b0 = _boxes([0.5, 0.5, 0.1], [0.5, 0.5, 0.15], [0.5, 0.5, 0.2])
    b1 = b0  # the grasp moves no box
    b2 = _boxes([0.5, 0.5, 0.1], [0.2, 0.8, 0.1], [0.2, 0.8, 0.15])  # boxes 1 and 2 carried
    b3 = b2
    b4 = _boxes([0.7, 0.3, 0.1], [0.2, 0.8, 0.1], [0.2, 0.8, 0.15])  # box 0 slid
    b5 = b4
    b6 = b5  # the second push moves nothing
    b7 = _boxes([0.7, 0.3, 0.1], [0.7, 0.3, 0.15], [0.2, 0.8, 0.15])  # box 1 onto box 0
    hands = [
        [0.0, 0.0, 0.4],
        [0.5, 0.5, 0.17],
        [0.2, 0.8, 0.17],
        [0.5, 0.5, 0.12],
        [0.7, 0.3, 0.12],
        [0.0, 0.0, 0.4],
        [0.3, 0.9, 0.12],  # the empty push moves the hand
        [0.7, 0.3, 0.17],
    ]
    info = {
        "step_box_positions": [b0, b1, b2, b3, b4, b5, b6, b7],
        "step_hand_positions": hands,
        "success": True,
        "reward": 0.25,
    }
    dry = VIEW.report(sequence, info)
    assert dry.steps == (
        StepReport("grasp:start_1", "grasps the box at start_1"),
        StepReport("displace:store_a_0", "lifts and carries box 1, box 2 to store_a_0"),
        StepReport("grasp:start_0", "grasps the box at start_0"),
        StepReport("push:target_0", "slides box 0 (bottom) to target_0"),
        StepReport("retract:rest", "opens the gripper and moves the hand to rest"),
        StepReport("push:store_b_0", "slides what it holds to store_b_0 (no box moved)"),
        StepReport("displace:target_1", "lifts and carries box 1 to target_1"),
    )
    assert dry == DryRun(
        str(sequence), dry.steps, True, "success: the task is solved (reward +0.250)", 0.25
    )


def test_one_box_is_the_box_and_a_move_without_a_box_says_so():
    sequence = S("grasp:start_0 displace:target_0 displace:store_a_0 wave:rest")
    one = [_boxes([0.5, 0.5, 0.1]), _boxes([0.5, 0.5, 0.1]), _boxes([0.6, 0.4, 0.1])]
    one += [one[-1], one[-1]]
    hands = [[0, 0, 0.4], [0.5, 0.5, 0.1], [0.6, 0.4, 0.1], [0.2, 0.8, 0.1], [0, 0, 0.4]]
    dry = VIEW.report(sequence, {"step_box_positions": one, "step_hand_positions": hands})
    assert [s.does for s in dry.steps] == [
        "grasps the box at start_0",
        "lifts and carries the box to target_0",
        "lifts and carries what it holds to store_a_0 (no box moved)",
        "wave at rest",  # a primitive the tabletop has no words for
    ]


def test_a_shift_of_exactly_the_threshold_is_no_move():
    # 0.01 m exactly (0.01 - 0 and the norm of (0.01, 0, 0) are exact): neither a
    # box nor the hand counts as moved, or as standing still.
    sequence = S("push:target_0 push:target_0")
    boxes = [_boxes([0.0, 0.5, 0.1], [0.3, 0.3, 0.1])]
    boxes += [_boxes([0.01, 0.5, 0.1], [0.3, 0.3, 0.1])] * 2
    hands = [[0.0, 0.0, 0.3], [0.01, 0.0, 0.3], [0.01, 0.0, 0.3]]
    dry = VIEW.report(sequence, {"step_box_positions": boxes, "step_hand_positions": hands})
    assert dry.steps == (
        StepReport("push:target_0", "slides what it holds to target_0 (no box moved)"),
        StepReport(
            "push:target_0", "nothing moves: the hand is already at target_0", does_nothing=True
        ),
    )


def test_idle_steps_are_flagged_and_the_rest_still_reported():
    sequence = S("displace:target_0 grasp:store_a_0 retract:rest grasp:start_0 retract:rest")
    boxes = [_boxes([0.5, 0.5, 0.1])] * 6
    hands = [
        [0, 0, 0.4],
        [0.6, 0.4, 0.1],
        [0.2, 0.8, 0.1],
        [0, 0, 0.4],
        [0, 0, 0.4],
        [0.5, 0.5, 0.1],
    ]
    info = {
        "events": [
            "step 0 (displace:target_0): the hand holds nothing; it only moves",
            "step 1 (grasp:store_a_0): the gripper closed on nothing",
            "step 10 (retract:rest): the hand holds nothing; it only moves",  # not step 1's
        ],
        "step_box_positions": boxes,
        "step_hand_positions": hands,
    }
    dry = VIEW.report(sequence, info)
    assert dry.steps == (
        StepReport(
            "displace:target_0",
            "the hand holds nothing here, so it only moves to target_0",
            does_nothing=True,
        ),
        StepReport(
            "grasp:store_a_0",
            "the gripper closes on nothing: no box is within reach at store_a_0",
            does_nothing=True,
        ),
        StepReport("retract:rest", "opens the gripper and moves the hand to rest"),
        StepReport(
            "grasp:start_0", "nothing moves: the hand is already at start_0", does_nothing=True
        ),
        StepReport("retract:rest", "opens the gripper and moves the hand to rest"),
    )
    assert [s.step for s in dry.idle_steps] == [
        "displace:target_0",
        "grasp:store_a_0",
        "grasp:start_0",
    ]
    # No success or reward in the info: neither is claimed.
    assert dry.success is False and dry.reward == 0.0
    assert dry.outcome == "failed: the task is not solved"


def test_a_collision_stops_the_robot_and_the_later_steps_do_not_run():
    sequence = S("grasp:start_0 displace:target_0 retract:rest grasp:start_0")
    boxes = [_boxes([0.5, 0.5, 0.1])] * 3
    hands = [[0, 0, 0.4], [0.5, 0.5, 0.1], [0.5, 0.5, 0.2]]
    info = {
        "step_box_positions": boxes,
        "step_hand_positions": hands,
        "steps_run": 2,
        "collision_step": 1,
        "collision": True,
        "sequence": sequence,
        "success": False,
        "reward": -1.0,
    }
    dry = VIEW.report(sequence, info)
    assert dry.steps == (
        StepReport("grasp:start_0", "grasps the box at start_0"),
        StepReport("displace:target_0", "hits the obstacle during this step; the robot stops"),
        StepReport("retract:rest", "not run: the robot stopped before it", ran=False),
        StepReport("grasp:start_0", "not run: the robot stopped before it", ran=False),
    )
    assert dry.sequence == "grasp:start_0 displace:target_0 retract:rest grasp:start_0"
    assert dry.outcome == (
        "collided with the obstacle at step 2 (displace:target_0); the robot stopped there"
    )
    assert dry.reward == -1.0 and dry.success is False


# ------------------------------------------------------------------- outcome
SEQ = S("grasp:start_0 displace:target_0")
STOPPED = "; the robot stopped there"


@pytest.mark.parametrize(
    ("step", "sequence", "where"),
    [
        (0, SEQ, " at step 1 (grasp:start_0)"),
        (1, SEQ, " at step 2 (displace:target_0)"),
        (2, SEQ, ""),  # past the sequence's end: no step to name
        (-1, SEQ, ""),
        (None, SEQ, ""),
        (1, None, ""),
        ("1", SEQ, ""),  # not an index
    ],
)
def test_a_collision_names_its_step_when_it_can(step, sequence, where):
    info = {"collision": True, "collision_step": step, "sequence": sequence, "reward": -1.0}
    assert VIEW.outcome(info) == f"collided with the obstacle{where}{STOPPED}"


@pytest.mark.parametrize(
    ("info", "words"),
    [
        ({"success": True}, "success: the task is solved"),
        ({"success": True, "reward": 1}, "success: the task is solved (reward +1.000)"),
        ({}, "failed: the task is not solved"),
        ({"reward": "high"}, "failed: the task is not solved"),  # no number, no reward
        ({"reason": "box 0 is 3 cm from the target"}, "failed: box 0 is 3 cm from the target"),
        (
            {"reason": "box 1 fell off", "reward": -0.25},
            "failed: box 1 fell off (reward -0.250)",
        ),
        (
            {"reason": "box 1 fell off", "collapsed": True, "reward": -0.5},
            "failed: the stack collapsed (box 1 fell off) (reward -0.500)",
        ),
        ({"collapsed": True}, "failed: the stack collapsed (the task is not solved)"),
    ],
)
def test_the_outcome_in_words(info, words):
    assert VIEW.outcome(info) == words
