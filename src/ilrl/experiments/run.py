r"""Running an experiment: ``ilrl run EXPERIMENT --episodes N --seed S --out DIR``.

:func:`run_experiment` builds the environment, the primitive library, the
teacher and the :class:`~ilrl.learner.InteractiveLearner` from an
:class:`~ilrl.experiments.config.ExperimentConfig`, runs the episodes and
commits each one (with its demonstration, if any) to the run's
:class:`~ilrl.store.ExperienceStore` in one transaction before the next
begins. At the end, and also when the run is interrupted (Ctrl-C, or a
terminal teacher quitting), it writes into ``DIR``:

- ``experience.sqlite``: the store (written episode by episode);
- ``config.toml``: the settings, as a ``--config`` file that repeats them;
- ``episodes.csv``: one row per episode (:meth:`ExperienceStore.export_csv`);
- ``summary.json``: :func:`~ilrl.experiments.summary.summarize` of the stored
  episodes, plus the run's identity (``experiment``, ``seed``, ``teacher``
  (its kind), ``teacher_mistakes`` and ``teacher_approves`` (its ``[teacher]``
  table), ``learner``, ``config``), ``requested_episodes``, ``complete``, ``resumed_at_episode``
  (``null`` for a fresh run), and this session's ``wall_time_s`` with
  ``time_breakdown_s``: ``simulation``, ``model``, ``teacher`` (the
  learner's own accounting), ``store`` (commits), ``setup``, ``replay``,
  ``outputs`` and ``other``;
- the figures of :mod:`ilrl.experiments.figures` (if matplotlib is installed).

Resuming
    With ``resume=True`` the store in ``DIR`` is reopened, its run is checked
    against the requested one (experiment, seed, teacher, learner and every
    setting must agree; only the number of episodes may grow), the stored episodes are
    replayed into a fresh learner, and the run continues at the store's next
    episode. Every episode's randomness derives from ``(seed, episode)``, and
    the replay rebuilds the learner's model exactly, so a killed and resumed
    run gives the same episodes as an uninterrupted one. Passing the
    experiment's *name* instead of a configuration resumes with the stored
    settings.

A person's answers
    With any teacher but the scripted one, each answer is kept in the store
    (:meth:`~ilrl.store.ExperienceStore.record_answer`) before the learner
    acts on it, and the answers of the episode a resume starts with, if it
    was killed after they were given, are used again instead of asking
    (:mod:`ilrl.experiments.durable`; one line on stderr says which). So the
    resumed run is the uninterrupted one with the same answers.

Learners
    ``learner`` names the learner (:data:`ilrl.baselines.LEARNERS`): ``ilrl``
    (the default), ``paper`` (the configuration with ``[learner] preset =
    "paper"``, the paper's method) or one of the baselines of
    :mod:`ilrl.baselines`. It is
    stored with the run's configuration (key ``learner_name``, beside the
    ``learner`` table of settings) and in ``summary.json`` (key ``learner``);
    a store written before learners were named holds an ``ilrl`` run. A
    baseline's own settings (:func:`ilrl.baselines.learner_options`) are
    stored too (``learner_options``), so a run is not resumed with others.

Example:
    >>> from ilrl.experiments import default_config, run_experiment
    >>> result = run_experiment(default_config("single-box"), "runs/sb", seed=0,
    ...                         episodes=20)  # doctest: +SKIP
    >>> result.summary["demonstrations"]  # doctest: +SKIP
    1
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sqlite3
import sys
import threading
import time
import traceback
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from ilrl.experiments.config import (
    MAX_EPISODES,
    ConfigError,
    ExperimentConfig,
    default_config,
)
from ilrl.experiments.durable import DurableTeacher, describe_answers
from ilrl.experiments.figures import FIGURES, POLICY_MAP, POLICY_MAP_DATA
from ilrl.experiments.summary import summarize
from ilrl.files import (
    atomic_write_text,
    describe_os_error,
    hold_directory,
    remove_stale_temporaries,
)
from ilrl.store import STORE_FILENAME, ExperienceStore, StoreError, StoreWarning

__all__ = [
    "OUTPUT_FILES",
    "RunCrash",
    "RunError",
    "RunResult",
    "Terminated",
    "make_env",
    "make_learner",
    "make_teacher",
    "run_experiment",
    "stored_config",
    "stored_learner",
    "wrap_teacher",
    "write_outputs",
]

#: The teachers ``ilrl run --teacher`` offers.
CSV_FILENAME = "episodes.csv"
SUMMARY_FILENAME = "summary.json"
CONFIG_FILENAME = "config.toml"
#: The web console's port and token, kept so that a resumed run's console reconnects.
CONSOLE_FILENAME = "console.json"
#: The key of the learner's name in a run's stored configuration (``learner`` is
#: the table of its settings there; ``summary.json`` calls the name ``learner``).
LEARNER_KEY = "learner_name"
#: The key of a baseline's own settings (e.g. ``max_std``) in a run's stored configuration.
OPTIONS_KEY = "learner_options"
#: The key of the teacher's kind in a run's stored configuration (``teacher`` is the
#: ``[teacher]`` table there).
TEACHER_KEY = "teacher_kind"


#: Everything a run writes into its directory; ``--force`` removes these, and only these.
OUTPUT_FILES = (
    STORE_FILENAME,
    CONFIG_FILENAME,
    CSV_FILENAME,
    SUMMARY_FILENAME,
    *FIGURES.values(),
    POLICY_MAP,
    POLICY_MAP_DATA,
)


class RunError(Exception):
    """A run that cannot start or continue as asked; the message says why and what to do."""


class RunCrash(RunError):
    """An episode raised an error; the committed episodes and the outputs were kept.

    Attributes:
        episode: The episode that crashed.
    """

    def __init__(self, message: str, episode: int) -> None:
        super().__init__(message)
        self.episode = episode


class _CommitFailed(Exception):
    """The store could not take an episode (a full disk, ...): no crash of the episode, which
    ran; the run stops and can continue (--resume) once the cause is removed."""

    def __init__(self, reason: str, episode: int, action: str = "") -> None:
        super().__init__(reason)
        self.episode = episode
        #: What could not be done, up to the store's path: "commit episode 3 to".
        self.action = action or f"commit episode {episode} to"


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived during a run: it stops as after Ctrl-C (outputs written, resumable)."""

    #: The exit status of ``ilrl`` (128 + SIGTERM).
    exit_status = 143


