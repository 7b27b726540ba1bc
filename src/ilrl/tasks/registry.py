"""The installed task plugins, found through the ``ilrl.tasks`` entry-point group.

Each entry point names a :class:`~ilrl.tasks.base.Task` (``module:ATTRIBUTE``).
ilrl's own tabletop is one of them, declared in ilrl's own package metadata,
so it is found the same way as any other. A plugin that fails to load, or
that is no :class:`~ilrl.tasks.base.Task`, is reported with its name and the
fix instead of taking the others down.

Example:
    >>> from ilrl.tasks.registry import find_experiment
    >>> task, experiment = find_experiment("stack")
    >>> task.name, experiment.episodes
    ('tabletop', 150)
"""

from __future__ import annotations

import difflib
from functools import lru_cache
from importlib.metadata import entry_points

from ilrl.tasks.base import Experiment, Task

__all__ = [
    "ENTRY_POINT_GROUP",
    "TaskError",
    "broken_tasks",
    "find_experiment",
    "installed_tasks",
]

#: The entry-point group task plugins announce themselves in.
ENTRY_POINT_GROUP = "ilrl.tasks"


class TaskError(LookupError):
    """An unknown experiment or task, or a plugin that cannot be used."""


@lru_cache(maxsize=1)
def _load() -> tuple[dict[str, Task], dict[str, str]]:
    tasks: dict[str, Task] = {}
    broken: dict[str, str] = {}
    for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        try:
            task = ep.load()
        except Exception as exc:  # a plugin's import error must not take ilrl down
            broken[ep.name] = f"cannot load {ep.value}: {type(exc).__name__}: {exc}"
            continue
        if not isinstance(task, Task):
            broken[ep.name] = (
                f"{ep.value} is a {type(task).__name__}, not an ilrl.tasks.Task; point the "
                f"entry point at a Task instance"
            )
            continue
        if task.name in tasks:
            broken[ep.name] = f"a second task named {task.name!r} ({ep.value})"
            continue
        tasks[task.name] = task
    seen: dict[str, str] = {}
    for task in tasks.values():
        for experiment in task.experiments:
            if experiment.name in seen:
                broken[task.name] = (
                    f"experiment {experiment.name!r} is also task {seen[experiment.name]!r}'s"
                )
            seen[experiment.name] = task.name
    return tasks, broken


def installed_tasks() -> dict[str, Task]:
    """The installed tasks by name (those that loaded)."""
    return dict(_load()[0])


def broken_tasks() -> dict[str, str]:
    """The entry points that could not be used, with why."""
    return dict(_load()[1])


def experiments() -> dict[str, tuple[Task, Experiment]]:
    """Every installed experiment by name, with its task."""
    out: dict[str, tuple[Task, Experiment]] = {}
    for task in installed_tasks().values():
        for experiment in task.experiments:
            out.setdefault(experiment.name, (task, experiment))
    return out


def find_experiment(name: str) -> tuple[Task, Experiment]:
    """The task and experiment of an experiment's name.

    Raises:
        TaskError: For an unknown name, with the closest known one and the
            list of known ones.
    """
    known = experiments()
    if name in known:
        return known[name]
    close = difflib.get_close_matches(str(name), list(known), n=1, cutoff=0.6)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    listing = ", ".join(known) or "none (is ilrl installed with its metadata?)"
    raise TaskError(
        f"unknown experiment {name!r}{hint}; known: {listing}. `ilrl tasks` lists the "
        f"installed tasks and their experiments"
    )
