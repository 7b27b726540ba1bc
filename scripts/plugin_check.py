"""How a task plugin fares with ilrl's recommended settings and with the paper's.

Runs one experiment of a task plugin with its scripted teacher on each seed
given, once with the recommended settings (``LearnerSettings()``, read
through the env's state layout, nothing of the task's own) and once with
``LearnerSettings.paper()``, and prints per seed and as medians the teacher
requests, the demonstrations, the last episode with a teacher request and the
collisions (counted by :func:`ilrl.experiments.summary.summarize`, as
``summary.json`` does). Seeds 40-59 are kept untuned for this check.

    python scripts/plugin_check.py sorting --seeds 40-59 \\
        --task ilrl_sorting:TASK --path examples/ilrl-sorting/src

The experiment is found among the installed plugins (the ``ilrl.tasks``
entry points); ``--task MODULE:ATTRIBUTE`` names a :class:`~ilrl.tasks.base.Task`
directly, for a plugin that is not installed (``--path`` puts its source
directory on ``sys.path``). ``--json FILE`` writes every run's counts.
"""

from __future__ import annotations

import argparse
import importlib
import json
import multiprocessing as mp
import statistics
import sys
import time
from pathlib import Path
from typing import Any

#: The settings compared, by name.
SETTINGS = ("recommended", "paper")
#: The counts reported, as ``summarize`` names them.
COUNTS = ("teacher_requests", "demonstrations", "last_teacher_episode", "collisions")
_HEADINGS = ("requests", "demos", "last request", "collisions")


def parse_seeds(texts: list[str]) -> list[int]:
    """Seeds from ``40-59`` ranges and single numbers, in the order given, each once.

    Raises:
        ValueError: For text that is neither, or a range that runs backwards.
    """
    seeds: list[int] = []
    for text in texts:
        for part in text.replace(",", " ").split():
            low, dash, high = part.partition("-")
            if dash and low.isdigit() and high.isdigit():
                if int(high) < int(low):
                    raise ValueError(f"seed range {part!r} runs backwards")
                seeds.extend(range(int(low), int(high) + 1))
            elif part.isdigit():
                seeds.append(int(part))
            else:
                raise ValueError(f"not a seed or a range of seeds (e.g. 40-59): {part!r}")
    return list(dict.fromkeys(seeds))


def load_task(spec: str | None, experiment: str) -> tuple[Any, Any]:
    """The task and experiment: from ``MODULE:ATTRIBUTE``, or the installed plugins."""
    if spec is None:
        from ilrl.tasks.registry import find_experiment

        return find_experiment(experiment)
    module, _, attribute = spec.partition(":")
    if not module or not attribute:
        raise ValueError(f"--task takes MODULE:ATTRIBUTE, e.g. ilrl_sorting:TASK; got {spec!r}")
    task = getattr(importlib.import_module(module), attribute)
    return task, task.experiment(experiment)


def run_one(job: tuple[str | None, list[str], str, int, int, str, int]) -> dict[str, Any]:
    """One run of the experiment: its counts, by the names of :data:`COUNTS`."""
    spec, path, name, episodes, seed, setting, max_length = job
    sys.path[:0] = [p for p in path if p not in sys.path]
    import torch

    torch.set_num_threads(1)
    from ilrl.experiments.summary import summarize
    from ilrl.learner import InteractiveLearner, LearnerSettings
    from ilrl.tasks.base import TeacherRequest

    task, experiment = load_task(spec, name)
    env = task.make_env(task.env_table(**experiment.env), max_length=max_length)
    segmenter = task.make_segmenter()
    teacher = task.make_teacher(TeacherRequest(task.teachers[0], env, segmenter, seed))
    settings = LearnerSettings() if setting == "recommended" else LearnerSettings.paper()
    learner = InteractiveLearner(env, teacher, segmenter, settings, seed=seed)
    t0 = time.perf_counter()
    summary = summarize(outcome.episode for outcome in learner.run(episodes))
    env.close()
    counts = {key: summary[key] for key in COUNTS}
    return {"setting": setting, "seed": seed, **counts, "time_s": time.perf_counter() - t0}


def median(values: list[Any]) -> float | None:
    """The median of the values that are not ``None`` (``None`` if there are none)."""
    present = [v for v in values if v is not None]
    return statistics.median(present) if present else None


def _cell(value: Any) -> str:
    return "-" if value is None else f"{value:g}"


def report(runs: list[dict[str, Any]], seeds: list[int]) -> str:
    """A table per setting: one row per seed, then the median, min and max."""
    lines = []
    for setting in SETTINGS:
        rows = sorted((r for r in runs if r["setting"] == setting), key=lambda r: r["seed"])
        if not rows:
            continue
        lines.append(f"{setting}:")
        lines.append(f"  {'seed':>6} " + " ".join(f"{h:>12}" for h in _HEADINGS))
        for r in rows:
            lines.append(f"  {r['seed']:>6} " + " ".join(f"{_cell(r[k]):>12}" for k in COUNTS))
        for label, fn in (("median", median), ("min", min), ("max", max)):
            cells = []
            for k in COUNTS:
                present = [r[k] for r in rows if r[k] is not None]
                cells.append(_cell(fn(present) if present else None))
            lines.append(f"  {label:>6} " + " ".join(f"{c:>12}" for c in cells))
        total = sum(r["collisions"] for r in rows)
        lines.append(f"  collisions in all: {total} over {len(rows)} runs of {len(seeds)} seeds")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments, run every seed under both settings, print the report."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("experiment", help="the experiment's name, e.g. sorting")
    parser.add_argument("--seeds", nargs="+", default=["40-59"], help="e.g. 40-59 or 1 2 3")
    parser.add_argument("--episodes", type=int, help="episodes per run (the experiment's)")
    parser.add_argument("--task", help="MODULE:ATTRIBUTE of a Task not installed as a plugin")
    parser.add_argument("--path", action="append", default=[], help="put this on sys.path")
    parser.add_argument("--max-length", type=int, default=12, help="longest sequence (12)")
    parser.add_argument("--settings", nargs="+", choices=SETTINGS, default=list(SETTINGS))
    parser.add_argument("--jobs", type=int, default=1, help="parallel runs (1)")
    parser.add_argument("--json", type=Path, help="write every run's counts here")
    args = parser.parse_args(argv)
    try:
        seeds = parse_seeds(args.seeds)
    except ValueError as exc:
        parser.error(str(exc))
    path = [str(Path(p).resolve()) for p in args.path]
    sys.path[:0] = path
    task, experiment = load_task(args.task, args.experiment)
    episodes = args.episodes if args.episodes is not None else experiment.episodes
    print(f"{task.name} / {experiment.name}: {episodes} episodes, seeds {seeds[0]}..{seeds[-1]}")
    jobs = [
        (args.task, path, experiment.name, episodes, seed, setting, args.max_length)
        for setting in args.settings
        for seed in seeds
    ]
    t0 = time.perf_counter()
    if args.jobs > 1:
        with mp.get_context("spawn").Pool(args.jobs) as pool:
            runs = pool.map(run_one, jobs)
    else:
        runs = [run_one(job) for job in jobs]
    print(report(runs, seeds))
    print(f"({len(runs)} runs in {time.perf_counter() - t0:.0f} s)")
    if args.json is not None:
        args.json.write_text(json.dumps(runs, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
