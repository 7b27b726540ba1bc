from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)

from ilrl.actions import Step
from ilrl.motion import MotionModel, Scene
from ilrl.tasks.tabletop import ScriptedMotion, StackTask
from ilrl.tasks.tabletop.executor import resample


def scene(holding=0, hand=None):
    task = StackTask()
    params = task.sample(np.random.default_rng(0), {"start": (0.2, 0.2), "target": (0.75, 0.75)})
    refs = task.reference_positions(params)
    return Scene(
        hand=refs["rest"] if hand is None else hand,
        references=refs,
        table_height=0.0,
        clearance_height=task.config.clearance_height,
        holding=holding,
    )


def test_scripted_motion_is_a_motion_model():
    assert isinstance(ScriptedMotion(), MotionModel)
    with pytest.raises(ValueError, match="primitives"):
        ScriptedMotion().generate(Step("jump", "rest"), scene(), np.random.default_rng(0))


@pytest.mark.parametrize("a", [4.0, 7.85])
def test_peak_acceleration_is_the_documented_value(a):
    model = ScriptedMotion(peak_acceleration=a, sample_rate=2000.0)
    s = scene()
    traj = model.generate(Step("grasp", "start_0"), s, np.random.default_rng(0))
    acc = np.diff(traj.hand, n=2, axis=0) / np.diff(traj.t)[0] ** 2
    peak = np.linalg.norm(acc, axis=1).max()
    assert 0.97 * a < peak <= 1.01 * a


def test_primitive_shapes_and_gripper():
    model = ScriptedMotion()
    rng = np.random.default_rng(0)
    s = scene()
    refs = s.references
    grasp = model.generate(Step("grasp", "start_0"), s, rng)
    np.testing.assert_allclose(grasp.hand[0], refs["rest"])
    np.testing.assert_allclose(grasp.hand[-1], refs["start_0"])
    assert grasp.gripper[-1] and not grasp.gripper[:-6].any()

    held = scene(holding=1, hand=refs["start_0"])
    displace = model.generate(Step("displace", "target_0"), held, rng)
    half = refs["start_0"][2]
    assert displace.hand[:, 2].max() >= held.clearance_height + half - 1e-9
    assert displace.gripper[0] and not displace.gripper[-1]
    np.testing.assert_allclose(displace.hand[-1], refs["target_0"])

    push = model.generate(Step("push", "target_0"), held, rng)
    np.testing.assert_allclose(push.hand[:, 2], half)  # never lifts
    assert push.gripper[0] and not push.gripper[-1]

    empty = model.generate(Step("displace", "target_0"), scene(hand=refs["start_0"]), rng)
    assert not empty.gripper.any()  # nothing held: a plain move

    retract = model.generate(Step("retract", "rest"), held, rng)
    assert not retract.gripper.any()
    np.testing.assert_allclose(retract.hand[-1], refs["rest"])


def test_resample_is_smooth_and_ends_on_the_last_sample():
    traj = ScriptedMotion(sample_rate=30.0).generate(
        Step("push", "target_0"), scene(holding=1, hand=scene().references["start_0"]), None
    )
    dt = 1 / 240
    points, gripper = resample(traj, dt)
    np.testing.assert_allclose(points[-1], traj.hand[-1])
    assert len(points) == int(np.ceil(traj.duration / dt - 1e-9))
    velocity = np.diff(points, axis=0) / dt
    # No velocity jumps at the coarse samples: acceleration stays near the profile's.
    acc = np.linalg.norm(np.diff(velocity, axis=0) / dt, axis=1)
    assert acc.max() < 2.0 * ScriptedMotion().peak_acceleration
    assert gripper[0] and not gripper[-1]
