"""A stand-in for ``ilrl run``, for the kill tests of the experience store.

It appends episodes to a store as fast as it can, resuming wherever the store
left off, and every episode's contents derive from ``(seed, episode number)``
alone, as a real run's do. The test kills it with SIGKILL at random points and
checks what survives. Run as::

    python store_kill_child.py STORE EPISODES SEED [--pause-at N]

With ``--pause-at N`` it prints ``in-transaction N`` and sleeps inside the
transaction of episode ``N``, after its rows are inserted and before the
commit, so the test can kill it there. ``python store_kill_child.py --zygote``
imports everything once and forks runs on request (see :func:`zygote`).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from ilrl.actions import ActionSequence, ActionSpace, Step
from ilrl.motion import Trajectory
from ilrl.records import DemonstrationRecord, Episode
from ilrl.seeding import episode_rng
from ilrl.store import ExperienceStore
from ilrl.tasks.tabletop.vocabulary import action_space

EXPERIMENT = "kill-test"


def _sequence(rng: np.random.Generator, space: ActionSpace) -> ActionSequence:
    n = int(rng.integers(1, space.max_length + 1))
    return ActionSequence(
        Step(str(rng.choice(space.primitives)), str(rng.choice(space.references))) for _ in range(n)
    )


def make_episode(seed: int, number: int) -> tuple[Episode, DemonstrationRecord | None]:
    """The episode ``number`` of a run with ``seed``: a function of the two only."""
    rng = episode_rng(seed, number)
    space = action_space()
    decision = str(rng.choice(["act", "propose", "demonstrate"]))
    executed = _sequence(rng, space)
    proposal, approved = None, None
    if decision == "propose":
        approved = bool(rng.random() < 0.5)
        proposal = executed if approved else _sequence(rng, space)
    episode = Episode(
        episode=number,
        state=tuple(rng.random(6)),
        decision=decision,
        approved=approved,
        proposal=proposal,
        executed=executed,
        reward=float(rng.uniform(-1, 1)),
        success=bool(rng.random() < 0.8),
        decision_score=None if number == 1 else float(rng.random()),
        time_s=float(rng.exponential(2.0)),
        metrics={"collision": bool(rng.random() < 0.05), "work": float(rng.random())},
    )
    demo = None
    if episode.demonstrated:
        T = int(rng.integers(50, 400))
        trajectory = Trajectory(
            t=np.cumsum(rng.uniform(0.005, 0.02, T)),
            hand=rng.normal(size=(T, 3)),
            gripper=rng.random(T) < 0.5,
            references={"start_0": rng.random(3), "rest": rng.random(3)},
        )
        demo = DemonstrationRecord(
            intended=_sequence(rng, space),
            segmented=executed,
            trajectory=trajectory,
            boundaries=tuple(sorted(int(b) for b in rng.choice(T, 3, replace=False))),
        )
    return episode, demo


def say(text: str) -> None:
    """Print one line in one write(2), so lines of forked processes never interleave."""
    os.write(sys.stdout.fileno(), (text + "\n").encode())


def run(path: Path, episodes: int, seed: int, pause_at: int | None, progress: bool = False) -> None:
    """Resume (or start) the run in ``path`` and append up to episode ``episodes``.

    With ``progress`` it prints ``committed N`` after each episode's commit.
    """
    if path.exists():
        store = ExperienceStore.open(path)
    else:
        store = ExperienceStore.create(path, experiment=EXPERIMENT, seed=seed)

    def pause(episode: Episode) -> None:
        if episode.episode == pause_at:
            say(f"in-transaction {episode.episode}")
            time.sleep(600)

    store._before_commit = pause
    say(f"ready {store.next_episode}")
    for number in range(store.next_episode, episodes + 1):
        store.append(*make_episode(seed, number))
        if progress:
            say(f"committed {number}")
    store.close()
    say("done")


def zygote() -> None:
    """Fork one run per command line read from stdin, so that a run starts in
    milliseconds instead of re-importing torch: ``STORE EPISODES SEED PAUSE_AT|- [progress]``.

    For each it prints ``forked PID``, waits for the run and prints
    ``exit PID STATUS`` (STATUS as ``os.waitpid`` gives it).
    """
    say("zygote ready")
    for line in sys.stdin:
        store, episodes, seed, pause_at, *flags = line.split()
        pid = os.fork()
        if pid == 0:  # the run: a separate process, killed on its own
            try:
                run(
                    Path(store),
                    int(episodes),
                    int(seed),
                    None if pause_at == "-" else int(pause_at),
                    progress="progress" in flags,
                )
            finally:
                os._exit(0)
        say(f"forked {pid}")
        _, status = os.waitpid(pid, 0)
        say(f"exit {pid} {status}")


def main() -> int:
    if sys.argv[1:] == ["--zygote"]:
        zygote()
        return 0
    parser = argparse.ArgumentParser()
    parser.add_argument("store", type=Path)
    parser.add_argument("episodes", type=int)
    parser.add_argument("seed", type=int)
    parser.add_argument("--pause-at", type=int, default=None)
    args = parser.parse_args()
    run(args.store, args.episodes, args.seed, args.pause_at)
    return 0


if __name__ == "__main__":
    sys.exit(main())
