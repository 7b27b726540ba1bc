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
