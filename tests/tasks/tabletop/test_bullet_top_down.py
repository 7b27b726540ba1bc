"""The top-down camera: a square ``extent`` wide around ``center`` fills the picture, +y up.

A flat marker at world (x, y) on the plane of ``center`` lands at column
``(1/2 + (x - cx) / extent) w`` and row ``(1/2 - (y - cy) / extent) h``.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)

from ilrl.tasks.tabletop.bullet import BulletSim


def _red(image):
    r, g, b = (image[..., k].astype(int) for k in range(3))
    return (r > 150) & (g < 80) & (b < 80)


@pytest.mark.parametrize(
    ("center", "extent", "camera_height"),
    [((0.0, 0.0, 0.0), 1.0, 2.0), ((0.3, -0.2, 0.5), 0.5, 1.2)],
)
def test_a_marker_lands_where_the_square_view_puts_it(center, extent, camera_height):
    sim = BulletSim()
    try:
        cx, cy, cz = center
        x, y = cx + 0.25 * extent, cy + 0.125 * extent  # right of and above the centre
        half = 0.02 * extent
        sim.add_box("marker", (half, half, 0.0005), (x, y, cz - 0.0005), rgba=(1, 0, 0, 1))
        w, h = 80, 64
        image = sim.render_top_down(center, extent, w, h, camera_height)
        assert image.shape == (h, w, 3) and image.dtype == np.uint8
        rows, cols = np.nonzero(_red(image))
        assert len(rows) > 0
        # The square spans the picture's height; its width is in proportion.
        assert cols.mean() == pytest.approx(w / 2 + 0.25 * h, abs=1.0)
        assert rows.mean() == pytest.approx(h / 2 - 0.125 * h, abs=1.0)
        # The marker, 0.04 extent wide, covers about 0.04 h pixels each way.
        assert cols.max() - cols.min() + 1 == pytest.approx(0.04 * h, abs=1.5)
        assert rows.max() - rows.min() + 1 == pytest.approx(0.04 * h, abs=1.5)
    finally:
        sim.close()


def test_the_default_picture_is_square():
    sim = BulletSim()
    try:
        assert sim.render_top_down((0.0, 0.0, 0.0), 1.0).shape == (256, 256, 3)
    finally:
        sim.close()
