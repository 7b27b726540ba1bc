"""The task's geometry, sampling and judgement against independent references.

The references are worked out apart from ``task.py``: rectangle distances by
brute force over points of both footprints, tilts from scipy's rotations,
reference points and observations by hand from the documented formulas.
"""

from __future__ import annotations

import numpy as np
import pytest

from ilrl.tasks.tabletop.task import StackTask, TaskConfig, TaskParams

# A geometry in exact binary fractions: the world is the normalised square, the
# obstacle spans [0.375, 0.625]^2 and a box's footprint is 0.25 wide.
EXACT = TaskConfig(
    workspace_origin=(0.0, 0.0),
    workspace_size=1.0,
    box_size=0.25,
    obstacle_center=(0.5, 0.5),
    obstacle_size=(0.25, 0.25),
)


def _brute_gap(c: TaskConfig, xy: np.ndarray, n: int = 150) -> float:
    """The gap between the box footprint at ``xy`` and the obstacle by enumeration.

    If the open rectangles share a point, they overlap; else the gap is the
    least distance between points of their outlines (``n`` per side), where
    the least distance between two disjoint rectangles is attained.
    """
    lo, hi = c.obstacle_bounds
    half = c.box_size / 2
    bl, bh = xy - half, xy + half
    if all(max(bl[i], lo[i]) < min(bh[i], hi[i]) for i in range(2)):
        return -1.0
    s = np.linspace(0.0, 1.0, n)

    def outline(a, b):
        x, y = a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])
        return np.concatenate(
            [
                np.stack([x, np.full(n, a[1])], 1),
                np.stack([x, np.full(n, b[1])], 1),
                np.stack([np.full(n, a[0]), y], 1),
                np.stack([np.full(n, b[0]), y], 1),
            ]
        )

    p, q = outline(bl, bh), outline(lo, hi)
    return float(np.min(np.linalg.norm(p[:, None, :] - q[None, :, :], axis=-1)))


def test_obstacle_gap_is_the_distance_between_the_footprints():
    c = TaskConfig()
    rng = np.random.default_rng(3)
    for uv in rng.uniform(0.0, 1.0, size=(25, 2)):
        xy = c.to_world(uv)
        gap = c.obstacle_gap(xy)
        brute = _brute_gap(c, xy)
        if brute < 0:
            assert gap == -1.0
        else:
            # The outline steps are about a millimetre at most.
            assert gap == pytest.approx(brute, abs=1e-3)


def test_obstacle_gap_at_exact_contacts_and_corners():
    c = EXACT
    # Touching along one side: gap 0, not an overlap.
    assert c.obstacle_gap(np.array([0.25, 0.5])) == 0.0
    assert c.obstacle_gap(np.array([0.75, 0.5])) == 0.0
    assert c.obstacle_gap(np.array([0.5, 0.25])) == 0.0
    assert c.obstacle_gap(np.array([0.5, 0.75])) == 0.0
    # Overlapping by a little on any side.
    for xy in ([0.2501, 0.5], [0.7499, 0.5], [0.5, 0.2501], [0.5, 0.7499], [0.5, 0.5]):
        assert c.obstacle_gap(np.array(xy)) == -1.0
    # Beside it on one axis: the gap along the other axis only.
    assert c.obstacle_gap(np.array([0.125, 0.5])) == pytest.approx(0.125)
    assert c.obstacle_gap(np.array([0.5, 0.875])) == pytest.approx(0.125)
    # Off a corner: the Euclidean distance between the nearest corners.
    assert c.obstacle_gap(np.array([0.125, 0.0625])) == pytest.approx(np.hypot(0.125, 0.1875))
    assert c.obstacle_gap(np.array([0.875, 0.9375])) == pytest.approx(np.hypot(0.125, 0.1875))
    # Diagonally touching corners only: gap 0.
    assert c.obstacle_gap(np.array([0.25, 0.25])) == 0.0


