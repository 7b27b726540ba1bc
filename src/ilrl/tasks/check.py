r"""Does a task plugin keep the task contract? :func:`check_task` (``ilrl check-task NAME``).

In the spirit of Gymnasium's ``check_env``, and in a few seconds: it builds
every experiment of a :class:`~ilrl.tasks.base.Task` and runs a few episodes'
worth of calls on the first one, as the learner would, and reports each
problem in one line that names what to fix. The checks (:data:`CHECKS`):

``experiments``
    Each experiment's ``[env]`` table validates, its ``longest_plan`` is a
    sequence length the learner can hold, and its env, segmenter, default
    teacher and learner (the recommended settings and the paper's) build.
``toml``
    Each experiment's ``[env]`` table, written as a TOML file and read
    back, is the same table (a pair needs :func:`ilrl.tables.Point`).
``spaces``
    The env declares ``action_sequence_space`` (an
    :class:`~ilrl.actions.ActionSpace` that holds the ``max_length`` the env
    was built with) and a shaped ``observation_space``.
``layout``
    The env declares a :class:`~ilrl.tasks.layout.StateLayout` with one
    index per feature of the observation, and every continuous feature has a
    finite range in the observation space's bounds.
``context``
    The values a context feature takes differ by 0.5 or more, so that task
    classes stay apart in the kernels (they are not scaled).
``reset``
    ``reset(seed=s)`` returns ``(observation, info)``, the observation is
    finite and within the bounds, and the same seed gives the same state.
``info``
    A step's ``info`` holds ``success`` and ``collision`` as bools, never both.
``reward``
    The reward is finite, and positive exactly when ``success`` is true.
``teacher``
    The default teacher meets :class:`~ilrl.teaching.Teacher` (and
    :class:`~ilrl.teaching.CountingTeacher` where it counts), its
    demonstrations perform valid sequences that succeed, and it approves them.
``segmenter``
    The segmenter reads each demonstration's trajectory back as the
    sequence the teacher meant.

A check that needs what an earlier one found broken is skipped (and listed
as such), so each problem is reported once, where it is. The whole contract,
in words, is on the documentation's task contract page.

Example:
    >>> from ilrl.tasks.registry import installed_tasks
    >>> report = check_task(installed_tasks()["tabletop"])  # doctest: +SKIP
    >>> report.ok, report.problems  # doctest: +SKIP
    (True, [])
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ilrl.actions import ActionSequence
from ilrl.seeding import int_seed
from ilrl.tables import from_toml, to_toml
from ilrl.tables import problems as table_problems
from ilrl.tasks.base import Task, TeacherRequest
from ilrl.tasks.contract import action_space_of, env_name, info_problem, reward_problem
from ilrl.tasks.layout import state_layout_of

__all__ = ["CHECKS", "CONTEXT_SPACING", "TaskProblem", "TaskReport", "check_task"]

#: The checks, in the order they run (see the module docs).
CHECKS = (
    "experiments",
    "toml",
    "spaces",
    "layout",
    "context",
    "reset",
    "info",
    "reward",
    "teacher",
    "segmenter",
)

#: The checks that try a few episodes and report the first that shows a problem.
_PER_EPISODE = frozenset({"reset", "context", "info", "reward", "teacher", "segmenter"})

#: The least difference between two values of a context feature: at the
#: recommended lengthscale 0.25, classes 0.5 apart correlate at most e^-2.
CONTEXT_SPACING = 0.5

#: The longest sequence a ``[learner]`` table holds (its ``max_length``).
_LONGEST = 32
#: The ``max_length`` the learner uses by default.
_DEFAULT_LENGTH = 12


@dataclass(frozen=True)
class TaskProblem:
    """One problem :func:`check_task` found.

    Attributes:
        check: The check that found it, one of :data:`CHECKS`.
        message: What is wrong and what to fix, in one line.
    """

    check: str
    message: str

    def __str__(self) -> str:
        return f"{self.check}: {self.message}"


@dataclass
class TaskReport:
    """What :func:`check_task` found for a task.

    Attributes:
        task: The task's name.
        problems: Every problem found, in the order of :data:`CHECKS`.
        skipped: The checks that did not run because one they need failed.
    """

    task: str
    problems: list[TaskProblem] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """Whether the task passes every check."""
        return not self.problems and not self.skipped

    @property
    def passed(self) -> list[str]:
        """The checks that ran and found nothing."""
        failed = {p.check for p in self.problems}
        return [c for c in CHECKS if c not in failed and c not in self.skipped]

    def failed(self, check: str) -> bool:
        """Whether ``check`` found a problem."""
        return any(p.check == check for p in self.problems)

    def add(self, check: str, message: str) -> None:
        """Record a problem: once per check of the episodes, once per line of the others.

        The checks that try episodes (reset, context, info, reward, teacher and
        segmenter) report the first episode that shows a problem, not every one.
        """
        if check in _PER_EPISODE and self.failed(check):
            return
        problem = TaskProblem(check, message)
        if problem not in self.problems:
            self.problems.append(problem)


def _raised(what: str, exc: BaseException) -> str:
    first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{what} raised {type(exc).__name__}" + (f": {first}" if first else "")


@contextmanager
def _quiet() -> Iterator[None]:
    # The layout check reports unranged features itself; the learner's warning
    # about them would say it a second time.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        yield


@dataclass
class _Built:
    """An experiment's parts, as :func:`check_task` built them."""

    name: str
    table: Any
    max_length: int = _DEFAULT_LENGTH
    env: Any = None
    segmenter: Any = None
    teacher: Any = None


