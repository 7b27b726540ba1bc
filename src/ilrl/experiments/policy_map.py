r"""A run's strategy map (the tabletop's is the paper's Fig. 3): ``ilrl policy-map DIR``.

A task that has one (:attr:`~ilrl.tasks.base.Task.policy_map`) asks learners
rebuilt from the first ``k`` stored episodes of a run what they would do in
states of its choosing, without executing anything: the tabletop, for a fixed
start and a grid of targets, whether the learner would lift, push or ask
(:mod:`ilrl.tasks.tabletop.policy_map`). This module does the generic part:
it opens the store, reads the run's settings and learner, and builds the
learners by replaying the episodes exactly as ``--resume`` does; nothing is
written to the store.

Example:
    >>> pm = policy_map("runs/single-box", grid=12)  # doctest: +SKIP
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

__all__ = ["AFTER", "policy_map"]

#: The stages of the paper's Fig. 3: after 10, 20, 30 and 60 episodes.
AFTER = (10, 20, 30, 60)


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
    after: Sequence[int] = AFTER,
    **options: Any,
) -> Any:
    """The strategy map of a run's learner after each stage, as its task draws it.

    Args:
        source: A run's directory, its store file, or an open store.
        after: Numbers of episodes to rebuild the learner from; stages beyond
            the stored episodes are dropped (all of them: the last stored one).
        options: The task's own options (the tabletop: ``start``, ``grid``,
            ``n_boxes``); ``None`` values are left out, so the task's
            defaults apply.

    Returns:
        What the task's ``policy_map`` returns: an object with ``to_dict()``
        (``policy_map.json``) and ``figure(env_table)``.

    Raises:
        StoreError: If ``source`` is not a store (or holds no episode).
        ValueError: For a task without a policy map, bad stages or options
            the task refuses (one line each).
    """
    from ilrl.experiments.run import make_env, make_learner, stored_config, stored_learner, task_of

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
    task = task_of(config)
    if task.policy_map is None:
        raise ValueError(
            f"task {config.task!r} draws no policy map ({store.path} holds one of its runs); "
            f"the tabletop's experiments have one"
        )
    kept = [k for k in stages if k <= len(episodes)] or [len(episodes)]
    env = make_env(config)
    try:
        segmenter = task.make_segmenter()

        def new_learner() -> Any:
            return make_learner(env, _NoTeacher(), segmenter, config, seed, learner=learner_name)

        given = {key: value for key, value in options.items() if value is not None}
        return task.policy_map(env, config.env, episodes, new_learner, kept, **given)
    finally:
        env.close()
