"""Issue 29 (13): a person's answers are never lost, even with the ``-wal`` file.

A committed episode first lives in ``experience.sqlite-wal``; SQLite moves it
into the store's own file at a checkpoint. A person who copies the ``.sqlite``
file alone, or removes the ``-wal`` after a kill, would lose every episode
since the last checkpoint: their answers, which cannot be asked again. So a
run with a teacher who is a person checkpoints each answered episode as it
commits it. A scripted teacher's answers are rerun on resume, and its runs
stay as fast as before: they keep the log (the contrast below shows that the
test would catch the loss).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)

from ilrl.store import STORE_FILENAME, ExperienceStore

TESTS = Path(__file__).resolve().parents[1]
SRC = TESTS.parent / "src"
CHILD = TESTS / "run_kill_child.py"
SEQUENCE = "grasp:start_0 displace:target_0 retract:rest"


def _kill_at_commit(out: Path, episode: int, teacher: str, answers: str) -> None:
    """Run ``ilrl run`` in a child, SIGKILL it just after episode ``episode`` commits."""
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")]),
    }
    for name in ("DISPLAY", "WAYLAND_DISPLAY"):  # the terminal teacher: no window
        env.pop(name, None)
    point = f"commit:{episode}"
    argv = ["run", "single-box", "--episodes", "5", "--teacher", teacher, "--out", str(out)]
    proc = subprocess.Popen(
        [sys.executable, str(CHILD), point, *argv, "--quiet", "--no-figures"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
    )
    try:
        assert proc.stdin is not None and proc.stdout is not None
        proc.stdin.write(answers.encode())
        proc.stdin.flush()
        # The terminal teacher prints its questions on stdout too, and a prompt ends
        # in no newline: the pause may follow one on its line.
        timer = threading.Timer(240, proc.kill)  # never wait for ever on a stuck child
        timer.start()
        try:
            for line in iter(proc.stdout.readline, b""):
                if line.decode(errors="replace").rstrip().endswith(f"paused {point}"):
                    break
            else:
                pytest.fail(f"the run ended before {point}: {proc.stderr.read().decode()[-2000:]}")
        finally:
            timer.cancel()
    finally:
        proc.kill()  # SIGKILL: no close, no checkpoint
        proc.wait(timeout=30)
        for stream in (proc.stdin, proc.stdout, proc.stderr):
            stream.close()  # type: ignore[union-attr]
    assert proc.returncode == -signal.SIGKILL


def _lose_the_log(out: Path) -> None:
    for suffix in ("-wal", "-shm"):
        (out / (STORE_FILENAME + suffix)).unlink(missing_ok=True)


@pytest.mark.slow
def test_a_persons_answers_survive_a_kill_and_the_loss_of_the_wal_file(tmp_path: Path):
    out = tmp_path / "person"
    # Episode 1: no experience, a demonstration (the typed sequence); episode 2 asks
    # again (one success is not enough to act alone), and the person approves.
    _kill_at_commit(out, 2, "terminal", f"{SEQUENCE}\ny\n")
    _lose_the_log(out)
    with ExperienceStore.open(out / STORE_FILENAME, read_only=True) as store:
        episodes = list(store.episodes())
        assert [ep.episode for ep in episodes] == [1, 2]
        assert all(ep.asked_teacher for ep in episodes)
        assert str(store.demonstration(1).intended) == SEQUENCE
    # And the run goes on from there (its answers replayed, the next ones asked).
    with ExperienceStore.open(out / STORE_FILENAME) as store:
        assert store.next_episode == 3


@pytest.mark.slow
def test_a_scripted_run_keeps_its_episodes_in_the_log_as_before(tmp_path: Path):
    out = tmp_path / "scripted"
    _kill_at_commit(out, 2, "scripted", "")
    _lose_the_log(out)  # a scripted run is rerun, so it pays no checkpoint per episode
    with ExperienceStore.open(out / STORE_FILENAME, read_only=True) as store:
        assert len(store) == 0
