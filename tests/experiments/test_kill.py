"""Issue 16: a real ``ilrl run`` killed with SIGKILL anywhere resumes to the same episodes.

The run is killed at 13 points, one after the other, each in a fresh process
resumed from what the last kill left: while the store is created, inside an
episode's transaction and after its commit, and while each output (the CSV,
the configuration, the figures, the summary) is moved into place. The
finished run must hold the episodes of an uninterrupted one, its outputs
must be whole, and no temporary file may be left.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)

from ilrl.files import TEMPORARY_SUFFIX
from ilrl.store import STORE_FILENAME, ExperienceStore

TESTS = Path(__file__).resolve().parents[1]
SRC = TESTS.parent / "src"
CHILD = TESTS / "run_kill_child.py"


def _load(name: str):  # the helpers of the store's and the command's kill tests
    spec = importlib.util.spec_from_file_location(f"_{name}_helpers", TESTS / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_Lines = _load("test_store")._Lines
rows_without_time = _load("test_cli").rows_without_time

EPISODES = 5
ARGS = ["run", "single-box", "--episodes", str(EPISODES), "--seed", "0", "--quiet"]
#: In the order a run reaches them; each kill is followed by a resume that is killed at the next.
KILL_POINTS = [
    "before:link:experience.sqlite",  # the store built at its temporary name only
    "after:link:experience.sqlite",  # the store in place, its temporary name still there
    "txn:1",
    "commit:1",
    "txn:2",
    "commit:3",
    "txn:5",
    "before:replace:episodes.csv",
    "after:replace:episodes.csv",
    "before:replace:config.toml",
    "before:replace:fig5_decisions.png",
    "after:replace:fig6_rewards.png",
    "before:replace:summary.json",
]


def _env() -> dict[str, str]:
    paths = [str(SRC), *filter(None, [os.environ.get("PYTHONPATH")])]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(paths)}


def _ilrl(point: str, argv: list[str]) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, str(CHILD), point, *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=_env(),
        bufsize=0,
    )


def _kill_at(point: str, argv: list[str]) -> None:
    proc = _ilrl(point, argv)
    try:
        assert _Lines(proc).next(timeout=120) == f"paused {point}"
    finally:
        proc.kill()  # SIGKILL
        proc.wait(timeout=30)
        proc.stdout.close()  # type: ignore[union-attr]
        proc.stderr.close()  # type: ignore[union-attr]
    assert proc.returncode == -signal.SIGKILL


def _finish(argv: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(CHILD), "-", *argv],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=300,
    )


def _episodes(out: Path) -> tuple[list, list]:
    with ExperienceStore.open(out / STORE_FILENAME, read_only=True) as store:
        episodes = [dataclasses.replace(e, time_s=0.0) for e in store.episodes()]
        return episodes, list(store.demonstrations())


def _stored(out: Path) -> int:
    if not (out / STORE_FILENAME).exists():
        return -1
    with ExperienceStore.open(out / STORE_FILENAME, read_only=True) as store:
        return len(store)


@pytest.mark.slow
def test_a_run_killed_at_every_point_resumes_to_the_uninterrupted_episodes(tmp_path: Path):
    pytest.importorskip("matplotlib", exc_type=ModuleNotFoundError)
    reference = tmp_path / "reference"
    done = _finish([*ARGS, "--out", str(reference)])
    assert done.returncode == 0, done.stderr

    out = tmp_path / "killed"
    argv = [*ARGS, "--out", str(out)]
    log = []
    for i, point in enumerate(KILL_POINTS):
        started = i > 0 and _stored(out) >= 0
        _kill_at(point, [*argv, "--resume"] if started else argv)
        log.append((point, _stored(out)))
        if i == 0:  # the store was never in place: nothing to resume, and it says so
            refused = _finish([*argv, "--resume"])
            assert refused.returncode == 2 and "nothing to resume" in refused.stderr
            assert refused.stderr.count("\n") == 1 and "Traceback" not in refused.stderr
        if point.startswith("txn:"):  # the episode was not committed, the ones before were
            assert _stored(out) == int(point[4:]) - 1, log
        elif point.startswith("commit:"):
            assert _stored(out) == int(point[7:]), log
    assert log[0] == ("before:link:experience.sqlite", -1)  # no half-made store
    assert log[1] == ("after:link:experience.sqlite", 0)  # an empty store, resumable

    resumed = _finish([*argv, "--resume"])  # after the last kill: the outputs being written
    assert resumed.returncode == 0, resumed.stderr
    assert resumed.stderr == ""

    assert _episodes(out) == _episodes(reference)
    assert rows_without_time(out / "episodes.csv") == rows_without_time(reference / "episodes.csv")
    assert (out / "config.toml").read_text() == (reference / "config.toml").read_text()
    summary = json.loads((out / "summary.json").read_text())
    ref = json.loads((reference / "summary.json").read_text())
    timing = {k for k in ref if "time" in k} | {"resumed_at_episode", "episodes_run"}
    assert {k: v for k, v in summary.items() if k not in timing} == {
        k: v for k, v in ref.items() if k not in timing
    }
    assert summary["complete"] and summary["episodes"] == EPISODES
    figures = sorted(p.name for p in reference.glob("*.png"))
    assert {"fig5_decisions.png", "fig6_rewards.png"} <= set(figures)
    assert sorted(p.name for p in out.glob("*.png")) == figures
    for name in figures:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    left = sorted(p.name for p in out.iterdir() if p.name.endswith(TEMPORARY_SUFFIX))
    assert left == [], f"temporary files left: {left}"
    # Closed cleanly: every episode is in the store's file, no journal or WAL holds any
    # (a reader may leave an empty -wal, and a -shm index).
    for sidecar in ("-wal", "-journal"):
        path = out / (STORE_FILENAME + sidecar)
        assert not path.exists() or path.stat().st_size == 0, sidecar
    print("kills (point, episodes stored after it):", log)
