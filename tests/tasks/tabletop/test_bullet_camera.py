"""The orbiting camera of :class:`BulletSim` against the pinhole model worked out by hand.

For a camera at ``distance`` d from its target, pitched by ``pitch`` (negative
looks down) with no roll, a point ``target + s * z`` lies ``s cos(pitch)``
up and ``d + s sin(pitch)`` ahead in the camera's frame, so its row is
``(1 - y / (z tan(fov / 2))) h / 2``; at yaw 0 the camera looks along ``+y``,
``+x`` is to its right and a point ``target + s * x`` lands at column
``(1 + s / (d tan(fov / 2) aspect)) w / 2``.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)

from ilrl.tasks.tabletop.bullet import BulletSim, project

W, H = 96, 64
# PyBullet computes its matrices in float32: pixels agree to about 1e-5.


@pytest.fixture
def sim():
    s = BulletSim()
    s.add_box("floor", (2.0, 2.0, 0.01), (0.0, 0.0, -0.01), rgba=(0.2, 0.2, 0.9, 1.0))
    s.add_box("red", (0.05, 0.05, 0.05), (0.3, -0.2, 0.05), rgba=(1.0, 0.0, 0.0, 1.0))
    yield s
    s.close()


@pytest.mark.parametrize(
    ("yaw", "pitch", "distance", "fov"),
    [(0.0, -30.0, 1.0, 45.0), (40.0, -60.0, 1.5, 60.0), (-120.0, -10.0, 0.8, 30.0)],
)
def test_camera_matrix_is_the_pinhole_model(sim, yaw, pitch, distance, fov):
    target = np.array([0.3, -0.2, 0.05])
    image, camera = sim.render_perspective(target, distance, yaw, pitch, W, H, fov)
    assert image.shape == (H, W, 3) and image.dtype == np.uint8
    assert camera.shape == (4, 4)
    col, row, depth = project(camera, target, W, H)[0]
    assert (col, row) == (pytest.approx(W / 2), pytest.approx(H / 2))
    assert depth == pytest.approx(distance)
    t = np.tan(np.radians(fov) / 2)
    th = np.radians(pitch)
    for s in (0.02, 0.1, -0.05):
        col, row, depth = project(camera, target + np.array([0.0, 0.0, s]), W, H)[0]
        up, ahead = s * np.cos(th), distance + s * np.sin(th)
        assert col == pytest.approx(W / 2, abs=1e-4)  # no roll: the vertical stays vertical
        assert row == pytest.approx((1 - up / (ahead * t)) * H / 2, rel=1e-5)
        assert depth == pytest.approx(ahead)
    # The box it looks at fills the middle of the picture, not its corners.
    red = image[..., 0].astype(int) - image[..., 2].astype(int)
    assert red[H // 2, W // 2] > 100
    assert red[0, 0] < 50 and red[-1, -1] < 50


def test_yaw_zero_looks_along_y_with_x_to_the_right(sim):
    target = np.array([0.3, -0.2, 0.05])
    d, fov = 1.2, 50.0
    _, camera = sim.render_perspective(target, d, 0.0, 0.0, W, H, fov)
    col, row, depth = project(camera, target + np.array([0.0, 0.4, 0.0]), W, H)[0]
    assert (col, row) == (pytest.approx(W / 2), pytest.approx(H / 2))
    assert depth == pytest.approx(d + 0.4)
    s = 0.1
    col, row, depth = project(camera, target + np.array([s, 0.0, 0.0]), W, H)[0]
    aspect = W / H
    assert col == pytest.approx((1 + s / (d * np.tan(np.radians(fov) / 2) * aspect)) * W / 2)
    assert row == pytest.approx(H / 2) and depth == pytest.approx(d)
    # A quarter turn of yaw looks along one of the x directions.
    _, quarter = sim.render_perspective(target, d, 90.0, 0.0, W, H, fov)
    ahead = [project(quarter, target + np.array([sx, 0.0, 0.0]), W, H)[0] for sx in (0.4, -0.4)]
    centred = [p for p in ahead if abs(p[0] - W / 2) < 1e-4 and p[2] > d]
    assert len(centred) == 1 and centred[0][2] == pytest.approx(d + 0.4)


def test_the_clipping_planes_keep_near_and_far_things_in_view(sim):
    # A red wall 2.9 m behind the target is inside the far plane (distance + 3 m);
    # the floor below the camera's line of sight is out of the picture.
    sim.add_box("wall", (3.0, 0.01, 3.0), (0.0, 3.0, 0.0), rgba=(1.0, 0.0, 0.0, 1.0))
    image, _ = sim.render_perspective((0.0, 0.1, 0.5), 0.2, 0.0, 0.0, W, H, 45.0)
    assert image[H // 2, W // 2, 0] > 100 and image[H // 2, W // 2, 2] < 60
    # 0.1 m in front of the camera is beyond the near plane (0.05 m): visible.
    sim.add_box("near", (0.01, 0.001, 0.01), (0.0, 0.0, 0.5), rgba=(0.0, 1.0, 0.0, 1.0))
    image, _ = sim.render_perspective((0.0, 0.1, 0.5), 0.2, 0.0, 0.0, W, H, 45.0)
    assert image[H // 2, W // 2, 1] > 100 and image[H // 2, W // 2, 0] < 60


def test_a_removed_state_cannot_be_restored(sim):
    state = sim.save_state()
    sim.restore_state(state)
    sim.remove_state(state)
    with pytest.raises(Exception, match="restore state"):
        sim.restore_state(state)