@dataclass
class RunResult:
    """What :func:`run_experiment` did.

    Attributes:
        out: The run's directory.
        summary: The contents of ``summary.json``.
        episodes_run: Episodes run in this session (not replayed ones).
        resumed_at: The first episode this session ran, if it resumed a run.
        interrupted: Why the run stopped before its last episode (``None`` if
            it did not): ``"teacher quit"``, ``"interrupted"`` (Ctrl-C) or
            ``"terminated"`` (SIGTERM).
        files: The files written at the end.
    """

    out: Path
    summary: dict[str, Any]
    episodes_run: int
    resumed_at: int | None = None
    interrupted: str | None = None
    files: list[Path] = field(default_factory=list)


# ------------------------------------------------------------------ building
def task_of(config: ExperimentConfig) -> Any:
    """The installed :class:`~ilrl.tasks.Task` a configuration's experiment belongs to.

    Raises:
        RunError: If that task is not installed.
    """
    from ilrl.tasks.registry import installed_tasks

    task = installed_tasks().get(config.task)
    if task is None:
        raise RunError(
            f"experiment {config.name!r} needs the task plugin {config.task!r}, which is not "
            f"installed; `ilrl tasks` lists the installed ones"
        )
    return task


def make_env(config: ExperimentConfig, **kwargs: Any) -> Any:
    """The env of a configuration's ``[env]`` table, built by its task plugin.

    Args:
        config: The experiment's configuration.
        kwargs: Further arguments of the env (e.g. ``render_mode``).
    """
    return task_of(config).make_env(config.env, max_length=config.learner.max_length, **kwargs)


def make_teacher(
    kind: str,
    library: Any,
    seed: int,
    *,
    env: Any = None,
    config: ExperimentConfig | None = None,
    input: IO[str] | None = None,
    output: IO[str] | None = None,
    options: Mapping[str, Any] | None = None,
    history: Sequence[Any] = (),
    address: Path | None = None,
) -> Any:
    """A teacher of the configuration's task (the tabletop's by default).

    Args:
        kind: One of the task's teacher kinds, e.g. ``scripted`` or ``terminal``.
        library: The task's segmenter.
        seed: The run's seed.
        env: The env it teaches in.
        config: The experiment's configuration (default: the tabletop's ``stack``).
        input: A person's answers (a terminal teacher).
        output: Where a person is shown the questions.
        options: The teacher kind's own settings (the web teacher's ``host`` and ``port``).
        history: The run's committed episodes.
        address: Where a web console keeps its port and token (see
            :class:`~ilrl.tasks.base.TeacherRequest`).

    Raises:
        RunError: For a kind the task does not have, or options it refuses.
    """
    from ilrl.tasks.base import TeacherRequest

    task = task_of(config if config is not None else default_config("stack"))
    if kind not in task.teacher_kinds:
        raise RunError(
            f"task {task.name!r} has no {kind!r} teacher; "
            f"choose one of {', '.join(task.teacher_kinds)}"
        )
    request = TeacherRequest(
        kind,
        env,
        library,
        seed,
        input=input,
        output=output,
        options=dict(options or {}),
        history=tuple(history),
        address=address,
    )
    try:
        if kind not in task.teachers:  # web, for a task that builds no console of its own
            return _web_teacher(task, request)
        return task.make_teacher(request)
    except ValueError as exc:
        raise RunError(str(exc)) from None


def _web_teacher(task: Any, request: Any) -> Any:
    """The console of a task that lists no ``web`` teacher: its ``view``, or the generic one.

    Raises:
        ValueError: For options other than ``host`` and ``port``, or a
            console that cannot listen where asked.
    """
    from ilrl.web import WebTeacher
    from ilrl.web.view import GenericView

    options = dict(request.options)
    unknown = sorted(set(options) - {"host", "port"})
    if unknown:
        raise ValueError(f"the web teacher takes host and port, not {', '.join(unknown)}")
    if task.view is not None:
        view = task.view(request.segmenter, request.seed)
    else:
        view = GenericView(request.segmenter, request.seed)
    return WebTeacher(
        view,
        request.env,
        output=request.output,
        history=request.history,
        address=request.address,
        **options,
    )


