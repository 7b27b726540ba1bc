r"""The learner's strategy over a grid of targets (the paper's Fig. 3): ``ilrl policy-map DIR``.

For a fixed start and every admissible target of a grid, :func:`policy_map`
asks a learner rebuilt from the first ``k`` stored episodes of a run what it
would do there: if eq. (4) lets it act alone, the sequence it would execute
(the expected-deviation choice around ``a_hat``, paper eq. 5), classified
as ``lift`` (it displaces the box), ``push``, ``lift+push`` or ``none`` (no
move); otherwise ``ask`` (it would propose to the teacher, or ask for a
demonstration). The learner is rebuilt by replaying the episodes exactly as
``--resume`` does, with the run's stored settings; nothing is executed and
nothing is written to the store.

Targets that ``reset`` would refuse (on or next to the obstacle, on a storage
location or on the start; :meth:`~ilrl.tasks.tabletop.task.StackTask.inadmissible`)
are left out of the grid.

Example:
    >>> pm = policy_map("runs/single-box")  # doctest: +SKIP
    >>> pm.strategies[60].count("push")  # doctest: +SKIP
    41
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ilrl.actions import ActionSequence
from ilrl.store import STORE_FILENAME, ExperienceStore, StoreError
from ilrl.tasks.tabletop.figures import PolicyMap, classify

__all__ = ["AFTER", "DEFAULT_START", "PolicyMap", "classify", "policy_map"]

#: The stages of the paper's Fig. 3: after 10, 20, 30 and 60 episodes.
AFTER = (10, 20, 30, 60)
#: The default start: left of the obstacle, so that targets behind it need a lift.
DEFAULT_START = (0.2, 0.5)


class _NoTeacher:
    """The rebuilt learner never meets a teacher: it only decides."""

    def judge(self, env: Any, sequence: ActionSequence) -> bool:  # pragma: no cover
        raise RuntimeError("a policy map asks no teacher")

    def demonstrate(self, env: Any) -> Any:  # pragma: no cover
        raise RuntimeError("a policy map asks no teacher")


def _open(source: str | os.PathLike[str] | ExperienceStore) -> tuple[ExperienceStore, bool]:
    if isinstance(source, ExperienceStore):
        return source, False
    path = Path(source)
    if path.is_dir():
        path = path / STORE_FILENAME
    try:
        return ExperienceStore.open(path, read_only=True), True
    except FileNotFoundError:
        raise StoreError(f"no experience store at {path}; run `ilrl run` first") from None


def policy_map(
    source: str | os.PathLike[str] | ExperienceStore,
    *,
    start: Sequence[float] = DEFAULT_START,
    grid: int = 12,
    after: Sequence[int] = AFTER,
    n_boxes: int = 1,
) -> PolicyMap:
    """The strategy a run's learner would choose for each grid target, after each stage.

    Args:
        source: A run's directory, its store file, or an open store.
        start: The fixed start (normalised x, y); must be admissible.
        grid: Targets per axis, spread over the sampled area of the workspace.
        after: Numbers of episodes to rebuild the learner from; stages beyond
            the stored episodes are dropped (all of them: the last stored one).
        n_boxes: The stack in every grid task (the highlighted box is the bottom one).

    Raises:
        StoreError: If ``source`` is not a store (or holds no episode).
        ValueError: For an inadmissible start, a grid below 2 or bad stages.
    """
    from ilrl.experiments.run import make_env, make_learner, stored_config, stored_learner, task_of

    if isinstance(grid, bool) or not isinstance(grid, int) or grid < 2:
        raise ValueError(f"--grid must be an integer of at least 2, got {grid!r}")
    stages = sorted({int(k) for k in after})
    if not stages or stages[0] < 1:
        raise ValueError(f"the stages must be positive numbers of episodes, got {list(after)}")
    store, owned = _open(source)
    try:
        config, _ = stored_config(store)
        learner_name = stored_learner(store)
        episodes = list(store.episodes())
        seed = store.meta.seed
    finally:
        if owned:
            store.close()
    if not episodes:
        raise StoreError(f"{store.path} holds no episode yet")
    if not 1 <= n_boxes <= config.env.max_boxes:
        raise ValueError(
            f"the stack must have 1 to {config.env.max_boxes} boxes in this run, got {n_boxes}"
        )
    kept = [k for k in stages if k <= len(episodes)] or [len(episodes)]
    if config.task != "tabletop":
        raise ValueError(
            f"the policy map is the tabletop's Fig. 3; {store.path} holds a run of task "
            f"{config.task!r}"
        )
    env = make_env(config)
    try:
        from ilrl.tasks.tabletop.policy_map import grid_policy_map

        library = task_of(config).make_segmenter()

        def new_learner() -> Any:
            return make_learner(env, _NoTeacher(), library, config, seed, learner=learner_name)

        return grid_policy_map(env, episodes, new_learner, start, grid, kept, n_boxes)
    finally:
        env.close()
