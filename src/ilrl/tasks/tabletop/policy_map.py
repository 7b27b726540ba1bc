"""The tabletop's Fig. 3: the learner's strategy over a grid of targets.

:func:`grid_policy_map` asks learners rebuilt from the first ``k`` episodes of
a run what they would do for a fixed start and every admissible target of a
grid; :func:`task_policy_map` is the tabletop's
:attr:`~ilrl.tasks.base.Task.policy_map`, which ``ilrl policy-map``
(:mod:`ilrl.experiments.policy_map`) calls with the learners it rebuilds
from a store.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch

from ilrl.records import Episode
from ilrl.tasks.tabletop.figures import PolicyMap, classify

__all__ = ["DEFAULT_START", "grid_policy_map", "task_policy_map"]

#: The default start: left of the obstacle, so that targets behind it need a lift.
DEFAULT_START = (0.2, 0.5)
#: The most targets per axis: each target costs a learner's decision per stage
#: (some 0.1 s), so 40 x 40 at four stages is already minutes; the paper draws 12.
MAX_GRID = 40


def task_policy_map(
    env: Any,
    table: Any,
    episodes: Sequence[Episode],
    new_learner: Callable[[], Any],
    kept: Sequence[int],
    *,
    start: Sequence[float] = DEFAULT_START,
    grid: int = 12,
    n_boxes: int = 1,
) -> PolicyMap:
    """The tabletop's Fig. 3 of a run (see :func:`grid_policy_map`), its options checked.

    Args:
        env: The run's env.
        table: The run's ``[env]`` table.
        episodes: The run's episodes, in order.
        new_learner: Builds a fresh learner on ``env`` with the run's settings.
        kept: The numbers of episodes to rebuild from.
        start: The fixed start (normalised x, y); must be admissible.
        grid: Targets per axis, spread over the sampled area of the workspace.
        n_boxes: The stack in every grid task (the highlighted box is the bottom one).

    Raises:
        ValueError: For a grid outside 2..:data:`MAX_GRID`, a stack the run's table does not
            hold, or an inadmissible start.
    """
    if isinstance(grid, bool) or not isinstance(grid, int) or not 2 <= grid <= MAX_GRID:
        raise ValueError(
            f"--grid must be an integer in 2..{MAX_GRID} (targets per axis; the paper's "
            f"figure has 12), got {str(grid)[:30]}"
        )
    if not 1 <= n_boxes <= table.max_boxes:
        raise ValueError(
            f"the stack must have 1 to {table.max_boxes} boxes in this run, got {n_boxes}"
        )
    return grid_policy_map(env, episodes, new_learner, start, grid, kept, n_boxes)


def grid_policy_map(
    env: Any,
    episodes: Sequence[Episode],
    new_learner: Callable[[], Any],
    start: Sequence[float],
    grid: int,
    kept: Sequence[int],
    n_boxes: int,
) -> PolicyMap:
    """The strategy of a learner rebuilt from the first ``k`` episodes, for each ``k`` of ``kept``.

    Args:
        env: The run's tabletop env (its task model gives the grid's admissible targets).
        episodes: The run's episodes, in order.
        new_learner: Builds a fresh learner on ``env`` with the run's settings.
        start: The fixed start (normalised x, y); must be admissible.
        grid: Targets per axis.
        kept: The numbers of episodes to rebuild from.
        n_boxes: The stack in every grid task (the highlighted box is the bottom one).

    Raises:
        ValueError: For an inadmissible start.
    """
    task_model = env.unwrapped.task_model
    c = task_model.config
    start_uv = np.asarray(start, dtype=float)
    if start_uv.shape != (2,) or np.any(start_uv < 0) or np.any(start_uv > 1):
        raise ValueError(f"the start must be (x, y) in [0, 1]^2, got {list(start)}")
    why = task_model.inadmissible(start_uv)
    if why is not None:
        raise ValueError(f"the start {start_uv.tolist()} is not admissible: {why}")
    axis = np.linspace(c.sample_margin, 1.0 - c.sample_margin, grid)
    targets, skipped = [], []
    for y in axis:
        for x in axis:
            uv = np.array([x, y])
            why = task_model.inadmissible(uv, start_uv)
            if why is None:
                targets.append(uv)
            else:
                skipped.append(((float(x), float(y)), why))
    rng = np.random.default_rng(0)
    states = [
        torch.as_tensor(
            task_model.observation(
                task_model.sample(
                    rng, {"start": start_uv, "target": t, "n_boxes": n_boxes, "box_index": 0}
                )
            ),
            dtype=torch.float64,
        )
        for t in targets
    ]
    out = PolicyMap(
        start=(float(start_uv[0]), float(start_uv[1])),
        n_boxes=n_boxes,
        targets=np.asarray(targets).reshape(-1, 2),
        after=kept,
        strategies={},
        sequences={},
        proposals={},
        demonstrations={},
        skipped=skipped,
        episodes=len(episodes),
    )
    for k in kept:
        learner = new_learner()
        learner.replay(episodes[:k])
        out.demonstrations[k] = sum(e.demonstrated for e in episodes[:k])
        strategies, sequences, proposals = [], [], []
        for obs in states:
            # The learner's own choice, on its own (scaled) features.
            plan = learner.plan(learner.features(obs))
            if plan.kind == "act":
                strategies.append(classify(plan.sequence))
                sequences.append(str(plan.sequence))
                proposals.append(None)
            else:
                strategies.append("ask")
                sequences.append(None)
                proposals.append(None if plan.sequence is None else str(plan.sequence))
        out.strategies[k] = strategies
        out.sequences[k] = sequences
        out.proposals[k] = proposals
    return out