def test_path_gap_is_the_least_gap_along_the_slide():
    c = TaskConfig()
    # A slide parallel to the obstacle's lower side keeps one gap all along.
    a, b = c.to_world((0.1, 0.1)), c.to_world((0.9, 0.1))
    lower = c.obstacle_bounds[0][1]
    assert c.path_gap(a, b) == pytest.approx(lower - (a[1] + c.box_size / 2))
    # A slide toward it: the gap at its nearer end.
    a, b = c.to_world((0.1, 0.5)), c.to_world((0.25, 0.5))
    assert c.path_gap(a, b) == pytest.approx(c.obstacle_gap(b))
    assert c.path_gap(b, a) == pytest.approx(c.obstacle_gap(b))
    # Through it: negative, though both ends are clear; with two samples
    # (the ends only) the crossing is missed.
    a, b = c.to_world((0.1, 0.5)), c.to_world((0.9, 0.5))
    assert c.obstacle_gap(a) > 0 and c.obstacle_gap(b) > 0
    assert c.path_gap(a, b) == -1.0
    assert c.path_gap(a, b, samples=2) == pytest.approx(min(c.obstacle_gap(a), c.obstacle_gap(b)))


def test_heights_and_clearance_with_a_raised_table():
    c = TaskConfig(table_height=0.7, box_size=0.04, obstacle_height=0.05, clearance_margin=0.02)
    assert c.level_height(0) == pytest.approx(0.72)
    assert c.level_height(2) == pytest.approx(0.8)
    # Two stored boxes (8 cm) are taller than the obstacle (5 cm).
    assert c.clearance_height == pytest.approx(0.7 + 0.08 + 0.02)
    two = TaskConfig(max_boxes=2, table_height=0.7, box_size=0.04, obstacle_height=0.05)
    assert two.clearance_height == pytest.approx(0.7 + 0.05 + two.clearance_margin)
    np.testing.assert_allclose(c.to_world((0.25, 1.0)), [-0.4 + 0.2, -0.4 + 0.8])
    np.testing.assert_allclose(c.to_normalised((0.0, 0.4)), [0.5, 1.0])


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"max_boxes": True}, TypeError, "max_boxes must be an int, got True"),
        ({"max_boxes": 2.0}, TypeError, "max_boxes must be an int, got 2.0"),
        ({"max_boxes": 0}, ValueError, r"max_boxes must be 1\.\.3, got 0"),
        ({"max_boxes": 4}, ValueError, r"max_boxes must be 1\.\.3, got 4"),
        ({"workspace_size": 0.0}, ValueError, "workspace_size must be a positive number"),
        ({"box_size": -0.05}, ValueError, "box_size must be a positive number, got -0.05"),
        ({"box_mass": float("nan")}, ValueError, "box_mass must be a positive number"),
        ({"obstacle_height": float("inf")}, ValueError, "obstacle_height must be a positive"),
        ({"work_scale": 0}, ValueError, "work_scale must be a positive number, got 0"),
        ({"obstacle_center": (0.5,)}, ValueError, "obstacle_center must be two finite numbers"),
        ({"obstacle_size": (0.1, 0.1, 0.1)}, ValueError, "obstacle_size must be two finite"),
        ({"rest": (0.5, float("nan"))}, ValueError, "rest must be two finite numbers"),
        ({"workspace_origin": (0.0, float("inf"))}, ValueError, "workspace_origin must be two"),
        ({"storage": ((0.1, 0.9),)}, ValueError, "storage must be two"),
        ({"storage": ((0.1, 0.9), (0.9, float("nan")))}, ValueError, "storage must be two"),
        ({"obstacle_size": (0.0, 0.2)}, ValueError, r"obstacle_size must be positive, got \(0"),
        ({"obstacle_size": (0.2, -0.1)}, ValueError, "obstacle_size must be positive"),
    ],
)
def test_config_refuses_bad_values_by_name(kwargs, error, match):
    with pytest.raises(error, match=match):
        TaskConfig(**kwargs)


def test_config_accepts_the_smallest_valid_values():
    TaskConfig(max_boxes=1)
    TaskConfig(max_boxes=np.int64(3).item())
    TaskConfig(workspace_size=1e-3, box_size=1e-3, box_mass=1e-3, obstacle_height=1e-3)


