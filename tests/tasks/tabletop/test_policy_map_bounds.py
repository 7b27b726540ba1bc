"""Issue 29 (16): the tabletop's ``--grid`` is bounded before any work is done."""

from __future__ import annotations

import pytest

from ilrl.tasks.tabletop.plugin import EnvTable
from ilrl.tasks.tabletop.policy_map import MAX_GRID, task_policy_map


@pytest.mark.parametrize("grid", [0, 1, MAX_GRID + 1, 100_000, 10**100, True, 2.5])
def test_a_grid_out_of_bounds_is_refused_at_once(grid):
    def never():
        pytest.fail("a learner was built for a refused grid")

    with pytest.raises(ValueError) as caught:
        task_policy_map(None, EnvTable(), [], never, [1], grid=grid)
    text = str(caught.value)
    assert text.startswith(f"--grid must be an integer in 2..{MAX_GRID}") and len(text) < 200
