from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)

from ilrl.tasks.tabletop import StackTask
from ilrl.tasks.tabletop.drawing import draw_workspace, move_segments

SPLIT = (
    "grasp:start_1 displace:store_a_0 grasp:start_0 push:target_0 "
    "grasp:store_a_0 displace:target_1 retract:rest"
)


def test_move_segments_follow_the_hand():
    task = StackTask()
    params = task.sample(np.random.default_rng(0), {"start": (0.2, 0.2), "target": (0.8, 0.3)})
    moves = move_segments(params, SPLIT, task.config)
    assert [m[0] for m in moves] == ["displace", "push", "displace"]
    np.testing.assert_allclose(moves[0][1], [0.2, 0.2])
    np.testing.assert_allclose(moves[0][2], task.config.storage[0])
    np.testing.assert_allclose(moves[1][2], [0.8, 0.3])
    np.testing.assert_allclose(moves[2][1], task.config.storage[0])


def test_draw_workspace(tmp_path):
    matplotlib = pytest.importorskip("matplotlib", exc_type=ModuleNotFoundError)
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    task = StackTask()
    rng = np.random.default_rng(1)
    episodes = [(task.sample(rng), SPLIT), (task.sample(rng), None)]
    ax = draw_workspace(task.config, episodes, title="demo")
    assert len(ax.patches) >= 1 + 1 + 2 + 2 * len(episodes)
    ax.figure.savefig(tmp_path / "workspace.png")
    plt.close(ax.figure)
