r"""Multi-seed sweeps of ilrl and its baselines: ``ilrl sweep EXPERIMENT --seeds 0-19 --out DIR``.

:func:`run_sweep` runs every (learner, seed) pair of a sweep with
:func:`~ilrl.experiments.run.run_experiment`, each in a worker process of its
own, into ``DIR/<learner>/seed-<S>/`` (the run's store, ``summary.json``,
``episodes.csv``; its figures only with ``figures=True``), and then writes
into ``DIR``:

- ``sweep.json``: the sweep's identity (experiment, settings, episodes,
  teacher) and the learners and seeds of its last invocation;
- ``runs.csv``: one row per (learner, seed): its status, error and metrics;
- ``sweep.csv`` and ``sweep.md``: for each learner and metric of
  :data:`METRICS`, the median and the 10th and 90th percentiles (numpy's
  default, linear interpolation) over the seeds whose run is complete;
- ``sweep.png`` (with the ``plot`` extra): teacher requests and collisions
  per learner, one point per seed;
- ``workers.log``: what the local workers printed (warnings, and the last
  words of a worker that died).

Random workspaces
    With ``workspaces`` (``--workspaces K``), every (learner, seed) runs on
    each of the task's random workspaces of those seeds (the task plugin's
    ``random_workspace`` of :class:`~ilrl.tasks.base.Task`, which sets the geometry keys
    of the ``[env]`` table), into ``DIR/workspace-<W>/<learner>/seed-<S>/``.
    Each ``DIR/workspace-<W>/`` gets its own ``runs.csv``, ``sweep.csv`` and
    ``sweep.md`` (and ``workspace.json``, its ``[env]`` table); ``DIR``'s
    tables cover every run of every workspace, ``runs.csv`` has a
    ``workspace`` column, and ``workspaces.csv`` and ``sweep.md``'s last
    section give each workspace's teacher requests and collisions per
    learner, as ``workspaces.png`` draws them.

The teacher's mistakes
    With ``teacher_mistakes`` (``--teacher-mistakes 0,0.05,0.1``), every
    (learner, seed) runs with the scripted teacher erring with each
    probability ε (the ``[teacher]`` table's ``mistakes``,
    :class:`~ilrl.teaching.Fallible`), into ``DIR/mistakes-<ε>/<learner>/seed-<S>/``
    (``DIR/workspace-<W>/mistakes-<ε>/...`` with random workspaces), and each
    such directory gets its own ``runs.csv``, ``sweep.csv`` and ``sweep.md``.
    ``DIR``'s tables give one row per learner and ε (``runs.csv`` and
    ``sweep.csv`` have a ``teacher_mistakes`` column), and ``mistakes.csv``
    and ``sweep.md``'s section "Against the teacher's mistakes" give, per ε
    and learner, the teacher requests, demonstrations, autonomous episodes,
    and the learner's own collisions (in its autonomous episodes) beside all
    collisions (a careless demonstration collides too). Every run's
    ``summary.json`` records its ``teacher_mistakes``.

Backends
    ``local`` (the default) runs the pairs on a pool of ``workers`` processes
    (forked from a clean fork server that has imported ilrl once, or started
    with ``spawn`` where there is none; torch and the numerical libraries
    limited to one thread each, since the parallelism is the pool's). A worker that dies (a
    segfault, the out-of-memory killer, ``os._exit``) costs only the run it
    was running: that run is reported as crashed, with its learner, seed and
    exit status, a fresh worker takes its place, and the sweep goes on.
    ``ray`` runs the same per-run function, :func:`run_one`, as Ray tasks
    (``pip install 'ilrl[ray]'``) on the cluster at ``ray_address``, or on a
    local Ray instance of ``workers`` CPUs if none is given; every Ray worker
    must be able to import ilrl and reach ``DIR`` (a shared file system).

Resuming and refusing
    Rerunning the same sweep skips every run whose ``summary.json`` says it is
    complete with the requested settings, learner, seed and episodes, resumes
    every run that has a store but is not complete (a crashed, killed or
    interrupted one, through ``run_experiment(resume=True)``: the episodes are
    the same as an uninterrupted run's), and starts the others. The learners
    and seeds may change between invocations (add seeds to a finished sweep);
    the table covers those asked for. A ``DIR`` whose ``sweep.json`` holds a
    different experiment, settings, episodes or teacher, or which holds files
    but no ``sweep.json``, is refused unless ``force=True``, which replaces
    the requested runs that do not match (and only those).

Example:
    >>> from ilrl.experiments.sweep import parse_seeds, run_sweep
    >>> parse_seeds("0,3,5-7")
    [0, 3, 5, 6, 7]
    >>> result = run_sweep("single-box", "sweeps/sb", seeds=range(4), episodes=20,
    ...                    learners=["ilrl", "pure-rl"], workers=2)  # doctest: +SKIP
    >>> result.failed  # doctest: +SKIP
    []
"""

from __future__ import annotations

import collections
import contextlib
import csv
import dataclasses
import io
import json
import math
import multiprocessing
import multiprocessing.connection
import os
import signal
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from ilrl.experiments.config import ConfigError, ExperimentConfig, default_config
from ilrl.files import LOCK_FILENAME, atomic_write_text, hold_directory

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = [
    "BACKENDS",
    "METRICS",
    "MISTAKE_FIELDS",
    "RunTask",
    "SweepError",
    "SweepResult",
    "SweepRun",
    "mistake_rows",
    "parse_learners",
    "parse_mistakes",
    "parse_seeds",
    "plot_sweep",
    "plot_workspaces",
    "run_one",
    "run_sweep",
    "sweep_table",
    "workspace_rows",
    "write_table",
]

#: The ways :func:`run_sweep` can run its runs.
BACKENDS = ("local", "ray")
SWEEP_FILENAME = "sweep.json"
RUNS_CSV = "runs.csv"
TABLE_CSV = "sweep.csv"
TABLE_MD = "sweep.md"
FIGURE = "sweep.png"
WORKER_LOG = "workers.log"
WORKSPACES_CSV = "workspaces.csv"
WORKSPACES_FIGURE = "workspaces.png"
WORKSPACE_FILENAME = "workspace.json"
MISTAKES_CSV = "mistakes.csv"
#: Environment of the worker processes: one thread per numerical library.
THREAD_ENV = {
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
}

#: The table's metrics: the ``summary.json`` key, its label, and its format.
METRICS: tuple[tuple[str, str, str], ...] = (
    ("teacher_requests", "teacher requests", "count"),
    ("demonstrations", "demonstrations", "count"),
    ("collisions", "collisions", "count"),
    ("last_teacher_episode", "last teacher episode", "count"),
    ("success_rate_after_50", "success rate after episode 50", "rate"),
    ("mean_reward_last_50", "mean reward of the last 50", "reward"),
    ("wall_time_s", "wall time (s)", "seconds"),
)


class SweepError(Exception):
    """A sweep that cannot start as asked; the message says why and what to do."""


