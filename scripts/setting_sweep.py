"""How the teacher's burden and the safety change with one learner setting.

Runs the learner with the scripted teacher on an experiment for each value of
one ``[learner]`` setting (``theta``, ``state_scale``, ``evidence.confidence``,
...) and each seed, in a process pool; prints a table of medians and ranges,
and writes the per-run counts as JSON and a figure (teacher requests and
collisions against the setting, one point per seed). ``ilrl sweep`` compares
learners; this script traces one learner's trade-off.

    python scripts/setting_sweep.py --experiment stack --setting state_scale \\
        --values 0.25 0.3 0.4 0.5 --seeds 20 --fix evidence.confidence=3 \\
        --out state_scale_sweep_stack

``--fix KEY=VALUE`` (repeatable, VALUE in TOML syntax) holds another
``[learner]`` setting at a value other than its default.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import statistics
import time
from pathlib import Path


def run_one(job: tuple[str, int, int, str, float, dict]) -> dict:
    experiment, episodes, seed, setting, value, fixed = job
    import torch

    torch.set_num_threads(1)
    from ilrl.experiments.config import default_config
    from ilrl.experiments.run import make_env, make_teacher
    from ilrl.learner import InteractiveLearner
    from ilrl.tasks.tabletop import PrimitiveLibrary

    config = default_config(experiment)
    env = make_env(config)
    library = PrimitiveLibrary.default()
    teacher = make_teacher("scripted", library, seed=seed)
    settings = config.replace(learner=nest({**fixed, setting: value})).learner.settings()
    learner = InteractiveLearner(env, teacher, library, settings, seed=seed)
    counts = {
        "value": value,
        "seed": seed,
        "teacher_requests": 0,
        "demonstrations": 0,
        "collisions": 0,
        "failures": 0,
        "failures_after_50": 0,
        "last_teacher_episode": 0,
    }
    for outcome in learner.run(episodes):
        ep = outcome.episode
        if ep.asked_teacher:
            counts["teacher_requests"] += 1
            counts["last_teacher_episode"] = ep.episode
        counts["demonstrations"] += ep.demonstrated
        counts["collisions"] += ep.collision
        counts["failures"] += not ep.success
        counts["failures_after_50"] += ep.episode > 50 and not ep.success
    env.close()
    return counts


def nest(flat: dict) -> dict:
    """``{"evidence.confidence": 3}`` as ``{"evidence": {"confidence": 3}}``."""
    out: dict = {}
    for key, value in flat.items():
        *tables, name = key.split(".")
        where = out
        for table in tables:
            where = where.setdefault(table, {})
        where[name] = value
    return out


def field_type(model, dotted: str):
    """The annotation of a dotted key of a settings table (``None`` if there is none)."""
    *tables, name = dotted.split(".")
    for table in tables:
        info = model.model_fields.get(table)
        if info is None:
            return None
        model = info.annotation
    info = model.model_fields.get(name)
    return None if info is None else info.annotation


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument("--experiment", default="stack", choices=["stack", "single-box"])
    parser.add_argument("--episodes", type=int, default=None)
    parser.add_argument("--setting", default="theta", help="a [learner] setting (default theta)")
    parser.add_argument("--values", type=float, nargs="+", required=True)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("setting_sweep"))
    parser.add_argument(
        "--fix",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="hold a [learner] setting at VALUE (TOML syntax), e.g. evidence.confidence=3",
    )
    args = parser.parse_args()
    import tomllib

    from ilrl.experiments.config import ConfigError, LearnerConfig, default_config

    fixed = {}
    for item in args.fix:
        key, sep, text = item.partition("=")
        try:
            if not sep:
                raise ValueError("expected KEY=VALUE")
            fixed[key.strip()] = tomllib.loads(f"v = {text.strip()}")["v"]
        except (ValueError, tomllib.TOMLDecodeError) as exc:
            parser.error(f"--fix {item!r}: {exc}; give KEY=VALUE, VALUE in TOML (true, 0.5)")
    if args.setting in fixed:
        parser.error(f"--fix {args.setting}: that is the swept --setting; drop one of them")
    try:
        default_config(args.experiment).replace(learner=nest(fixed))
    except ConfigError as exc:
        parser.error(f"--fix: {exc}")
    if field_type(LearnerConfig, args.setting) is not float:
        parser.error(
            f"--setting {args.setting!r} is not a numeric [learner] setting; give a key like "
            "theta, state_scale or evidence.confidence"
        )

    episodes = args.episodes or default_config(args.experiment).episodes
    jobs = [
        (args.experiment, episodes, s, args.setting, v, fixed)
        for v in args.values
        for s in range(args.seeds)
    ]
    t0 = time.perf_counter()
    with mp.get_context("spawn").Pool(args.workers) as pool:
        rows = pool.map(run_one, jobs)
    wall = time.perf_counter() - t0
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".json").write_text(json.dumps(rows, indent=1))
    keys = (
        "teacher_requests",
        "demonstrations",
        "collisions",
        "failures_after_50",
        "last_teacher_episode",
    )
    name = args.setting
    held = "".join(f", {k}={v}" for k, v in fixed.items())
    print(
        f"{args.experiment}, {episodes} episodes, {args.seeds} seeds per {name}{held}, {wall:.0f} s"
    )
    print(f"{name:>14s}  " + "  ".join(f"{k:>24s}" for k in keys))
    for value in args.values:
        sel = [r for r in rows if r["value"] == value]
        cells = []
        for k in keys:
            v = sorted(r[k] for r in sel)
            cells.append(f"{statistics.median(v):>8g} [{v[0]:g}, {v[-1]:g}]".rjust(24))
        print(f"{value:14g}  " + "  ".join(cells))
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # pragma: no cover
        print("matplotlib is missing (pip install ilrl[plot]); no figure")
        return
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2))
    for ax, key, label in zip(
        axes, ("teacher_requests", "collisions"), ("teacher requests", "collisions"), strict=True
    ):
        span = (max(args.values) - min(args.values)) or 1.0
        for value in args.values:
            vals = [r[key] for r in rows if r["value"] == value]
            jitter = [(j - (len(vals) - 1) / 2) * 0.002 * span for j in range(len(vals))]
            ax.scatter(
                [value + d for d in jitter],
                vals,
                s=18,
                color="tab:blue" if key != "collisions" else "tab:red",
            )
            half = 0.04 * span
            ax.plot([value - half, value + half], [statistics.median(vals)] * 2, color="k", lw=2)
        ax.set(xlabel=name, ylabel=f"{label} in {episodes} episodes", title=label)
        ax.grid(alpha=0.3)
    fig.suptitle(f"{args.experiment}: one point per seed, bar = median")
    fig.tight_layout()
    fig.savefig(args.out.with_suffix(".png"), dpi=120)
    print(f"wrote {args.out.with_suffix('.png')} and {args.out.with_suffix('.json')}")


if __name__ == "__main__":
    main()
