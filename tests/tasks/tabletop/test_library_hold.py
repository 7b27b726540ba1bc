"""A hand already at its goal holds still for 0.3 s over the tempo; classification's rate.

The hold has ``max(ceil(0.3 / tempo * output_rate), 2) + 1`` samples, counted
by hand below for each setting.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

from ilrl.actions import ActionSequence, Step
from ilrl.motion import Scene, Trajectory
from ilrl.tasks.tabletop import SymbolicTabletop, TaskState
from ilrl.tasks.tabletop.library import (
    _floor,
    _smoothed_velocity,
    resample,
    segment_features,
)

CLEAR = ((-0.25, -0.2), (0.25, -0.2))


@pytest.mark.parametrize(
    ("tempo", "output_rate", "samples"),
    [(1.0, 50.0, 16), (2.0, 50.0, 9), (1.0, 5.0, 3), (10.0, 5.0, 3), (0.5, 20.0, 13)],
)
def test_a_hand_at_its_goal_holds_for_the_tempos_share_of_0_3_s(
    library, tempo, output_rate, samples
):
    lib = library.replace(tempo=tempo, output_rate=output_rate)
    env = SymbolicTabletop(None, TaskState(*CLEAR, 1, 0))
    refs = {k: np.asarray(v, dtype=float) for k, v in env.reference_positions().items()}
    scene = Scene(refs["rest"], refs, 0.0, 0.05, 0)
    hold = lib.generate(Step("retract", "rest"), scene, np.random.default_rng(0))
    assert len(hold) == samples
    np.testing.assert_allclose(hold.t[1] - hold.t[0], 1.0 / output_rate)
    np.testing.assert_array_equal(hold.hand, np.repeat(refs["rest"][None], samples, axis=0))
    assert hold.hand.dtype == np.float64


def _features_at(trajectory, rate):
    _, hand, gripper = resample(trajectory, rate)
    velocity = _smoothed_velocity(hand, rate)
    return segment_features(hand, gripper, _floor(trajectory.references, hand), velocity, rate)


def test_classify_reads_at_the_librarys_rate_with_or_without_references(library):
    env = SymbolicTabletop(None, TaskState(*CLEAR, 1, 0))
    refs = {k: np.asarray(v, dtype=float) for k, v in env.reference_positions().items()}
    scene = Scene(refs["start_0"], refs, 0.0, 0.05, 1)
    push = library.generate(Step("push", "target_0"), scene, np.random.default_rng(1))
    assert library.classify(push) == "push"
    for rate in (20.0, 7.0):
        lib = library.replace(rate=rate)
        scores = lib.log_likelihoods(_features_at(push, rate))
        assert lib.classify(push) == max(scores, key=scores.__getitem__)
    # Without reference points the floor is the hand's lowest point.
    bare = Trajectory(push.t, push.hand, push.gripper)
    scores = library.log_likelihoods(_features_at(bare, library.rate))
    assert library.classify(bare) == max(scores, key=scores.__getitem__)


def test_the_symbolic_split_through_store_b():
    env = SymbolicTabletop(None, TaskState(*CLEAR, 3, 0))
    g = env.geometry
    out = env.simulate(
        ActionSequence.parse(
            "grasp:start_1 displace:store_b_0 grasp:start_0 push:target_0 "
            "grasp:store_b_0 displace:target_1 retract:rest"
        )
    )
    start, target = np.asarray(CLEAR[0]), np.asarray(CLEAR[1])
    store = np.asarray(g.store_b, dtype=float)
    expected = 3.0 * 2 * np.linalg.norm(store - start) + np.linalg.norm(target - start)
    expected += 3.0 * 2 * np.linalg.norm(target - store)
    assert out["success"] and out["work"] == pytest.approx(expected)


def test_the_task_state_keeps_two_coordinates_of_each_place():
    state = TaskState((0.1, 0.2), np.array([0.3, 0.4, 0.9]), 1, 0)
    assert state.as_dict()["target"] == [0.3, 0.4]
