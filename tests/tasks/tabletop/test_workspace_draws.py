"""Random workspaces keep every documented bound, and the layout check's rectangle overlap.

Bounds (``plugin.py``): obstacle sides in [0.05, 0.6] of the workspace, area at
most 0.16, 0.1 free on every side, height in [0.04, 0.2]; storage drawn in
[0.08, 0.92]; every number rounded to 3 decimals.
"""

from __future__ import annotations

import pytest

pytest.importorskip("pydantic", exc_type=ModuleNotFoundError)

from ilrl.tasks.tabletop.plugin import EnvTable, _overlap, random_workspace


def test_two_hundred_workspaces_keep_the_bounds():
    for seed in range(200):
        ws = random_workspace(seed)
        numbers = [*ws["obstacle_center"], *ws["obstacle_size"], ws["obstacle_height"]]
        numbers += [*ws["store_a"], *ws["store_b"]]
        assert all(round(v, 3) == v for v in numbers), (seed, ws)
        (cx, cy), (w, d) = ws["obstacle_center"], ws["obstacle_size"]
        assert 0.05 <= w <= 0.6 and 0.05 <= d <= 0.6
        assert w * d <= 0.16 + 1e-3
        assert cx - w / 2 >= 0.1 - 1e-3 and cx + w / 2 <= 0.9 + 1e-3
        assert cy - d / 2 >= 0.1 - 1e-3 and cy + d / 2 <= 0.9 + 1e-3
        assert 0.04 <= ws["obstacle_height"] <= 0.2
        for store in (ws["store_a"], ws["store_b"]):
            assert all(0.08 <= v <= 0.92 for v in store)
        EnvTable(**ws)  # a valid layout


def test_rectangles_overlap_only_where_they_share_an_open_area():
    box = ((0.0, 0.0), (1.0, 2.0))
    # Touching sides or corners: no overlap (strict).
    assert not _overlap((3.0, 0.0), (2.0, 2.0), box)
    assert not _overlap((-3.0, 0.0), (2.0, 2.0), box)
    assert not _overlap((0.0, 4.0), (2.0, 2.0), box)
    assert not _overlap((0.0, -4.0), (2.0, 2.0), box)
    assert not _overlap((3.0, 4.0), (2.0, 2.0), box)
    # A little closer on either axis, on either side: overlap.
    for center in ((2.9, 0.0), (-2.9, 0.0), (0.0, 3.9), (0.0, -3.9), (2.9, 3.9)):
        assert _overlap(center, (2.0, 2.0), box), center
    # Apart on one axis only is enough to be apart.
    assert not _overlap((0.5, 4.5), (2.0, 2.0), box)
    assert not _overlap((3.5, 0.5), (2.0, 2.0), box)
    # Away from the origin: only the offset counts.
    assert _overlap((10.5, 20.5), (0.25, 0.25), ((10.0, 20.0), (0.3, 0.3)))
    assert not _overlap((10.6, 20.0), (0.25, 0.25), ((10.0, 20.0), (0.3, 0.3)))
    assert not _overlap((10.0, 20.6), (0.25, 0.25), ((10.0, 20.0), (0.3, 0.3)))