def test_task_params_are_frozen_copies_and_compare_by_task():
    start = [0.2, 0.3]
    p = TaskParams(
        start=start,
        target=[0.7, 0.8],
        n_boxes=3,
        box_index=1,
        start_world=[0.0, 0.0],
        target_world=[1.0, 1.0],
    )
    start[0] = 0.9
    assert p.start.tolist() == [0.2, 0.3] and p.start.dtype == np.float64
    for name in ("start", "target", "start_world", "target_world"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(p, name)[0] = 5.0
    assert p.n_moved == 2
    same = TaskParams([0.2, 0.3], [0.7, 0.8], 3, 1, [9.0, 9.0], [9.0, 9.0])
    assert p == same  # the world positions follow from the rest
    assert p != TaskParams([0.2, 0.3], [0.7, 0.8], 3, 2, [0.0, 0.0], [1.0, 1.0])
    assert p != TaskParams([0.2, 0.3], [0.7, 0.8], 2, 1, [0.0, 0.0], [1.0, 1.0])
    assert p != TaskParams([0.2, 0.4], [0.7, 0.8], 3, 1, [0.0, 0.0], [1.0, 1.0])
    assert p != TaskParams([0.2, 0.3], [0.7, 0.9], 3, 1, [0.0, 0.0], [1.0, 1.0])
    assert p.__eq__("task") is NotImplemented
    with pytest.raises(TypeError, match="unhashable"):
        hash(p)


def test_storage_and_rest_in_world_coordinates():
    c = TaskConfig(storage=((0.25, 0.75), (0.75, 0.125)), rest=(0.5, 0.25), rest_height=0.3)
    task = StackTask(c)
    assert set(task.storage_world) == {"store_a", "store_b"}
    np.testing.assert_allclose(task.storage_world["store_a"], [-0.2, 0.2])
    np.testing.assert_allclose(task.storage_world["store_b"], [0.2, -0.3])
    np.testing.assert_allclose(task.rest_world, [0.0, -0.2, 0.3])
    assert StackTask().config == TaskConfig()


def test_reference_positions_by_hand():
    c = TaskConfig(table_height=0.5)
    task = StackTask(c)
    params = task.sample(np.random.default_rng(0), {"start": (0.2, 0.2), "target": (0.8, 0.3)})
    refs = task.reference_positions(params)
    assert len(refs) == 13
    places = {
        "start": c.to_world((0.2, 0.2)),
        "target": c.to_world((0.8, 0.3)),
        "store_a": c.to_world(c.storage[0]),
        "store_b": c.to_world(c.storage[1]),
    }
    for place, xy in places.items():
        for level in range(3):
            np.testing.assert_allclose(
                refs[f"{place}_{level}"], [*xy, 0.5 + (level + 0.5) * c.box_size]
            )
    np.testing.assert_allclose(refs["rest"], [*c.to_world(c.rest), 0.5 + c.rest_height])
    refs["rest"][0] = 99.0  # a copy: the task's own rest pose is unchanged
    assert task.reference_positions(params)["rest"][0] == pytest.approx(0.0)
    boxes = task.initial_box_positions(
        task.sample(np.random.default_rng(0), {"start": (0.2, 0.2), "n_boxes": 2})
    )
    np.testing.assert_allclose(boxes, [[*places["start"], 0.525], [*places["start"], 0.575]])


def test_observation_by_hand():
    task = StackTask()
    params = task.sample(
        np.random.default_rng(0),
        {"start": (0.2, 0.3), "target": (0.8, 0.3), "n_boxes": 3, "box_index": 1},
    )
    obs = task.observation(params)
    assert obs.dtype == np.float64
    np.testing.assert_allclose(obs, [0.2, 0.3, 0.8, 0.3, 1.0, 0.5])
    two = StackTask(TaskConfig(max_boxes=2))
    p2 = two.sample(np.random.default_rng(0), {"n_boxes": 2, "box_index": 1})
    np.testing.assert_allclose(two.observation(p2)[4:], [1.0, 1.0])
    one = StackTask(TaskConfig(max_boxes=1))
    p1 = one.sample(np.random.default_rng(0))
    np.testing.assert_allclose(one.observation(p1)[4:], [0.0, 0.0])


def test_tilt_matches_scipy_rotations():
    Rotation = pytest.importorskip("scipy.spatial.transform").Rotation

    rng = np.random.default_rng(5)
    for q in Rotation.random(50, random_state=7).as_quat():
        z = Rotation.from_quat(q).apply([0.0, 0.0, 1.0])
        expected = np.degrees(np.arccos(np.clip(z[2], -1.0, 1.0)))
        assert StackTask.tilt_deg(q) == pytest.approx(expected, abs=1e-6)
    for angle in rng.uniform(0, 180, size=5):
        q = Rotation.from_euler("y", angle, degrees=True).as_quat()
        assert StackTask.tilt_deg(q) == pytest.approx(angle, abs=1e-6)
    # A turn about the vertical tilts nothing; upside down is 180°.
    assert StackTask.tilt_deg(Rotation.from_euler("z", 70, degrees=True).as_quat()) == 0.0
    assert StackTask.tilt_deg(np.array([1.0, 0.0, 0.0, 0.0])) == pytest.approx(180.0)


def _stacked(task, params, at_target):
    """Box centres: the boxes in ``at_target`` stacked at the target, the others at the start."""
    c = task.config
    pos = np.zeros((params.n_boxes, 3))
    start_level = target_level = 0
    for j in range(params.n_boxes):
        if j in at_target:
            pos[j] = [*params.target_world, c.level_height(target_level)]
            target_level += 1
        else:
            pos[j] = [*params.start_world, c.level_height(start_level)]
            start_level += 1
    return pos


def _about_x(deg):
    return np.array([np.sin(np.radians(deg) / 2), 0.0, 0.0, np.cos(np.radians(deg) / 2)])


def test_evaluate_names_each_reason():
    task = StackTask()
    c = task.config
    params = task.sample(
        np.random.default_rng(4),
        {"start": (0.2, 0.2), "target": (0.8, 0.2), "n_boxes": 3, "box_index": 1},
    )
    up = np.tile([0.0, 0.0, 0.0, 1.0], (3, 1))
    good = _stacked(task, params, {1, 2})
    out = task.evaluate(params, good, up)
    assert (out.success, out.collapsed, out.reason) == (True, False, "success")

    out = task.evaluate(params, _stacked(task, params, {1}), up)
    assert out.reason == "box(es) [2] did not reach the target" and not out.success
    out = task.evaluate(params, _stacked(task, params, set()), up)
    assert out.reason == "box(es) [1, 2] did not reach the target"
    out = task.evaluate(params, _stacked(task, params, {0, 1, 2}), up)
    assert out.reason == "box(es) [0] below the highlighted box were moved to the target too"

    # Within and just past the horizontal tolerance.
    near = good.copy()
    near[2, 0] += 0.99 * c.tol_xy
    assert task.evaluate(params, near, up).success
    near[2, 0] += 0.02 * c.tol_xy
    assert task.evaluate(params, near, up).reason == "box(es) [2] did not reach the target"

    # Heights: within tol_z passes, past it fails, and either box may be the lower.
    for dz, ok in ((0.9 * c.tol_z, True), (-0.9 * c.tol_z, True), (1.1 * c.tol_z, False)):
        moved = good.copy()
        moved[1, 2] += dz
        reason = task.evaluate(params, moved, up).reason
        assert (reason == "success") is ok, (dz, reason)
        if not ok:
            assert reason == "the boxes at the target do not form a stack standing on the table"
    raised = good.copy()
    raised[1:, 2] += 0.5 * c.box_size  # a stack floating above the table
    assert "stack standing on the table" in task.evaluate(params, raised, up).reason

    # Tilt: up to tol_tilt_deg is upright; past it not (but no collapse below 45°).
    tilted = up.copy()
    tilted[2] = _about_x(0.9 * c.tol_tilt_deg)
    assert task.evaluate(params, good, tilted).success
    tilted[2] = _about_x(1.1 * c.tol_tilt_deg)
    out = task.evaluate(params, good, tilted)
    assert (out.success, out.collapsed, out.reason) == (
        False,
        False,
        "a box at the target is not upright",
    )
    tilted[0] = _about_x(30.0)  # a box left at the start may lean
    tilted[2] = up[2]
    assert task.evaluate(params, good, tilted).success

    out = task.evaluate(params, good, up, held={1})
    assert out.reason == "a box at the target is still held by the hand"
    assert task.evaluate(params, good, up, held={0}).success  # holding a box not moved


def test_evaluate_flags_each_kind_of_collapse():
    task = StackTask()
    c = task.config
    params = task.sample(
        np.random.default_rng(4),
        {"start": (0.2, 0.2), "target": (0.8, 0.2), "n_boxes": 2, "box_index": 0},
    )
    up = np.tile([0.0, 0.0, 0.0, 1.0], (2, 1))
    good = _stacked(task, params, {0, 1})
    assert not task.evaluate(params, good, up).collapsed

    toppled = up.copy()
    toppled[1] = _about_x(46.0)
    assert task.evaluate(params, good, toppled).collapsed
    toppled[1] = _about_x(44.0)
    assert not task.evaluate(params, good, toppled).collapsed

    fallen = good.copy()
    fallen[1, 2] = c.table_height - 0.001
    assert task.evaluate(params, fallen, up).collapsed
    fallen[1, 2] = c.table_height + 0.001
    assert not task.evaluate(params, fallen, up).collapsed

    # Scattered: farther than a box width from every place (start, target, storage).
    for place in (params.start_world, params.target_world, *task.storage_world.values()):
        away = good.copy()
        away[1, :2] = place + np.array([0.9 * c.box_size, 0.0])
        assert not task.evaluate(params, away, up).collapsed
        away[1, :2] = place + np.array([0.0, 0.9 * c.box_size])
        assert not task.evaluate(params, away, up).collapsed
    lost = good.copy()
    lost[1, :2] = c.to_world((0.5, 0.05))
    assert task.evaluate(params, lost, up).collapsed
    just = good.copy()
    just[1, :2] = params.start_world + np.array([1.01 * c.box_size, 0.0])
    assert task.evaluate(params, just, up).collapsed


def test_reward_is_the_papers_scaled_form():
    task = StackTask(TaskConfig(work_scale=3.0))
    assert task.reward(True, False, 1.0) == pytest.approx(3.0 / 4.0)
    assert task.reward(True, False, 6.0) == pytest.approx(1.0 / 3.0)
    assert task.reward(True, False, -5.0) == 1.0  # no negative work
    assert task.reward(False, True, 0.0) == -1.0
    assert task.reward(False, False, 0.0) == 0.0
    assert isinstance(task.reward(True, False, np.float32(1.0)), float)


def test_path_clear_compares_the_gap_with_the_margin():
    task = StackTask()
    c = task.config
    params = task.sample(np.random.default_rng(0), {"start": (0.1, 0.1), "target": (0.9, 0.1)})
    gap = c.path_gap(params.start_world, params.target_world)
    assert gap > c.keep_out
    assert task.path_clear(params)
    assert task.path_clear(params, margin=gap - 1e-6)
    assert not task.path_clear(params, margin=gap)
    assert not task.path_clear(params, margin=gap + 1e-6)
    assert task.path_clear(params, margin=0.0)
    # A default keep_out larger than the gap makes the same path unclear.
    wide = StackTask(TaskConfig(keep_out=gap + 0.01))
    p2 = TaskParams(params.start, params.target, 1, 0, params.start_world, params.target_world)
    assert not wide.path_clear(p2)
    assert wide.path_clear(p2, margin=0.0)


def test_inadmissible_spacing_boundaries():
    c = EXACT
    task = StackTask(
        TaskConfig(
            workspace_origin=(0.0, 0.0),
            workspace_size=1.0,
            box_size=0.0625,
            keep_out=0.0625,
            obstacle_center=(0.5, 0.5),
            obstacle_size=(0.125, 0.125),
            storage=((0.125, 0.875), (0.875, 0.875)),
        )
    )
    del c
    # Storage: within box_size + keep_out (0.125) on the larger axis is refused.
    assert task.inadmissible((0.125 + 0.125, 0.875)) is None
    assert "store_a" in task.inadmissible((0.125 + 0.12, 0.875))
    assert "store_a" in task.inadmissible((0.125, 0.875 - 0.12))
    assert "store_b" in task.inadmissible((0.875 - 0.12, 0.875 - 0.12))
    assert task.inadmissible((0.875, 0.875 - 0.125)) is None
    # The start: the same spacing.
    assert task.inadmissible((0.2, 0.2), start=(0.325, 0.2)) is None
    assert task.inadmissible((0.2, 0.2), start=(0.2, 0.075)) is None
    assert task.inadmissible((0.2, 0.2), start=(0.32, 0.2)) == "it overlaps the start"
    assert task.inadmissible((0.2, 0.2), start=(0.2, 0.08)) == "it overlaps the start"
    # The obstacle (footprint [0.4375, 0.5625]^2): a gap of keep_out or more is fine.
    assert task.inadmissible((0.5, 0.5 - 0.0625 - 0.03125 - 0.0625)) is None
    assert task.inadmissible((0.5, 0.5 - 0.0625 - 0.03125 - 0.06)) == (
        "it overlaps (or nearly touches) the obstacle"
    )


def test_sample_refuses_bad_options_by_name():
    task = StackTask()
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError) as info:
        task.sample(rng, {"n_box": 2, "colour": "red"})
    assert str(info.value) == (
        "unknown reset option(s) ['colour', 'n_box']; valid options: "
        "['start', 'target', 'n_boxes', 'box_index']"
    )
    cases = [
        ({"n_boxes": True}, "option 'n_boxes' must be an int, got True"),
        ({"n_boxes": 2.0}, "option 'n_boxes' must be an int, got 2.0"),
        ({"n_boxes": 0}, "option 'n_boxes' must lie in 1..3, got 0"),
        ({"n_boxes": 4}, "option 'n_boxes' must lie in 1..3, got 4"),
        ({"box_index": -1}, "option 'box_index' must lie in 0..2, got -1"),
        ({"box_index": 3}, "option 'box_index' must lie in 0..2, got 3"),
        ({"n_boxes": 2, "box_index": 2}, "option 'box_index' must lie in 0..1, got 2"),
        ({"box_index": False}, "option 'box_index' must be an int, got False"),
        ({"start": "here"}, "option 'start' must be (x, y) numbers, got 'here'"),
        ({"start": (0.2, 0.2, 0.2)}, "option 'start' must be two finite numbers (x, y)"),
        ({"start": (0.2, float("nan"))}, "option 'start' must be two finite numbers (x, y)"),
        ({"target": (-0.01, 0.2)}, "option 'target' must lie in the normalised workspace"),
        ({"target": (0.2, 1.01)}, "option 'target' must lie in the normalised workspace"),
        ({"start": (0.5, 0.5)}, "option 'start'=[0.5, 0.5] is not admissible: it overlaps"),
        (
            {"start": (0.2, 0.2), "target": (0.21, 0.2)},
            "option 'target'=[0.21, 0.2] is not admissible: it overlaps the start",
        ),
    ]
    for options, message in cases:
        with pytest.raises(ValueError) as info:
            task.sample(rng, options)
        assert str(info.value).startswith(message), (options, str(info.value))
    # The edges of the workspace itself are accepted (if admissible).
    params = task.sample(rng, {"start": (0.0, 0.0), "target": (1.0, 0.0)})
    assert params.start.tolist() == [0.0, 0.0] and params.target.tolist() == [1.0, 0.0]
    assert task.sample(rng, {"n_boxes": np.int64(2)}).n_boxes == 2