# ------------------------------------------------------------------ parsing
#: The most seeds a sweep takes (each seed is one run per learner).
MAX_SEEDS = 10_000
#: The most digits of a seed (a seed is a 64-bit integer at most).
_SEED_DIGITS = 20


def parse_seeds(text: str) -> list[int]:
    """The seeds of a ``--seeds`` value: ranges and lists such as ``0-19`` or ``0,3,5-7``.

    Ranges include both ends. Seeds are non-negative integers; each may
    appear once.

    Raises:
        ValueError: For an empty value, an item that is neither a seed nor a
            range ``A-B`` with ``A <= B``, or a seed given twice.
    """
    if not isinstance(text, str) or not text.strip():
        raise ValueError("no seeds given; give a list or ranges of seeds such as 0-19 or 0,3,5-7")
    seeds: list[int] = []
    seen: set[int] = set()
    for item in text.split(","):
        part = item.strip()
        low, sep, high = part.partition("-")
        if not (
            low.strip().isdigit()
            and (not sep or high.strip().isdigit())
            and len(part) <= 2 * _SEED_DIGITS + 1
        ):
            raise ValueError(
                f"bad seed {_clip(part)} in {_clip(text)}: expected a non-negative integer (of at "
                f"most {_SEED_DIGITS} digits) or a range A-B such as 5-7"
            )
        a = int(low)
        b = int(high) if sep else a
        if a > b:
            raise ValueError(
                f"bad seed range {_clip(part)} in {_clip(text)}: it runs backwards; write {b}-{a}"
            )
        if len(seeds) + (b - a + 1) > MAX_SEEDS:
            # Checked before the range is expanded: 0-10**18 must not fill the memory.
            raise ValueError(
                f"--seeds {_clip(text)} gives more than {MAX_SEEDS} seeds (one run per "
                f"learner each); split the sweep, or give fewer"
            )
        for seed in range(a, b + 1):
            if seed in seen:  # a set: a sweep of thousands of seeds parses at once
                raise ValueError(f"seed {seed} is given twice in {_clip(text)}")
            seen.add(seed)
            seeds.append(seed)
    return seeds


def _clip(text: str) -> str:
    shown = repr(text)
    return shown if len(shown) <= 80 else f"{shown[:60]}...{shown[-15:]}"


def parse_learners(text: str) -> list[str]:
    """The learners of a ``--learners`` value: names of :data:`ilrl.baselines.LEARNERS`.

    Raises:
        ValueError: For an empty value, an unknown name or a name given twice.
    """
    from ilrl.baselines import LEARNERS

    names = [name.strip() for name in text.split(",")] if isinstance(text, str) else []
    if not names or not all(names):
        raise ValueError(
            f"bad --learners {text!r}: give a comma-separated list of {', '.join(LEARNERS)}"
        )
    for name in names:
        if name not in LEARNERS:
            raise ValueError(f"unknown learner {name!r}; choose from {', '.join(LEARNERS)}")
    duplicated = sorted({n for n in names if names.count(n) > 1})
    if duplicated:
        raise ValueError(f"learner {duplicated[0]!r} is given twice in {text!r}")
    return names


def parse_mistakes(text: str) -> list[float]:
    """The probabilities of a ``--teacher-mistakes`` value, such as ``0,0.05,0.1``.

    Raises:
        ValueError: For an empty value, an item that is not a number in
            [0, 1], or a value given twice.
    """
    items = [item.strip() for item in text.split(",")] if isinstance(text, str) else []
    if not items or not all(items):
        raise ValueError(
            f"bad --teacher-mistakes {text!r}: give comma-separated probabilities such as 0,0.1"
        )
    values = []
    for item in items:
        try:
            value = float(item)
        except ValueError:
            raise ValueError(
                f"bad --teacher-mistakes item {item!r}: expected a number in [0, 1]"
            ) from None
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"bad --teacher-mistakes item {item!r}: not in [0, 1]")
        if value in values:
            raise ValueError(f"teacher mistakes {value:g} is given twice in {text!r}")
        values.append(value)
    return values


# ----------------------------------------------------------------- one run
@dataclass(frozen=True)
class RunTask:
    """One (learner, seed) run of a sweep: everything its worker needs, picklable.

    Attributes:
        learner: A name of :data:`ilrl.baselines.LEARNERS`.
        seed: The run's seed.
        out: The run's directory.
        config: The experiment's configuration, as :meth:`ExperimentConfig.to_dict`.
        episodes: The run's number of episodes.
        figures: Draw the run's figures.
        force: Replace a stored run that cannot be resumed as this one.
    """

    learner: str
    seed: int
    out: str
    config: dict[str, Any]
    episodes: int
    figures: bool = False
    force: bool = False


def _error(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}".strip()


def _unfinished(task: RunTask, status: str, error: str) -> dict[str, Any]:
    """The result of a run that did not finish."""
    return {
        "learner": task.learner,
        "seed": task.seed,
        "status": status,
        "error": error,
        "summary": None,
    }


def _limit_threads() -> None:
    import torch

    torch.set_num_threads(1)
    with contextlib.suppress(Exception):  # numba without a threading layer
        import numba

        numba.set_num_threads(1)


def run_one(task: RunTask) -> dict[str, Any]:
    """Run (or resume) one (learner, seed) of a sweep; the function each worker runs.

    A run with a store in ``task.out`` is resumed; one whose store cannot be
    resumed as asked is replaced if ``task.force``, and fails otherwise.

    Returns:
        ``learner``, ``seed``, ``status`` (``"done"``, ``"failed"`` or
        ``"interrupted"``), ``error`` (``None`` or the message), ``summary``
        (the run's ``summary.json``, ``None`` if it failed) and
        ``resumed_at`` (the first episode this call ran, if it resumed).
    """
    from ilrl.experiments.run import RunError, run_experiment
    from ilrl.store import STORE_FILENAME

    _limit_threads()
    out = Path(task.out)
    base = {"learner": task.learner, "seed": task.seed}
    try:
        config = ExperimentConfig.from_dict(task.config, source="the sweep's config")
        common = dict(
            seed=task.seed, episodes=task.episodes, learner=task.learner, figures=task.figures
        )
        if (out / STORE_FILENAME).exists():
            try:
                result = run_experiment(config, out, resume=True, **common)
            except RunError as exc:
                if not task.force:
                    raise RunError(f"{exc}\nreplace this run with --force") from None
                result = run_experiment(config, out, force=True, **common)
        else:
            result = run_experiment(config, out, force=task.force, **common)
    except Exception as exc:
        return _unfinished(task, "failed", _error(exc))
    status = "interrupted" if result.interrupted else "done"
    error = f"the run stopped early ({result.interrupted})" if result.interrupted else None
    return {
        **base,
        "status": status,
        "error": error,
        "summary": result.summary,
        "resumed_at": result.resumed_at,
    }


