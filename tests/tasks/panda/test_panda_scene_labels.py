"""The Panda's labelled picture in the generic view: no label hides the item, its goal or a label.

The overlap is measured independently of the placement: the test renders
the env's camera itself with PyBullet's segmentation, takes the item's and
the goal's bodies from it, and intersects them with the reported label boxes.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

pytest.importorskip("pybullet")
pytest.importorskip("PIL")

from ilrl.tasks.panda import PandaShelfEnv
from ilrl.tasks.panda.env import _CAMERA, _FOV
from ilrl.web.view import GenericView

SIZE = (512, 384)


def segmentation(env: PandaShelfEnv) -> np.ndarray:
    """The body id at every pixel of the env's camera, rendered here with PyBullet directly."""
    import pybullet

    p = env.sim.client
    view = p.computeViewMatrix(list(_CAMERA[0]), list(_CAMERA[1]), [0, 0, 1])
    projection = p.computeProjectionMatrixFOV(_FOV, SIZE[0] / SIZE[1], 0.05, 6.0)
    _, _, _, _, seg = p.getCameraImage(
        SIZE[0], SIZE[1], view, projection, renderer=pybullet.ER_TINY_RENDERER
    )
    return np.asarray(seg, dtype=np.int64).reshape(SIZE[1], SIZE[0])


# Both goals, and the corners of the item's range, where it comes nearest the bin, pad and shelf.
CASES = [
    {"fragile": False, "distance": 0.5, "bearing": 0.0},
    {"fragile": True, "distance": 0.5, "bearing": 0.0},
    {"fragile": False, "distance": 0.84, "bearing": -0.45},
    {"fragile": True, "distance": 0.46, "bearing": 0.45},
    {"fragile": False, "distance": 0.46, "bearing": -0.45},
    {"fragile": True, "distance": 0.84, "bearing": 0.45},
]


@pytest.mark.parametrize(
    "options", [*CASES, None, None], ids=[*map(str, CASES), "seed-1", "seed-2"]
)
def test_no_label_covers_the_item_its_goal_or_another_label(options):
    env = PandaShelfEnv(render_mode="rgb_array")
    try:
        env.reset(seed=len(str(options)), options=options)
        scene = GenericView(scene_size=SIZE).scene(env)
        seg = segmentation(env)
        item = seg == env.sim.body("item")
        goal_names = (
            ("shelf", "shelf_wall")
            if env.task.fragile
            else ("bin_north", "bin_south", "bin_east", "bin_west")
        )
        goal = np.isin(seg, [env.sim.body(n) for n in goal_names])
        assert item.sum() > 30 and goal.sum() > 300, (item.sum(), goal.sum())
        labels = scene.labels
        assert {label.name for label in labels} == set(env.reference_positions())
        for label in labels:
            x0, y0, x1, y1 = label.box
            assert 0 <= x0 < x1 <= SIZE[0] and 0 <= y0 < y1 <= SIZE[1], label
            assert int(item[y0:y1, x0:x1].sum()) == 0, f"{label.name} covers the item"
            assert int(goal[y0:y1, x0:x1].sum()) == 0, f"{label.name} covers the goal"
            inside = scene.image[y0 + 2 : y1 - 2, x0 + 2 : x1 - 2].reshape(-1, 3)
            assert (inside.max(axis=1) < 100).sum() > 5  # dark text in the box
        for a, b in itertools.combinations(labels, 2):
            apart = min(a.box[2], b.box[2]) <= max(a.box[0], b.box[0]) or min(
                a.box[3], b.box[3]
            ) <= max(a.box[1], b.box[1])
            assert apart, f"{a.name} overlaps {b.name}"
    finally:
        env.close()


def test_the_same_task_gives_the_same_picture():
    pictures = []
    for _ in range(2):
        env = PandaShelfEnv(render_mode="rgb_array")
        try:
            env.reset(seed=3)
            pictures.append(GenericView(scene_size=SIZE).scene(env).image)
        finally:
            env.close()
    assert np.array_equal(*pictures)
