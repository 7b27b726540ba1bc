"""One physics step of :class:`BulletSim` against free fall, and its camera's defaults.

PyBullet integrates semi-implicitly: after ``n`` steps of ``dt`` from rest a
body falls with velocity ``-g n dt`` and has dropped ``g dt^2 n (n + 1) / 2``
(no damping on a body without contacts once its damping is set to zero).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)

from ilrl.tasks.tabletop.bullet import BulletSim, project


@pytest.mark.parametrize(("time_step", "gravity"), [(1 / 240, -9.81), (1 / 100, -3.0)])
def test_steps_follow_free_fall(time_step, gravity):
    sim = BulletSim(time_step=time_step, gravity=gravity)
    try:
        body = sim.add_box("cube", (0.02, 0.02, 0.02), (0.0, 0.0, 1.0), mass=0.1)
        sim.client.changeDynamics(body, -1, linearDamping=0.0, angularDamping=0.0)
        sim.step()
        v = sim.client.getBaseVelocity(body)[0][2]
        assert v == pytest.approx(gravity * time_step, rel=1e-6)
        assert sim.pose("cube")[0][2] == pytest.approx(1.0 + gravity * time_step**2, rel=1e-9)
        sim.step(4)
        n = 5
        assert sim.client.getBaseVelocity(body)[0][2] == pytest.approx(
            gravity * n * time_step, rel=1e-6
        )
        drop = gravity * time_step**2 * n * (n + 1) / 2
        assert sim.pose("cube")[0][2] == pytest.approx(1.0 + drop, rel=1e-9)
        sim.step(0)  # no step, no motion
        assert sim.pose("cube")[0][2] == pytest.approx(1.0 + drop, rel=1e-9)
    finally:
        sim.close()


def test_pose_is_position_and_unit_quaternion():
    sim = BulletSim()
    try:
        sim.add_box("cube", (0.02, 0.02, 0.02), (0.1, -0.2, 0.3))
        position, orientation = sim.pose("cube")
        np.testing.assert_allclose(position, [0.1, -0.2, 0.3])
        np.testing.assert_allclose(orientation, [0.0, 0.0, 0.0, 1.0])
        assert position.shape == (3,) and orientation.shape == (4,)
    finally:
        sim.close()


def test_the_camera_defaults_and_its_far_plane():
    sim = BulletSim()
    try:
        sim.add_box("red", (0.05, 0.05, 0.05), (0.0, 0.0, 0.05), rgba=(1.0, 0.0, 0.0, 1.0))
        image, camera = sim.render_perspective((0.0, 0.0, 0.05), 1.0, 0.0, -30.0)
        assert image.shape == (240, 320, 3)
        # 45 degrees of vertical view: a point 0.1 m above the target at 1 m, pitched
        # 30 degrees down, is 0.1 cos 30 up and 1 + 0.1 sin(-30) ahead.
        row = project(camera, np.array([0.0, 0.0, 0.15]), 320, 240)[0, 1]
        up, ahead = 0.1 * np.cos(np.radians(30)), 1.0 - 0.1 * np.sin(np.radians(30))
        assert row == pytest.approx((1 - up / (ahead * np.tan(np.radians(22.5)))) * 120, rel=1e-5)
        # A wall 3.5 m from a camera 0.2 m from its target lies past the far plane
        # (0.2 + 3 m): it is not drawn.
        sim.add_box("wall", (3.0, 0.01, 3.0), (0.0, 3.3, 0.5), rgba=(0.0, 1.0, 0.0, 1.0))
        far, _ = sim.render_perspective((0.0, 0.0, 0.5), 0.2, 0.0, 0.0, 64, 48)
        assert far[24, 32].tolist() == [255, 255, 255]  # the empty background
        near, _ = sim.render_perspective((0.0, 2.0, 0.5), 0.2, 0.0, 0.0, 64, 48)
        assert near[24, 32, 1] > 100 and near[24, 32, 0] < 60  # the wall, 1.5 m away
    finally:
        sim.close()
