"""``sweep.png`` (:func:`~ilrl.experiments.sweep.plot_sweep`) by the points and medians it draws.

Hand-made runs whose teacher requests, collisions and failures all differ, and
some incomplete runs that must not be drawn; the points and median bars are
read back from the figure's collections.
"""

from __future__ import annotations

from pathlib import Path
from statistics import median

import numpy as np
import pytest

pytest.importorskip("matplotlib", exc_type=ModuleNotFoundError)

from matplotlib.collections import LineCollection, PathCollection

from ilrl.experiments.sweep import SweepRun, plot_sweep


def run(learner, seed, requests, collisions, status="done", mistakes=None) -> SweepRun:
    summary = {"teacher_requests": requests, "collisions": collisions, "failures": 7}
    return SweepRun(
        learner, seed, Path(f"/runs/{learner}/{seed}"), status, None, summary, None, mistakes
    )


RUNS = [
    run("ilrl", 0, 10, 0),
    run("ilrl", 1, 20, 5),  # skewed: the median is not the mean
    run("ilrl", 2, 12, 1),
    run("ilrl", 3, 99, 99, status="failed"),  # incomplete: not drawn
    run("pure-rl", 0, 0, 30),
    run("pure-rl", 1, 0, 20, status="skipped"),  # found complete: drawn
    run("ilrl", 0, 20, 4, mistakes=0.1),
]
# Per panel, per group (in first-seen order): the values drawn.
EXPECTED = {
    "teacher requests": [[10, 20, 12], [0, 0], [20]],
    "collisions": [[0, 5, 1], [30, 20], [4]],
}


def drawn(ax) -> tuple[list[tuple[list[float], list[float]]], list[tuple[float, float, float]]]:
    """The scatter points (x, y) per group and the median bars (x0, x1, y)."""
    points = [
        (c.get_offsets()[:, 0].tolist(), c.get_offsets()[:, 1].tolist())
        for c in ax.collections
        if isinstance(c, PathCollection)
    ]
    bars = [
        (float(seg[0][0]), float(seg[1][0]), float(seg[0][1]))
        for c in ax.collections
        if isinstance(c, LineCollection)
        for seg in c.get_segments()
    ]
    return points, bars


def test_each_panel_draws_every_complete_run_and_the_groups_median():
    fig = plot_sweep(RUNS)
    assert [ax.get_title() for ax in fig.axes] == ["teacher requests", "collisions"]
    for ax in fig.axes:
        points, bars = drawn(ax)
        expected = EXPECTED[ax.get_title()]
        assert [y for _, y in points] == expected
        for i, ((x, _), values) in enumerate(zip(points, expected, strict=True)):
            spread = np.linspace(-0.25, 0.25, len(values)) if len(values) > 1 else [0.0]
            assert x == pytest.approx([i + s for s in spread], abs=1e-12)
        np.testing.assert_allclose(
            bars, [(i - 0.35, i + 0.35, median(v)) for i, v in enumerate(expected)], atol=1e-12
        )
        labels = [t.get_text() for t in ax.get_xticklabels()]
        assert len(labels) == 3 and "0.1" in labels[2] and "ilrl" in labels[0]


def test_a_group_without_a_complete_run_draws_nothing():
    fig = plot_sweep([run("ilrl", 0, 5, 1, status="crashed"), run("pure-rl", 0, 3, 2)])
    for ax in fig.axes:
        points, bars = drawn(ax)
        assert len(points) == len(bars) == 1
        # The complete group keeps its place on the axis: the second.
        assert points[0][0] == [1.0]
