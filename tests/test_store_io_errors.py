"""The store where SQLite itself fails: no shared memory for WAL, a checkpoint that cannot write.

Nothing here mocks SQLite or the store. The failures are SQLite's own, brought
about in the test process itself (mutmut switches a mutant on only inside its
own process, so a child process would run the original code):

- *No shared memory*: SQLite's ``unix-none`` and ``unix-dotfile`` VFSes (its
  Unix file access for file systems whose POSIX locks do not work, such as some
  network shares) have no shared-memory methods, so on them SQLite will not
  switch a database to WAL: ``PRAGMA journal_mode=WAL`` answers the old mode.
  The store names no VFS in its URI, so the test makes one of them SQLite's
  default for a moment (``sqlite3_vfs_register(vfs, 1)``, SQLite's C API,
  through :mod:`ctypes`) and restores the default ``unix`` one after.
- *A checkpoint that cannot write*: with ``RLIMIT_FSIZE`` at 0 every write to a
  regular file fails (``EFBIG``; Python ignores ``SIGXFSZ``), so the WAL
  checkpoint at close fails with ``SQLITE_IOERR_WRITE`` ("disk I/O error"),
  as it would on a full or failing disk. Lowering a soft limit and raising it
  back up to the hard one needs no privilege.
"""

from __future__ import annotations

import contextlib
import ctypes
import re
import resource
import signal
import sqlite3
from collections.abc import Iterator
from pathlib import Path

import pytest

from ilrl.store import ExperienceStore, StoreError
from test_store import episode

#: The refusal of a store SQLite cannot put in WAL mode (the old mode is 'delete').
NO_WAL = (
    "could not switch the store to WAL mode (got 'delete'); is it on a file system "
    "without shared-memory support (e.g. a network share)?"
)

#: SQLite's Unix VFSes without shared memory (xShmMap), hence without WAL.
NO_SHM_VFSES = ["unix-none", "unix-dotfile"]


def exact(message: str) -> str:
    return f"^{re.escape(message)}$"


def _sqlite_library() -> ctypes.CDLL:
    """The SQLite library that Python's sqlite3 module runs on (not another copy)."""
    import _sqlite3

    lib = ctypes.CDLL(_sqlite3.__file__)  # its symbols and those of its libsqlite3
    try:
        lib.sqlite3_vfs_find.restype = ctypes.c_void_p
        lib.sqlite3_vfs_find.argtypes = [ctypes.c_char_p]
        lib.sqlite3_vfs_register.restype = ctypes.c_int
        lib.sqlite3_vfs_register.argtypes = [ctypes.c_void_p, ctypes.c_int]
    except AttributeError:
        pytest.skip("this Python's SQLite does not export its VFS functions")
    return lib


@contextlib.contextmanager
def default_vfs(name: str) -> Iterator[None]:
    """Make SQLite's VFS ``name`` the default one for new connections, then restore it."""
    lib = _sqlite_library()
    before = lib.sqlite3_vfs_find(None)
    vfs = lib.sqlite3_vfs_find(name.encode())
    assert before and vfs, f"SQLite has no {name} VFS"
    assert lib.sqlite3_vfs_register(vfs, 1) == 0
    try:
        yield
    finally:
        assert lib.sqlite3_vfs_register(before, 1) == 0
        assert lib.sqlite3_vfs_find(None) == before


@contextlib.contextmanager
def no_file_writes() -> Iterator[None]:
    """Every write to a regular file by this process fails with EFBIG, for a moment.

    Nothing may print inside: captured output goes to a file too.
    """
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    handler = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (0, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
        signal.signal(signal.SIGXFSZ, handler)


def count_episodes(path: Path) -> int:
    conn = sqlite3.connect(path)
    try:
        return int(conn.execute("SELECT COUNT(*) FROM episodes").fetchone()[0])
    finally:
        conn.close()


@pytest.mark.parametrize("vfs", NO_SHM_VFSES)
def test_creating_a_store_where_sqlite_has_no_shared_memory_is_refused(tmp_path: Path, vfs):
    path = tmp_path / "run" / "experience.sqlite"
    with default_vfs(vfs), pytest.raises(StoreError, match=exact(NO_WAL)):
        ExperienceStore.create(path, experiment="x", seed=0)
    # Nothing is left behind: neither the store nor its temporary sibling.
    assert list(path.parent.iterdir()) == []
    # With the default VFS back, the same path takes a store.
    with ExperienceStore.create(path, experiment="x", seed=0) as store:
        store.append(episode(1))
    assert count_episodes(path) == 1


@pytest.mark.parametrize("vfs", NO_SHM_VFSES)
def test_resuming_a_rollback_journal_store_without_shared_memory_is_refused(tmp_path: Path, vfs):
    # A store taken out of WAL mode (sqlite3 experience.sqlite "PRAGMA journal_mode=DELETE").
    path = tmp_path / "experience.sqlite"
    with ExperienceStore.create(path, experiment="x", seed=0) as store:
        store.append(episode(1))
    conn = sqlite3.connect(path)
    assert conn.execute("PRAGMA journal_mode=DELETE").fetchone() == ("delete",)
    conn.close()
    before = path.read_bytes()
    with default_vfs(vfs):
        with pytest.raises(StoreError, match=exact(NO_WAL)):
            ExperienceStore.open(path)
        # Reading needs no WAL: a read-only open still works.
        with ExperienceStore.open(path, read_only=True) as store:
            assert [e.episode for e in store] == [1]
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["experience.sqlite"]


def test_close_survives_a_checkpoint_that_cannot_write(tmp_path: Path):
    path = tmp_path / "experience.sqlite"
    wal = tmp_path / "experience.sqlite-wal"
    store = ExperienceStore.create(path, experiment="x", seed=0)
    for n in (1, 2, 3):
        store.append(episode(n))
    assert wal.stat().st_size > 0  # the episodes are in the log, not yet in the file
    before = path.read_bytes()
    with no_file_writes():
        store.close()  # the checkpoint fails (SQLITE_IOERR_WRITE); close does not
    assert store.closed
    with pytest.raises(StoreError, match="is closed"):
        len(store)
    # The checkpoint wrote nothing, and SQLite kept the log with the episodes in it.
    assert path.read_bytes() == before
    assert wal.stat().st_size > 0
    # Nothing is lost: the next open reads every episode, and its close checkpoints.
    with ExperienceStore.open(path) as store:
        assert [e.episode for e in store] == [1, 2, 3]
        store.append(episode(4))
    assert [p.name for p in tmp_path.iterdir()] == ["experience.sqlite"]
    assert count_episodes(path) == 4