# --------------------------------------------------------------- the sweep
@dataclass
class SweepRun:
    """The outcome of one (learner, seed) of a sweep.

    Attributes:
        learner: The learner's name.
        seed: The seed.
        out: The run's directory.
        status: ``"done"`` (run, or resumed, in this sweep), ``"skipped"``
            (found complete), ``"failed"`` (the run raised), ``"crashed"``
            (its worker died) or ``"interrupted"``.
        error: What went wrong (``None`` if nothing did).
        summary: The run's ``summary.json`` (``None`` if there is none).
        workspace: The random workspace's seed (``None``: the experiment's own).
        mistakes: The teacher's ε on the sweep's ``teacher_mistakes`` axis
            (``None``: the sweep has no such axis).
    """

    learner: str
    seed: int
    out: Path
    status: str
    error: str | None = None
    summary: dict[str, Any] | None = None
    workspace: int | None = None
    mistakes: float | None = None

    @property
    def group(self) -> tuple[str, float | None]:
        """What the tables put in one row: the learner, and the teacher's ε on that axis."""
        return self.learner, self.mistakes

    @property
    def ok(self) -> bool:
        """Whether the run is complete (run now or before)."""
        return self.status in ("done", "skipped")


@dataclass
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes:
        out: The sweep's directory.
        runs: One entry per (learner, seed), learners in the order asked.
        table: The rows of :func:`sweep_table`.
        files: The files written into ``out``.
        wall_time_s: The sweep's wall time.
        interrupted: Whether the sweep was interrupted (Ctrl-C).
        figure_skipped: Why ``sweep.png`` was not drawn (``None`` if it was).
    """

    out: Path
    runs: list[SweepRun]
    table: list[dict[str, Any]]
    files: list[Path] = field(default_factory=list)
    wall_time_s: float = 0.0
    interrupted: bool = False
    figure_skipped: str | None = None

    @property
    def executed(self) -> list[SweepRun]:
        """The runs this sweep did not find complete: run, resumed, or stopped before their end."""
        return [r for r in self.runs if r.status != "skipped"]

    @property
    def skipped(self) -> list[SweepRun]:
        """The runs found complete and not run again."""
        return [r for r in self.runs if r.status == "skipped"]

    @property
    def failed(self) -> list[SweepRun]:
        """The runs that failed, crashed, were interrupted or never ran."""
        return [r for r in self.runs if not r.ok]


def _identity(
    config: ExperimentConfig, random_workspaces: bool, mistakes_axis: bool = False
) -> dict[str, Any]:
    return {
        "experiment": config.name,
        "teacher": "scripted",
        "config": config.to_dict(),
        "random_workspaces": random_workspaces,
        _MISTAKES_AXIS: mistakes_axis,
    }


_MISTAKES_AXIS = "teacher_mistakes_axis"


def _flat(obj: Any, prefix: str = "") -> dict[str, Any]:
    if not isinstance(obj, Mapping):
        return {prefix.rstrip("."): obj}
    out: dict[str, Any] = {}
    for key, value in obj.items():
        out.update(_flat(value, f"{prefix}{key}."))
    return out


def _check_dir(out: Path, identity: dict[str, Any], force: bool) -> None:
    if out.exists() and not out.is_dir():
        raise SweepError(f"--out {out} is a file, not a directory")
    path = out / SWEEP_FILENAME
    if path.exists():
        try:
            stored = json.loads(path.read_text())
            stored_identity = {k: stored.get(k) for k in identity}
        except (OSError, ValueError, KeyError, TypeError) as exc:
            if force:
                return
            raise SweepError(
                f"{path} is not a sweep's description ({exc}); replace the sweep with --force "
                f"or choose another --out"
            ) from None
        if stored_identity == identity or force:
            return
        a, b = _flat(stored_identity), _flat(identity)
        diffs = [
            f"  - {key}: stored {a.get(key)!r}, requested {b.get(key)!r}"
            for key in sorted(a.keys() | b.keys())
            if a.get(key) != b.get(key)
        ]
        raise SweepError(
            f"{out} holds a different sweep:\n" + "\n".join(diffs) + "\nrefusing to mix them; "
            "rerun with the stored settings, replace its runs with --force, or choose another --out"
        )
    if out.is_dir() and any(p.name != LOCK_FILENAME for p in out.iterdir()) and not force:
        raise SweepError(
            f"{out} is not empty and holds no {SWEEP_FILENAME}: not a sweep's directory; "
            f"choose another --out (or use it anyway with --force)"
        )


def _finished(run_dir: Path, task: RunTask) -> dict[str, Any] | None:
    """The run's summary if it is complete and is the run ``task`` asks for."""
    from ilrl.baselines import learner_options
    from ilrl.experiments.run import SUMMARY_FILENAME

    try:
        summary = json.loads((run_dir / SUMMARY_FILENAME).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(summary, dict):
        return None
    matches = (
        summary.get("complete") is True
        and summary.get("learner", "ilrl") == task.learner
        and summary.get("learner_options", {}) == learner_options(task.learner)
        and summary.get("seed") == task.seed
        and summary.get("teacher") == "scripted"
        and summary.get("config") == task.config
        and summary.get("episodes") == task.episodes
    )
    return summary if matches else None


def _crash_message(exitcode: int | None) -> str:
    if exitcode is not None and exitcode < 0:
        with contextlib.suppress(ValueError):
            return f"its worker process was killed by {signal.Signals(-exitcode).name}"
    return f"its worker process died (exit status {exitcode})"


@contextlib.contextmanager
def _environment(env: Mapping[str, str]):
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _stop_run(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def _worker_main(conn: Any, runner: Callable[[RunTask], dict[str, Any]], log: str) -> None:
    """A local worker: runs the tasks it receives until it receives ``None``."""
    # Ctrl-C is the parent's to handle. It stops a worker with SIGTERM, which
    # interrupts the run as Ctrl-C interrupts ``ilrl run``: the committed
    # episodes are kept and the run's outputs written.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _stop_run)
    try:
        _serve(conn, runner, log)
    except KeyboardInterrupt:
        pass


def _serve(conn: Any, runner: Callable[[RunTask], dict[str, Any]], log: str) -> None:
    # The workers' own output (PyBullet's banner, warnings, a dying worker's last
    # words) goes to the log, not through the progress bar.
    with contextlib.suppress(OSError):
        fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        os.close(fd)
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        try:
            result = runner(task)
        except Exception as exc:  # a runner other than run_one may raise
            result = _unfinished(task, "failed", _error(exc))
        conn.send(result)


#: What a fork server imports once, so that its workers start without importing them
#: (torch, BoTorch, the learner; not PyBullet, quick to import, whose banner on
#: stderr belongs in the workers' log).
_PRELOAD = [
    "ilrl.experiments.sweep",
    "ilrl.experiments.run",
    "ilrl.baselines",
    "ilrl.demonstrations",
]


def _context() -> Any:
    """``forkserver`` (a clean process forking the workers) where there is one, else ``spawn``."""
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(_PRELOAD)
        return ctx
    return multiprocessing.get_context("spawn")


class _Worker:
    def __init__(self, ctx: Any, runner: Callable[[RunTask], dict[str, Any]], log: str) -> None:
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_worker_main, args=(child, runner, log), daemon=True)
        with _environment(THREAD_ENV):
            self.process.start()
        child.close()
        self.task: RunTask | None = None

    def give(self, task: RunTask) -> None:
        self.task = task
        # A worker that died meanwhile is found by its sentinel, and the task reported.
        with contextlib.suppress(OSError):
            self.conn.send(task)

    def stop(self, wait: float) -> None:
        with contextlib.suppress(OSError, BrokenPipeError):
            self.conn.send(None)
        self.process.join(wait)
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(5)
        self.conn.close()


def _run_local(
    tasks: list[RunTask],
    workers: int,
    runner: Callable[[RunTask], dict[str, Any]],
    report: Callable[[RunTask, dict[str, Any]], None],
    log: str,
) -> None:
    ctx = _context()
    pending = collections.deque(tasks)
    pool: list[_Worker] = []
    try:
        for _ in range(min(workers, len(pending))):
            worker = _Worker(ctx, runner, log)
            worker.give(pending.popleft())
            pool.append(worker)
        while pool:
            waitables = [w.conn for w in pool] + [w.process.sentinel for w in pool]
            multiprocessing.connection.wait(waitables)
            for worker in list(pool):
                task = worker.task
                assert task is not None
                result = None
                if worker.conn.poll():
                    with contextlib.suppress(EOFError, OSError):
                        result = worker.conn.recv()
                    if result is None:  # the pipe closed: the worker died
                        worker.process.join(5)
                elif worker.process.is_alive():
                    continue
                if result is None:
                    error = _crash_message(worker.process.exitcode)
                    result = _unfinished(task, "crashed", error)
                    worker.stop(0)
                    pool.remove(worker)
                    if pending:
                        worker = _Worker(ctx, runner, log)
                        pool.append(worker)
                report(task, result)
                if pending:
                    worker.give(pending.popleft())
                elif worker in pool:
                    worker.stop(10)
                    pool.remove(worker)
    except KeyboardInterrupt:
        _interrupt(pool, report)
        raise
    finally:
        for worker in pool:
            worker.process.terminate()
            worker.process.join(5)
            worker.conn.close()


def _interrupt(
    pool: list[_Worker], report: Callable[[RunTask, dict[str, Any]], None], grace: float = 60.0
) -> None:
    """Stop the workers' runs (SIGTERM) and collect what they report, for ``grace`` seconds."""
    for worker in pool:
        if worker.process.is_alive():
            worker.process.terminate()
    deadline = time.monotonic() + grace
    for worker in pool:
        with contextlib.suppress(EOFError, OSError):
            if worker.task is not None and worker.conn.poll(max(deadline - time.monotonic(), 0)):
                report(worker.task, worker.conn.recv())


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as exc:
        raise ImportError(
            "--backend ray needs Ray, the optional 'ray' extra of ilrl: pip install 'ilrl[ray]' "
            "(or use --backend local)"
        ) from exc
    return ray


def _ray_task(task: RunTask, runner: Callable[[RunTask], dict[str, Any]]) -> dict[str, Any]:
    return runner(task)


def _run_ray(
    tasks: list[RunTask],
    workers: int | None,
    address: str | None,
    runner: Callable[[RunTask], dict[str, Any]],
    report: Callable[[RunTask, dict[str, Any]], None],
) -> None:
    ray = _import_ray()
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {
            "runtime_env": {"env_vars": dict(THREAD_ENV)},
            "log_to_driver": False,
            "include_dashboard": False,
            "configure_logging": False,
        }
        if address is None and workers is not None:
            kwargs["num_cpus"] = workers
        ray.init(address=address, **kwargs)
        started = True
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(_ray_task)
        pending = collections.deque(tasks)
        limit = workers or len(tasks)
        refs: dict[Any, RunTask] = {}
        while pending or refs:
            while pending and len(refs) < limit:
                task = pending.popleft()
                refs[remote.remote(task, runner)] = task
            done, _ = ray.wait(list(refs), num_returns=1)
            for ref in done:
                task = refs.pop(ref)
                try:
                    result = ray.get(ref)
                except Exception as exc:  # a crashed Ray worker, or the task raising
                    status = "failed" if isinstance(exc, ray.exceptions.RayTaskError) else "crashed"
                    result = _unfinished(task, status, _error(exc).splitlines()[0])
                report(task, result)
    finally:
        if started:
            ray.shutdown()


class _SweepProgress:
    def __init__(self, total: int, initial: int, desc: str, stream: IO[str] | None) -> None:
        self.bar = None
        self.failed = 0
        if stream is not None:
            from tqdm.auto import tqdm

            self.bar = tqdm(
                total=total, initial=initial, desc=desc, unit="run", file=stream, dynamic_ncols=True
            )

    def update(self, run: SweepRun) -> None:
        self.failed += not run.ok
        if self.bar is not None:
            self.bar.set_postfix_str(
                f"last {run.learner} seed {run.seed}: {run.status}, failed {self.failed}",
                refresh=False,
            )
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_sweep(
    config: ExperimentConfig | str,
    out: str | os.PathLike[str],
    *,
    seeds: Iterable[int],
    learners: Sequence[str] | None = None,
    episodes: int | None = None,
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    force: bool = False,
    figures: bool = False,
    progress: bool = False,
    progress_stream: IO[str] | None = None,
    runner: Callable[[RunTask], dict[str, Any]] = run_one,
    workspaces: Iterable[int] | None = None,
    teacher_mistakes: Iterable[float] | None = None,
) -> SweepResult:
    """Run every learner on every seed, in parallel, and tabulate the metrics across seeds.

    Args:
        config: The configuration, or an experiment's name (its defaults).
        out: The sweep's directory; run ``(learner, seed)`` goes into
            ``out/<learner>/seed-<seed>/``.
        seeds: The seeds (see :func:`parse_seeds`).
        learners: Names of :data:`ilrl.baselines.LEARNERS` (default: all).
        episodes: Episodes per run (default: the configuration's).
        workers: Runs at once (default: the number of CPUs for ``local``; for
            ``ray``, all that the cluster takes).
        backend: ``"local"`` or ``"ray"``.
        ray_address: The Ray cluster to connect to (``ray`` only; default: a
            local Ray instance).
        force: Use a directory holding another sweep, replacing the runs that
            do not match.
        figures: Draw each run's figures.
        progress: Show a progress bar over the runs.
        progress_stream: Where progress goes (default ``sys.stderr``).
        runner: The per-run function (default :func:`run_one`); a module-level
            function, since it is sent to the workers.
        workspaces: Seeds of the task's random workspaces to run every
            learner and seed on (see the module docs); ``None``: the
            configuration's own workspace.
        teacher_mistakes: The teacher's probabilities of a mistake (ε) to
            run every learner and seed with (see the module docs); ``None``:
            the configuration's ``[teacher]`` table as it is.

    Returns:
        The :class:`SweepResult`; runs that failed or crashed are in its
        ``failed``, and rerunning the same sweep retries (resumes) them.

    Raises:
        SweepError: For bad arguments or a refused directory.
        ImportError: For ``backend="ray"`` without Ray installed.
    """
    t_start = time.perf_counter()
    from ilrl.baselines import LEARNERS

    if isinstance(config, str):
        try:
            config = default_config(config)
        except ConfigError as exc:
            raise SweepError(str(exc)) from None
    if backend not in BACKENDS:
        raise SweepError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    if ray_address is not None and backend != "ray":
        raise SweepError("--ray-address needs --backend ray")
    if episodes is not None and (
        isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1
    ):
        raise SweepError(f"the number of episodes must be a positive integer, got {episodes!r}")
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise SweepError(f"the number of workers must be a positive integer, got {workers!r}")
    seeds = _distinct_seeds(seeds, "seed", "no seeds given", "see parse_seeds")
    if isinstance(learners, str):
        raise SweepError(
            f"learners must be a list of names, got the string {learners!r}; see parse_learners"
        )
    learners = list(LEARNERS) if learners is None else list(learners)
    unknown = [name for name in learners if name not in LEARNERS]
    if unknown or not learners or len(set(learners)) != len(learners):
        raise SweepError(
            f"bad learners {learners}: give distinct names among {', '.join(LEARNERS)}"
        )
    if episodes is not None:
        config = dataclasses.replace(config, episodes=episodes)
    mistakes = None if teacher_mistakes is None else _mistakes(teacher_mistakes)
    cells = _cells(config, workspaces, mistakes)
    if backend == "ray":
        _import_ray()

    out = Path(out)
    identity = _identity(config, workspaces is not None, mistakes is not None)
    _check_dir(out, identity, force)
    with hold_directory(out, "sweep", SweepError):
        out.mkdir(parents=True, exist_ok=True)
        description = {**identity, "learners": learners, "seeds": seeds, "figures": figures}
        if workspaces is not None:
            description["workspaces"] = list(dict.fromkeys(c.workspace for c in cells))
        if mistakes is not None:
            description["teacher_mistakes"] = mistakes
        _write_text(out / SWEEP_FILENAME, json.dumps(description, indent=2) + "\n")

        runs: dict[str, SweepRun] = {}
        tasks: list[RunTask] = []
        for cell in cells:
            workspace, cell_config, cell_dir = cell.workspace, cell.config, cell.dir
            base = out if cell_dir is None else out / cell_dir
            if cell_dir is not None:
                base.mkdir(parents=True, exist_ok=True)
            if workspace is not None:
                env = json.dumps(cell_config.to_dict()["env"], indent=2) + "\n"
                _write_text(base / WORKSPACE_FILENAME, env)
            for learner in learners:
                for seed in seeds:
                    run_dir = base / learner / f"seed-{seed}"
                    task = RunTask(
                        learner,
                        seed,
                        str(run_dir),
                        cell_config.to_dict(),
                        cell_config.episodes,
                        figures,
                        force,
                    )
                    summary = _finished(run_dir, task)
                    run = SweepRun(
                        learner, seed, run_dir, "pending", "not run", None, workspace, cell.mistakes
                    )
                    if summary is not None:
                        run.status, run.error, run.summary = "skipped", None, summary
                    else:
                        tasks.append(task)
                    runs[task.out] = run

        bar = _SweepProgress(
            len(runs),
            len(runs) - len(tasks),
            f"sweep {config.name}",
            (progress_stream or sys.stderr) if progress else None,
        )

        def report(task: RunTask, result: dict[str, Any]) -> None:
            run = runs[task.out]
            run.status = result["status"]
            run.error = result.get("error")
            run.summary = result.get("summary")
            bar.update(run)

        interrupted = False
        try:
            if tasks and backend == "local":
                log = str(out / WORKER_LOG)
                _run_local(tasks, workers or os.cpu_count() or 1, runner, report, log)
            elif tasks:
                _run_ray(tasks, workers, ray_address, runner, report)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            bar.close()
        ordered = list(runs.values())
        for run in ordered:
            if run.status == "pending":  # never reported: the sweep stopped before it ended
                run.status, run.error = "interrupted", "the sweep was interrupted before it ended"
        result = SweepResult(out=out, runs=ordered, table=[], interrupted=interrupted)
        result.table = sweep_table(_rows(ordered), learners=learners)
        title = f"{config.name}, {config.episodes} episodes"
        for cell in cells:
            if cell.dir is None:
                continue
            mine = [r for r in ordered if (r.workspace, r.mistakes) == cell.key]
            table = sweep_table(_rows(mine), learners=learners)
            where = [] if cell.workspace is None else [f"workspace {cell.workspace}"]
            where += [] if cell.mistakes is None else [f"teacher mistakes {cell.mistakes:g}"]
            write_table(out / cell.dir, mine, table, title=", ".join([title, *where]), figure=False)
        if workspaces is not None:
            n = len({cell.workspace for cell in cells})
            title += f", {_plural(n, 'random workspace')}"
        if mistakes is not None:
            title += ", teacher mistakes " + ", ".join(f"{m:g}" for m in mistakes)
        result.files, result.figure_skipped = write_table(out, ordered, result.table, title=title)
        result.wall_time_s = time.perf_counter() - t_start
        return result


def _distinct_seeds(values: Iterable[int], what: str, empty: str, hint: str = "") -> list[int]:
    """``values`` as a list of distinct non-negative integers, or a :class:`SweepError`."""
    if isinstance(values, str):
        raise SweepError(
            f"{what}s must be integers, got the string {values!r}" + (f"; {hint}" if hint else "")
        )
    seeds = list(values)
    if not seeds:
        raise SweepError(empty)
    for seed in seeds:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise SweepError(f"{what}s must be non-negative integers, got {seed!r}")
    if len(set(seeds)) != len(seeds):
        raise SweepError(f"a {what} is given twice in {seeds}")
    return seeds


def _mistakes(values: Iterable[float]) -> list[float]:
    """``values`` as a list of distinct probabilities, or a :class:`SweepError`."""
    if isinstance(values, str):
        raise SweepError(
            f"teacher_mistakes must be numbers, got the string {values!r}; see parse_mistakes"
        )
    out = list(values)
    if not out:
        raise SweepError("no teacher mistakes given; give probabilities such as 0, 0.1")
    for value in out:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= 1:
            raise SweepError(f"teacher mistakes must be probabilities in [0, 1], got {value!r}")
    out = [float(v) for v in out]
    if len(set(out)) != len(out):
        raise SweepError(f"a teacher mistake probability is given twice in {out}")
    return out


@dataclass(frozen=True)
class _Cell:
    """One workspace and teacher of a sweep: its configuration and directory under ``out``."""

    workspace: int | None
    mistakes: float | None
    config: ExperimentConfig
    dir: str | None

    @property
    def key(self) -> tuple[int | None, float | None]:
        return self.workspace, self.mistakes


def _cells(
    config: ExperimentConfig,
    workspaces: Iterable[int] | None,
    mistakes: Sequence[float] | None = None,
) -> list[_Cell]:
    """The sweep's cells: each workspace, with each of the teacher's ε."""
    cells = [_Cell(w, None, c, d) for w, c, d in _workspaces(config, workspaces)]
    if mistakes is None:
        return cells
    out = []
    for cell in cells:
        for m in mistakes:
            try:
                mine = cell.config.replace(teacher={"mistakes": m})
            except ConfigError as exc:
                raise SweepError(f"teacher mistakes {m:g}: {exc}") from None
            name = f"mistakes-{m:g}"
            out.append(
                _Cell(cell.workspace, m, mine, name if cell.dir is None else f"{cell.dir}/{name}")
            )
    return out


def _workspaces(
    config: ExperimentConfig, workspaces: Iterable[int] | None
) -> list[tuple[int | None, ExperimentConfig, str | None]]:
    """The sweep's workspaces: (seed, configuration, directory under ``out``)."""
    if workspaces is None:
        return [(None, config, None)]
    seeds = _distinct_seeds(
        workspaces,
        "workspace seed",
        "no workspaces given; --workspaces needs a count of at least 1",
    )
    from ilrl.experiments.run import RunError, task_of

    try:
        task = task_of(config)
    except RunError as exc:
        raise SweepError(str(exc)) from None
    if task.random_workspace is None:
        raise SweepError(
            f"the task {task.name!r} of experiment {config.name!r} has no random workspaces "
            f"(its plugin gives no random_workspace); run the sweep without --workspaces"
        )
    cells = []
    for w in seeds:
        try:
            geometry = task.random_workspace(w, config.env)
            cells.append((w, config.replace(env=geometry), f"workspace-{w}"))
        except (ConfigError, ValueError) as exc:
            raise SweepError(
                f"the task {task.name!r} made an invalid workspace for seed {w}: {exc}"
            ) from None
    return cells


_write_text = atomic_write_text


# ------------------------------------------------------------------- table
def _rows(runs: Sequence[SweepRun]) -> list[dict[str, Any]]:
    rows = []
    for run in runs:
        row: dict[str, Any] = {
            "learner": run.learner,
            "seed": run.seed,
            "workspace": run.workspace,
            "teacher_mistakes": run.mistakes,
        }
        summary = run.summary if run.ok and run.summary is not None else {}
        for key, _, _ in METRICS:
            row[key] = summary.get(key)
        rows.append(row)
    return [row for row, run in zip(rows, runs, strict=True) if run.ok]


def sweep_table(
    runs: Sequence[Mapping[str, Any]], learners: Sequence[str] | None = None
) -> list[dict[str, Any]]:
    """Each learner's median and 10th-90th percentile range of each metric across seeds.

    Args:
        runs: One mapping per complete run, with ``learner`` and the keys of
            :data:`METRICS` (a value of ``None``, e.g. no episode after 50,
            leaves that run out of that metric), and optionally
            ``teacher_mistakes`` (the teacher's ε on a sweep's axis), which
            gives each learner one group of rows per ε.
        learners: The learners, in order (default: as they first appear).

    Returns:
        The rows, one per learner (and ε) and metric, with the keys
        ``learner``, ``teacher_mistakes`` (``None`` without that axis),
        ``metric``, ``label``, ``n`` (the runs counted), ``median``, ``p10``,
        ``p90``, ``min``, ``max`` and ``mean`` (``None`` where ``n`` is 0).
        The percentiles are :func:`numpy.percentile`'s, linearly interpolated.
    """
    if learners is None:
        learners = list(dict.fromkeys(r["learner"] for r in runs))
    groups = [
        (learner, m)
        for learner in learners
        for m in dict.fromkeys(
            [r.get("teacher_mistakes") for r in runs if r["learner"] == learner] or [None]
        )
    ]
    table = []
    for learner, m in groups:
        mine = [r for r in runs if r["learner"] == learner and r.get("teacher_mistakes") == m]
        for key, label, _ in METRICS:
            values = np.array([float(r[key]) for r in mine if r.get(key) is not None])
            row: dict[str, Any] = {
                "learner": learner,
                "teacher_mistakes": m,
                "metric": key,
                "label": label,
            }
            row["n"] = int(values.size)
            stats = ("median", "p10", "p90", "min", "max", "mean")
            if values.size:
                p10, median, p90 = np.percentile(values, [10, 50, 90])
                numbers = (median, p10, p90, values.min(), values.max(), values.mean())
                row.update({k: float(v) for k, v in zip(stats, numbers, strict=True)})
            else:
                row.update(dict.fromkeys(stats))
            table.append(row)
    return table


def _fmt(value: float | None, kind: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if kind == "rate":
        return f"{100 * value:.1f}%"
    if kind == "reward":
        return f"{value:.3f}"
    if kind == "seconds":
        return f"{value:.1f}"
    return f"{value:.0f}" if float(value).is_integer() else f"{value:.1f}"


def _plural(n: int, what: str) -> str:
    return f"{n} {what}{'' if n == 1 else 's'}"


def _label(group: tuple[str, float | None]) -> str:
    learner, mistakes = group
    return learner if mistakes is None else f"{learner} (ε = {mistakes:g})"


def _markdown(
    runs: Sequence[SweepRun], table: Sequence[Mapping[str, Any]], title: str | None
) -> str:
    kinds = {key: kind for key, _, kind in METRICS}
    learners = list(dict.fromkeys(r.learner for r in runs))
    groups = list(dict.fromkeys(r.group for r in runs))
    seeds = sorted({r.seed for r in runs})
    header = ["learner", "runs", *(label for _, label, _ in METRICS)]
    lines = [
        f"# Sweep{f' of {title}' if title else ''}: {_plural(len(learners), 'learner')} x "
        f"{_plural(len(seeds), 'seed')}",
        "",
        "Each cell: the median over the complete runs, and in brackets the 10th and 90th "
        "percentiles (wall time: of each run's last session).",
        "",
        "| " + " | ".join(header) + " |",
        "| " + " | ".join(["---"] + ["---:"] * (len(header) - 1)) + " |",
    ]
    for group in groups:
        mine = [r for r in runs if r.group == group]
        cells = [_label(group), f"{sum(r.ok for r in mine)}/{len(mine)}"]
        for row in table:
            if (row["learner"], row.get("teacher_mistakes")) != group:
                continue
            kind = kinds[row["metric"]]
            if row["n"] == 0:
                cells.append("-")
            else:
                cells.append(
                    f"{_fmt(row['median'], kind)} [{_fmt(row['p10'], kind)}, "
                    f"{_fmt(row['p90'], kind)}]"
                )
        lines.append("| " + " | ".join(cells) + " |")
    per_workspace = workspace_rows(runs)
    if len({row["workspace"] for row in per_workspace}) > 1:
        lines += [
            "",
            "## Per workspace",
            "",
            "Teacher requests (median over the complete runs) and collisions (their sum, and "
            "how many runs collided); each workspace's own tables are in workspace-<W>/.",
            "",
            "| workspace | learner | runs | teacher requests | collisions | runs that collided |",
            "| ---: | --- | ---: | ---: | ---: | ---: |",
        ]
        for row in per_workspace:
            lines.append(
                f"| {row['workspace']} | {row['learner']} | {row['runs']} | "
                f"{_fmt(row['teacher_requests'], 'count')} | {_fmt(row['collisions'], 'count')} | "
                f"{_fmt(row['runs_collided'], 'count')} |"
            )
    by_mistakes = mistake_rows(runs)
    if by_mistakes:
        lines += [
            "",
            "## Against the teacher's mistakes",
            "",
            "The scripted teacher errs with probability ε per answer (a flipped judgement, a "
            "preferred other sequence, a careless one). Teacher requests, demonstrations and "
            "autonomous episodes: the median over the complete runs [10th, 90th percentiles]; "
            "own collisions: collisions in the learner's autonomous episodes, their sum and how "
            "many runs had one; all collisions: the sum, the teacher's included.",
            "",
            "| ε | learner | runs | teacher requests | demonstrations | autonomous episodes | "
            "own collisions | runs with own collisions | all collisions | last teacher episode |",
            "| ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
        ]
        for row in by_mistakes:
            spread = [
                "-"
                if row[key] is None
                else f"{_fmt(row[key], 'count')} [{_fmt(row[key + '_p10'], 'count')}, "
                f"{_fmt(row[key + '_p90'], 'count')}]"
                for key in ("teacher_requests", "demonstrations", "autonomous")
            ]
            lines.append(
                f"| {row['teacher_mistakes']:g} | {row['learner']} | {row['runs']} | "
                + " | ".join(spread)
                + f" | {_fmt(row['autonomous_collisions'], 'count')} | "
                f"{_fmt(row['runs_with_own_collisions'], 'count')} | "
                f"{_fmt(row['collisions'], 'count')} | "
                f"{_fmt(row['last_teacher_episode'], 'count')} |"
            )
    failed = [r for r in runs if not r.ok]
    if failed:
        lines += ["", f"{len(failed)} runs are not complete (rerun the sweep to retry them):", ""]
        lines += [
            f"- {r.learner} seed {r.seed}"
            f"{'' if r.workspace is None else f' workspace {r.workspace}'}"
            f"{'' if r.mistakes is None else f' teacher mistakes {r.mistakes:g}'}: "
            f"{r.status}: {r.error}"
            for r in failed
        ]
    return "\n".join(lines) + "\n"


def _complete(runs: Sequence[SweepRun], **attributes: Any) -> list[dict[str, Any]]:
    """The summaries of the complete runs whose attributes have the values given."""
    return [
        r.summary
        for r in runs
        if r.ok and r.summary and all(getattr(r, k) == v for k, v in attributes.items())
    ]


#: The columns of ``mistakes.csv``, the rows of :func:`mistake_rows`.
MISTAKE_FIELDS = (
    "teacher_mistakes",
    "learner",
    "runs",
    "teacher_requests",
    "teacher_requests_p10",
    "teacher_requests_p90",
    "demonstrations",
    "demonstrations_p10",
    "demonstrations_p90",
    "autonomous",
    "autonomous_p10",
    "autonomous_p90",
    "autonomous_collisions",
    "runs_with_own_collisions",
    "collisions",
    "last_teacher_episode",
)


def mistake_rows(runs: Sequence[SweepRun]) -> list[dict[str, Any]]:
    """Each (teacher's ε, learner): the teacher's burden and the learner's own collisions.

    Returns:
        One row per ε and learner, over every workspace and seed (none for a
        sweep without the ``teacher_mistakes`` axis), with the keys of
        :data:`MISTAKE_FIELDS`: ``runs`` (the complete ones); the median and
        10th and 90th percentiles of ``teacher_requests``,
        ``demonstrations`` and ``autonomous`` (episodes); the sum of
        ``autonomous_collisions`` (the learner's own), the number of runs
        with one (``runs_with_own_collisions``), the sum of all
        ``collisions``, and the median ``last_teacher_episode``. A value is
        ``None`` where no run has it (a summary from before it was counted).
    """
    rows = []
    mistakes = list(dict.fromkeys(r.mistakes for r in runs if r.mistakes is not None))
    learners = list(dict.fromkeys(r.learner for r in runs))
    for m in mistakes:
        for learner in learners:
            mine = _complete(runs, mistakes=m, learner=learner)
            row: dict[str, Any] = {"teacher_mistakes": m, "learner": learner, "runs": len(mine)}
            for key in ("teacher_requests", "demonstrations", "autonomous"):
                values = [float(s[key]) for s in mine if s.get(key) is not None]
                p10, median, p90 = np.percentile(values, [10, 50, 90]) if values else [None] * 3
                row.update({key: median, f"{key}_p10": p10, f"{key}_p90": p90})
            own = [int(s["autonomous_collisions"]) for s in mine if "autonomous_collisions" in s]
            row["autonomous_collisions"] = sum(own) if own else None
            row["runs_with_own_collisions"] = sum(c > 0 for c in own) if own else None
            row["collisions"] = sum(int(s["collisions"]) for s in mine)
            last = [float(s["last_teacher_episode"] or 0) for s in mine]
            row["last_teacher_episode"] = float(np.median(last)) if last else None
            rows.append({k: float(v) if isinstance(v, np.floating) else v for k, v in row.items()})
    return rows


def workspace_rows(runs: Sequence[SweepRun]) -> list[dict[str, Any]]:
    """Each (workspace, learner)'s median teacher requests and summed collisions.

    Returns:
        One row per workspace and learner (none for a sweep without random
        workspaces), with ``workspace``, ``learner`` (with the teacher's ε on
        that axis, e.g. ``ilrl (ε = 0.1)``), ``runs`` (complete ones),
        ``teacher_requests`` (the median, ``None`` without runs),
        ``collisions`` (the sum) and ``runs_collided``.
    """
    rows = []
    workspaces = list(dict.fromkeys(r.workspace for r in runs if r.workspace is not None))
    groups = list(dict.fromkeys(r.group for r in runs))
    for workspace in workspaces:
        for group in groups:
            mine = _complete(runs, workspace=workspace, group=group)
            requests = [float(s["teacher_requests"]) for s in mine]
            collisions = [int(s["collisions"]) for s in mine]
            rows.append(
                {
                    "workspace": workspace,
                    "learner": _label(group),
                    "runs": len(mine),
                    "teacher_requests": float(np.median(requests)) if requests else None,
                    "collisions": sum(collisions),
                    "runs_collided": sum(c > 0 for c in collisions),
                }
            )
    return rows


def _csv_text(rows: Sequence[Mapping[str, Any]], fields: Sequence[str]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(fields), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: "" if row.get(k) is None else row[k] for k in fields})
    return buffer.getvalue()


def write_table(
    out: Path,
    runs: Sequence[SweepRun],
    table: Sequence[Mapping[str, Any]],
    *,
    title: str | None = None,
    figure: bool = True,
) -> tuple[list[Path], str | None]:
    """Write ``runs.csv``, ``sweep.csv``, ``sweep.md`` and (with matplotlib) ``sweep.png``.

    With random workspaces, also ``workspaces.csv`` (:func:`workspace_rows`);
    with the teacher's mistakes as an axis, ``mistakes.csv`` (:func:`mistake_rows`).

    Args:
        out: The sweep's directory.
        runs: Every run of the sweep.
        table: The rows of :func:`sweep_table`.
        title: What the sweep is, for the heading of ``sweep.md``.
        figure: Draw ``sweep.png``.

    Returns:
        The files written, and why the figure was skipped (``None`` if drawn).
    """
    keys = [key for key, _, _ in METRICS]
    run_rows = []
    for run in runs:
        summary = run.summary or {}
        run_rows.append(
            {
                "workspace": run.workspace,
                "teacher_mistakes": run.mistakes,
                "autonomous": summary.get("autonomous"),
                "autonomous_collisions": summary.get("autonomous_collisions"),
                "learner": run.learner,
                "seed": run.seed,
                "status": run.status,
                "error": run.error,
                "episodes": summary.get("episodes"),
                **{key: summary.get(key) for key in keys},
                "failures": summary.get("failures"),
                "dir": str(run.out.relative_to(out)) if run.out.is_relative_to(out) else run.out,
            }
        )
    run_fields = ["learner", "seed", "status", "error", "episodes", *keys, "failures", "dir"]
    stat_fields = ["learner", "metric", "n", "median", "p10", "p90", "min", "max", "mean"]
    per_workspace = workspace_rows(runs)
    by_mistakes = mistake_rows(runs)
    if by_mistakes:
        run_fields[1:1] = ["teacher_mistakes"]
        run_fields[-2:-2] = ["autonomous", "autonomous_collisions"]
        stat_fields.insert(1, "teacher_mistakes")
    if any(run.workspace is not None for run in runs):
        run_fields.insert(0, "workspace")
    files = [
        _write_text(out / RUNS_CSV, _csv_text(run_rows, run_fields)),
        _write_text(out / TABLE_CSV, _csv_text(table, stat_fields)),
        _write_text(out / TABLE_MD, _markdown(runs, table, title)),
    ]
    if by_mistakes:
        files.append(_write_text(out / MISTAKES_CSV, _csv_text(by_mistakes, MISTAKE_FIELDS)))
    several = len({row["workspace"] for row in per_workspace}) > 1
    if several:
        fields = ["workspace", "learner", "runs", "teacher_requests", "collisions", "runs_collided"]
        files.append(_write_text(out / WORKSPACES_CSV, _csv_text(per_workspace, fields)))
    skipped = None
    if not figure:
        return files, "not asked for"
    try:
        from ilrl.experiments.figures import save_figure

        files.append(save_figure(plot_sweep(runs), out / FIGURE))
        if several:
            files.append(save_figure(plot_workspaces(per_workspace), out / WORKSPACES_FIGURE))
    except ImportError as exc:
        skipped = str(exc)
    return files, skipped


def plot_workspaces(rows: Sequence[Mapping[str, Any]]) -> Figure:
    """Per random workspace: each learner's median teacher requests and its collisions.

    Args:
        rows: The rows of :func:`workspace_rows`.

    Raises:
        ImportError: Without matplotlib (``pip install 'ilrl[plot]'``).
    """
    try:
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise ImportError(
            "the sweep's figure needs matplotlib, the optional 'plot' extra: "
            "pip install 'ilrl[plot]'"
        ) from exc
    workspaces = list(dict.fromkeys(row["workspace"] for row in rows))
    learners = list(dict.fromkeys(row["learner"] for row in rows))
    fig = Figure(figsize=(max(6.0, 0.16 * len(workspaces) + 2), 4.8), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    x = np.arange(len(workspaces))
    width = 0.8 / len(learners)
    for i, learner in enumerate(learners):
        mine = {row["workspace"]: row for row in rows if row["learner"] == learner}
        requests = [mine[w]["teacher_requests"] if w in mine else None for w in workspaces]
        collisions = [mine[w]["collisions"] if w in mine else 0 for w in workspaces]
        values = np.array([np.nan if r is None else r for r in requests], dtype=float)
        top.plot(x, values, "o", ms=3.5, color=f"C{i}", label=learner)
        bottom.bar(x + (i - (len(learners) - 1) / 2) * width, collisions, width, color=f"C{i}")
    top.set_ylabel("teacher requests\n(median of the seeds)")
    top.set_ylim(bottom=0)
    top.grid(axis="y", alpha=0.3)
    top.legend(loc="best", fontsize=8)
    bottom.set_ylabel("collisions\n(sum over the seeds)")
    bottom.grid(axis="y", alpha=0.3)
    # Counts: whole-number ticks from 0, and words where a bar of 0 shows nothing.
    most = max((row["collisions"] for row in rows), default=0)
    bottom.set_ylim(0, max(1, most) * 1.1)
    bottom.yaxis.get_major_locator().set_params(integer=True)
    if most == 0:
        bottom.text(
            0.5,
            0.5,
            "no collision in any workspace",
            transform=bottom.transAxes,
            ha="center",
            va="center",
            color="0.3",
        )
    step = max(1, len(workspaces) // 12)
    bottom.set_xticks(x[::step], [str(w) for w in workspaces[::step]])
    bottom.set_xlabel("random workspace (seed)")
    return fig


def plot_sweep(runs: Sequence[SweepRun]) -> Figure:
    """Teacher requests and collisions per learner, one point per seed, median as a bar.

    Raises:
        ImportError: Without matplotlib (``pip install 'ilrl[plot]'``).
    """
    try:
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise ImportError(
            "the sweep's figure needs matplotlib, the optional 'plot' extra: "
            "pip install 'ilrl[plot]'"
        ) from exc
    groups = list(dict.fromkeys(r.group for r in runs))
    fig = Figure(figsize=(4 + 1.2 * len(groups), 3.6), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, key, label in zip(
        axes, ("teacher_requests", "collisions"), ("teacher requests", "collisions"), strict=True
    ):
        for i, group in enumerate(groups):
            values = np.array(
                [
                    float(r.summary[key])
                    for r in runs
                    if r.group == group and r.ok and r.summary is not None
                ]
            )
            if not values.size:
                continue
            # A fixed spread (not random jitter), so that the figure is reproducible.
            offsets = np.linspace(-0.25, 0.25, values.size) if values.size > 1 else np.zeros(1)
            ax.scatter(i + offsets, values, s=14, alpha=0.7, color=f"C{i}", linewidths=0)
            ax.hlines(np.median(values), i - 0.35, i + 0.35, color="black", linewidth=1.5)
        ax.set_xticks(range(len(groups)), [_label(g) for g in groups], rotation=20)
        ax.set_ylabel(f"{label} per run")
        ax.set_title(label)
        ax.set_ylim(bottom=-0.5)
        ax.grid(axis="y", alpha=0.3)
    return fig
