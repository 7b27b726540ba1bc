"""Issue 29 (4): a full disk ends ``ilrl run`` with one line and exit 2, the store intact.

The disk fills at the lowest level the run writes through: SQLite's own I/O at
the store's creation and at a commit (SQLite reports ``disk I/O error`` and
``database or disk is full``, as it did on a 32 KB tmpfs), and ``os.fsync``
of an output's temporary file (where a full disk surfaces for a buffered
write). Each is injected; a real tiny tmpfs needs root.
"""

from __future__ import annotations

import errno
import os
import sqlite3
from pathlib import Path

import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)

import ilrl.files
import ilrl.store
from ilrl.cli import main
from ilrl.files import TEMPORARY_SUFFIX
from ilrl.store import STORE_FILENAME, ExperienceStore

ARGV = ["run", "single-box", "--episodes", "2", "--quiet", "--no-figures", "--out"]


def run(out: Path, capsys, *more: str) -> tuple[int, str]:
    rc = main([*ARGV, str(out), *more])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return rc, err


def one_line(err: str) -> str:
    lines = err.rstrip("\n").split("\n")
    assert len(lines) == 1, err
    assert lines[0].startswith("ilrl run: error: ") and len(lines[0]) < 600, err
    return lines[0]


def intact(out: Path) -> int:
    path = out / STORE_FILENAME
    conn = sqlite3.connect(path)
    try:
        assert conn.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
    finally:
        conn.close()
    with ExperienceStore.open(path, read_only=True) as store:
        episodes = list(store.episodes())
        list(store.demonstrations())
    assert [ep.episode for ep in episodes] == list(range(1, len(episodes) + 1))
    return len(episodes)


def no_temporaries(out: Path) -> None:
    assert not [p.name for p in out.iterdir() if TEMPORARY_SUFFIX in p.name]


def test_a_full_disk_at_the_stores_creation(tmp_path: Path, capsys, monkeypatch):
    def full(conn, *, read_only):
        raise sqlite3.OperationalError("disk I/O error")  # what a 32 KB tmpfs gave

    monkeypatch.setattr(ilrl.store, "_configure", full)
    out = tmp_path / "run"
    rc, err = run(out, capsys)
    assert rc == 2
    line = one_line(err)
    assert f"cannot create {out / STORE_FILENAME}" in line and "is the disk full" in line
    assert not (out / STORE_FILENAME).exists()  # nothing half-made
    no_temporaries(out)


def test_a_full_disk_at_a_commit_stops_the_run_resumably(tmp_path: Path, capsys, monkeypatch):
    real = ExperienceStore.append

    def append(self, episode, demonstration=None, **options):
        if episode.episode == 2:
            raise sqlite3.OperationalError("database or disk is full")
        real(self, episode, demonstration, **options)

    monkeypatch.setattr(ExperienceStore, "append", append)
    out = tmp_path / "run"
    rc, err = run(out, capsys)
    assert rc == 2  # not 1: no episode crashed, and --resume will not fail the same way
    line = one_line(err)
    assert "cannot commit episode 2" in line and "the disk is full" in line
    assert "The 1 committed episodes are kept" in line and "--resume" in line
    assert intact(out) == 1
    monkeypatch.setattr(ExperienceStore, "append", real)
    rc = main([*ARGV, str(out), "--resume"])
    assert rc == 0 and intact(out) == 2


def test_a_full_disk_at_the_outputs(tmp_path: Path, capsys, monkeypatch):
    real = os.fsync

    def fsync(fd: int) -> None:
        # Only the outputs' temporary files: SQLite syncs in C, unaffected.
        if TEMPORARY_SUFFIX in os.readlink(f"/proc/self/fd/{fd}"):
            raise OSError(errno.ENOSPC, "No space left on device")
        real(fd)

    if not os.path.isdir("/proc/self/fd"):
        pytest.skip("needs /proc to tell the files apart")
    monkeypatch.setattr(ilrl.files.os, "fsync", fsync)
    out = tmp_path / "run"
    rc, err = run(out, capsys)
    assert rc == 2
    line = one_line(err)
    assert f"cannot write the run's outputs in {out}: no space left on the device" in line
    assert "The 2 committed episodes are kept" in line
    assert intact(out) == 2
    assert not (out / "episodes.csv").exists()  # never half of it
    no_temporaries(out)


def test_a_full_disk_when_a_persons_answer_is_kept_stops_the_run_before_it_acts(
    tmp_path: Path, capsys, monkeypatch
):
    import io

    real = ExperienceStore.record_answer

    def record_answer(self, episode, kind, value):
        if episode == 2:
            raise sqlite3.OperationalError("database or disk is full")
        real(self, episode, kind, value)

    monkeypatch.setattr(ExperienceStore, "record_answer", record_answer)
    for name in ("DISPLAY", "WAYLAND_DISPLAY"):  # the terminal teacher: no window
        monkeypatch.delenv(name, raising=False)
    sequence = "grasp:start_0 displace:target_0 retract:rest"
    monkeypatch.setattr("sys.stdin", io.StringIO(f"{sequence}\ny\n"))
    out = tmp_path / "run"
    rc, err = run(out, capsys, "--teacher", "terminal")
    assert rc == 2
    line = one_line(err)
    assert f"cannot keep episode 2's answer in {out / STORE_FILENAME}" in line
    assert "the disk is full" in line and "--resume" in line
    assert intact(out) == 1  # episode 2 was not run on an answer that was not kept
    monkeypatch.setattr(ExperienceStore, "record_answer", real)
    monkeypatch.setattr("sys.stdin", io.StringIO("y\n"))
    rc = main([*ARGV, str(out), "--teacher", "terminal", "--resume"])
    assert rc == 0 and intact(out) == 2