def _make_run_env(config: ExperimentConfig, teacher: str, gui: bool) -> Any:
    """The run's env; one that a person watches renders images where the task can.

    The terminal teacher and a console built from the task contract show
    ``env.render()``, so they ask for ``render_mode="rgb_array"``; an env
    that refuses it (a task that draws nothing) is built without.
    """
    task = task_of(config)
    options: dict[str, Any] = {"gui": True} if gui else {}
    wants_pictures = teacher == "terminal" or (teacher == "web" and task.view is None)
    try:
        if wants_pictures:
            try:
                return make_env(config, render_mode="rgb_array", **options)
            except (TypeError, ValueError):
                pass  # it draws nothing: the console shows the state's table instead
        return make_env(config, **options)
    except TypeError as exc:
        if gui:
            raise RunError(f"the {task.name!r} task's env has no GUI (--gui): {exc}") from None
        raise


def _check_teacher(config: ExperimentConfig, teacher: str) -> None:
    kinds = task_of(config).teacher_kinds
    if teacher not in kinds:
        raise RunError(f"unknown teacher {teacher!r}; choose one of {', '.join(kinds)}")
    if teacher != "scripted" and not config.teacher.perfect:
        raise RunError(
            f"the [teacher] table (mistakes {config.teacher.mistakes}, approves "
            f"{config.teacher.approves!r}) changes the scripted teacher only, not the "
            f"{teacher} one; leave it at its defaults or use --teacher scripted"
        )


def wrap_teacher(teacher: Any, config: ExperimentConfig, seed: int) -> Any:
    """The scripted ``teacher`` as the configuration's ``[teacher]`` table describes it.

    Raises:
        RunError: If the teacher lacks a hook the table needs (the message names it).
    """
    try:
        return config.teacher.wrap(teacher, seed)
    except (TypeError, ValueError) as exc:
        raise RunError(f"[teacher]: {exc}") from None


def make_learner(
    env: Any,
    teacher: Any,
    library: Any,
    config: ExperimentConfig,
    seed: int,
    on_episode: Callable[[Any], None] | None = None,
    learner: str = "ilrl",
) -> Any:
    """The learner of a configuration's ``[learner]`` settings.

    Args:
        env: The env.
        teacher: The teacher.
        library: The primitive library (the segmenter).
        config: The experiment's configuration.
        seed: The run's seed.
        on_episode: Called with each episode's outcome.
        learner: A name of :data:`ilrl.baselines.LEARNERS`: ``ilrl`` runs
            :class:`~ilrl.learner.Eq4Policy` with its parts, the others a baseline.

    Raises:
        RunError: For an unknown learner.
    """
    from ilrl import baselines

    try:
        return baselines.make_learner(
            learner,
            env,
            teacher,
            library,
            config.learner.settings(),
            seed=seed,
            on_episode=on_episode,
        )
    except ValueError as exc:
        raise RunError(str(exc)) from None


def _with_preset(config: ExperimentConfig, learner: str) -> ExperimentConfig:
    """``config`` with the ``[learner]`` preset a learner's name stands for (``paper``)."""
    from ilrl.baselines import PRESET_OF

    preset = PRESET_OF.get(learner)
    if preset is None or config.learner.preset == preset:
        return config
    return config.replace(learner={"preset": preset})


def stored_config(store: ExperienceStore) -> tuple[ExperimentConfig, str]:
    """The configuration and teacher kind a store's run was started with.

    Raises:
        RunError: If the stored configuration cannot be read.
    """
    data = dict(store.meta.config)
    teacher = data.pop(TEACHER_KEY, "scripted")
    data.pop(LEARNER_KEY, None)
    data.pop(OPTIONS_KEY, None)
    try:
        return ExperimentConfig.from_dict(data, source=f"{store.path} (stored config)"), teacher
    except ConfigError as exc:
        raise RunError(str(exc)) from None


def stored_learner(store: ExperienceStore) -> str:
    """The name of the learner a store's run was started with (``ilrl`` if none is stored)."""
    return str(store.meta.config.get(LEARNER_KEY, "ilrl"))


def _run_config(config: ExperimentConfig, teacher: str, learner: str = "ilrl") -> dict[str, Any]:
    from ilrl.baselines import learner_options

    data = {**config.to_dict(), TEACHER_KEY: teacher, LEARNER_KEY: learner}
    options = learner_options(learner)
    if options:  # so that a change of a baseline's own default is not resumed over
        data[OPTIONS_KEY] = options
    return data


