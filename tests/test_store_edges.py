"""The store at the edges of its file system and of its inputs: the longest
names, a lock held by another connection, a stale ``-shm`` that is another
file's name, and an episode's metrics changed after it was built."""

from __future__ import annotations

import os
import sqlite3
import threading
import time
from pathlib import Path

import pytest

from ilrl.store import LOCK_TIMEOUT_S, ExperienceStore, StoreError
from test_store import episode


def name_max(directory: Path) -> int:
    return os.pathconf(directory, "PC_NAME_MAX")


def test_a_store_may_have_the_longest_name_its_side_files_allow(tmp_path: Path):
    # SQLite keeps NAME-wal and NAME-shm beside the store: 4 bytes longer.
    longest = name_max(tmp_path) - 4
    path = tmp_path / ("x" * (longest - len(".sqlite")) + ".sqlite")
    with ExperienceStore.create(path, experiment="x", seed=0) as store:
        store.append(episode(1))
    with ExperienceStore.open(path, read_only=True) as store:
        assert [e.episode for e in store.episodes()] == [1]
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary


def test_a_name_too_long_is_refused_by_its_length(tmp_path: Path):
    longest = name_max(tmp_path) - 4
    path = tmp_path / ("x" * (longest + 1))
    with pytest.raises(
        StoreError,
        match=rf"^cannot create .*: its name is {longest + 1} bytes long, and SQLite's files "
        rf"beside it \(its name with -wal and -shm added\) would not fit this file system's "
        rf"names; choose a name of at most {longest} bytes$",
    ):
        ExperienceStore.create(path, experiment="x", seed=0)
    path = tmp_path / ("x" * (name_max(tmp_path) + 1))
    with pytest.raises(StoreError, match=r"^cannot create .*: File name too long$"):
        ExperienceStore.create(path, experiment="x", seed=0)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_a_write_waits_for_another_connections_lock(tmp_path: Path):
    # Another process may hold the write lock for a while (longer than
    # sqlite3's default wait of 5 s); the store waits for it, up to
    # LOCK_TIMEOUT_S, instead of failing.
    held_s = 6.0
    assert LOCK_TIMEOUT_S >= 5 * held_s
    path = tmp_path / "experience.sqlite"
    with ExperienceStore.create(path, experiment="x", seed=0) as store:
        other = sqlite3.connect(path, isolation_level=None, check_same_thread=False)
        other.execute("BEGIN IMMEDIATE")
        timer = threading.Timer(held_s, lambda: other.execute("ROLLBACK"))
        t0 = time.monotonic()
        timer.start()
        try:
            store.append(episode(1))
        finally:
            timer.join()
            other.close()
        assert time.monotonic() - t0 >= held_s - 0.5
        assert len(store) == 1


def test_replacing_a_store_unlinks_its_stale_shm_and_never_writes_it(tmp_path: Path):
    # The -shm beside the old store is removed, not opened and reused: another
    # name of that file (a hard link) keeps its bytes.
    path = tmp_path / "run" / "experience.sqlite"
    with ExperienceStore.create(path, experiment="old", seed=0):
        pass
    other = tmp_path / "other"
    other.write_bytes(b"\x01" * 32768)
    os.link(other, f"{path}-shm")
    with ExperienceStore.create(path, experiment="new", seed=1, force=True) as store:
        assert store.meta.experiment == "new"
    assert other.read_bytes() == b"\x01" * 32768


def test_metrics_changed_after_the_episode_was_built_are_stored_canonically(tmp_path: Path):
    path = tmp_path / "experience.sqlite"
    e = episode(1, metrics={})
    e.metrics["z"] = {"b": 1, "a": 2}
    e.metrics["a"] = 2
    with ExperienceStore.create(path, experiment="x", seed=0) as store:
        store.append(e)
    conn = sqlite3.connect(path)
    try:
        (text,) = conn.execute("SELECT metrics FROM episodes").fetchone()
    finally:
        conn.close()
    assert text == '{"a": 2, "z": {"a": 2, "b": 1}}'


def test_a_nan_metric_added_after_the_episode_was_built_is_refused(tmp_path: Path):
    path = tmp_path / "experience.sqlite"
    e = episode(1, metrics={})
    e.metrics["m"] = float("nan")
    with ExperienceStore.create(path, experiment="x", seed=0) as store:
        with pytest.raises(ValueError, match="not JSON compliant"):
            store.append(e)
        assert len(store) == 0
