"""ilrl.scene_labels on pictures made here: measured pixel overlap decides where a label goes."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

pytest.importorskip("PIL")

from ilrl.scene_labels import (
    SceneLayers,
    check_size,
    draw_labels,
    label_scene,
    overlap,
    place_labels,
)

W, H = 480, 360


def blobs(rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` filled discs of random places and sizes: what labels must keep clear of."""
    rows, cols = np.mgrid[:H, :W]
    mask = np.zeros((H, W), dtype=bool)
    for _ in range(n):
        r = rng.uniform(10, 30)
        cx, cy = rng.uniform(60, W - 60), rng.uniform(60, H - 60)
        mask |= (cols - cx) ** 2 + (rows - cy) ** 2 <= r * r
    return mask


@pytest.mark.parametrize("seed", range(6))
def test_labels_cover_no_kept_pixel_no_other_label_and_no_marker(seed):
    rng = np.random.default_rng(seed)
    keep = blobs(rng, 5)
    # A crowded column of points on the blobs (a stack's levels) and scattered ones.
    points = {f"level_{k}": (150.0 + 2 * k, 200.0 - 22 * k) for k in range(4)}
    points |= {
        f"p{k}": (float(rng.uniform(30, W - 30)), float(rng.uniform(30, H - 30))) for k in range(8)
    }
    labels = place_labels(points, {"kept": keep}, (W, H))
    assert [lb.name for lb in labels] == list(points)
    for lb in labels:
        x0, y0, x1, y1 = lb.box
        assert 0 <= x0 < x1 <= W and 0 <= y0 < y1 <= H
        assert int(keep[y0:y1, x0:x1].sum()) == 0, lb
        for name, (px, py) in points.items():
            # No box holds a point's marker, its own included.
            assert not (x0 <= px < x1 and y0 <= py < y1), (lb.name, name)
    for a, b in itertools.combinations(labels, 2):
        assert min(a.box[2], b.box[2]) <= max(a.box[0], b.box[0]) or min(a.box[3], b.box[3]) <= max(
            a.box[1], b.box[1]
        ), (a, b)
    # Same input, same places.
    assert place_labels(points, {"kept": keep}, (W, H)) == labels


def test_a_label_goes_beside_its_point_when_there_is_room():
    keep = np.zeros((H, W), dtype=bool)
    (label,) = place_labels({"only": (240.0, 180.0)}, keep, (W, H))
    x0, y0, x1, y1 = label.box
    gap = max(x0 - 240, 240 - x1, y0 - 180, 180 - y1)
    assert 0 < gap <= 20  # the shortest leader tried, not a far corner


def test_a_label_finds_the_one_free_place_in_reach_and_else_covers_the_least():
    keep = np.ones((H, W), dtype=bool)
    keep[230:270, 260:340] = False  # one free patch, some 50 px up and left of the point
    (label,) = place_labels({"p": (400.0, 300.0)}, keep, (W, H))
    x0, y0, x1, y1 = label.box
    assert overlap(label.box, keep) == 0 and 260 <= x0 and x1 <= 340 and 230 <= y0 and y1 <= 270
    keep[:] = True
    keep[230:240, 260:340] = False  # too thin for a label: no place is free
    (label,) = place_labels({"p": (400.0, 300.0)}, keep, (W, H))
    # The overlap is there to be measured (a test of a crowded picture fails on it) ...
    covering = overlap(label.box, keep)
    assert covering > 0
    # ... and it is the least of the places tried: the label sits on the thin free strip.
    x0, y0, x1, y1 = label.box
    assert covering < (x1 - x0) * (y1 - y0)


def test_drawing_paints_the_boxes_and_the_leaders_and_nothing_far_away():
    image = np.full((H, W, 3), 90, dtype=np.uint8)
    layers = SceneLayers(image, {"a": (100.0, 100.0), "b": (300.0, 250.0)}, texts={"b": "bee"})
    drawn, labels = label_scene(layers)
    assert [lb.text for lb in labels] == ["a", "bee"]
    changed = np.any(drawn != image, axis=2)
    for lb in labels:
        x0, y0, x1, y1 = lb.box
        inside = drawn[y0 + 2 : y1 - 2, x0 + 2 : x1 - 2].reshape(-1, 3)
        assert (inside.min(axis=1) > 240).mean() > 0.5  # a white box ...
        assert (inside.max(axis=1) < 60).sum() > 3  # ... with dark text
    assert not changed[:, :40].any() and not changed[320:, :].any()
    assert np.array_equal(draw_labels(image, labels), drawn)


def test_overlap_counts_the_pixels_a_box_hides_and_clips_at_the_border():
    mask = np.zeros((10, 10), dtype=bool)
    mask[2:5, 3:7] = True
    assert overlap((0, 0, 10, 10), mask) == 12
    assert overlap((5, 3, 20, 20), mask) == 4
    assert overlap((-5, -5, 3, 3), mask) == 0


@pytest.mark.parametrize("size", [(15, 100), (100, 2049), (100,), (100.0, 100), (1, 2, 3)])
def test_a_picture_size_outside_16_to_2048_pixels_is_refused(size):
    with pytest.raises(ValueError, match=r"^size must be \(width, height\) in 16\.\.2048 pixels"):
        check_size(size)
    check_size(None)
    check_size((16, 2048))