# ------------------------------------------------------------------ progress
class _Progress:
    """The running counts, shown on a tqdm bar or as one line per episode."""

    def __init__(
        self,
        total: int,
        done: list[Any],
        mode: str,
        desc: str,
        stream: IO[str],
        paced_by_a_person: bool = False,
    ):
        self.mode = mode
        self.stream = stream
        self.n = self.asked = self.demos = self.collisions = 0
        self.reward = 0.0
        for ep in done:
            self._count(ep)
        self.bar = None
        if mode == "bar":
            from tqdm.auto import tqdm

            # A person's answer times say nothing of the episodes to come: no rate, no ETA.
            untimed = "{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}{postfix}]"
            self.bar = tqdm(
                total=total,
                initial=self.n,
                desc=desc,
                unit="ep",
                file=stream,
                dynamic_ncols=True,
                bar_format=untimed if paced_by_a_person else None,
            )
            self._postfix()

    def _count(self, ep: Any) -> None:
        self.n += 1
        self.asked += ep.asked_teacher
        self.demos += ep.demonstrated
        self.collisions += ep.collision
        self.reward += ep.reward

    def _postfix(self) -> None:
        assert self.bar is not None
        mean = self.reward / self.n if self.n else float("nan")
        self.bar.set_postfix_str(
            f"asked {self.asked}, demos {self.demos}, collisions {self.collisions}, "
            f"mean reward {mean:.3f}",
            refresh=False,
        )

    def update(self, ep: Any) -> None:
        self._count(ep)
        if self.bar is not None:
            self._postfix()
            self.bar.update(1)
        elif self.mode == "lines":
            self.stream.write(
                f"episode {ep.episode}: {ep.outcome}, executed {ep.executed}, reward "
                f"{ep.reward:+.3f}{'' if ep.success else ' (failed)'}"
                f"{' COLLISION' if ep.collision else ''}\n"
            )
            self.stream.flush()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


# ----------------------------------------------------------------- the run
def _check_seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise RunError(f"the seed must be a non-negative integer, got {seed!r}")
    return seed


def _nothing_to_resume(out: Path) -> None:
    raise RunError(
        f"nothing to resume: {out} holds no {STORE_FILENAME}"
        + ("" if out.is_dir() else f" ({out} does not exist)")
        + "; start the run without --resume"
    )


def _open_for_resume(
    out: Path,
    config: ExperimentConfig | str,
    seed: int,
    teacher: str,
    episodes: int | None,
    learner: str = "ilrl",
) -> tuple[ExperienceStore, ExperimentConfig, int]:
    path = out / STORE_FILENAME
    if not path.exists():
        _nothing_to_resume(out)
    try:
        store = ExperienceStore.open(path)
    except StoreError as exc:
        raise RunError(f"cannot resume from {path}: {exc}") from None
    try:
        stored, _ = stored_config(store)
        if isinstance(config, str):
            if config != stored.name:
                raise RunError(
                    f"cannot resume {path}: it holds a {stored.name!r} run, not {config!r}"
                )
            config = stored
        stored_total = store.run_info.get("requested_episodes")
        if not isinstance(stored_total, int) or isinstance(stored_total, bool):
            stored_total = config.episodes  # a store from before the count was kept
        n = max(stored_total, len(store)) if episodes is None else episodes
        requested = _run_config(config, teacher, learner)
        requested["episodes"] = store.meta.config.get("episodes", requested["episodes"])
        # The learner is compared here (a store from before learners were named
        # holds none, and an ilrl run), the rest by the store.
        del requested[LEARNER_KEY]
        if LEARNER_KEY in store.meta.config:
            requested[LEARNER_KEY] = store.meta.config[LEARNER_KEY]
        diffs = store.meta.differences(experiment=config.name, seed=seed, config=requested)
        if learner != stored_learner(store):
            diffs.append(f"learner: stored {stored_learner(store)!r}, requested {learner!r}")
        if diffs:
            lines = "\n".join(f"  - {d}" for d in diffs)
            raise RunError(
                f"cannot resume {path}: the requested run differs from the stored one "
                f"(only --episodes may grow):\n{lines}"
            )
        if n < len(store):
            raise RunError(
                f"cannot resume {path} to {n} episodes: it already holds {len(store)}; "
                f"give --episodes {len(store)} or more"
            )
    except BaseException:
        store.close()
        raise
    return store, config, n


def _create(
    out: Path,
    config: ExperimentConfig,
    seed: int,
    teacher: str,
    force: bool,
    learner: str = "ilrl",
    total: int | None = None,
) -> ExperienceStore:
    total = config.episodes if total is None else total
    if out.exists() and not out.is_dir():
        raise RunError(f"--out {out} is a file, not a directory")
    if out.is_dir():
        existing = [name for name in OUTPUT_FILES if (out / name).exists()]
        if existing and not force:
            raise RunError(
                f"{out} already holds a run ({', '.join(existing)}); refusing to overwrite it. "
                f"Continue it with --resume, replace it with --force, or choose another --out"
            )
        for name in existing:
            target = out / name
            if target.is_dir():
                raise RunError(f"{target} is a directory; remove it yourself")
            if name != STORE_FILENAME:
                target.unlink()
    try:
        return ExperienceStore.create(
            out / STORE_FILENAME,
            experiment=config.name,
            seed=seed,
            config=_run_config(config, teacher, learner),
            force=force,
            run_info={"requested_episodes": total},
        )
    except (OSError, StoreError) as exc:
        raise RunError(f"cannot create the run's store in {out}: {exc}") from None