def _build(task: Task, report: TaskReport) -> list[_Built]:
    """Every experiment's table, env, segmenter and default teacher; problems to ``report``."""
    from pydantic import ValidationError

    built = []
    kind = task.teachers[0]
    for experiment in task.experiments:
        where = f"experiment {experiment.name!r}"
        try:
            table = task.env_table(**dict(experiment.env))
        except ValidationError as exc:
            for line in table_problems(exc, "env", task.env_table):
                report.add("experiments", f"{where}: {line}; fix the experiment's env overrides")
            continue
        except Exception as exc:
            report.add("experiments", f"{where}: " + _raised("its [env] table", exc))
            continue
        max_length = _DEFAULT_LENGTH
        if task.longest_plan is not None:
            try:
                longest = task.longest_plan(table)
            except Exception as exc:
                report.add("experiments", f"{where}: " + _raised("longest_plan", exc))
                continue
            if isinstance(longest, bool) or not isinstance(longest, int) or longest < 1:
                report.add(
                    "experiments",
                    f"{where}: longest_plan must return a positive int (steps), got {longest!r}",
                )
                continue
            if longest > _LONGEST:
                report.add(
                    "experiments",
                    f"{where}: longest_plan is {longest} steps, more than the {_LONGEST} a "
                    f"[learner] max_length holds; shorten the task's plans",
                )
                continue
            max_length = max(max_length, longest)
        part = _Built(experiment.name, table, max_length)
        if _make(task, part, kind, where, report):
            built.append(part)
        elif part.env is not None:
            _close(part.env)
    return built


def _make(task: Task, part: _Built, kind: str, where: str, report: TaskReport) -> bool:
    """Build ``part``'s env, segmenter and teacher; ``False`` (and a problem) if one fails."""
    what = "make_env"
    try:
        part.env = task.make_env(part.table, max_length=part.max_length)
        what = "make_segmenter"
        part.segmenter = task.make_segmenter()
        what = f"make_teacher for the {kind!r} kind"
        part.teacher = task.make_teacher(TeacherRequest(kind, part.env, part.segmenter, seed=0))
    except Exception as exc:
        report.add("experiments", f"{where}: " + _raised(what, exc))
        return False
    return True


def _close(env: Any) -> None:
    close = getattr(env, "close", None)
    if callable(close):
        close()


