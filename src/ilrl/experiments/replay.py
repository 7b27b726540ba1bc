"""Replaying a stored episode: ``ilrl replay RUN --episode N --out ep.gif``.

:func:`replay_episode` rebuilds the run's env from its stored settings, resets
it with the episode's seed (every episode's randomness derives from
``(seed, episode)`` alone; a correction of an episode marked wrong takes that
episode's seed, since it is in that episode's state), checks that it draws
the stored state, and runs the stored executed sequence again, taking frames
as it goes. The replay must give the stored outcome bit for bit (the reward
and every stored metric); anything else is an error that names what differs,
never a silent animation of another episode. The frames are written as a captioned GIF or MP4
(:mod:`ilrl.animation`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ilrl.experiments.run import RunError, make_env, stored_config, task_of
from ilrl.store import STORE_FILENAME, ExperienceStore, StoreError

__all__ = ["ReplayError", "ReplayResult", "replay_episode"]


class ReplayError(RunError):
    """An episode that cannot be replayed, or whose replay differs from the store."""


@dataclass(frozen=True)
class ReplayResult:
    """What :func:`replay_episode` did.

    Attributes:
        path: The animation written.
        episode: The episode replayed.
        executed: Its executed sequence, as text.
        outcome: The outcome in words.
        frames: The number of frames.
        reward: The replayed reward (equal to the stored one).
    """

    path: Path
    episode: int
    executed: str
    outcome: str
    frames: int
    reward: float


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


def replay_episode(
    run: str | os.PathLike[str], episode: int, out: str | os.PathLike[str]
) -> ReplayResult:
    """Re-simulate episode ``episode`` of the run in ``run`` and write its animation to ``out``.

    Args:
        run: The run's directory (or its ``experience.sqlite``).
        episode: The episode (from 1).
        out: The animation file, ``.gif`` or ``.mp4``.

    Raises:
        ReplayError: For a missing store or episode, a bad ``out``, a task
            that gives no frames, or a replay that differs from the store.
    """
    from ilrl.animation import FORMATS, caption_frames, write_animation
    from ilrl.records import metrics_from_info
    from ilrl.seeding import int_seed

    run = Path(run)
    store_path = run / STORE_FILENAME if run.is_dir() else run
    if not store_path.exists():
        raise ReplayError(f"no experience store at {store_path}; give the directory of a run")
    out = Path(out)
    if out.suffix.lower() not in FORMATS:
        # ".gif" alone is a hidden file's name with no suffix, not a GIF without a name.
        example = out.with_name("ep" + out.name) if out.name.lower() in FORMATS else None
        if example is None:
            example = out.with_suffix(".gif") if out.name else Path("ep.gif")
        raise ReplayError(f"--out {out}: give a .gif or .mp4 file, e.g. {example}")
    if not out.parent.is_dir():
        raise ReplayError(f"--out {out}: the directory {out.parent} does not exist; create it")
    if out.is_dir():
        raise ReplayError(f"--out {out} is a directory; give a file name, e.g. {out / 'ep.gif'}")
    try:
        with ExperienceStore.open(store_path, read_only=True) as store:
            config, _ = stored_config(store)
            seed = store.meta.seed
            n = len(store)
            last = store.next_episode - 1
            if last != n:
                # Episodes are committed consecutively: a gap means the store was edited.
                raise ReplayError(
                    f"{store_path} holds {n} episodes numbered up to {last}: some are missing, "
                    f"so the store was edited or damaged; restore it from a copy"
                )
            if isinstance(episode, bool) or not isinstance(episode, int) or not 1 <= episode <= n:
                raise ReplayError(
                    f"{store_path} holds episodes 1 to {n}; there is no episode {episode}"
                )
            stored = store.episode(episode)
    except ReplayError:
        raise
    except (StoreError, RunError) as exc:  # RunError: a stored config that is invalid
        raise ReplayError(str(exc)) from None
    task = task_of(config)
    env = make_env(config)
    try:
        u = getattr(env, "unwrapped", env)
        if not callable(getattr(u, "render_episode", None)):
            raise ReplayError(f"the {task.name!r} task's env gives no frames (no render_episode)")
        # A correction is in the state of the episode it corrects, drawn with that one's seed.
        drawn = episode if stored.corrects is None else stored.corrects
        obs, _ = env.reset(seed=int_seed(seed, drawn, "env"))
        state = tuple(float(v) for v in obs.reshape(-1))
        if state != stored.state:
            raise ReplayError(
                f"{store_path}: episode {episode}: the env draws the state {list(state)}, the "
                f"store holds {list(stored.state)}; was the store written by another version "
                f"of the task?"
            )
        rendering = u.render_episode(stored.executed)
        info = rendering.info
        differences = []
        if not _same(float(info["reward"]), stored.reward):
            differences.append(f"reward: stored {stored.reward!r}, replayed {info['reward']!r}")
        metrics = metrics_from_info(info)
        for key, value in stored.metrics.items():
            if not _same(metrics.get(key), value):
                differences.append(f"{key}: stored {value!r}, replayed {metrics.get(key)!r}")
        if differences:
            raise ReplayError(
                f"{store_path}: episode {episode} does not replay bit for bit: "
                + "; ".join(differences)
            )
        view_outcome = _outcome(task, info)
        images = caption_frames(rendering, stored.executed, view_outcome)
        try:
            write_animation(out, images, rendering.fps)
        except OSError as exc:
            raise ReplayError(f"cannot write {out}: {exc}") from None
        return ReplayResult(
            out, episode, str(stored.executed), view_outcome, len(images), float(info["reward"])
        )
    finally:
        env.close()


def _outcome(task: Any, info: Any) -> str:
    """The outcome in the words of the task's teaching view, if it has one."""
    if task.view is not None:
        return str(task.view(None, 0).outcome(info))
    reason = info.get("reason")
    if info.get("success"):
        return f"success (reward {float(info['reward']):+.3f})"
    if info.get("collision"):
        return f"collision (reward {float(info['reward']):+.3f})"
    return f"failed: {reason}" if reason else "failed"