def check_stored(store: ExperienceStore, episodes: list[Any], env: Any) -> None:
    """Check the stored episodes against the env before they are replayed.

    Raises:
        StoreError: For the first bad row: a missing episode, a state of
            another width than the env's, or a sequence the env's action space
            does not hold (an unknown primitive or reference, too many steps);
            the message names the store, the episode and the cause.
    """
    from ilrl.actions import ActionSpace
    from ilrl.tasks.contract import env_attribute

    space = env_attribute(env, "action_sequence_space")
    layout = env_attribute(env, "state_layout")
    width = getattr(layout, "size", None)
    _check_demonstrations(store, episodes)
    for expected, ep in enumerate(episodes, start=1):
        where = f"{store.path}: episode {ep.episode}"
        if ep.episode != expected:
            raise StoreError(
                f"{store.path}: episode {expected} is missing (the next stored one is "
                f"{ep.episode}); the store was edited or damaged: start the run again "
                f"with --force"
            )
        if isinstance(width, int) and len(ep.state) != width:
            raise StoreError(
                f"{where}: its state has {len(ep.state)} features, the env's have {width}; "
                f"was the store edited, or written for other [env] settings?"
            )
        if isinstance(space, ActionSpace):
            for name, seq in (("proposal", ep.proposal), ("executed", ep.executed)):
                if seq is None:
                    continue
                try:
                    space.validate(seq)
                except ValueError as exc:
                    raise StoreError(f"{where}: its {name} sequence is unusable: {exc}") from None


def _check_demonstrations(store: ExperienceStore, episodes: list[Any]) -> None:
    """Every demonstrated episode has its demonstration, readable, and no other has one.

    The learner rebuilds its model from the episodes alone, so a deleted or
    damaged demonstration would pass unnoticed into a continued run, which
    then no longer holds what the teacher showed.
    """
    demonstrated = {ep.episode for ep in episodes if ep.demonstrated}
    stored = set()
    for number, _ in store.demonstrations():  # reading each checks its arrays
        stored.add(number)
    missing, extra = sorted(demonstrated - stored), sorted(stored - demonstrated)
    if missing:
        raise StoreError(
            f"{store.path}: episode {missing[0]} holds a demonstration, but its demonstration "
            f"row is missing ({len(missing)} in all); the store was edited or damaged: "
            f"restore it from a copy, or start the run again with --force"
        )
    if extra:
        raise StoreError(
            f"{store.path}: episode {extra[0]} has a demonstration row, but the episode is no "
            f"demonstration; the store was edited or damaged: restore it from a copy, or start "
            f"the run again with --force"
        )


def _write_json(path: Path, data: dict[str, Any]) -> Path:
    return atomic_write_text(path, json.dumps(data, indent=2) + "\n")


def write_outputs(
    store: ExperienceStore,
    out: Path,
    extra: dict[str, Any] | None = None,
    *,
    figures: bool = True,
    state_names: Any = None,
) -> tuple[dict[str, Any], list[Path], str | None]:
    """Write ``config.toml``, ``episodes.csv``, ``summary.json`` and the figures.

    ``episodes.csv`` names its state columns ``state_names`` (the env's
    :attr:`~ilrl.tasks.layout.StateLayout.feature_names`; default ``state_0`` ...).

    Returns:
        The summary, the files written, and why figures were skipped (``None``
        if they were drawn or not asked for).
    """
    episodes = list(store.episodes())
    config, teacher = stored_config(store)
    files = [out / CONFIG_FILENAME, store.export_csv(out / CSV_FILENAME, state_names)]
    atomic_write_text(out / CONFIG_FILENAME, config.to_toml())
    summary = {
        "experiment": store.meta.experiment,
        "seed": store.meta.seed,
        "teacher": teacher,
        "teacher_mistakes": config.teacher.mistakes,
        "teacher_approves": config.teacher.approves,
        "learner": stored_learner(store),
        "learner_options": dict(store.meta.config.get(OPTIONS_KEY, {})),
        **summarize(episodes),
        **(extra or {}),
        "config": config.to_dict(),
    }
    skipped = None
    if figures:
        try:
            from ilrl.experiments.figures import write_run_figures

            files += write_run_figures(out, episodes, config)
        except ImportError as exc:
            skipped = str(exc)
    files.append(_write_json(out / SUMMARY_FILENAME, summary))
    return summary, files, skipped


