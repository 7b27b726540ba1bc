"""The symbolic tabletop's rules, one sequence per rule, and its work counted by hand.

Work is the carried or pushed distance times the boxes moved, a displace
costing ``lift_cost`` times a push.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

from ilrl.actions import ActionSequence
from ilrl.tasks.tabletop import SymbolicTabletop, TabletopGeometry, TaskState

S = ActionSequence.parse
CLEAR = ((-0.25, -0.2), (0.25, -0.2))  # the straight path passes below the obstacle
BLOCKED = ((-0.25, 0.0), (0.25, 0.0))  # through it


def _env(positions=CLEAR, n=1, b=0, **kwargs):
    return SymbolicTabletop(None, TaskState(*positions, n, b), **kwargs)


def _result(env, text):
    return env.simulate(S(text))


def _dist(env, a, b):
    g = env.geometry
    xy = {
        "start": env.task.start,
        "target": env.task.target,
        "store_a": g.store_a,
        "store_b": g.store_b,
    }
    return float(np.linalg.norm(np.asarray(xy[b], float) - np.asarray(xy[a], float)))


def test_successes_and_their_work():
    env = _env()
    d = _dist(env, "start", "target")
    assert _result(env, "grasp:start_0 push:target_0 retract:rest") == {
        "success": True,
        "collision": False,
        "collapsed": False,
        "work": pytest.approx(d),
        "reason": "",
    }
    lifted = _result(env, "grasp:start_0 displace:target_0 retract:rest")
    assert lifted["success"] and lifted["work"] == pytest.approx(3.0 * d)
    cheap = _result(_env(lift_cost=1.5), "grasp:start_0 displace:target_0 retract:rest")
    assert cheap["work"] == pytest.approx(1.5 * d)
    # Two boxes pushed together count twice.
    two = _env(n=2)
    assert _result(two, "grasp:start_0 push:target_0 retract:rest")["work"] == pytest.approx(2 * d)
    # The split of three: two boxes to storage, one to the target, two back on top.
    three = _env(n=3)
    split = _result(
        three,
        "grasp:start_1 displace:store_a_0 grasp:start_0 push:target_0 "
        "grasp:store_a_0 displace:target_1 retract:rest",
    )
    expected = 3.0 * 2 * _dist(three, "start", "store_a") + d
    expected += 3.0 * 2 * _dist(three, "store_a", "target")
    assert split["success"] and split["work"] == pytest.approx(expected)
    # Only the highlighted box and those above it go: box 1 of 2.
    upper = _env(n=2, b=1)
    assert _result(upper, "grasp:start_1 displace:target_0 retract:rest")["success"]


@pytest.mark.parametrize(
    ("env_args", "text", "reason", "flags"),
    [
        ((), "grasp:start_0 grasp:start_0", "grasp:start_0: the hand already holds a box", ()),
        ((), "grasp:target_0", "grasp:target_0: there is no box to grasp there", ()),
        ((), "grasp:start_1", "grasp:start_1: there is no box to grasp there", ()),
        ((), "grasp:rest", "grasp:rest: there is no box to grasp there", ()),
        ((), "push:target_0", "push:target_0: the hand holds nothing", ()),
        ((), "displace:target_0", "displace:target_0: the hand holds nothing", ()),
        ((), "grasp:start_0 displace:rest", "displace:rest: boxes cannot be set down at rest", ()),
        (
            (CLEAR, 3, 0),
            "grasp:start_0 displace:target_0",
            "displace:target_0: 3 stacked boxes collapse when moved",
            ("collapsed",),
        ),
        (
            (),
            "grasp:start_0 displace:target_1",
            "displace:target_1: level 1 is not the top of the stack at target",
            (),
        ),
        (
            (CLEAR, 2, 1),
            "grasp:start_1 push:target_0",
            "push:target_0: only boxes standing on the table can be pushed",
            (),
        ),
        (
            (CLEAR, 2, 0),
            "grasp:start_1 displace:target_0 grasp:start_0 push:target_1",
            "push:target_1: a push cannot put a box on top of another",
            (),
        ),
        (
            (BLOCKED, 1, 0),
            "grasp:start_0 push:target_0",
            "push:target_0: the pushed box hits the obstacle",
            ("collision",),
        ),
        (
            (),
            "grasp:start_0 retract:rest",
            "retract:rest: the hand lets go mid-air and the boxes fall",
            ("collapsed",),
        ),
        ((), "grasp:start_0", "the sequence ends with boxes in the hand", ()),
        ((), "retract:rest", "the target holds boxes [], not [0]", ()),
        (
            (CLEAR, 2, 1),
            "grasp:start_0 displace:target_0 retract:rest",
            "the target holds boxes [0, 1], not [1]",
            (),
        ),
    ],
)
def test_each_rule_fails_with_its_reason(env_args, text, reason, flags):
    out = _result(_env(*env_args), text)
    assert out["reason"] == reason
    assert out["success"] is False
    assert out["collision"] is ("collision" in flags)
    assert out["collapsed"] is ("collapsed" in flags)


def test_work_done_before_a_failure_is_counted():
    env = _env(n=2)
    d = _dist(env, "start", "target")
    out = _result(env, "grasp:start_1 displace:target_0 grasp:start_0 push:target_1")
    assert out["work"] == pytest.approx(3.0 * d)
    assert out["reason"] == "push:target_1: a push cannot put a box on top of another"


def test_a_push_keeps_half_a_box_and_a_centimetre_from_the_obstacle():
    g = TabletopGeometry()
    lo = np.asarray(g.obstacle.center) - np.asarray(g.obstacle.half_extents)
    half = g.box_size / 2
    # A slide along the obstacle's lower side, just outside and just inside the margin.
    for gap, hits in ((half + 0.011, False), (half + 0.009, True)):
        y = lo[1] - gap
        env = SymbolicTabletop(None, TaskState((-0.3, y), (0.3, y), 1, 0))
        out = _result(env, "grasp:start_0 push:target_0 retract:rest")
        assert out["collision"] is hits, gap


def test_simulating_leaves_the_task_alone_and_validates():
    env = _env(n=2)
    before = env.task
    _result(env, "grasp:start_0 push:target_0 retract:rest")
    assert env.task is before
    with pytest.raises(ValueError):
        env.simulate(S(" ".join(["retract:rest"] * 13)))  # past max_length 12


def test_the_task_state_as_a_dict():
    state = TaskState(np.array([0.1, 0.2, 0.7]), (0.3, 0.4), np.int64(3), np.int64(1))
    d = state.as_dict()
    assert d == {"start": [0.1, 0.2], "target": [0.3, 0.4], "n_boxes": 3, "box_index": 1}
    assert all(type(v) is float for v in d["start"] + d["target"])
    assert type(d["n_boxes"]) is int and type(d["box_index"]) is int
