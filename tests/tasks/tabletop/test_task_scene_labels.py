"""The console's tabletop picture: no label hides the box to move, its target or another label.

The overlap is measured here, independently of the placement: the test
renders the same camera itself with PyBullet's segmentation, takes the
highlighted box's and the target marker's pixels from it, and intersects
them with the label boxes the picture reports.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

pytest.importorskip("pybullet")
pytest.importorskip("PIL")

from ilrl.tasks.tabletop import TabletopStackEnv
from ilrl.tasks.tabletop.console import TabletopView

SIZE = (640, 480)

# Tasks by hand (the issue's: a stack beside the obstacle and the target just
# behind it, where the old front view showed a sliver) and drawn ones.
TASKS = [
    {"start": (0.18, 0.24), "target": (0.82, 0.28), "n_boxes": 3, "box_index": 0},
    {"start": (0.2, 0.25), "target": (0.5, 0.72), "n_boxes": 3, "box_index": 1},
    {"start": (0.75, 0.3), "target": (0.25, 0.7), "n_boxes": 2, "box_index": 0},
    {"start": (0.5, 0.2), "target": (0.5, 0.8), "n_boxes": 1, "box_index": 0},
]


def matrices(env: TabletopStackEnv) -> tuple[list[float], list[float]]:
    cam = env.camera(SIZE)
    return env.sim.look_at_matrices(cam["eye"], cam["target"], *SIZE, cam["fov"])


def segmentation(env: TabletopStackEnv) -> np.ndarray:
    """The body id at every pixel of the console's camera, rendered here without the env's help."""
    import pybullet

    view, projection = matrices(env)
    _, _, _, _, seg = env.sim.client.getCameraImage(
        SIZE[0], SIZE[1], view, projection, renderer=pybullet.ER_TINY_RENDERER
    )
    return np.asarray(seg, dtype=np.int64).reshape(SIZE[1], SIZE[0])


def target_cube(env: TabletopStackEnv) -> np.ndarray:
    """The pixels of a box standing on the target (where the wire cube is drawn), all six faces."""
    from PIL import Image, ImageDraw

    view, projection = matrices(env)
    camera = np.asarray(projection).reshape(4, 4).T @ np.asarray(view).reshape(4, 4).T
    c, (x, y) = env.config, env.task.target_world
    h = c.box_size / 2
    corners = np.array(
        [
            [x + sx * h, y + sy * h, c.table_height + z * c.box_size]
            for z in (0, 1)
            for sx in (-1, 1)
            for sy in (-1, 1)
        ]
    )
    clip = np.c_[corners, np.ones(8)] @ camera.T
    uv = np.c_[
        (clip[:, 0] / clip[:, 3] + 1) * SIZE[0] / 2, (1 - clip[:, 1] / clip[:, 3]) * SIZE[1] / 2
    ]
    faces = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
    mask = Image.new("1", SIZE, 0)
    for face in faces:
        ImageDraw.Draw(mask).polygon([tuple(uv[i]) for i in face], fill=1)
    return np.asarray(mask, dtype=bool)


def covered(mask: np.ndarray, box: tuple[int, int, int, int]) -> int:
    x0, y0, x1, y1 = box
    return int(mask[y0:y1, x0:x1].sum())


def cases():
    for options in TASKS:
        yield pytest.param(0, options, id=f"{options['n_boxes']}-boxes-{options['target']}")
    for n, seed in itertools.product((1, 2, 3), (0, 7)):
        yield pytest.param(seed, {"n_boxes": n}, id=f"{n}-boxes-seed-{seed}")


@pytest.fixture(scope="module")
def view():
    return TabletopView(scene_size=SIZE)


@pytest.mark.parametrize(("seed", "options"), list(cases()))
def test_no_label_covers_the_box_to_move_the_target_or_another_label(view, seed, options):
    env = TabletopStackEnv(max_boxes=3)
    try:
        env.reset(seed=seed, options=options)
        picture = view.scene(env)
        seg = segmentation(env)
        task = env.task
        moved = seg == env.boxes[task.box_index]
        # The target: its marker where it is seen, and the box-sized cube drawn on it, seen or not.
        target = (seg == env.sim.body("marker_target")) | target_cube(env)
        assert moved.sum() > 50 and target.sum() > 100, (moved.sum(), target.sum())
        labels = picture.labels
        # Every reference point shown gets a label, at its own point.
        assert [label.name for label in labels] == list(picture.points)
        # The four places at each level of the stack, and rest.
        assert len(labels) == 4 * task.n_boxes + 1
        for label in labels:
            assert label.point == picture.points[label.name]
            x0, y0, x1, y1 = label.box
            assert 0 <= x0 < x1 <= SIZE[0] and 0 <= y0 < y1 <= SIZE[1], label
            assert covered(moved, label.box) == 0, f"{label.name} covers the box to move"
            assert covered(target, label.box) == 0, f"{label.name} covers the target"
            # The label is drawn where it says: a white box with dark text inside.
            inside = picture.image[y0 + 2 : y1 - 2, x0 + 2 : x1 - 2].reshape(-1, 3)
            assert (inside.min(axis=1) > 240).mean() > 0.5
            assert (inside.max(axis=1) < 100).sum() > 5
        for a, b in itertools.combinations(labels, 2):
            overlap_x = min(a.box[2], b.box[2]) - max(a.box[0], b.box[0])
            overlap_y = min(a.box[3], b.box[3]) - max(a.box[1], b.box[1])
            assert overlap_x <= 0 or overlap_y <= 0, f"{a.name} overlaps {b.name}"
    finally:
        env.close()


def test_the_picture_is_the_same_for_the_same_seed_and_leaves_the_episode_alone(view):
    env = TabletopStackEnv(max_boxes=3)
    other = TabletopStackEnv(max_boxes=3)
    try:
        env.reset(seed=4)
        other.reset(seed=4)
        before = env.simulate("grasp:start_0 displace:target_0 retract:rest")
        first, second = view.scene(env), view.scene(other)
        assert np.array_equal(first.image, second.image)
        assert [lab.box for lab in first.labels] == [lab.box for lab in second.labels]
        after = env.simulate("grasp:start_0 displace:target_0 retract:rest")
        assert after["reward"] == before["reward"]
        np.testing.assert_array_equal(after["box_positions"], before["box_positions"])
    finally:
        env.close()
        other.close()


def test_the_hand_is_drawn_dark_and_keeps_its_collision_cube():
    env = TabletopStackEnv(max_boxes=1)
    try:
        env.reset(seed=1)
        seg = segmentation(env)
        image, _ = env.render_scene(SIZE)
        hand = seg == env.executor.hand
        assert hand.sum() > 100
        # A dark gripper, not the yellow cube it was: dark on average, and no yellow pixel.
        colours = image[hand].astype(int)
        assert colours.mean() < 90
        assert not ((colours[:, 0] > 180) & (colours[:, 1] > 160) & (colours[:, 2] < 90)).any()
        shape = env.sim.client.getCollisionShapeData(env.executor.hand, -1)
        half = env.executor.hand_half_size
        np.testing.assert_allclose(shape[0][3], (2 * half,) * 3)
    finally:
        env.close()