def test_sample_draws_what_the_options_leave_open():
    task = StackTask()
    c = task.config
    rng = np.random.default_rng(11)
    seen_n, seen_index = set(), set()
    for _ in range(200):
        p = task.sample(rng)
        seen_n.add(p.n_boxes)
        seen_index.add((p.n_boxes, p.box_index))
        for uv in (p.start, p.target):
            assert np.all(uv >= c.sample_margin) and np.all(uv <= 1 - c.sample_margin)
        assert task.inadmissible(p.start) is None
        assert task.inadmissible(p.target, p.start) is None
        assert np.hypot(*(p.start - p.target)) >= c.min_distance
        np.testing.assert_allclose(p.start_world, c.to_world(p.start))
        np.testing.assert_allclose(p.target_world, c.to_world(p.target))
    assert seen_n == {1, 2, 3}
    assert seen_index == {(n, b) for n in (1, 2, 3) for b in range(n)}
    # A fixed box index leaves only stacks that have it.
    assert {task.sample(rng, {"box_index": 2}).n_boxes for _ in range(20)} == {3}
    assert {task.sample(rng, {"box_index": 1}).n_boxes for _ in range(40)} == {2, 3}
    assert {task.sample(rng, {"n_boxes": 2}).box_index for _ in range(40)} == {0, 1}
    # A fixed target: the start is drawn away from it.
    for _ in range(30):
        p = task.sample(rng, {"target": (0.2, 0.2)})
        assert p.target.tolist() == [0.2, 0.2]
        assert np.hypot(*(p.start - p.target)) >= c.min_distance
        assert task.inadmissible(p.start, p.target) is None
    # A fixed start: the target is drawn away from it.
    for _ in range(30):
        p = task.sample(rng, {"start": (0.8, 0.2)})
        assert p.start.tolist() == [0.8, 0.2]
        assert np.hypot(*(p.start - p.target)) >= c.min_distance
    # One seed, one task.
    a = task.sample(np.random.default_rng(99))
    b = task.sample(np.random.default_rng(99))
    assert a == b
    # The options object is not changed.
    options = {"n_boxes": 2}
    task.sample(rng, options)
    assert options == {"n_boxes": 2}
    assert task.sample(rng, None).n_boxes in (1, 2, 3)
