"""Issue 29 (13): a person's answers are never lost, even with the ``-wal`` file.

A committed episode first lives in ``experience.sqlite-wal``; SQLite moves it
into the store's own file at a checkpoint. A person who copies the ``.sqlite``
file alone, or removes the ``-wal`` after a kill, would lose every episode
since the last checkpoint: their answers, which cannot be asked again. So a
run with a teacher who is a person checkpoints each answered episode as it
commits it. A scripted teacher's answers are rerun on resume, and its runs
stay as fast as before: they keep the log (the contrast below shows that the
test would catch the loss).

And an answer is kept before its episode runs: a run killed after the person
answered and before the robot's episode committed, its ``-wal`` removed,
resumes with that answer instead of asking again (at the terminal, its input
ends there; the web console's next question is the episode after), and ends
with the store of an uninterrupted run given the same answers.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import ClassVar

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


# ------------------------------------------------- answers kept before the episode runs
def _ilrl(point: str, out: Path, answers: str, *more: str) -> tuple[str, str]:
    """``ilrl run`` of 2 single-box episodes taught at the terminal, in a child.

    With a point, SIGKILL it there (as :func:`_kill_at_commit`); with ``-`` let it end.

    Returns:
        What it wrote on stdout (the teacher's prompts) and on stderr.
    """
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")]),
    }
    for name in ("DISPLAY", "WAYLAND_DISPLAY"):
        env.pop(name, None)
    argv = ["run", "single-box", "--episodes", "2", "--teacher", "terminal", "--out", str(out)]
    argv += [*more, "--quiet", "--no-figures"]
    proc = subprocess.Popen(
        [sys.executable, str(CHILD), point, *argv],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
    )
    if point == "-":
        stdout, stderr = proc.communicate(answers.encode(), timeout=240)
        assert proc.returncode == 0, stderr.decode()[-2000:]
        return stdout.decode(), stderr.decode()
    seen = []
    try:
        assert proc.stdin is not None and proc.stdout is not None
        proc.stdin.write(answers.encode())
        proc.stdin.close()  # the answers end here: a question asked again would quit the run
        timer = threading.Timer(240, proc.kill)
        timer.start()
        try:
            for line in iter(proc.stdout.readline, b""):
                seen.append(line.decode(errors="replace"))
                if seen[-1].rstrip().endswith(f"paused {point}"):
                    break
            else:
                pytest.fail(f"the run ended before {point}: {proc.stderr.read().decode()[-2000:]}")
        finally:
            timer.cancel()
    finally:
        proc.kill()  # SIGKILL: no close, no checkpoint
        proc.wait(timeout=30)
        stderr = proc.stderr.read().decode()  # type: ignore[union-attr]
        for stream in (proc.stdout, proc.stderr):
            stream.close()  # type: ignore[union-attr]
    assert proc.returncode == -signal.SIGKILL
    return "".join(seen), stderr


def _stored(out: Path) -> tuple[list, list, list]:
    """A run's episodes (their times left out), demonstrations and pending answers."""
    with ExperienceStore.open(out / STORE_FILENAME, read_only=True) as store:
        episodes = [dataclasses.replace(ep, time_s=0.0) for ep in store.episodes()]
        return episodes, list(store.demonstrations()), store.pending_answers()


ASKED_TO_DEMONSTRATE = "Demonstrate: type a sequence"
ASKED_TO_APPROVE = "Approve it?"


@pytest.mark.slow
def test_an_answer_kept_before_its_episode_runs_survives_a_kill_and_the_loss_of_the_wal(
    tmp_path: Path,
):
    # Episode 1 asks for a demonstration (the typed sequence), episode 2 to approve.
    reference = tmp_path / "uninterrupted"
    _ilrl("-", reference, f"{SEQUENCE}\ny\n")
    expected = _stored(reference)
    assert [ep.outcome for ep in expected[0]] == ["demonstration", "proposal_accepted"]
    assert expected[2] == []

    out = tmp_path / "killed"
    # Killed after the demonstration was given, before the robot performed it.
    asked, _ = _ilrl("answer:1", out, f"{SEQUENCE}\n")
    assert ASKED_TO_DEMONSTRATE in asked
    _lose_the_log(out)
    episodes, _, pending = _stored(out)
    assert episodes == [] and [a.kind for a in pending] == ["demonstrate"]
    assert str(pending[0].value.intended) == SEQUENCE

    # Resumed, the demonstration is not asked again (no input is left for it) but used;
    # episode 2's approval is asked, given, and the run killed before the robot acts.
    asked, said = _ilrl("answer:2", out, "y\n", "--resume")
    assert ASKED_TO_DEMONSTRATE not in asked and ASKED_TO_APPROVE in asked
    assert "episode 1: the answers given in it before the run stopped" in said
    _lose_the_log(out)
    episodes, _, pending = _stored(out)
    assert [ep.episode for ep in episodes] == [1]
    assert [(a.kind, a.value) for a in pending] == [("judge", True)]

    # Resumed with no input at all: the approval is the kept one, and the run ends whole.
    asked, said = _ilrl("-", out, "", "--resume")
    assert ASKED_TO_APPROVE not in asked
    assert "(an approval) are used; they are not asked again" in said
    assert _stored(out) == expected


class _Console:
    """A child ``ilrl run single-box --episodes 2 --teacher web``, taught through its HTTP API."""

    #: Every child started, killed at the end of the test whatever happened.
    started_children: ClassVar[list[subprocess.Popen]] = []

    def __init__(self, point: str, out: Path, *more: str) -> None:
        env = {
            **os.environ,
            "PYTHONPATH": os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")]),
            "PYTHONUNBUFFERED": "1",
        }
        argv = ["run", "single-box", "--episodes", "2", "--teacher", "web", "--port", "0"]
        argv += ["--out", str(out), *more, "--quiet", "--no-figures"]
        self.point = point
        self.proc = subprocess.Popen(
            [sys.executable, str(CHILD), point, *argv],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env=env,
        )
        self.started_children.append(self.proc)
        self.lines: list[str] = []
        self.paused = threading.Event()
        self.started = threading.Event()
        threading.Thread(target=self._read, daemon=True).start()
        self.stderr = b""
        if not self.started.wait(120):
            self.proc.kill()
            pytest.fail(f"the console printed no URL: {self.proc.stderr.read().decode()[-2000:]}")
        url = next(line for line in self.lines if "http://" in line)
        url = url.split("Teach in the browser: ", 1)[1].strip()
        self.base, _, self.token = url.partition("/?token=")

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for raw in iter(self.proc.stdout.readline, b""):
            self.lines.append(raw.decode(errors="replace"))
            if "http://" in self.lines[-1]:
                self.started.set()
            if self.lines[-1].rstrip().endswith(f"paused {self.point}"):
                self.paused.set()

    def call(self, route: str, body: dict | None = None) -> dict:
        import json
        import urllib.request

        data = None if body is None else json.dumps(body).encode()
        request = urllib.request.Request(
            f"{self.base}{route}",
            data=data,
            headers={"X-Token": self.token, "Content-Type": "application/json"},
            method="GET" if body is None else "POST",
        )
        with urllib.request.urlopen(request, timeout=60) as response:
            return json.loads(response.read())

    def question(self, timeout: float = 120) -> dict:
        """The question the page is asked, once there is one."""
        import time

        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            state = self.call("/api/state")
            if state["question"] is not None:
                return state["question"]
            if self.proc.poll() is not None:
                pytest.fail(f"the run ended with no question: {self.proc.stderr.read()[-2000:]}")
            time.sleep(0.1)
        pytest.fail("no question came")

    def answer(self, question: dict) -> None:
        if question["kind"] == "demonstrate":
            reply = self.call(
                "/api/demonstrate", {"question": question["id"], "sequence": SEQUENCE}
            )
            if reply.get("needs_confirmation"):
                reply = self.call(
                    "/api/demonstrate",
                    {"question": question["id"], "sequence": SEQUENCE, "confirm": reply["confirm"]},
                )
        else:
            assert question["kind"] == "propose"
            reply = self.call("/api/judge", {"question": question["id"], "approve": True})
        assert reply.get("ok"), reply

    def kill_when_paused(self) -> None:
        assert self.paused.wait(120), f"the run did not reach {self.point}"
        self.proc.kill()  # SIGKILL
        assert self.proc.wait(30) == -signal.SIGKILL

    def end(self) -> str:
        """Wait for the run to end by itself (stdout is the reader thread's); its stderr."""
        try:
            code = self.proc.wait(120)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(30)
            pytest.fail("the run did not end: is it asking a question?")
        stderr = self.proc.stderr.read().decode()  # type: ignore[union-attr]
        assert code == 0, stderr[-2000:]
        return stderr


@pytest.fixture
def consoles() -> Iterator[type[_Console]]:
    yield _Console
    for proc in _Console.started_children:
        if proc.poll() is None:
            proc.kill()
            proc.wait(30)
    _Console.started_children.clear()


@pytest.mark.slow
def test_the_web_console_does_not_ask_a_kept_answer_again(tmp_path: Path, consoles: type[_Console]):
    pytest.importorskip("starlette", exc_type=ModuleNotFoundError)
    pytest.importorskip("uvicorn", exc_type=ModuleNotFoundError)
    pytest.importorskip("imageio", exc_type=ModuleNotFoundError)
    reference = tmp_path / "uninterrupted"
    console = consoles("-", reference)
    for _ in range(2):
        console.answer(console.question())
    console.end()
    expected = _stored(reference)
    assert [ep.outcome for ep in expected[0]] == ["demonstration", "proposal_accepted"]

    out = tmp_path / "killed"
    console = consoles("answer:1", out)
    first = console.question()
    assert (first["episode"], first["kind"]) == (1, "demonstrate")
    console.answer(first)
    console.kill_when_paused()
    _lose_the_log(out)
    assert [a.kind for a in _stored(out)[2]] == ["demonstrate"]

    # The resumed console's first question is episode 2's: the demonstration was kept.
    console = consoles("answer:2", out, "--resume")
    second = console.question()
    assert (second["episode"], second["kind"]) == (2, "propose")
    console.answer(second)
    console.kill_when_paused()
    _lose_the_log(out)
    assert [(a.kind, a.value) for a in _stored(out)[2]] == [("judge", True)]

    # Resumed again, it asks nothing (end() would wait in vain) and ends with the same store.
    said = consoles("-", out, "--resume").end()
    assert "(an approval) are used; they are not asked again" in said
    assert _stored(out) == expected
