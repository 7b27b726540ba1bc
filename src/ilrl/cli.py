r"""The ``ilrl`` command line.

``ilrl run EXPERIMENT``
    Run one of the paper's experiments (``single-box`` or ``stack``) with a
    teacher, committing every episode to ``DIR/experience.sqlite``, and write
    ``episodes.csv``, ``summary.json`` and Figs. 2, 5 and 6 into ``DIR``
    (:mod:`ilrl.experiments.run`)::

        ilrl run stack --episodes 150 --seed 0 --out runs/stack-seed0
        ilrl run stack --episodes 150 --seed 0 --out runs/stack-seed0 --resume
        ilrl run single-box --config my.toml --teacher terminal

    Options: ``--episodes N`` (default: the experiment's, 60 for
    ``single-box`` and 150 for ``stack``), ``--seed S`` (default 0), ``--out
    DIR`` (default ``runs/EXPERIMENT-seedS``), ``--config FILE.toml``
    (:mod:`ilrl.experiments.config`), ``--resume`` (continue the run in
    ``DIR``; without ``--config`` it keeps the stored settings), ``--force``
    (replace a run in ``DIR``), ``--teacher scripted|terminal|web`` (``web``:
    a teaching console in the browser, at the URL it prints, with ``--host``
    and ``--port``, see docs "Teaching from the browser"), ``--gui`` (the
    simulator's own window), ``--learner
    ilrl|paper|always-demo|pure-rl|confidence`` (default ``ilrl``; ``paper``
    is the paper's method, ``[learner] preset = "paper"``; the others are
    the baselines of :mod:`ilrl.baselines`), ``--teacher-mistakes EPS`` (the
    scripted teacher errs in a fraction EPS of its answers) and
    ``--teacher-approves any|own-plan`` (``own-plan``: it approves only the
    sequence it would show; both set the ``[teacher]`` table of
    :mod:`ilrl.experiments.config`), ``--quiet`` (no progress bar and no
    report), ``--no-figures``.

``ilrl sweep EXPERIMENT --seeds 0-19 --out DIR``
    Run every learner on every seed in parallel, each run into
    ``DIR/<learner>/seed-<S>/``, and write the median and 10th-90th
    percentile range of each metric across seeds (``sweep.md``,
    ``sweep.csv``), one row per run (``runs.csv``) and ``sweep.png``
    (:mod:`ilrl.experiments.sweep`)::

        ilrl sweep stack --seeds 0-19 --workers 2 --out sweeps/stack
        ilrl sweep stack --seeds 0,3,5-7 --learners ilrl,pure-rl --out sweeps/stack
        ilrl sweep stack --seeds 0-99 --backend ray --ray-address auto --out /shared/stack
        ilrl sweep single-box --seeds 0-3 --learners ilrl --teacher-mistakes 0,0.1 --out sw/eps

    Rerunning the same command skips the finished runs and resumes the
    others. Options: ``--learners A,B`` (default: all five, e.g.
    ``ilrl,paper,pure-rl``), ``--episodes N``,
    ``--config FILE.toml``, ``--workers K`` (default: the number of CPUs),
    ``--backend local|ray``, ``--ray-address ADDR``, ``--workspaces K`` and
    ``--first-workspace W`` (random workspaces), ``--teacher-mistakes
    0,0.05,0.1`` (an axis: every learner and seed with the scripted teacher
    erring with each probability, into ``DIR/mistakes-<ε>/``, and a section
    of ``sweep.md`` against ε), ``--teacher-approves any|own-plan``,
    ``--force`` (use a ``DIR`` that holds another sweep), ``--figures`` (draw
    each run's figures), ``--quiet``. Exit status 1 if a run failed or crashed (the
    report names them; rerun to retry).

``ilrl policy-map DIR``
    Draw Fig. 3 of a run: for a fixed start and a grid of targets, the
    strategy the learner would choose after 10, 20, 30 and 60 episodes
    (:mod:`ilrl.experiments.policy_map`); writes ``DIR/fig3_policy_map.png``
    and ``DIR/policy_map.json``. Options: ``--start X Y``, ``--grid N`` (2 to 40),
    ``--after K [K ...]``, ``--boxes N``, ``--out FILE.png``.

``ilrl replay DIR --episode N --out ep.gif``
    Re-simulate episode ``N`` of a run bit for bit (an error if it differs
    from the store) and write its animation, a GIF or an MP4
    (:mod:`ilrl.experiments.replay`).

``ilrl tasks``
    The installed task plugins, their experiments, teachers and ``[env]``
    keys, and the learner presets (``[learner] preset``).

``ilrl check-task NAME``
    Check that a task plugin keeps the task contract
    (:func:`ilrl.tasks.check_task`): one line per problem, naming what to
    fix; exit status 1 if there is one.

``ilrl demo [EXPERIMENT]``
    A short demonstration of the sequence machinery, on an experiment's
    action space and its teacher's plan (default ``single-box``).

Exit status (:data:`EXIT_CODES`):

- 0: success (the run holds every requested episode);
- 1: a run crashed in an episode (the message names it; the committed
  episodes and the outputs are kept), or runs of a sweep failed;
- 2: a bad argument, a bad configuration file, a refused overwrite, a
  directory another ilrl process is writing to, or a store that cannot be
  resumed or replayed (the message names the file, table and key, or the
  store and episode);
- 3: the terminal teacher quit or its input ended before the last episode
  (the outputs are written; ``--resume`` continues);
- 130: interrupted with Ctrl-C, 143: stopped with SIGTERM (the committed
  episodes are kept and the outputs written; ``--resume``, or the same
  sweep, continues).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["EXIT_CODES", "build_parser", "main"]

#: What each exit status of ``ilrl`` means.
EXIT_CODES = {
    0: "success",
    1: "a run crashed (or runs of a sweep failed)",
    2: "a bad argument, configuration, directory or store",
    3: "the teacher quit before the last episode (resumable)",
    130: "interrupted with Ctrl-C (resumable)",
    143: "stopped with SIGTERM (resumable)",
}
_EPILOG = "exit status: " + "; ".join(f"{code} {what}" for code, what in EXIT_CODES.items())

#: The names of :data:`ilrl.baselines.LEARNERS`, without importing torch to build the parser.
_LEARNERS = ("ilrl", "paper", "always-demo", "pure-rl", "confidence")


def _demo(args: argparse.Namespace) -> int:
    from ilrl.experiments.config import ConfigError, default_config
    from ilrl.experiments.run import make_env, task_of
    from ilrl.tasks.base import TeacherRequest
    from ilrl.tasks.contract import action_space_of

    try:
        config = default_config(args.experiment).replace(learner={"max_length": args.max_length})
    except ConfigError as exc:
        return _fail("ilrl demo", str(exc))
    task = task_of(config)
    env = make_env(config)
    try:
        space = action_space_of(env)
        env.reset(seed=0)
        segmenter = task.make_segmenter()
        teacher = task.make_teacher(TeacherRequest(task.teachers[0], env, segmenter, seed=0))
        demo = teacher.demonstrate(env)
        seq = demo.intended if demo.intended is not None else segmenter.segment(demo.trajectory)
    finally:
        env.close()
    print(
        f"action space: {len(space.primitives)} primitives, {len(space.references)} "
        f"reference points, max_length={space.max_length}"
    )
    print(f"sequence:   {seq} (the {args.experiment} teacher's plan for its task of seed 0)")
    print(f"encoding:   {space.encode(seq)[0].long().tolist()}")
    neighbours = space.neighbors(seq)
    print(f"one-edit neighbourhood: {len(neighbours)} sequences, e.g. {neighbours[0]}")
    return 0


def _int_at_least(low: int, what: str):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a {what} integer, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"expected a {what} integer, got {value}")
        return value

    return parse


_positive = _int_at_least(1, "positive")
_non_negative = _int_at_least(0, "non-negative")


def _port(text: str) -> int:
    value = _non_negative(text)
    if value > 65535:
        raise argparse.ArgumentTypeError(f"expected a port in 0..65535, got {value}")
    return value


def _episodes(text: str) -> int:
    from ilrl.experiments.config import MAX_EPISODES

    value = _positive(text)
    if value > MAX_EPISODES:
        raise argparse.ArgumentTypeError(f"at most {MAX_EPISODES} episodes, got {value}")
    return value


def _directory(text: str) -> Path:
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path; give a directory, e.g. runs/my-run")
    return _path(text)


def _path(text: str) -> Path:
    """A path argument the file system can name (each name within its limit, no NUL)."""
    from ilrl.files import check_path

    try:
        return check_path(text, "the path")
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _unit(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {text!r}") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {value:g}")
    return value


def _mistakes(text: str) -> list[float]:
    from ilrl.experiments.sweep import parse_mistakes

    try:
        return parse_mistakes(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _with_teacher(config: Any, args: argparse.Namespace, mistakes: bool = True) -> Any:
    """``config`` (a configuration or an experiment's name) with the ``--teacher-*`` options.

    Raises:
        ConfigError: For an unknown experiment.
    """
    from ilrl.experiments.config import default_config

    changes: dict[str, Any] = {}
    if mistakes and args.teacher_mistakes is not None:
        changes["mistakes"] = args.teacher_mistakes
    if args.teacher_approves is not None:
        changes["approves"] = args.teacher_approves
    if not changes:
        return config
    base = default_config(config) if isinstance(config, str) else config
    return base.replace(teacher=changes)


def _wildcard(host: str) -> bool:
    return host.strip("[]") in ("", "0.0.0.0", "::")


def _loopback(host: str) -> bool:
    """Whether ``host`` is this machine only (``localhost``, ``127.x.x.x``, ``::1``).

    A host name other than ``localhost`` counts as reachable from elsewhere:
    what it resolves to is the network's business, not the flag's.
    """
    import ipaddress

    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def _fail(prog: str, message: str) -> int:
    print(f"{prog}: error: {message}", file=sys.stderr)
    return 2


def _seconds(s: float) -> str:
    return f"{s:.1f} s" if s < 600 else f"{s / 60:.1f} min"


def _resumed(result: Any) -> str:
    if not result.resumed_at:
        return ""
    if not result.episodes_run:
        return " (resumed: already complete, nothing to run)"
    return f" (resumed at episode {result.resumed_at})"


def _report(result: Any, quiet: bool) -> None:
    if quiet:
        return
    s = result.summary
    rate = s["success_rate_after_50"]
    mean = s["mean_reward_last_50"]
    learner = "" if s.get("learner", "ilrl") == "ilrl" else f", learner {s['learner']}"
    lines = [
        f"{s['experiment']}, seed {s['seed']}{learner}: {s['episodes']} episodes in {result.out}"
        + _resumed(result),
        f"  teacher requests {s['teacher_requests']} (first 50: "
        f"{s['teacher_requests_first_50']}), demonstrations {s['demonstrations']}, "
        f"accepted proposals {s['accepted_proposals']}, collisions {s['collisions']}, "
        f"failures {s['failures']}",
        f"  last teacher request in episode {s['last_teacher_episode']}, last demonstration in "
        f"episode {s['last_demonstration_episode']}",
        f"  mean reward of the last 50 episodes "
        f"{'-' if mean is None else f'{mean:.3f}'}, success rate after episode 50 "
        f"{'-' if rate is None else f'{100 * rate:.1f}%'}",
    ]
    t = s["time_breakdown_s"]
    parts = ", ".join(f"{k} {_seconds(v)}" for k, v in t.items())
    lines.append(f"wall time {_seconds(s['wall_time_s'])}: {parts}")
    if result.files:
        lines.append("wrote " + ", ".join(p.name for p in result.files))
    else:
        lines.append("nothing written: the outputs are those of the finished run")
    if "figures_skipped" in s:
        lines.append(f"figures skipped: {s['figures_skipped']}")
    print("\n".join(lines))


def _run(args: argparse.Namespace) -> int:
    prog = "ilrl run"
    from ilrl.experiments.config import ConfigError, load_config
    from ilrl.experiments.run import RunCrash, RunError, run_experiment
    from ilrl.store import StoreError

    out = args.out if args.out is not None else Path("runs") / f"{args.experiment}-seed{args.seed}"
    if args.config is not None:
        try:
            config: Any = load_config(args.config, args.experiment)
        except (ConfigError, FileNotFoundError, ModuleNotFoundError) as exc:
            return _fail(prog, f"bad --config: {exc}")
    else:
        config = args.experiment
    try:
        config = _with_teacher(config, args)
    except ConfigError as exc:
        return _fail(prog, str(exc))
    options: dict[str, Any] = {}
    if args.host is not None:
        options["host"] = args.host
    if args.port is not None:
        options["port"] = args.port
    if (options or args.public) and args.teacher != "web":
        named = "--host and --port are" if options else "--public is"
        return _fail(prog, f"{named} for --teacher web")
    if args.host is not None and not _loopback(args.host):
        where = "every network interface" if _wildcard(args.host) else f"{args.host!r}"
        if not args.public:
            return _fail(
                prog,
                f"--host {args.host!r} makes the teaching console reachable on {where}: "
                f"whoever gets its URL can teach the run, over plain HTTP; add --public if "
                f"you mean it, or leave --host out (127.0.0.1) and tunnel with ssh -L",
            )
        print(
            f"{prog}: warning: --public: the teaching console listens on {where}; whoever "
            f"gets its URL can teach this run, and its traffic is plain HTTP (unencrypted)",
            file=sys.stderr,
        )
    if args.gui and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return _fail(
            prog,
            "--gui opens the simulator's window, but there is no display (DISPLAY and "
            "WAYLAND_DISPLAY are unset); run it on a desktop, or with X forwarding (ssh -X)",
        )
    try:
        result = run_experiment(
            config,
            out,
            seed=args.seed,
            episodes=args.episodes,
            resume=args.resume,
            force=args.force,
            teacher=args.teacher,
            learner=args.learner,
            progress=not args.quiet,
            figures=not args.no_figures,
            teacher_options=options,
            gui=args.gui,
        )
    except RunCrash as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 1
    except (RunError, StoreError) as exc:
        return _fail(prog, str(exc))
    _report(result, args.quiet)
    if result.interrupted:
        total = result.summary.get("requested_episodes")
        print(
            f"stopped ({result.interrupted}) after episode {result.summary['episodes']}; "
            f"continue with: {_resume_command(args, out, total)}",
            file=sys.stderr,
        )
        return {"interrupted": 130, "terminated": 143}.get(result.interrupted, 3)
    return 0


def _resume_command(args: argparse.Namespace, out: Path, total: Any) -> str:
    import shlex

    words = ["ilrl", "run", args.experiment, "--seed", str(args.seed), "--out", str(out)]
    if isinstance(total, int):
        words += ["--episodes", str(total)]
    words.append("--resume")
    if args.teacher != "scripted":
        words += ["--teacher", args.teacher]
    for option in ("host", "port"):
        if getattr(args, option, None) is not None:
            words += [f"--{option}", str(getattr(args, option))]
    if getattr(args, "public", False):
        words.append("--public")
    if args.learner != "ilrl":
        words += ["--learner", args.learner]
    return shlex.join(words)


def _seeds(text: str) -> list[int]:
    from ilrl.experiments.sweep import parse_seeds

    try:
        return parse_seeds(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _learners(text: str) -> list[str]:
    from ilrl.experiments.sweep import parse_learners

    try:
        return parse_learners(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _sweep(args: argparse.Namespace) -> int:
    prog = "ilrl sweep"
    from ilrl.experiments.config import ConfigError, load_config
    from ilrl.experiments.sweep import SweepError, run_sweep

    if args.config is not None:
        try:
            config: Any = load_config(args.config, args.experiment)
        except (ConfigError, FileNotFoundError, ModuleNotFoundError) as exc:
            return _fail(prog, f"bad --config: {exc}")
    else:
        config = args.experiment
    try:
        config = _with_teacher(config, args, mistakes=False)
    except ConfigError as exc:
        return _fail(prog, str(exc))
    try:
        result = run_sweep(
            config,
            args.out,
            seeds=args.seeds,
            learners=args.learners,
            episodes=args.episodes,
            workers=args.workers,
            backend=args.backend,
            ray_address=args.ray_address,
            force=args.force,
            figures=args.figures,
            progress=not args.quiet,
            workspaces=None
            if args.workspaces is None
            else range(args.first_workspace, args.first_workspace + args.workspaces),
            teacher_mistakes=args.teacher_mistakes,
        )
    except (SweepError, ImportError) as exc:
        return _fail(prog, str(exc))
    failed = result.failed
    if not args.quiet:
        print((result.out / "sweep.md").read_text(), end="")
        n = len(result.runs)
        print(
            f"sweep of {n} runs: {n - len(result.skipped) - len(failed)} run, "
            f"{len(result.skipped)} already complete, {len(failed)} not complete; "
            f"wall time {_seconds(result.wall_time_s)}"
        )
        print("wrote " + ", ".join(p.name for p in result.files) + f" in {result.out}")
        if result.figure_skipped:
            print(f"figure skipped: {result.figure_skipped}")
    if failed:
        for run in failed:
            print(
                f"{prog}: {run.learner} seed {run.seed}: {run.status}: {run.error}", file=sys.stderr
            )
        print(f"{prog}: rerun the same command to retry (resume) these runs", file=sys.stderr)
    if result.interrupted:
        return 130
    return 1 if failed else 0


def _policy_map(args: argparse.Namespace) -> int:
    prog = "ilrl policy-map"
    from ilrl.experiments.figures import POLICY_MAP, POLICY_MAP_DATA
    from ilrl.experiments.policy_map import policy_map
    from ilrl.experiments.run import RunError, stored_config
    from ilrl.files import atomic_write_text
    from ilrl.store import STORE_FILENAME, ExperienceStore, StoreError

    run_dir = Path(args.dir)
    store_path = run_dir / STORE_FILENAME if run_dir.is_dir() else run_dir
    if not store_path.exists():
        return _fail(prog, f"no experience store at {store_path}; give the directory of a run")
    try:
        with ExperienceStore.open(store_path, read_only=True) as store:
            config, _ = stored_config(store)
            pmap = policy_map(
                store, start=args.start, grid=args.grid, after=args.after, n_boxes=args.boxes
            )
    except (StoreError, RunError, ValueError) as exc:
        return _fail(prog, str(exc))
    dropped = sorted(set(args.after) - set(pmap.after))
    png = Path(args.out) if args.out is not None else store_path.parent / POLICY_MAP
    if not png.parent.is_dir():
        return _fail(prog, f"--out {png}: the directory {png.parent} does not exist; create it")
    if png.is_dir():
        return _fail(prog, f"--out {png} is a directory; give a file name, e.g. {png / POLICY_MAP}")
    try:
        from ilrl.plotting import save_figure

        save_figure(pmap.figure(config.env), png)
    except ImportError as exc:
        return _fail(prog, str(exc))
    data = png.with_name(POLICY_MAP_DATA) if args.out is None else png.with_suffix(".json")
    atomic_write_text(data, json.dumps(pmap.to_dict(), indent=1) + "\n")
    if not args.quiet:
        if dropped:
            print(
                f"the run holds {pmap.episodes} episodes: "
                f"no stage after {', '.join(map(str, dropped))}"
            )
        for k in pmap.after:
            st = pmap.strategies[k]
            counts = ", ".join(f"{name} {st.count(name)}" for name in sorted(set(st)))
            n_demos = pmap.demonstrations[k]
            plural = "" if n_demos == 1 else "s"
            print(f"after {k} episodes ({n_demos} demonstration{plural}): {counts}")
        print(f"{len(pmap.targets)} targets ({len(pmap.skipped)} inadmissible left out)")
        print(f"wrote {png} and {data}")
    return 0


def _replay(args: argparse.Namespace) -> int:
    prog = "ilrl replay"
    from ilrl.experiments.replay import ReplayError, replay_episode

    try:
        result = replay_episode(args.dir, args.episode, args.out)
    except (ReplayError, ImportError) as exc:
        return _fail(prog, str(exc))
    if not args.quiet:
        print(
            f"episode {result.episode}: executed {result.executed}: {result.outcome}; replayed "
            f"bit for bit; wrote {result.path} ({result.frames} frames)"
        )
    return 0


_EXPERIMENT_HELP = (
    "an installed task's experiment, e.g. the tabletop's single-box (one box) or stack (up to "
    "three boxes); `ilrl tasks` lists them all"
)


def _experiment(text: str) -> str:
    from ilrl.tasks.registry import TaskError, find_experiment

    try:
        find_experiment(text)
    except TaskError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def _tasks(args: argparse.Namespace) -> int:
    from ilrl.learner import PRESETS
    from ilrl.tasks.registry import broken_tasks, installed_tasks

    tasks = installed_tasks()
    for task in tasks.values():
        print(f"{task.name}: {task.description}")
        print(f"  teachers: {', '.join(task.teacher_kinds)}; [env] keys: ", end="")
        print(", ".join(task.env_table.model_fields))
        for e in task.experiments:
            print(f"  ilrl run {e.name:<14} {e.episodes:>4} episodes  {e.description}")
    presets = ", ".join(f"{n} (ilrl run X --learner {n})" if n != "ilrl" else n for n in PRESETS)
    print(f"learner presets ([learner] preset = NAME): {presets}")
    for name, why in broken_tasks().items():
        print(f"{name}: not usable: {why}", file=sys.stderr)
    if not tasks:
        print("no task plugins are installed", file=sys.stderr)
        return 1
    return 0


def _check_task(args: argparse.Namespace) -> int:
    prog = "ilrl check-task"
    from ilrl.tasks import check_task
    from ilrl.tasks.check import CHECKS
    from ilrl.tasks.registry import TaskError, broken_tasks, find_experiment, installed_tasks

    tasks = installed_tasks()
    name = args.name
    if name not in tasks:
        if name in broken_tasks():
            return _fail(prog, f"task {name!r} is installed but not usable: {broken_tasks()[name]}")
        try:
            task, _ = find_experiment(name)  # an experiment's name stands for its task
        except TaskError:
            known = ", ".join(tasks) or "none"
            return _fail(prog, f"no task or experiment {name!r}; installed tasks: {known}")
    else:
        task = tasks[name]
    report = check_task(task)
    for problem in report.problems:
        print(f"{task.name}: {problem}")
    if report.skipped:
        print(f"{task.name}: not checked, as they need what failed: {', '.join(report.skipped)}")
    if report.ok:
        print(f"{task.name}: passes the {len(CHECKS)} checks ({', '.join(CHECKS)})")
        return 0
    n = len(report.problems)
    print(f"{task.name}: {n} problem{'s' if n != 1 else ''}", file=sys.stderr)
    return 1


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``ilrl`` command."""
    parser = argparse.ArgumentParser(
        prog="ilrl",
        description="Learn sequences of motion primitives from demonstrations and own experience.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser(
        "run",
        help="run an installed task's experiment",
        description="Run an experiment with a teacher; every episode is committed to "
        "DIR/experience.sqlite, and episodes.csv, summary.json and the figures are written "
        "at the end.",
        epilog=_EPILOG,
    )
    run.add_argument("experiment", type=_experiment, metavar="EXPERIMENT", help=_EXPERIMENT_HELP)
    run.add_argument(
        "--episodes",
        type=_episodes,
        default=None,
        metavar="N",
        help="episodes in all (default: the experiment's, e.g. single-box 60, stack 150)",
    )
    run.add_argument("--seed", type=_non_negative, default=0, metavar="S", help="default 0")
    run.add_argument(
        "--out",
        type=_directory,
        default=None,
        metavar="DIR",
        help="the run's directory (default runs/EXPERIMENT-seedS)",
    )
    run.add_argument(
        "--config",
        type=_path,
        default=None,
        metavar="FILE.toml",
        help="[env], [learner] and [teacher] settings",
    )
    run.add_argument(
        "--resume",
        action="store_true",
        help="continue the run stored in DIR (without --config: with its stored settings)",
    )
    run.add_argument("--force", action="store_true", help="replace a run already in DIR")
    run.add_argument(
        "--teacher",
        default="scripted",
        metavar="KIND",
        help="scripted (default), web (the browser console, every task) or another of the "
        "task's teachers (tabletop: terminal)",
    )
    run.add_argument(
        "--host",
        default=None,
        metavar="ADDR",
        help="--teacher web: the address the console listens on (default 127.0.0.1: this "
        "machine only; any other needs --public)",
    )
    run.add_argument(
        "--public",
        action="store_true",
        help="--teacher web: allow a --host that other machines reach (0.0.0.0, '', an "
        "interface's address); the URL's token is then all that guards the run",
    )
    run.add_argument(
        "--port",
        type=_port,
        default=None,
        metavar="PORT",
        help="--teacher web: its port (default 8000; 0 picks a free one)",
    )
    run.add_argument(
        "--gui", action="store_true", help="watch the robot in the simulator's own window"
    )
    run.add_argument(
        "--learner",
        choices=_LEARNERS,
        default="ilrl",
        help='ilrl (default), paper (the paper\'s method: [learner] preset = "paper") or a '
        "baseline (ilrl.baselines)",
    )
    run.add_argument(
        "--teacher-mistakes",
        type=_unit,
        default=None,
        metavar="EPS",
        help="the scripted teacher errs in a fraction EPS of its answers: a flipped judgement, "
        "another working sequence or a careless one ([teacher] mistakes; default 0)",
    )
    run.add_argument(
        "--teacher-approves",
        choices=("any", "own-plan"),
        default=None,
        help="the scripted teacher approves any sequence that works (default) or only its own "
        "plan ([teacher] approves)",
    )
    run.add_argument("--quiet", action="store_true", help="no progress bar, no report")
    run.add_argument("--no-figures", action="store_true", help="do not draw the figures")
    run.set_defaults(func=_run)

    sw = sub.add_parser(
        "sweep",
        help="run ilrl and the baselines on many seeds, and tabulate the results",
        description="Run every learner on every seed in parallel, each run into "
        "DIR/<learner>/seed-<S>/, and write the median and 10th-90th percentile range of each "
        "metric across seeds (sweep.md, sweep.csv), runs.csv and sweep.png. Rerunning the same "
        "command skips the finished runs and resumes the others.",
        epilog=_EPILOG,
    )
    sw.add_argument("experiment", type=_experiment, metavar="EXPERIMENT", help=_EXPERIMENT_HELP)
    sw.add_argument(
        "--seeds", type=_seeds, required=True, metavar="SEEDS", help="e.g. 0-19 or 0,3,5-7"
    )
    sw.add_argument(
        "--out", type=_directory, required=True, metavar="DIR", help="the sweep's directory"
    )
    sw.add_argument(
        "--learners",
        type=_learners,
        default=None,
        metavar="A,B",
        help=f"comma-separated, of {','.join(_LEARNERS)} (default: all)",
    )
    sw.add_argument(
        "--episodes",
        type=_episodes,
        default=None,
        metavar="N",
        help="episodes per run (default: the experiment's)",
    )
    sw.add_argument(
        "--config",
        type=_path,
        default=None,
        metavar="FILE.toml",
        help="[env], [learner] and [teacher] settings",
    )
    sw.add_argument(
        "--workers",
        type=_positive,
        default=None,
        metavar="K",
        help="runs at once (default: the number of CPUs; with ray: as many as the cluster takes)",
    )
    sw.add_argument("--backend", choices=("local", "ray"), default="local")
    sw.add_argument(
        "--ray-address",
        default=None,
        metavar="ADDR",
        help="the Ray cluster (default: a local Ray instance); needs --backend ray",
    )
    sw.add_argument(
        "--workspaces",
        type=_positive,
        default=None,
        metavar="K",
        help="run every learner and seed on K random workspaces of the task, each into "
        "DIR/workspace-<W>/ (default: the experiment's own workspace)",
    )
    sw.add_argument(
        "--first-workspace",
        type=_non_negative,
        default=1000,
        metavar="W",
        help="the first random workspace's seed (default 1000: seeds 0-99 are for tuning)",
    )
    sw.add_argument(
        "--teacher-mistakes",
        type=_mistakes,
        default=None,
        metavar="E1,E2",
        help="run every learner and seed with the scripted teacher erring with each of these "
        "probabilities, e.g. 0,0.05,0.1, each into DIR/mistakes-<E>/ (default: the config's)",
    )
    sw.add_argument(
        "--teacher-approves",
        choices=("any", "own-plan"),
        default=None,
        help="the scripted teacher approves any sequence that works (default) or only its own plan",
    )
    sw.add_argument("--force", action="store_true", help="use a DIR that holds another sweep")
    sw.add_argument("--figures", action="store_true", help="draw each run's figures (slower)")
    sw.add_argument("--quiet", action="store_true", help="no progress bar, no table")
    sw.set_defaults(func=_sweep)

    pm = sub.add_parser(
        "policy-map",
        help="draw the learner's strategy over a grid of targets (Fig. 3)",
        description="For a fixed start and a grid of targets, the strategy (lift, push or ask "
        "the teacher) a learner rebuilt from the run's first K episodes would choose.",
    )
    pm.add_argument(
        "dir", type=_path, metavar="DIR", help="a run's directory (or its experience.sqlite)"
    )
    pm.add_argument(
        "--start",
        nargs=2,
        type=_unit,
        default=None,
        metavar=("X", "Y"),
        help="the fixed start, normalised (the tabletop's default: 0.2 0.5)",
    )
    pm.add_argument(
        "--grid", type=_positive, default=None, metavar="N", help="targets per axis (12)"
    )
    pm.add_argument(
        "--after",
        nargs="+",
        type=_positive,
        default=[10, 20, 30, 60],
        metavar="K",
        help="numbers of episodes (default 10 20 30 60)",
    )
    pm.add_argument("--boxes", type=_positive, default=None, metavar="N", help="stack size (1)")
    pm.add_argument(
        "--out",
        type=_path,
        default=None,
        metavar="FILE.png",
        help="default DIR/fig3_policy_map.png",
    )
    pm.add_argument("--quiet", action="store_true")
    pm.set_defaults(func=_policy_map)

    tasks = sub.add_parser(
        "tasks",
        help="list the installed task plugins and their experiments",
        description="The task plugins of the ilrl.tasks entry-point group, with their "
        "experiments, teachers and [env] keys.",
    )
    tasks.set_defaults(func=_tasks)

    check = sub.add_parser(
        "check-task",
        help="check that a task plugin keeps the task contract",
        description="Build every experiment of a task and try a few episodes' worth of resets, "
        "demonstrations and steps, as the learner would; print one line per problem, naming "
        "what to fix (exit status 1 if there is one). The contract: docs, the task contract.",
    )
    check.add_argument("name", metavar="NAME", help="an installed task (or one of its experiments)")
    check.set_defaults(func=_check_task)

    rp = sub.add_parser(
        "replay",
        help="re-simulate a stored episode and write its animation (GIF or MP4)",
        description="Re-simulate episode N of a run bit for bit from its store (an error if it "
        "differs) and write what the robot did as a captioned animation.",
    )
    rp.add_argument(
        "dir", type=_path, metavar="DIR", help="a run's directory (or its experience.sqlite)"
    )
    rp.add_argument("--episode", type=_positive, required=True, metavar="N", help="from 1")
    rp.add_argument("--out", type=_path, required=True, metavar="FILE", help="ep.gif or ep.mp4")
    rp.add_argument("--quiet", action="store_true")
    rp.set_defaults(func=_replay)

    demo = sub.add_parser("demo", help="a short demonstration of the sequence machinery")
    demo.add_argument(
        "experiment",
        nargs="?",
        default="single-box",
        type=_experiment,
        metavar="EXPERIMENT",
        help="whose action space and teacher's plan to show (default single-box)",
    )
    demo.add_argument("--max-length", type=_positive, default=12)
    demo.set_defaults(func=_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``ilrl`` command; returns the exit status."""
    import sqlite3

    from ilrl.files import describe_os_error

    prog = "ilrl"
    try:
        parser = build_parser()
        args = parser.parse_args(argv)  # may import the task plugins
        prog = f"ilrl {args.command}"
        return args.func(args)
    except (OSError, sqlite3.OperationalError) as exc:
        # The file system's state, never a bug of ilrl (a full disk, a name too
        # long, a file without permission): each command names its own paths'
        # problems; this says what happened where it did not, in one line.
        return _fail(prog, describe_os_error(exc))
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM (ilrl.experiments.run.Terminated)
        code = getattr(exc, "exit_status", 130)
        print("stopped (SIGTERM)" if code == 143 else "interrupted", file=sys.stderr)
        return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
