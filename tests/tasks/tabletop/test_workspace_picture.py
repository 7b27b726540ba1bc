"""The terminal's text picture of the workspace, cell by cell.

The places span x in [0.05, 3.95] and y in [0.05, 1.95], so with the 0.05
margin the picture covers [0, 4] x [0, 2]: on a 21 x 11 grid a point lands
in column ``round(5 x)`` and row ``round(5 (2 - y))``, and the obstacle
(x in [1.7, 2.3], y in [0.7, 1.3]) covers columns 9-11 of rows 4-6.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

from ilrl.tasks.tabletop import Footprint, SymbolicTabletop, workspace_map

LEGEND = "S start  T target  a/b storage  r rest  # obstacle (top view, +y up)"


class _Scene:
    def __init__(self, refs, obstacle):
        self._refs, self.obstacle = refs, obstacle

    def reference_positions(self):
        if isinstance(self._refs, Exception):
            raise self._refs
        return {k: np.array([*v, 0.1]) for k, v in self._refs.items()}


PLACES = {
    "start_0": (0.05, 1.95),
    "target_0": (3.95, 0.05),
    "store_a_0": (1.0, 1.0),
    "store_b_0": (3.0, 1.6),
    "rest": (2.0, 0.4),
    "start_1": (9.0, 9.0),  # not drawn, and not in the picture's extent
}


def test_every_place_and_the_obstacle_are_where_they_belong():
    scene = _Scene(PLACES, Footprint((2.0, 1.0), (0.3, 0.3)))
    rows = [
        "S" + " " * 20,
        " " * 21,
        " " * 15 + "b" + " " * 5,
        " " * 21,
        " " * 9 + "###" + " " * 9,
        " " * 5 + "a" + " " * 3 + "###" + " " * 9,
        " " * 9 + "###" + " " * 9,
        " " * 21,
        " " * 10 + "r" + " " * 10,
        " " * 21,
        " " * 20 + "T",
    ]
    border = "+" + "-" * 21 + "+"
    expected = "\n".join([border, *(f"|{r}|" for r in rows), border, LEGEND])
    assert workspace_map(scene, width=21, height=11) == expected


def _grid(marks, blocked=None, width=81, height=41):
    """The expected picture from cells counted by hand: ``marks`` (row, col) and a block."""
    grid = [[" "] * width for _ in range(height)]
    if blocked is not None:
        (r0, r1), (c0, c1) = blocked
        for r in range(r0, r1 + 1):
            for c in range(c0, c1 + 1):
                grid[r][c] = "#"
    for mark, (r, c) in marks.items():
        grid[r][c] = mark
    border = "+" + "-" * width + "+"
    return "\n".join([border, *("|" + "".join(g) + "|" for g in grid), border, LEGEND])


def test_a_fine_picture_of_a_shifted_scene():
    # Everything 1 m further along x and y: the picture covers [1, 5] x [1, 3],
    # so on 81 x 41 cells a point lands in column round(20 (x - 1)) and row
    # round(20 (3 - y)); the obstacle (x in [2.69, 3.31], y in [1.69, 2.31])
    # covers columns 34-46 of rows 14-26.
    shifted = {k: (x + 1.0, y + 1.0) for k, (x, y) in PLACES.items() if k != "start_1"}
    scene = _Scene(shifted, Footprint((3.0, 2.0), (0.31, 0.31)))
    marks = {"S": (1, 1), "T": (39, 79), "a": (20, 20), "b": (8, 60), "r": (32, 40)}
    expected = _grid(marks, ((14, 26), (34, 46)))
    assert workspace_map(scene, width=81, height=41) == expected


def test_an_obstacle_larger_than_the_places_sets_the_extent():
    # The obstacle spans x in [1.05, 4.95] and y in [1.05, 2.95], S and T lie
    # inside: the picture covers [1, 5] x [1, 3], on 41 x 21 cells one per
    # 0.1 m, and the obstacle covers every cell but the outermost ring.
    refs = {"start_0": (2.0, 2.0), "target_0": (4.0, 1.5)}
    scene = _Scene(refs, Footprint((3.0, 2.0), (1.95, 0.95)))
    expected = _grid({"S": (10, 10), "T": (15, 30)}, ((1, 19), (1, 39)), width=41, height=21)
    assert workspace_map(scene, width=41, height=21) == expected


def test_without_an_obstacle_only_the_places_are_drawn():
    scene = _Scene(PLACES, None)
    lines = workspace_map(scene, width=21, height=11).splitlines()
    assert "#" not in "".join(lines[1:12])
    assert lines[1] == "|S" + " " * 20 + "|" and lines[11] == "|" + " " * 20 + "T|"


def test_the_default_size_and_a_real_scene():
    art = workspace_map(SymbolicTabletop(seed=0))
    lines = art.splitlines()
    assert len(lines) == 14 + 3 and lines[-1] == LEGEND
    assert all(len(line) == 36 + 2 for line in lines[:-1])
    assert lines[0] == lines[15] == "+" + "-" * 36 + "+"
    body = "".join(lines[1:15])
    for mark in "STabr":
        assert body.count(mark) == 1
    assert "#" in body


def test_no_picture_without_reference_points():
    assert workspace_map(_Scene(RuntimeError("no task yet"), None)) == ""
    assert workspace_map(_Scene({}, None)) == ""
    assert workspace_map(object()) == ""