def _toml(task: Task, built: list[_Built], report: TaskReport) -> None:
    from pydantic import ValidationError

    for part in built:
        where = f"experiment {part.name!r}"
        data = part.table.model_dump(mode="json")
        try:
            text = to_toml({"env": data})
        except TypeError as exc:
            report.add("toml", f"{where}: {exc}; give the key a number, string, bool or array")
            continue
        read = from_toml(text).get("env", {})
        try:
            back = task.env_table.model_validate(read)
        except ValidationError as exc:
            for error, line in zip(
                exc.errors(include_url=False),
                table_problems(exc, "env", task.env_table),
                strict=True,
            ):
                hint = ""
                if error["type"] in ("tuple_type", "too_short", "too_long"):
                    hint = "; TOML gives an array: declare a pair with ilrl.tables.Point()"
                report.add("toml", f"{where}: read back from TOML, {line}{hint}")
            continue
        if back != part.table:
            keys = [k for k in data if getattr(back, k) != getattr(part.table, k)]
            for key in keys:
                report.add(
                    "toml",
                    f"{where}: [env] {key} = {getattr(part.table, key)!r} reads back from TOML "
                    f"as {getattr(back, key)!r}; give it a value TOML holds exactly (no None)",
                )


def _spaces(part: _Built, report: TaskReport) -> Any:
    env = part.env
    try:
        space = action_space_of(env)
    except TypeError as exc:
        report.add("spaces", str(exc))
        return None
    wanted = part.max_length
    if space.max_length != wanted:
        report.add(
            "spaces",
            f"make_env(table, max_length={wanted}) gave an action_sequence_space with "
            f"max_length {space.max_length}; build the ActionSpace with the max_length given",
        )
        return None
    shape = getattr(getattr(env, "observation_space", None), "shape", None)
    if not shape or not all(isinstance(n, (int, np.integer)) and n > 0 for n in shape):
        report.add(
            "spaces",
            f"{env_name(env)}.observation_space must have a shape (e.g. gymnasium.spaces.Box), "
            f"got {getattr(env, 'observation_space', None)!r}",
        )
        return None
    return space


def _layout(part: _Built, report: TaskReport) -> Any:
    env = part.env
    try:
        layout = state_layout_of(env)
    except TypeError as exc:
        report.add("layout", str(exc))
        return None
    space = env.observation_space
    size = int(np.prod(space.shape))
    try:
        layout.check_size(size)
    except ValueError as exc:
        report.add("layout", str(exc))
        return None
    low, high = getattr(space, "low", None), getattr(space, "high", None)
    if low is None or high is None:
        report.add(
            "layout",
            f"{env_name(env)}.observation_space declares no low and high bounds; use a "
            f"gymnasium.spaces.Box with each continuous feature's true range",
        )
        return None
    low = np.broadcast_to(np.asarray(low, dtype=np.float64), space.shape).reshape(-1)
    high = np.broadcast_to(np.asarray(high, dtype=np.float64), space.shape).reshape(-1)
    names = layout.feature_names
    for i in layout.continuous:
        if not (math.isfinite(low[i]) and math.isfinite(high[i]) and high[i] > low[i]):
            report.add(
                "layout",
                f"continuous feature {names[i]!r} (index {i}) has the bounds [{low[i]:g}, "
                f"{high[i]:g}] in observation_space; give it its finite range, high > low: the "
                f"learner measures it in units of that range",
            )
    return layout


def _seeds(n: int) -> list[int]:
    # The seeds of a run's first episodes, as the learner resets with them.
    return [int_seed(0, episode, "env") for episode in range(1, n + 1)]


def _reset(part: _Built, layout: Any, report: TaskReport, seeds: list[int]) -> list[np.ndarray]:
    env = part.env
    space = env.observation_space
    states = []
    for seed in seeds:
        try:
            first = env.reset(seed=seed)
        except Exception as exc:
            report.add("reset", _raised(f"reset(seed={seed})", exc))
            return []
        if not (isinstance(first, tuple) and len(first) == 2 and isinstance(first[1], dict)):
            report.add(
                "reset",
                f"reset(seed={seed}) must return (observation, info) with info a dict, got "
                f"{type(first).__name__}",
            )
            return []
        obs = np.asarray(first[0], dtype=np.float64)
        if obs.shape != tuple(space.shape):
            report.add(
                "reset",
                f"reset(seed={seed}) returned an observation of shape {obs.shape}, but "
                f"observation_space has shape {tuple(space.shape)}",
            )
            return []
        if not np.all(np.isfinite(obs)):
            report.add("reset", f"reset(seed={seed}) returned a non-finite observation {obs}")
            return []
        low = np.asarray(getattr(space, "low", -np.inf), dtype=np.float64)
        high = np.asarray(getattr(space, "high", np.inf), dtype=np.float64)
        outside = np.flatnonzero(((obs < low - 1e-9) | (obs > high + 1e-9)).reshape(-1))
        if outside.size:
            i = int(outside[0])
            name = layout.feature_names[i] if layout is not None else f"state_{i}"
            report.add(
                "reset",
                f"reset(seed={seed}) gave {name!r} = {obs.reshape(-1)[i]:g}, outside "
                f"observation_space's bounds; widen the bounds or keep the state in them",
            )
        again = np.asarray(env.reset(seed=seed)[0], dtype=np.float64)
        if not np.array_equal(obs, again):
            report.add(
                "reset",
                f"reset(seed={seed}) gave two different states; draw the task from "
                f"self.np_random after super().reset(seed=seed), not from global randomness",
            )
        states.append(obs.reshape(-1))
    return states