def run_experiment(
    config: ExperimentConfig | str,
    out: str | os.PathLike[str],
    *,
    seed: int = 0,
    episodes: int | None = None,
    resume: bool = False,
    force: bool = False,
    teacher: str = "scripted",
    learner: str = "ilrl",
    progress: bool = False,
    figures: bool = True,
    teacher_input: IO[str] | None = None,
    teacher_output: IO[str] | None = None,
    progress_stream: IO[str] | None = None,
    teacher_options: Mapping[str, Any] | None = None,
    gui: bool = False,
) -> RunResult:
    """Run (or resume) an experiment into the directory ``out``.

    Args:
        config: The configuration, or an experiment's name (its defaults; on
            resume, the stored settings).
        out: The run's directory (created if missing).
        seed: The run's seed; episode ``t`` derives its randomness from
            ``(seed, t)``.
        episodes: The number of episodes the run should have in all (default:
            the configuration's).
        resume: Continue the run stored in ``out``.
        force: Replace a run already in ``out``.
        teacher: A teacher kind of the task, e.g. ``"scripted"``, ``"terminal"`` or ``"web"``.
        learner: The learner, a name of :data:`ilrl.baselines.LEARNERS`
            (``"ilrl"``, ``"paper"``, ``"always-demo"``, ``"pure-rl"`` or ``"confidence"``);
            on resume it must be the stored run's.
        progress: Show a progress bar with the running counts (one line per
            episode with the terminal teacher, whose prompts share the terminal).
        figures: Draw the figures at the end.
        teacher_input: The terminal teacher's input (default ``sys.stdin``).
        teacher_output: The terminal teacher's output (default ``sys.stdout``).
        progress_stream: Where progress goes (default ``sys.stderr``).
        teacher_options: The teacher kind's own settings (``--teacher web``:
            ``host`` and ``port``).
        gui: Open the simulator's own window (the env's ``gui`` option).

    Raises:
        RunError: For a refused overwrite, a store that cannot be resumed (not
            a store, another run, fewer episodes than stored), a bad seed,
            episode count, teacher or learner, an empty ``out``, or a ``out``
            another process is writing to (its lock ``out/.lock`` is held).
        RunCrash: If an episode raised an error: the committed episodes and
            the outputs are kept, and the store remembers the crash, so that
            a resume warns that it will probably happen again.
        StoreError: For a stored episode the env cannot replay (the message
            names the store, the episode and the cause).
        Terminated: For SIGTERM during set-up (during the episodes it stops
            the run as Ctrl-C does: ``interrupted == "terminated"``).
    """
    t_start = time.perf_counter()
    # The heavy imports (the learner, torch) count as setup.
    from ilrl.learner import InteractiveLearner  # noqa: F401

    t_imports = time.perf_counter() - t_start

    seed = _check_seed(seed)
    from ilrl.baselines import LEARNERS

    if learner not in LEARNERS:
        raise RunError(f"unknown learner {learner!r}; choose one of {', '.join(LEARNERS)}")
    if episodes is not None and (
        isinstance(episodes, bool)
        or not isinstance(episodes, int)
        or not 1 <= episodes <= MAX_EPISODES
    ):
        raise RunError(
            f"the number of episodes must be an integer in 1..{MAX_EPISODES}, got {episodes!r}"
        )
    if resume and force:
        raise RunError("--resume continues the run in the directory, --force replaces it: not both")
    if not os.fspath(out).strip():
        # Path("") is the current directory: a run would scatter its files there.
        raise RunError("--out is empty; give the run's directory, e.g. --out runs/my-run")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise RunError(f"--out {out} is a file, not a directory")
    if not resume and isinstance(config, str):
        try:
            config = default_config(config)
        except ConfigError as exc:
            raise RunError(str(exc)) from None
    if isinstance(config, ExperimentConfig):
        config = _with_preset(config, learner)
    if not resume:
        assert isinstance(config, ExperimentConfig)
        _check_teacher(config, teacher)
    if resume and not (out / STORE_FILENAME).exists():
        _nothing_to_resume(out)
    try:
        with hold_directory(out, "run", RunError), _signals() as signals:
            return _run_locked(
                config,
                out,
                seed=seed,
                episodes=episodes,
                resume=resume,
                force=force,
                teacher=teacher,
                learner=learner,
                progress=progress,
                figures=figures,
                teacher_input=teacher_input,
                teacher_output=teacher_output,
                progress_stream=progress_stream,
                teacher_options=teacher_options,
                gui=gui,
                t_start=t_start,
                t_imports=t_imports,
                signals=signals,
            )
    except (OSError, sqlite3.Error) as exc:
        # The file system under the run (a full disk, a file it cannot create): what
        # and where in one line; the store's commits are whole or absent.
        raise RunError(f"the run in {out} cannot go on: {describe_os_error(exc)}") from None


@contextlib.contextmanager
def _store_warnings_in_one_line() -> Any:
    """Show a :class:`~ilrl.store.StoreWarning` as the run's other warnings: one line on stderr."""
    with warnings.catch_warnings():
        warnings.simplefilter("always", StoreWarning)
        shown = warnings.showwarning

        def show(message: Any, category: Any, *args: Any, **kwargs: Any) -> None:
            if issubclass(category, StoreWarning):
                print(f"warning: {message}", file=sys.stderr, flush=True)
            else:
                shown(message, category, *args, **kwargs)

        warnings.showwarning = show
        yield


class _Signals:
    """SIGTERM as Ctrl-C: raised as :class:`Terminated` while ``armed``, else remembered."""

    def __init__(self) -> None:
        self.armed = True
        self.pending = False

    def __call__(self, signum: int, frame: Any) -> None:
        if self.armed:
            self.armed = False
            raise Terminated
        self.pending = True


