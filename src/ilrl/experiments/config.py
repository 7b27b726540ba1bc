r"""Experiment configurations: the named experiments' defaults and ``--config`` files.

An :class:`ExperimentConfig` is an experiment's name and episode count, its
environment settings (:class:`EnvConfig`) and its learner settings
(:class:`LearnerConfig`). :data:`EXPERIMENTS` holds the defaults of the
paper's two experiments (docs: the method): ``single-box`` and ``stack``.

``ilrl run EXPERIMENT --config FILE.toml`` overrides any of the settings with a
TOML file of at most two tables; every key is optional::

    [env]
    obstacle_center = [0.5, 0.5]   # (x, y), normalised workspace coordinates
    obstacle_size = [0.2, 0.2]     # (width, height), normalised
    obstacle_height = 0.1          # metres
    max_boxes = 3                  # 1 to 3
    store_a = [0.1, 0.9]           # storage locations, normalised (x, y)
    store_b = [0.9, 0.9]

    [learner]
    theta = 0.25                   # eq. (4): ask the teacher above this score
    alpha = 0.25                   # weight of the value gap in eq. (4)
    q_max = 1.0
    success_lengthscale = 0.25     # RBF width of the success GP (state part)
    failure_lengthscale = 0.25     # ... and of the failure GP (the paper: 0.055)
    max_length = 12                # longest action sequence
    state_scale = 0.5              # continuous features' factor in the kernels and eq. (4)
    weighting = "precision"        # the mixture's per-query weights
    safe_exploration = true        # act only on candidates with mu - kappa sigma > 0
    act_confidence = 2.0           # ... kappa
    broad_reach = true             # vetted sequences reach across their task class

:func:`load_config` validates strictly and names the file, table and key of
every problem: unknown tables and keys (with the closest valid name), wrong
types (no coercion: ``"2"`` is not a number, ``true`` is not a number, ``2.0``
is not an integer; an integer is accepted where a float is expected) and
values out of range. :meth:`ExperimentConfig.to_dict` gives the JSON object a
run stores in its experience store, and :meth:`ExperimentConfig.from_dict`
reads it back.

Example:
    >>> cfg = default_config("stack")
    >>> cfg.episodes, cfg.env.max_boxes, cfg.learner.theta
    (150, 3, 0.25)
    >>> ExperimentConfig.from_dict(cfg.to_dict()) == cfg
    True
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    try:
        import tomli as tomllib  # type: ignore[no-redef]
    except ModuleNotFoundError:
        tomllib = None  # type: ignore[assignment]

__all__ = [
    "EXPERIMENTS",
    "ConfigError",
    "EnvConfig",
    "ExperimentConfig",
    "LearnerConfig",
    "default_config",
    "load_config",
]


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
        if len(self.problems) == 1:
            message = prefix + self.problems[0]
        else:
            lines = "\n".join(f"  - {p}" for p in self.problems)
            message = f"{prefix}{len(self.problems)} problems in the configuration:\n{lines}"
        super().__init__(message)


class _Invalid(Exception):
    """A value's problem, before the table and key are known."""


def _describe(value: object) -> str:
    if isinstance(value, bool):
        return f"{str(value).lower()} (a boolean)"
    if isinstance(value, str):
        return f"the string {value!r}"
    return f"{value!r} ({type(value).__name__})"


def _number(value: object) -> float:
    # bool is an int subclass; in TOML, true is never meant as 1.
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        hint = " without quotes" if isinstance(value, str) else ""
        raise _Invalid(f"expected a number, got {_describe(value)}; write a number{hint}")
    out = float(value)
    if not math.isfinite(out):
        raise _Invalid(f"expected a finite number, got {out}")
    return out