def _context(layout: Any, states: list[np.ndarray], report: TaskReport) -> None:
    for i in layout.context:
        values = sorted({float(s[i]) for s in states})
        gaps = [(a, b) for a, b in itertools.pairwise(values) if b - a < CONTEXT_SPACING]
        if gaps:
            a, b = gaps[0]
            report.add(
                "context",
                f"context feature {layout.feature_names[i]!r} takes the values {a:g} and {b:g}, "
                f"closer than {CONTEXT_SPACING:g}; encode its classes {CONTEXT_SPACING:g} or more "
                f"apart (e.g. 0, 0.5, 1 or integers): context features are not scaled",
            )


def _episodes(part: _Built, space: Any, report: TaskReport, seeds: list[int]) -> None:
    """The teacher's demonstrations, their segmentation and their steps, per seed."""
    from ilrl.teaching import CountingTeacher, Teacher

    env, teacher, segmenter = part.env, part.teacher, part.segmenter
    if not isinstance(teacher, Teacher):
        report.add(
            "teacher",
            f"{type(teacher).__name__} is no ilrl.teaching.Teacher: give it "
            f"demonstrate(env) and judge(env, sequence)",
        )
        return
    if not callable(getattr(segmenter, "segment", None)):
        report.add(
            "segmenter",
            f"{type(segmenter).__name__} is no ilrl.teaching.Segmenter: give it "
            f"segment(trajectory) -> ActionSequence",
        )
        return
    counting = isinstance(teacher, CountingTeacher)
    for seed in seeds:
        env.reset(seed=seed)
        before = teacher.n_demonstrations if counting else None
        if counting and (isinstance(before, bool) or not isinstance(before, int)):
            report.add(
                "teacher",
                f"n_demonstrations must be an int (the demonstrations given), got {before!r}",
            )
            return
        try:
            demo = teacher.demonstrate(env)
        except Exception as exc:
            report.add("teacher", _raised(f"demonstrate(env) after reset(seed={seed})", exc))
            return
        if counting and teacher.n_demonstrations != before + 1:
            report.add(
                "teacher",
                f"n_demonstrations went from {before} to {teacher.n_demonstrations} in one "
                f"demonstrate; add 1 per demonstration (the learner adds the stored ones on "
                f"resume)",
            )
        trajectory = getattr(demo, "trajectory", None)
        intended = getattr(demo, "intended", None)
        if trajectory is None:
            report.add(
                "teacher",
                f"demonstrate(env) returned a {type(demo).__name__} without a trajectory; "
                f"return an ilrl.demonstrations.Demonstration",
            )
            return
        if intended is not None:
            try:
                intended = space.validate(intended)
            except (TypeError, ValueError) as exc:
                report.add(
                    "teacher",
                    f"the demonstration for reset(seed={seed}) means {intended}, which is not a "
                    f"sequence of the env's action_sequence_space: {exc}",
                )
                return
        try:
            segmented = segmenter.segment(trajectory)
            segmented = space.validate(segmented)
        except Exception as exc:
            report.add(
                "segmenter", _raised(f"segment(...) of the reset(seed={seed}) demonstration", exc)
            )
            segmented = None
        exact = bool(getattr(demo, "exact", False))
        if segmented is not None and intended is not None and not exact and segmented != intended:
            report.add(
                "segmenter",
                f"the demonstration for reset(seed={seed}) meant {intended} but the segmenter "
                f"reads {segmented}; the learner executes what it reads",
            )
        executed = intended if intended is not None else segmented
        if executed is None:
            return
        # Judged in the state it was shown in, before the step, as the learner asks.
        try:
            approved = teacher.judge(env, executed)
        except Exception as exc:
            report.add("teacher", _raised(f"judge(env, {executed})", exc))
            approved = None
        _step(part, executed, seed, report, approved)


