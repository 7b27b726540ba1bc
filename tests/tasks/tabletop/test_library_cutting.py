"""Cutting a trajectory into training examples, against frames counted by hand.

The hand moves along ``x`` at 1 cm per 20 Hz frame, so resampling at 20 Hz
keeps every sample, a step ending at sample ``e`` ends at frame ``e``, and
Gaussian smoothing (which keeps straight lines away from the ends) leaves
the path length of an inner segment at exactly 1 cm per frame.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

from ilrl.actions import ActionSequence
from ilrl.motion import Trajectory
from ilrl.tasks.tabletop.library import FEATURES, cut_examples, segment_features

S = ActionSequence.parse
N = 60
GRIPPER = FEATURES.index("gripper")
HEIGHT = FEATURES.index("height")


def _line(n=N, rate=20.0, closed_from=20, open_from=40, floor=0.1):
    t = np.arange(n) / rate
    hand = np.column_stack([0.01 * np.arange(n), np.zeros(n), np.full(n, 0.3)])
    gripper = (np.arange(n) >= closed_from) & (np.arange(n) < open_from)
    refs = {"start_0": np.array([0.0, 0.0, floor]), "rest": np.array([0.0, 0.0, 0.5])}
    return Trajectory(t, hand, gripper, refs)


def test_each_step_runs_from_the_last_boundary_frame_to_its_own():
    traj = _line()
    seq = S("grasp:start_0 push:target_0 retract:rest")
    examples = cut_examples(traj, seq, [19, 39, 59])
    assert [e[0] for e in examples] == ["grasp", "push", "retract"]
    frames = [(0, 19), (19, 39), (39, 59)]
    for (_, feats, duration, _), (a, b) in zip(examples, frames, strict=True):
        assert feats.shape == (b - a + 1, len(FEATURES))
        assert duration == pytest.approx((b - a) / 20.0)
        # The gripper column is the trajectory's own, frame by frame.
        np.testing.assert_array_equal(feats[:, GRIPPER], traj.gripper[a : b + 1])
        # Heights are over the lowest reference point (0.1 m), in decimetres.
        np.testing.assert_allclose(feats[:, HEIGHT], 10.0 * (0.3 - 0.1))
    # An inner segment: the straight path's length, 1 cm per frame.
    assert examples[1][3] == pytest.approx(0.20, abs=1e-12)
    # The ends are smoothed a little shorter, never longer.
    assert 0.17 < examples[0][3] < 0.2 and 0.17 < examples[2][3] < 0.2
    # The features use the whole trajectory's velocity (no segment edge effect):
    # a constant speed is 1 mean speed in every frame.
    speed = FEATURES.index("speed")
    np.testing.assert_allclose(examples[1][1][:, speed], 1.0, atol=1e-12)


def test_the_features_are_those_of_the_segment_with_the_shared_velocity():
    traj = _line()
    seq = S("grasp:start_0 push:target_0 retract:rest")
    _, feats, _, _ = cut_examples(traj, seq, [19, 39, 59])[1]
    # Away from the ends the smoothed velocity is the true one: 1 cm per frame at
    # 20 Hz; the mean speed it is scaled by is the segment's, not the trajectory's.
    velocity = np.tile([0.2, 0.0, 0.0], (21, 1))
    expected = segment_features(traj.hand[19:40], traj.gripper[19:40], 0.1, velocity)
    np.testing.assert_allclose(feats, expected, atol=1e-12)


def test_a_step_with_no_frames_of_its_own_still_gets_two():
    traj = _line()
    seq = S("grasp:start_0 push:target_0 retract:rest")
    examples = cut_examples(traj, seq, [19, 19, 59])
    # The second step ends where the first does: it is given frames 19 and 20.
    assert examples[1][1].shape[0] == 2 and examples[1][2] == pytest.approx(0.05)
    assert examples[2][1].shape[0] == 60 - 19
    # After a step that ends at the last frame, none is left: one frame, no time.
    last = cut_examples(traj, S("grasp:start_0 push:target_0"), [59, 59])
    assert last[0][1].shape[0] == 60
    assert last[1][1].shape[0] == 1 and last[1][2] == 0.0 and last[1][3] == 0.0


def test_a_boundary_lands_on_the_first_frame_at_or_after_the_end_time():
    # 61 samples over 3 s: at 10 Hz every other sample is a frame. An end at
    # sample 19 (0.95 s) lands on frame 10 (1.0 s), one at sample 20 (1.0 s)
    # exactly on frame 10 too.
    traj = _line(n=61)
    seq = S("grasp:start_0 push:target_0")
    for end in (19, 20):
        first, second = cut_examples(traj, seq, [end, 60], rate=10.0)
        assert first[1].shape[0] == 11 and first[2] == pytest.approx(1.0)
        assert second[1].shape[0] == 21 and second[2] == pytest.approx(2.0)
    first, _ = cut_examples(traj, seq, [21, 60], rate=10.0)
    assert first[1].shape[0] == 12  # 1.05 s: frame 11 (1.1 s)


def test_ends_and_steps_must_match():
    traj = _line()
    with pytest.raises(ValueError) as info:
        cut_examples(traj, S("grasp:start_0 push:target_0"), [10, 20, 59])
    assert str(info.value) == "2 steps but 3 step ends"