def _real(
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> Callable[[object], float]:
    def check(value: object) -> float:
        out = _number(value)
        _check_range(out, low, high, low_open, high_open)
        return out

    return check


def _check_range(
    value: float, low: float | None, high: float | None, low_open: bool, high_open: bool
) -> None:
    too_low = low is not None and (value <= low if low_open else value < low)
    too_high = high is not None and (value >= high if high_open else value > high)
    if too_low or too_high:
        if low is not None and high is not None:
            want = f"in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
        elif low is not None:
            want = f"{'>' if low_open else '>='} {low:g}"
        else:
            want = f"{'<' if high_open else '<='} {high:g}"
        raise _Invalid(f"must be {want}, got {value:g}")


def _integer(low: int, high: int | None = None) -> Callable[[object], int]:
    def check(value: object) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            hint = ""
            if isinstance(value, float) and value.is_integer():
                hint = f"; write {int(value)}"
            elif isinstance(value, str):
                hint = "; write an integer without quotes"
            raise _Invalid(f"expected an integer, got {_describe(value)}{hint}")
        if value < low or (high is not None and value > high):
            want = f"in {low}..{high}" if high is not None else f">= {low}"
            raise _Invalid(f"must be an integer {want}, got {value}")
        return value

    return check


def _point(
    what: str, low: float, high: float, *, low_open: bool = False
) -> Callable[[object], tuple[float, float]]:
    def check(value: object) -> tuple[float, float]:
        if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
            raise _Invalid(f"expected {what}, two numbers like [0.5, 0.5], got {_describe(value)}")
        if len(value) != 2:
            raise _Invalid(f"expected {what}, two numbers, got {len(value)}: {list(value)!r}")
        out = []
        for name, v in zip(what.strip("()").split(", "), value, strict=True):
            try:
                x = _number(v)
                _check_range(x, low, high, low_open, False)
            except _Invalid as exc:
                raise _Invalid(f"{name}: {exc}") from None
            out.append(x)
        return (out[0], out[1])

    return check


def _boolean(value: object) -> bool:
    if not isinstance(value, bool):
        raise _Invalid(f"expected true or false, got {_describe(value)}")
    return value


def _choice(*options: str) -> Callable[[object], str]:
    def check(value: object) -> str:
        if value not in options:
            raise _Invalid(
                f"expected one of {', '.join(map(repr, options))}, got {_describe(value)}"
            )
        return str(value)

    return check


def _name(value: object) -> str:
    if not isinstance(value, str) or not value or value != value.strip():
        raise _Invalid(f"expected a non-empty name, got {_describe(value)}")
    return value


def _spec(default: Any, check: Callable[[object], Any]) -> Any:
    """A dataclass field whose value ``check`` validates and normalises."""
    return field(default=default, metadata={"check": check})


def _validate(obj: Any, table: str) -> list[str]:
    """Check and normalise every field of a config dataclass; return the problems."""
    problems = []
    for f in dataclasses.fields(obj):
        check = f.metadata.get("check")
        if check is None:
            continue
        try:
            object.__setattr__(obj, f.name, check(getattr(obj, f.name)))
        except _Invalid as exc:
            problems.append(f"{table}{f.name}: {exc}")
    return problems


def _inside(point: tuple[float, float], center: tuple[float, float], size: tuple[float, float]):
    return all(abs(p - c) <= s / 2 for p, c, s in zip(point, center, size, strict=True))


@dataclass(frozen=True)
class EnvConfig:
    """Environment settings; positions in normalised workspace coordinates [0, 1]².

    Args:
        obstacle_center: The obstacle's centre (x, y).
        obstacle_size: The obstacle's footprint (width, height), each in (0, 1];
            the footprint must lie inside the workspace.
        obstacle_height: The obstacle's height above the table, in metres.
        max_boxes: The most boxes a task's stack holds, 1 to 3.
        store_a: The first storage location (x, y), outside the obstacle.
        store_b: The second storage location (x, y), outside the obstacle.
            The defaults (0.1, 0.9) and (0.9, 0.9), two corners away from the
            obstacle, are provisional until the environment fixes its layout.

    Raises:
        ConfigError: Listing every invalid field.
    """

    obstacle_center: tuple[float, float] = _spec((0.5, 0.5), _point("(x, y)", 0.0, 1.0))
    obstacle_size: tuple[float, float] = _spec(
        (0.2, 0.2), _point("(width, height)", 0.0, 1.0, low_open=True)
    )
    obstacle_height: float = _spec(0.1, _real(0.0, low_open=True))
    max_boxes: int = _spec(3, _integer(1, 3))
    store_a: tuple[float, float] = _spec((0.1, 0.9), _point("(x, y)", 0.0, 1.0))
    store_b: tuple[float, float] = _spec((0.9, 0.9), _point("(x, y)", 0.0, 1.0))

    def __post_init__(self) -> None:
        problems = _validate(self, "[env] ")
        if not problems:
            problems = self._layout_problems()
        if problems:
            raise ConfigError(problems)

    def _layout_problems(self) -> list[str]:
        problems = []
        (cx, cy), (w, h) = self.obstacle_center, self.obstacle_size
        if cx - w / 2 < 0 or cx + w / 2 > 1 or cy - h / 2 < 0 or cy + h / 2 > 1:
            problems.append(
                f"[env] obstacle_center/obstacle_size: the obstacle spans x in "
                f"[{cx - w / 2:g}, {cx + w / 2:g}], y in [{cy - h / 2:g}, {cy + h / 2:g}], "
                f"outside the workspace [0, 1]²; move its centre or make it smaller"
            )
        for name in ("store_a", "store_b"):
            point = getattr(self, name)
            if _inside(point, self.obstacle_center, self.obstacle_size):
                problems.append(
                    f"[env] {name}: {list(point)} lies on the obstacle (centre "
                    f"{list(self.obstacle_center)}, size {list(self.obstacle_size)}); put the "
                    f"storage location beside it"
                )
        if self.store_a == self.store_b:
            problems.append(f"[env] store_b: the same place as store_a ({list(self.store_a)})")
        return problems


@dataclass(frozen=True)
class LearnerConfig:
    """The ``[learner]`` table: :class:`~ilrl.learner.LearnerSettings` as a file holds them.

    The defaults are ilrl's recommended method, the same as
    ``LearnerSettings()``; :meth:`settings` builds those. Every setting is per
    feature group of the env's state layout, none names a feature index.

    Args:
        theta: Threshold of the decision score (eq. 4): above it the learner
            asks its teacher. The paper's 0.25.
        alpha: Weight of the value term in the decision score (eq. 4); 0.25 (ours).
        q_max: The best possible reward ``Q_max`` (eqs. 4 and 5).
        success_lengthscale: RBF width over the state for the success GP.
        failure_lengthscale: RBF width over the state for the failure GP
            (the paper: 0.055; ours: 0.25, see the results page).
        max_length: The longest action sequence the learner considers.
        state_scale: Factor of the continuous features (mapped to ``[0, 1]``
            by the observation space's bounds) in the kernels and eq. (4);
            context features keep factor 1.
        weighting: The mixture's per-query weighting rule,
            ``"precision"`` (ours) or ``"reduction"``.
        safe_exploration: The safe set: act only on candidates with
            ``mu - act_confidence * sigma > 0`` (ours; ``false``: the paper's search).
        act_confidence: ``kappa`` of the safe set.
        broad_reach: Broad reach (ours; needs ``safe_exploration``; see
            :mod:`ilrl.extensions.broad_reach`).
        reach_scale: Factor of the continuous features in the reach model and
            in eq. (4), with ``broad_reach``.
        reach_vetting: Vetted successes a sequence needs in a task class
            before it may reach across it.
        tainted_confidence: ``kappa`` of the strict bound for a sequence that
            failed or was rejected in the current class, or holds a blamed step.
        primitive_vetting: Shown or approved successes that prove a primitive.

    Raises:
        ConfigError: Listing every invalid field.
    """

    theta: float = _spec(0.25, _real(0.0, low_open=True))
    alpha: float = _spec(0.25, _real(0.0))
    q_max: float = _spec(1.0, _real(0.0, low_open=True))
    success_lengthscale: float = _spec(0.25, _real(0.0, low_open=True))
    failure_lengthscale: float = _spec(0.25, _real(0.0, low_open=True))
    max_length: int = _spec(12, _integer(1, 32))
    state_scale: float = _spec(0.5, _real(0.0, low_open=True))
    weighting: str = _spec("precision", _choice("precision", "reduction"))
    safe_exploration: bool = _spec(True, _boolean)
    act_confidence: float = _spec(2.0, _real(0.0))
    broad_reach: bool = _spec(True, _boolean)
    reach_scale: float = _spec(0.1, _real(0.0, low_open=True))
    reach_vetting: int = _spec(1, _integer(1))
    tainted_confidence: float = _spec(5.0, _real(0.0))
    primitive_vetting: int = _spec(10, _integer(1))

    def __post_init__(self) -> None:
        problems = _validate(self, "[learner] ")
        if not problems and self.tainted_confidence < self.act_confidence:
            problems.append(
                f"[learner] tainted_confidence: {self.tainted_confidence} is below "
                f"act_confidence ({self.act_confidence}); it can only tighten the safe set, "
                f"so give a value >= act_confidence"
            )
        if not problems and self.broad_reach and not self.safe_exploration:
            problems.append(
                "[learner] broad_reach: it widens the safe set, so it needs "
                "safe_exploration = true; set broad_reach = false too"
            )
        if problems:
            raise ConfigError(problems)

    def settings(self) -> Any:
        """The :class:`~ilrl.learner.LearnerSettings` of this table."""
        from ilrl.extensions import BroadReachSettings, SafeSetSettings
        from ilrl.learner import LearnerSettings

        safe = SafeSetSettings(self.act_confidence) if self.safe_exploration else None
        reach = None
        if self.broad_reach and safe is not None:
            reach = BroadReachSettings(
                scale=self.reach_scale,
                vetting=self.reach_vetting,
                tainted_confidence=self.tainted_confidence,
                proven=self.primitive_vetting,
            )
        return LearnerSettings(
            theta=self.theta,
            alpha=self.alpha,
            q_max=self.q_max,
            success_lengthscale=self.success_lengthscale,
            failure_lengthscale=self.failure_lengthscale,
            state_scale=self.state_scale,
            weighting=self.weighting,
            safe_set=safe,
            broad_reach=reach,
        )


_SECTIONS: dict[str, type[EnvConfig] | type[LearnerConfig]] = {
    "env": EnvConfig,
    "learner": LearnerConfig,
}


@dataclass(frozen=True)
class ExperimentConfig:
    """A whole experiment: its name, length and settings.

    Args:
        name: The experiment's name, e.g. ``"stack"``.
        episodes: The number of episodes a run has by default.
        env: The environment settings.
        learner: The learner settings.
    """

    name: str = _spec("stack", _name)
    episodes: int = _spec(150, _integer(1))
    env: EnvConfig = field(default_factory=EnvConfig)
    learner: LearnerConfig = field(default_factory=LearnerConfig)

    def __post_init__(self) -> None:
        problems = _validate(self, "")
        for name, cls in _SECTIONS.items():
            if not isinstance(getattr(self, name), cls):
                problems.append(f"{name}: expected an {cls.__name__}")
        if problems:
            raise ConfigError(problems)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-compatible dict: ``name``, ``episodes``, ``env``, ``learner``."""

        def plain(value: Any) -> Any:
            return list(value) if isinstance(value, tuple) else value

        out: dict[str, Any] = {"name": self.name, "episodes": self.episodes}
        for section in _SECTIONS:
            sub = getattr(self, section)
            out[section] = {f.name: plain(getattr(sub, f.name)) for f in dataclasses.fields(sub)}
        return out

    def to_toml(self) -> str:
        """The settings as a ``--config`` file that :func:`load_config` reads back exactly.

        Floats are written in their shortest exact form; ``name`` and
        ``episodes`` are not settings of the file and appear only in a comment.
        """

        def value(v: Any) -> str:
            if isinstance(v, (list, tuple)):
                return "[" + ", ".join(value(x) for x in v) + "]"
            if isinstance(v, bool):
                return "true" if v else "false"
            if isinstance(v, str):
                return json.dumps(v)  # a basic TOML string
            return repr(v)  # exact for float and int, and valid TOML for both

        data = self.to_dict()
        lines = [f"# ilrl run {self.name} (default {self.episodes} episodes)"]
        for section in _SECTIONS:
            lines += ["", f"[{section}]"]
            lines += [f"{key} = {value(v)}" for key, v in data[section].items()]
        return "\n".join(lines) + "\n"

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "config") -> ExperimentConfig:
        """Rebuild a configuration from :meth:`to_dict`'s form, as strictly as a file.

        ``name`` is required; missing ``episodes`` and settings take the named
        experiment's defaults (or the generic ones for an unknown name), so a
        store written before a setting existed still reads.

        Raises:
            ConfigError: Listing every problem.
        """
        if not isinstance(data, Mapping):
            raise ConfigError([f"expected a mapping, got {_describe(data)}"], source)
        problems = _unknown(data, ("name", "episodes", *_SECTIONS), "")
        if "name" not in data:
            raise ConfigError(["name: missing; give the experiment's name"], source)
        try:
            name = _name(data["name"])
        except _Invalid as exc:
            raise ConfigError([f"name: {exc}"], source) from None
        base = EXPERIMENTS.get(name, dataclasses.replace(ExperimentConfig(), name=name))
        episodes: Any = data.get("episodes", base.episodes)
        sections, more = _sections(data, base)
        problems += more
        if problems:
            raise ConfigError(problems, source)
        try:
            return cls(name=name, episodes=episodes, **sections)
        except ConfigError as exc:
            raise ConfigError(exc.problems, source) from None


def _closest(name: str, valid: list[str] | tuple[str, ...]) -> str | None:
    """The valid name a misspelt ``name`` most likely meant, if any."""
    close = difflib.get_close_matches(name, valid, n=1, cutoff=0.6)
    if close:
        return close[0]
    # Abbreviations and long forms: "environment" for "env", "learn" for "learner".
    lowered = name.lower()
    prefixed = [v for v in valid if lowered.startswith(v) or v.startswith(lowered)]
    return prefixed[0] if len(prefixed) == 1 and len(lowered) >= 3 else None


def _unknown(table: Mapping[str, Any], valid: tuple[str, ...], where: str) -> list[str]:
    problems = []
    for key in table:
        if key not in valid:
            close = _closest(str(key), valid)
            hint = f" (did you mean {close!r}?)" if close else ""
            problems.append(f"{where}unknown key {key!r}{hint}; valid keys: {', '.join(valid)}")
    return problems


def _sections(data: Mapping[str, Any], base: ExperimentConfig) -> tuple[dict[str, Any], list[str]]:
    """Override ``base``'s settings with the ``env`` and ``learner`` tables of ``data``."""
    sections: dict[str, Any] = {}
    problems: list[str] = []
    for section, cls in _SECTIONS.items():
        default = getattr(base, section)
        table = data.get(section, {})
        if not isinstance(table, Mapping):
            problems.append(
                f"{section}: expected a table [{section}] of settings, got {_describe(table)}"
            )
            continue
        valid = tuple(f.name for f in dataclasses.fields(cls))
        unknown = _unknown(table, valid, f"[{section}] ")
        problems += unknown
        known = {k: v for k, v in table.items() if k in valid}
        try:
            sections[section] = dataclasses.replace(default, **known)
        except ConfigError as exc:
            problems += exc.problems
    return sections, problems


def _experiments() -> dict[str, ExperimentConfig]:
    return {
        # 60 episodes: the paper's Fig. 3 shows the single-box policy after 10,
        # 20, 30 and 60 episodes.
        "single-box": ExperimentConfig("single-box", 60, EnvConfig(max_boxes=1)),
        "stack": ExperimentConfig("stack", 150, EnvConfig(max_boxes=3)),
    }


#: The named experiments' default configurations.
EXPERIMENTS: Mapping[str, ExperimentConfig] = _experiments()


def default_config(experiment: str) -> ExperimentConfig:
    """The default configuration of a named experiment.

    Raises:
        ConfigError: For an unknown name, with the closest known one.
    """
    if experiment not in EXPERIMENTS:
        close = _closest(str(experiment), list(EXPERIMENTS))
        hint = f" (did you mean {close!r}?)" if close else ""
        raise ConfigError(
            [f"unknown experiment {experiment!r}{hint}; known: {', '.join(EXPERIMENTS)}"]
        )
    return EXPERIMENTS[experiment]


def load_config(path: str | os.PathLike[str], experiment: str) -> ExperimentConfig:
    """The named experiment's defaults, overridden by a TOML file's ``[env]`` and ``[learner]``.

    Args:
        path: The TOML file.
        experiment: The experiment's name (``single-box`` or ``stack``).

    Raises:
        FileNotFoundError: If the file does not exist.
        ConfigError: If it is not TOML or holds anything invalid; the message
            names the file and every problem's table and key.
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
        with path.open("rb") as f:
            data = tomllib.load(f)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError([f"not valid TOML: {exc}"], str(path)) from None
    problems = []
    for key, value in data.items():
        if key in _SECTIONS:
            continue
        if isinstance(value, dict):
            close = _closest(key, list(_SECTIONS))
            hint = f" (did you mean [{close}]?)" if close else ""
            problems.append(f"unknown table [{key}]{hint}; valid tables: [env], [learner]")
        else:
            owner = [s for s, cls in _SECTIONS.items() if key in _field_names(cls)]
            hint = (
                f"; it belongs in the [{owner[0]}] table"
                if owner
                else "; settings go in the [env] or [learner] table"
            )
            problems.append(f"top-level key {key!r} is not a setting{hint}")
    sections, more = _sections(data, base)
    problems += more
    if problems:
        raise ConfigError(problems, str(path))
    return dataclasses.replace(base, **sections)


def _field_names(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))