def _step(
    part: _Built, sequence: ActionSequence, seed: int, report: TaskReport, approved: Any
) -> None:
    env = part.env
    try:
        out = env.step(sequence)
    except Exception as exc:
        report.add("info", _raised(f"step({sequence}) after reset(seed={seed})", exc))
        return
    if not (isinstance(out, tuple) and len(out) == 5):
        report.add(
            "info",
            f"step must return (observation, reward, terminated, truncated, info), got "
            f"{type(out).__name__}",
        )
        return
    _, reward, _, _, info = out
    problem = info_problem(info)
    if problem is not None:
        report.add("info", f"step({sequence}) after reset(seed={seed}): {problem}")
        return
    problem = reward_problem(info, reward)
    if problem is not None:
        report.add("reward", f"step({sequence}) after reset(seed={seed}): {problem}")
        return
    if not info["success"]:
        why = info.get("reason")
        report.add(
            "teacher",
            f"the demonstration for reset(seed={seed}), {sequence}, does not succeed"
            + (f" ({why})" if isinstance(why, str) and why else "")
            + "; the scripted teacher must show a sequence that works",
        )
        return
    if approved is None:
        return
    if not isinstance(approved, (bool, np.bool_)):
        report.add("teacher", f"judge must return a bool, got {approved!r}")
    elif not approved:
        report.add(
            "teacher",
            f"judge rejects {sequence} for reset(seed={seed}), the sequence its own "
            f"demonstration performs and which succeeds; approve what works",
        )


def _learners(built: list[_Built], report: TaskReport) -> None:
    from ilrl.learner import InteractiveLearner, LearnerSettings

    for part in built:
        for name, settings in (
            ("recommended", LearnerSettings()),
            ("paper", LearnerSettings.paper()),
        ):
            try:
                with _quiet():
                    InteractiveLearner(part.env, part.teacher, part.segmenter, settings)
            except Exception as exc:
                report.add(
                    "experiments",
                    f"experiment {part.name!r}: " + _raised(f"the learner ({name} settings)", exc),
                )


def check_task(task: Task, *, episodes: int = 3, resets: int = 20) -> TaskReport:
    """Check a task plugin against the task contract (see the module docs).

    Args:
        task: The :class:`~ilrl.tasks.base.Task`.
        episodes: How many of a run's first episodes to try (demonstrations,
            judgements, steps) on the first experiment.
        resets: How many of a run's first resets to try (each twice), and
            to read the context features' values from.

    Returns:
        A :class:`TaskReport`: ``ok`` when every check passed; otherwise each
        problem in one line that names what to fix.
    """
    if not isinstance(task, Task):
        report = TaskReport(str(getattr(task, "name", type(task).__name__)))
        report.add(
            "experiments",
            f"{type(task).__name__} is no ilrl.tasks.base.Task; bundle the plugin's parts in a "
            f"Task and point the entry point at it",
        )
        report.skipped = [c for c in CHECKS if c != "experiments"]
        return report
    report = TaskReport(task.name)
    seeds = _seeds(max(episodes, resets))
    with _quiet():
        built = _build(task, report)
    try:
        _toml(task, built, report)
        if not built or built[0].name != task.experiments[0].name:
            report.skipped = [c for c in CHECKS if c not in ("experiments", "toml")]
            return report
        first = built[0]
        space = _spaces(first, report)
        layout = _layout(first, report) if space is not None else None
        if space is None:
            report.skipped = [c for c in CHECKS[CHECKS.index("layout") :]]
            return report
        states = _reset(first, layout, report, seeds)
        if layout is not None and states:
            _context(layout, states, report)
        else:
            report.skipped.append("context")
        if not report.failed("layout"):
            _learners(built, report)
        if not states:
            report.skipped += ["info", "reward", "teacher", "segmenter"]
            return report
        _episodes(first, space, report, seeds[:episodes])
        if report.failed("info"):
            report.skipped.append("reward")
        return report
    finally:
        for part in built:
            _close(part.env)
