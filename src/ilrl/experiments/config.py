r"""Experiment configurations: the installed experiments' defaults and ``--config`` files.

An :class:`ExperimentConfig` is an experiment's name, its task, its episode
count, its ``[env]`` table (the task plugin's schema), its ``[learner]``
table (:class:`LearnerConfig`, the core's, with one sub-table per learner
part) and its ``[teacher]`` table (:class:`TeacherConfig`: how far the
scripted teacher is from perfect). Every table is a strict pydantic schema
(:mod:`ilrl.tables`).

``ilrl run EXPERIMENT --config FILE.toml`` overrides any of the settings with a
TOML file; every key is optional. For the tabletop's ``stack``::

    [env]
    obstacle_center = [0.5, 0.5]   # (x, y), normalised workspace coordinates
    obstacle_size = [0.2, 0.2]     # (width, height), normalised
    obstacle_height = 0.1          # metres
    max_boxes = 3                  # 1 to 3
    store_a = [0.1, 0.9]           # storage locations, normalised (x, y)
    store_b = [0.9, 0.9]

    [learner]
    preset = "ilrl"                # where the settings start: "ilrl" or "paper" (the paper's)
    theta = 0.25                   # eq. (4): ask the teacher above this score
    alpha = 0.25                   # weight of the value gap in eq. (4)
    q_max = 1.0
    success_lengthscale = 0.25     # RBF width of the success GP (state part)
    failure_lengthscale = 0.25     # ... and of the failure GP (the paper: 0.055)
    max_length = 12                # longest action sequence
    state_scale = 0.5              # continuous features' factor in the kernels and eq. (4)
    weighting = "precision"        # the mixture's per-query weights

    [learner.evidence]             # who may run alone where: the outcome model
    enabled = true
    confidence = 2.0               # kappa of the lower bounds mu - kappa sigma > 0
    lengthscale = 0.25             # the outcome model's prior median lengthscale

    [teacher]                      # the scripted teacher (ilrl.teaching.OwnPlan, Fallible)
    mistakes = 0.0                 # probability that an answer is a mistake, in [0, 1]
    approves = "any"               # "any" sequence that works, or only its "own-plan"

:func:`load_config` validates strictly and names the file, table and key of
every problem: unknown tables and keys (with the closest valid name), wrong
types (no coercion: ``"2"`` is not a number, ``true`` is not a number, ``2.0``
is not an integer; an integer is accepted where a float is expected) and
values out of range. :meth:`ExperimentConfig.to_dict` gives the JSON object a
run stores in its experience store, and :meth:`ExperimentConfig.from_dict`
reads it back as strictly.

Example:
    >>> cfg = default_config("stack")
    >>> cfg.episodes, cfg.env.max_boxes, cfg.learner.theta
    (150, 3, 0.25)
    >>> ExperimentConfig.from_dict(cfg.to_dict()) == cfg
    True
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal

from pydantic import Field, ValidationError, model_validator

from ilrl.extensions import EvidenceSettings
from ilrl.files import describe_os_error
from ilrl.learner import PRESETS, LearnerSettings
from ilrl.records import MAX_NESTING, nesting_depth
from ilrl.tables import Table, closest, describe, problems, to_toml

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    try:
        import tomli as tomllib  # type: ignore[no-redef]
    except ModuleNotFoundError:
        tomllib = None  # type: ignore[assignment]

__all__ = [
    "MAX_CONFIG_BYTES",
    "MAX_EPISODES",
    "ConfigError",
    "EvidenceTable",
    "ExperimentConfig",
    "LearnerConfig",
    "TeacherConfig",
    "default_config",
    "load_config",
]

#: The most episodes a run may have (a run of this length takes weeks).
MAX_EPISODES = 1_000_000
#: The largest ``--config`` file read, in bytes: a few hundred make a whole
#: configuration, and a larger file is read no further than this.
MAX_CONFIG_BYTES = 1 << 20
#: The most problems a :class:`ConfigError` lists one by one (the rest are counted).
MAX_PROBLEMS = 20
#: The longest problem line, in characters (a value it quotes is cut short).
MAX_PROBLEM_CHARS = 300

_TABLES = ("env", "learner", "teacher")
_VALID_TABLES = ", ".join(f"[{name}]" for name in _TABLES)


class ConfigError(ValueError):
    """An invalid configuration; the message lists every problem found.

    Attributes:
        problems: One line per problem, each naming its table and key.
        source: The file (or other origin) the configuration came from.
    """

    def __init__(self, problems: list[str], source: str | None = None) -> None:
        self.problems = list(problems)
        self.source = source
        prefix = f"{source}: " if source else ""
        # A file of 20,000 bad keys, or of a megabyte-long value, still gets a short message.
        shown = [_clip(p) for p in self.problems[:MAX_PROBLEMS]]
        if len(self.problems) == 1:
            message = prefix + shown[0]
        else:
            lines = "\n".join(f"  - {p}" for p in shown)
            more = len(self.problems) - len(shown)
            if more:
                lines += f"\n  - and {more} more"
            message = f"{prefix}{len(self.problems)} problems in the configuration:\n{lines}"
        super().__init__(message)


def _clip(line: str) -> str:
    line = line.replace("\n", " ")
    if len(line) <= MAX_PROBLEM_CHARS:
        return line
    return f"{line[: MAX_PROBLEM_CHARS - 30]}... ({len(line)} characters in all)"


class EvidenceTable(EvidenceSettings):
    """``[learner.evidence]``: :class:`~ilrl.extensions.EvidenceSettings`, and whether it is on."""

    enabled: bool = True


class LearnerConfig(LearnerSettings):
    """The ``[learner]`` table: :class:`~ilrl.learner.LearnerSettings` as a file holds them.

    The same schema, with what a TOML file cannot say made explicit: the
    evidence part is switched off with ``[learner.evidence] enabled = false``,
    not with a missing value, and ``state_scale`` is a number except where
    the preset leaves the observation unscaled (``preset = "paper"``, with
    ``state_scale`` left out). It adds ``max_length``, the longest action
    sequence the task's env encodes. :meth:`settings` gives the learner's
    settings.

    ``preset = "paper"`` starts the table from the paper's method
    (:data:`~ilrl.learner.PRESETS`); the keys written beside it override the
    preset's values. Where a table is laid over another
    (:meth:`ExperimentConfig.replace`, a ``--config`` file over the
    experiment's defaults), a change of preset resets the keys presets set
    to the new preset's values, unless the same change gives them.
    """

    removed_keys: ClassVar[dict[str, str]] = {
        "safe_set": "the outcome model's bounds stand in its place; "
        "set [learner.evidence] confidence instead",
        "broad_reach": "how far a success carries is fitted by the outcome model; "
        "remove the table ([learner.evidence] holds its settings)",
    }

    max_length: int = Field(12, ge=1, le=32)
    evidence: EvidenceTable = EvidenceTable()

    @classmethod
    def preset_values(cls, name: str) -> dict[str, Any]:
        """The values preset ``name`` gives, as the file's table holds them."""
        values = dict(PRESETS[name])
        if "evidence" in values and values["evidence"] is None:
            values["evidence"] = {"enabled": False}
        return values

    @model_validator(mode="after")
    def _scaled_unless_the_preset_says(self) -> LearnerConfig:
        unscaled = self.preset_values(self.preset).get("state_scale", 0.5) is None
        if self.state_scale is None and not unscaled:
            raise ValueError(
                'state_scale: expected a number in (0, 1e+06]; only preset = "paper" '
                "measures the observation as it is (leave state_scale out there)"
            )
        return self

    def settings(self) -> LearnerSettings:
        """The :class:`~ilrl.learner.LearnerSettings` of this table."""
        data = self.model_dump(exclude={"max_length", "evidence"})
        evidence = self.evidence.model_dump(exclude={"enabled"})
        return LearnerSettings(
            **data, evidence=EvidenceSettings(**evidence) if self.evidence.enabled else None
        )


class TeacherConfig(Table):
    """The ``[teacher]`` table: how the scripted teacher departs from a perfect one.

    It applies to the scripted teacher of any task (``ilrl run --teacher
    scripted``, the default); :meth:`wrap` builds the teacher it describes.

    Attributes:
        mistakes: ε, the probability that an answer is a mistake
            (:class:`~ilrl.teaching.Fallible`: a flipped judgement, a
            preferred other sequence that works, or a careless one); 0 never errs.
        approves: ``"any"``: the teacher approves every proposal that works
            (the task's own judge); ``"own-plan"``: only the sequence it would
            have shown itself (:class:`~ilrl.teaching.OwnPlan`).
    """

    mistakes: float = Field(0.0, ge=0.0, le=1.0)
    approves: Literal["any", "own-plan"] = "any"

    @property
    def perfect(self) -> bool:
        """Whether the table leaves the scripted teacher as it is."""
        return self.mistakes == 0.0 and self.approves == "any"

    def wrap(self, teacher: Any, seed: int) -> Any:
        """``teacher`` as this table describes it, its mistakes seeded by the run's ``seed``.

        :class:`~ilrl.teaching.OwnPlan` goes inside and
        :class:`~ilrl.teaching.Fallible` outside, so that a flip applies to
        what the teacher would answer, own-plan preference included.

        Raises:
            TypeError: If the teacher lacks a hook a wrapper needs (one line).
        """
        from ilrl.teaching import Fallible, OwnPlan

        if self.approves == "own-plan":
            teacher = OwnPlan(teacher)
        if self.mistakes > 0:
            teacher = Fallible(teacher, self.mistakes, seed=seed)
        return teacher


def _plan_problem(task_name: str, env: Table, learner: LearnerConfig) -> str | None:
    """Why ``[learner] max_length`` cannot hold the task's longest plan (``None`` if it can).

    A run whose teacher demonstrates a sequence longer than ``max_length``
    would stop at that episode, and again at the same episode on every
    resume, so such a configuration is refused before the run starts.
    """
    from ilrl.tasks.registry import installed_tasks

    task = installed_tasks().get(task_name)
    if task is None or task.longest_plan is None:
        return None
    longest = int(task.longest_plan(env))
    if learner.max_length >= longest:
        return None
    return (
        f"[learner] max_length: {learner.max_length} is shorter than the longest plan of task "
        f"{task_name!r} under this [env] table ({longest} steps), so the teacher's "
        f"demonstrations would not fit; give max_length = {longest} or more"
    )


def _validate(model: type[Table], data: Any, table: str) -> tuple[Table | None, list[str]]:
    if not isinstance(data, Mapping):
        return None, [f"{table}: expected a table [{table}] of settings, got {describe(data)}"]
    try:
        return model.model_validate(dict(data)), []
    except ValidationError as exc:
        return None, problems(exc, table, model)


@dataclass(frozen=True)
class ExperimentConfig:
    """A whole experiment: its name, task, length and settings.

    Build one with :func:`default_config`, :func:`load_config` or
    :meth:`from_dict`, which validate every table.

    Attributes:
        name: The experiment's name, e.g. ``"stack"``.
        task: The name of its task plugin, e.g. ``"tabletop"``.
        episodes: The number of episodes a run has by default.
        env: The ``[env]`` table, of the task's schema.
        learner: The ``[learner]`` table.
        teacher: The ``[teacher]`` table.
    """

    name: str
    task: str
    episodes: int
    env: Table
    learner: LearnerConfig
    teacher: TeacherConfig = field(default_factory=TeacherConfig)

    def __post_init__(self) -> None:
        e = self.episodes
        if isinstance(e, bool) or not isinstance(e, int) or not 1 <= e <= MAX_EPISODES:
            raise ConfigError([f"episodes: must be an integer in 1..{MAX_EPISODES}, got {e!r}"])
        if not isinstance(self.learner, LearnerConfig):
            raise ConfigError([f"learner: expected a LearnerConfig, got {describe(self.learner)}"])
        if not isinstance(self.env, Table):
            raise ConfigError([f"env: expected the task's [env] table, got {describe(self.env)}"])
        if not isinstance(self.teacher, TeacherConfig):
            raise ConfigError([f"teacher: expected a TeacherConfig, got {describe(self.teacher)}"])
        problem = _plan_problem(self.task, self.env, self.learner)
        if problem:
            raise ConfigError([problem])

    def replace(self, **tables: Mapping[str, Any]) -> ExperimentConfig:
        """A copy with keys of the tables (``env``, ``learner``, ``teacher``) changed, rechecked.

        Example: ``cfg.replace(learner={"theta": 0.5, "evidence": {"confidence": 3.0}})``.

        Raises:
            ConfigError: Listing every problem.
        """
        data = self.to_dict()
        for table, changes in tables.items():
            if table not in _TABLES:
                raise ConfigError([f"unknown table [{table}]; valid tables: {_VALID_TABLES}"])
            data[table] = _overlay(table, data[table], changes)
        return ExperimentConfig.from_dict(data)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-compatible dict: ``name``, ``task``, ``episodes`` and the tables by name."""
        return {
            "name": self.name,
            "task": self.task,
            "episodes": self.episodes,
            **{name: getattr(self, name).model_dump(mode="json") for name in _TABLES},
        }

    def to_toml(self) -> str:
        """The settings as a ``--config`` file that :func:`load_config` reads back exactly.

        Floats are written in their shortest exact form; ``name``, ``task`` and
        ``episodes`` are not settings of the file and appear only in a comment.
        """

        data = self.to_dict()
        header = f"# ilrl run {self.name} ({self.task} task, default {self.episodes} episodes)\n\n"
        return header + to_toml({name: data[name] for name in _TABLES})

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "config") -> ExperimentConfig:
        """Rebuild a configuration from :meth:`to_dict`'s form, as strictly as a file.

        ``name`` is required and must be an installed experiment; missing
        settings take that experiment's defaults.

        Raises:
            ConfigError: Listing every problem.
        """
        if not isinstance(data, Mapping):
            raise ConfigError([f"expected a mapping, got {describe(data)}"], source)
        keys = ("name", "task", "episodes", *_TABLES)
        found = [f"unknown key {k!r}; valid keys: {', '.join(keys)}" for k in data if k not in keys]
        if "name" not in data:
            raise ConfigError(["name: missing; give the experiment's name"], source)
        base = _default(data["name"], source)
        if data.get("task", base.task) != base.task:
            found.append(
                f"task: {data['task']!r}, but experiment {base.name!r} is task {base.task!r}'s"
            )
        episodes = data.get("episodes", base.episodes)
        tables = {}
        for name in _TABLES:
            default = getattr(base, name).model_dump(mode="json")
            table, more = _validate(
                type(getattr(base, name)), _overlay(name, default, data.get(name, {})), name
            )
            tables[name] = table
            found += more
        if found:
            raise ConfigError(found, source)
        try:
            return cls(base.name, base.task, episodes, *(tables[name] for name in _TABLES))
        except ConfigError as exc:
            raise ConfigError(exc.problems, source) from None


def _overlay(table: str, base: Mapping[str, Any], changes: Any) -> Any:
    """``changes`` laid over a table's ``base``, a change of ``[learner] preset`` included.

    A new preset resets the keys that presets set to its own values (those
    ``changes`` does not give), so that ``preset = "paper"`` over the
    recommended defaults is the paper's method, not a mixture of the two.
    """
    if table == "learner" and isinstance(changes, Mapping):
        name = changes.get("preset")
        if isinstance(name, str) and name in PRESETS and name != base.get("preset", "ilrl"):
            fresh = LearnerConfig(preset=name).model_dump(mode="json")
            governed = {key for values in PRESETS.values() for key in values}
            base = {**base, **{key: fresh[key] for key in governed}}
    return _merge(base, changes)


def _merge(base: Mapping[str, Any], changes: Any) -> Any:
    """``base`` with ``changes`` laid over it, nested tables merged key by key."""
    if not isinstance(changes, Mapping):
        return changes  # the table's validation names the problem
    out = dict(base)
    for key, value in changes.items():
        if isinstance(value, Mapping) and isinstance(base.get(key), Mapping):
            out[key] = _merge(base[key], value)
        else:
            out[key] = value
    return out


def _default(experiment: Any, source: str | None = None) -> ExperimentConfig:
    from ilrl.tasks.registry import TaskError, find_experiment

    if not isinstance(experiment, str):
        raise ConfigError([f"name: expected an experiment's name, got {describe(experiment)}"])
    try:
        task, spec = find_experiment(experiment)
    except TaskError as exc:
        raise ConfigError([str(exc)], source) from None
    env, found = _validate(task.env_table, dict(spec.env), "env")
    if found:  # the plugin's own defaults are wrong: say whose
        raise ConfigError([f"task {task.name!r}, experiment {spec.name!r}: {p}" for p in found])
    assert env is not None
    return ExperimentConfig(spec.name, task.name, spec.episodes, env, LearnerConfig())


def default_config(experiment: str) -> ExperimentConfig:
    """The default configuration of an installed experiment.

    Raises:
        ConfigError: For an unknown name, with the closest known one.
    """
    return _default(experiment)


def load_config(path: str | os.PathLike[str], experiment: str) -> ExperimentConfig:
    """The named experiment's defaults, overridden by a TOML file's tables.

    Args:
        path: The TOML file.
        experiment: The experiment's name (e.g. ``single-box`` or ``stack``).

    Raises:
        FileNotFoundError: If the file does not exist.
        ConfigError: If it cannot be read, is not UTF-8 TOML, or holds anything
            invalid; the message names the file and every problem's table and key.
    """
    base = default_config(experiment)
    path = Path(path)
    if tomllib is None:  # pragma: no cover - Python 3.10 without tomli
        raise ModuleNotFoundError(
            "reading a TOML config on Python 3.10 needs the 'tomli' package: pip install tomli "
            "(Python 3.11 and later read TOML themselves)"
        )
    if not path.is_file():
        raise FileNotFoundError(f"config file {path} does not exist (or is not a file)")
    try:
        # Bounded before and while reading: a huge file (or one still growing) is
        # refused without being read whole.
        too_big = path.stat().st_size > MAX_CONFIG_BYTES
        if not too_big:
            with path.open("rb") as f:
                raw = f.read(MAX_CONFIG_BYTES + 1)
            too_big = len(raw) > MAX_CONFIG_BYTES
        if too_big:
            raise ConfigError(
                [
                    f"the file is larger than {MAX_CONFIG_BYTES} bytes, and a configuration "
                    f"is a few hundred; is it the right file?"
                ],
                str(path),
            )
        text = raw.decode("utf-8")
        data = tomllib.loads(text)
    except RecursionError:
        raise ConfigError(
            [
                f"its arrays or tables nest too deeply for the TOML reader (no setting nests "
                f"more than a few levels; ilrl reads at most {MAX_NESTING})"
            ],
            str(path),
        ) from None
    except OSError as exc:
        raise ConfigError([f"cannot read the file: {describe_os_error(exc)}"], str(path)) from None
    except UnicodeDecodeError as exc:
        raise ConfigError(
            [f"not UTF-8 text (byte {exc.start}); save the file as UTF-8"], str(path)
        ) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError([f"not valid TOML: {exc}"], str(path)) from None
    if nesting_depth(data) > MAX_NESTING:
        # Within the TOML parser's reach, but deeper than any setting and than the
        # recursive merging and validation below may safely go.
        raise ConfigError(
            [f"its arrays or tables nest more than {MAX_NESTING} levels deep; no setting does"],
            str(path),
        )
    found = []
    for key, value in data.items():
        if key in _TABLES:
            continue
        if isinstance(value, dict):
            close = closest(key, list(_TABLES))
            hint = f" (did you mean [{close}]?)" if close else ""
            found.append(f"unknown table [{key}]{hint}; valid tables: {_VALID_TABLES}")
        else:
            owner = [t for t in _TABLES if key in type(getattr(base, t)).model_fields]
            hint = (
                f"; it belongs in the [{owner[0]}] table"
                if owner
                else f"; settings go in a table: {_VALID_TABLES}"
            )
            found.append(f"top-level key {key!r} is not a setting{hint}")
    tables = {}
    for name in _TABLES:
        table, more = _validate(
            type(getattr(base, name)),
            _overlay(name, getattr(base, name).model_dump(mode="json"), data.get(name, {})),
            name,
        )
        if name in data and not isinstance(data[name], Mapping):
            more = [f"{name}: expected a table [{name}] of settings, got {describe(data[name])}"]
        tables[name] = table
        found += more
    if found:
        raise ConfigError(found, str(path))
    try:
        return ExperimentConfig(base.name, base.task, base.episodes, *(tables[n] for n in _TABLES))
    except ConfigError as exc:
        raise ConfigError(exc.problems, str(path)) from None