@contextlib.contextmanager
def _signals() -> Any:
    """Handle SIGTERM as Ctrl-C is handled while a run goes (if nobody else handles it)."""
    handler = _Signals()
    installed = False
    if threading.current_thread() is threading.main_thread():
        if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
            signal.signal(signal.SIGTERM, handler)
            installed = True
    try:
        yield handler
    finally:
        if installed:
            signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _finished_summary(out: Path) -> dict[str, Any] | None:
    try:
        data = json.loads((out / SUMMARY_FILENAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and data.get("complete") is True else None


def _crash_message(exc: BaseException, episode: int, committed: int, out: Path) -> str:
    frames = traceback.extract_tb(exc.__traceback__)
    where = f" (at {Path(frames[-1].filename).name}:{frames[-1].lineno})" if frames else ""
    text = str(exc).splitlines()[0] if str(exc) else ""
    return (
        f"episode {episode} crashed: {type(exc).__name__}: {text}{where}. The {committed} "
        f"committed episodes and the outputs in {out} are kept; every episode is "
        f"deterministic, so --resume would crash at episode {episode} again: change the "
        f"settings and start anew (--force), or report the bug with this message"
    )


def _run_locked(
    config: ExperimentConfig | str,
    out: Path,
    *,
    seed: int,
    episodes: int | None,
    resume: bool,
    force: bool,
    teacher: str,
    learner: str,
    progress: bool,
    figures: bool,
    teacher_input: IO[str] | None,
    teacher_output: IO[str] | None,
    progress_stream: IO[str] | None,
    teacher_options: Mapping[str, Any] | None,
    gui: bool,
    t_start: float,
    t_imports: float,
    signals: _Signals,
) -> RunResult:
    from ilrl.teaching import TeacherQuit

    remove_stale_temporaries(out)
    if resume:
        store, config, total = _open_for_resume(out, config, seed, teacher, episodes, learner)
    else:
        assert isinstance(config, ExperimentConfig)
        total = config.episodes if episodes is None else episodes
        store = _create(out, config, seed, teacher, force, learner, total)

    timings = {"store": 0.0, "setup": 0.0, "replay": 0.0, "outputs": 0.0}
    interrupted = None
    crash: tuple[BaseException, int] | None = None
    commit_failed: _CommitFailed | None = None
    learner_obj = None
    progress_bar = None
    with contextlib.closing(store):
        done = list(store.episodes())
        resumed_at = store.next_episode if resume else None
        if resume and len(done) >= total:
            finished = _finished_summary(out)
            if finished is not None and finished.get("episodes") == len(done):
                # Nothing to run and the outputs are there: change nothing.
                return RunResult(out=out, summary=finished, episodes_run=0, resumed_at=resumed_at)
        if resume:
            previous = store.run_info.get("crash")
            if (
                isinstance(previous, dict)
                and previous.get("episode") == store.next_episode
                and len(done) < total
            ):
                print(
                    f"warning: episode {previous['episode']} crashed when this run was last "
                    f"continued ({previous.get('error')}); it is deterministic and will "
                    f"probably crash again: change the settings and start anew with --force, "
                    f"or upgrade ilrl if it has been fixed",
                    file=sys.stderr,
                )
        if store.run_info.get("requested_episodes") != total:
            store.update_run_info(requested_episodes=total)
        t0 = time.perf_counter()
        task = task_of(config)
        library = task.make_segmenter()
        env = _make_run_env(config, teacher, gui)
        from ilrl.tasks.contract import env_attribute

        layout = env_attribute(env, "state_layout")
        state_names = None if layout is None else layout.feature_names
        teacher_obj: Any = None
        # A resumed run's console comes back at the URL of the one before (its
        # port and token), so the page left open reconnects; a new run gets a new one.
        address = out / CONSOLE_FILENAME
        if not resume:
            address.unlink(missing_ok=True)
        try:
            check_stored(store, done, env)
            teacher_obj = make_teacher(
                teacher,
                library,
                seed,
                env=env,
                config=config,
                input=teacher_input,
                output=teacher_output,
                options=teacher_options,
                history=done,
                address=address if teacher == "web" else None,
            )
            if teacher == "scripted":
                teacher_obj = wrap_teacher(teacher_obj, config, seed)

            # A person's answers cannot be asked again: each is kept in the store's own
            # file before the robot acts on it (and the episode that holds them is
            # checkpointed when it commits), so that neither a kill nor the loss of the
            # -wal file after it takes one. Scripted answers are rerun.
            durable = teacher != "scripted"
            if durable:
                pending = store.pending_answers() if len(done) < total else []
                if pending:
                    print(
                        f"episode {store.next_episode}: the answers given in it before the run "
                        f"stopped ({describe_answers(pending)}) are used; they are not asked "
                        f"again",
                        file=sys.stderr,
                    )

                def record(kind: str, value: Any) -> None:
                    # Its time is the teacher's: the learner times the call that records.
                    number = store.next_episode
                    try:
                        store.record_answer(number, kind, value)
                    except (OSError, sqlite3.Error) as exc:
                        action = f"keep episode {number}'s answer in"
                        raise _CommitFailed(describe_os_error(exc), number, action) from None

                teacher_obj = DurableTeacher(
                    teacher_obj,
                    record,
                    pending,
                    mismatch=lambda line: print(f"warning: {line}", file=sys.stderr),
                )

            def commit(outcome: Any) -> None:
                t = time.perf_counter()
                episode = outcome.episode
                try:
                    store.append(
                        episode,
                        outcome.demonstration,
                        checkpoint=durable and episode.asked_teacher,
                    )
                except (OSError, sqlite3.Error) as exc:
                    raise _CommitFailed(describe_os_error(exc), episode.episode) from None
                timings["store"] += time.perf_counter() - t
                if progress_bar is not None:
                    progress_bar.update(outcome.episode)

            learner_obj = make_learner(
                env, teacher_obj, library, config, seed, on_episode=commit, learner=learner
            )
            timings["setup"] = t_imports + time.perf_counter() - t0
            t0 = time.perf_counter()
            learner_obj.replay(done)
            timings["replay"] = time.perf_counter() - t0
            mode = "none"
            if progress:
                mode = "lines" if teacher == "terminal" else "bar"
            stream = progress_stream or (
                (teacher_output or sys.stdout) if mode == "lines" else sys.stderr
            )
            desc = f"{config.name} seed {seed}" + ("" if learner == "ilrl" else f" {learner}")
            paced = bool(getattr(teacher_obj, "paced_by_a_person", False))
            progress_bar = _Progress(total, done, mode, desc, stream, paced)
            try:
                with _store_warnings_in_one_line():
                    for _ in range(total - len(done)):
                        learner_obj.run_episode()
            except TeacherQuit:
                interrupted = "teacher quit"
            except Terminated:
                interrupted = "terminated"
            except KeyboardInterrupt:
                interrupted = "interrupted"
            except _CommitFailed as exc:
                commit_failed = exc
            except Exception as exc:  # reported below, after the outputs
                crash = (exc, store.next_episode)
            finally:
                signals.armed = False  # a SIGTERM from here on waits for the outputs
                progress_bar.close()
        finally:
            signals.armed = False
            close = getattr(teacher_obj, "close", None)
            if callable(close):  # e.g. the web console: the page says the run has ended
                close("finished" if len(store) >= total else "stopped")
            env.close()

        t0 = time.perf_counter()
        run_times = dict(learner_obj.timings) if learner_obj is not None else {}
        n_stored = len(store)
        if crash is not None:
            exc, episode = crash
            interrupted = "crashed"
            # Best effort: the crash may have been the store's own.
            with contextlib.suppress(StoreError, sqlite3.Error, OSError):
                store.update_run_info(
                    crash={"episode": episode, "error": f"{type(exc).__name__}: {exc}"[:500]}
                )
        elif store.run_info.get("crash") is not None:
            store.update_run_info(crash=None)
        if commit_failed is not None:
            # The store stayed as it was (the failed transaction was rolled back);
            # outputs on that file system would fail the same way.
            raise RunError(
                f"cannot {commit_failed.action} {store.path}: "
                f"{commit_failed}. The {n_stored} committed episodes are kept; once it is "
                f"fixed, continue with --resume"
            )
        extra = {
            "requested_episodes": total,
            "complete": n_stored >= total,
            "resumed_at_episode": resumed_at,
            "episodes_run": n_stored - len(done),
            "interrupted": interrupted,
        }
        try:
            summary, files, skipped = write_outputs(
                store, out, extra, figures=figures, state_names=state_names
            )
        except OSError as exc:
            raise RunError(
                f"cannot write the run's outputs in {out}: {describe_os_error(exc)}. The "
                f"{n_stored} committed episodes are kept in {store.path}; once it is fixed, "
                f"--resume writes the outputs"
            ) from None
        timings["outputs"] = time.perf_counter() - t0
        wall = time.perf_counter() - t_start
        breakdown = {
            "simulation": run_times.get("simulation", 0.0),
            "model": run_times.get("model", 0.0),
            "teacher": run_times.get("teacher", 0.0),
            **timings,
        }
        breakdown["other"] = max(wall - sum(breakdown.values()), 0.0)
        summary["wall_time_s"] = wall
        summary["time_breakdown_s"] = breakdown
        if skipped:
            summary["figures_skipped"] = skipped
        try:
            _write_json(out / SUMMARY_FILENAME, summary)
        except OSError as exc:
            raise RunError(
                f"cannot write {out / SUMMARY_FILENAME}: {describe_os_error(exc)}; the "
                f"{n_stored} committed episodes are kept in {store.path}"
            ) from None
    if crash is not None:
        exc, episode = crash
        raise RunCrash(_crash_message(exc, episode, n_stored, out), episode) from exc
    if signals.pending and interrupted is None and n_stored < total:
        interrupted = "terminated"
    return RunResult(
        out=out,
        summary=summary,
        episodes_run=n_stored - len(done),
        resumed_at=resumed_at,
        interrupted=interrupted,
        files=files,
    )
