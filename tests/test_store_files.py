"""The store's files on disk: where ``create`` puts them, what ``open`` and
``close`` leave behind, and the refusals that name the file and what is wrong.

The checks read the files themselves (bytes, SQLite headers, a second
``sqlite3`` connection) rather than the store's own view of them.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import sqlite3
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from ilrl.store import APPLICATION_ID, ExperienceStore, NotAStoreError, StoreError
from test_store import episode


def count_episodes(path: Path) -> int:
    conn = sqlite3.connect(path)
    try:
        return int(conn.execute("SELECT COUNT(*) FROM episodes").fetchone()[0])
    finally:
        conn.close()


def journal_mode_bytes(path: Path) -> bytes:
    """Bytes 18-19 of an SQLite file: 1, 1 for a rollback journal, 2, 2 for WAL."""
    return path.read_bytes()[18:20]


def exact(message: str) -> str:
    return f"^{re.escape(message)}$"


@pytest.fixture
def path(tmp_path: Path) -> Path:
    return tmp_path / "run" / "experience.sqlite"


# ----------------------------------------------------------------- create
def test_create_makes_missing_parent_directories(tmp_path: Path):
    path = tmp_path / "a" / "b" / "c" / "experience.sqlite"
    with ExperienceStore.create(path, experiment="x", seed=0) as store:
        assert store.path == path
    assert count_episodes(path) == 0
    assert sorted(p.name for p in path.parent.iterdir()) == ["experience.sqlite"]


def test_create_and_open_take_str_paths_and_refuse_others(path: Path):
    with ExperienceStore.create(str(path), experiment="x", seed=0) as store:
        assert store.path == path and isinstance(store.path, Path)
    with ExperienceStore.open(str(path)) as store:
        assert store.path == path
    message = "a store path must be a str or a path, got int"
    with pytest.raises(TypeError, match=exact(message)):
        ExperienceStore.open(3)  # type: ignore[arg-type]
    with pytest.raises(
        TypeError, match=exact("a store path must be a str or a path, got NoneType")
    ):
        ExperienceStore.create(None, experiment="x", seed=0)  # type: ignore[arg-type]
    with ExperienceStore.open(path) as store:
        with pytest.raises(
            TypeError, match=exact("a store path must be a str or a path, got list")
        ):
            store.export_csv([1])  # type: ignore[arg-type]


@pytest.mark.parametrize("experiment", ["", 3, None])
def test_create_refuses_an_experiment_that_is_not_a_non_empty_str(path: Path, experiment):
    message = f"experiment must be a non-empty str, got {experiment!r}"
    with pytest.raises(TypeError, match=exact(message)):
        ExperienceStore.create(path, experiment=experiment, seed=0)
    assert not path.exists()


def test_create_refuses_config_that_json_cannot_hold(path: Path):
    with pytest.raises(ValueError, match=r"^config must be JSON-serialisable \(str keys"):
        ExperienceStore.create(path, experiment="x", seed=0, config={"lr": float("nan")})
    with pytest.raises(TypeError, match=r"^config must be a mapping with str keys, got tuple$"):
        ExperienceStore.create(path, experiment="x", seed=0, config=(1,))  # type: ignore[arg-type]
    assert not path.parent.exists() or not any(path.parent.iterdir())


def test_create_does_not_follow_a_dangling_link_at_the_path(path: Path):
    # A dangling symbolic link "does not exist" for Path.exists, but it is a
    # name in the directory: create must not replace it (nor create its target).
    path.parent.mkdir(parents=True)
    target = path.parent / "elsewhere.sqlite"
    path.symlink_to(target)
    message = f"{path} appeared while the store was being created; refusing to overwrite it"
    with pytest.raises(FileExistsError, match=exact(message)):
        ExperienceStore.create(path, experiment="x", seed=0)
    assert path.is_symlink() and os.readlink(path) == str(target) and not target.exists()
    assert sorted(p.name for p in path.parent.iterdir()) == ["experience.sqlite"]  # no .tmp


def _no_hard_links(src, dst, *args, **kwargs):
    raise PermissionError(1, "Operation not permitted (no hard links here)")


def test_create_without_hard_links_moves_the_file_into_place(path: Path, monkeypatch):
    # Some file systems (FAT, some network and FUSE mounts) have no hard links;
    # the test's own file system has them, so os.link stands in for one that
    # refuses them as such a file system does.
    monkeypatch.setattr(os, "link", _no_hard_links)
    with ExperienceStore.create(path, experiment="x", seed=4) as store:
        store.append(episode(1))
    assert count_episodes(path) == 1
    assert sorted(p.name for p in path.parent.iterdir()) == ["experience.sqlite"]
    with ExperienceStore.open(path) as store:
        assert store.meta.seed == 4


def test_create_without_hard_links_still_never_overwrites(path: Path, monkeypatch):
    # Another process creates the file between the first check and the move.
    def other_process_wins(src, dst, *args, **kwargs):
        Path(dst).write_text("someone else's file")
        _no_hard_links(src, dst)

    path.parent.mkdir(parents=True)
    monkeypatch.setattr(os, "link", other_process_wins)
    with pytest.raises(FileExistsError, match=exact(f"{path} already exists")):
        ExperienceStore.create(path, experiment="x", seed=0)
    assert path.read_text() == "someone else's file"
    assert sorted(p.name for p in path.parent.iterdir()) == ["experience.sqlite"]


def _live_copy(source: Path, episodes: int, dest: Path) -> None:
    """Copy a store's file and its write-ahead log while its run is still open."""
    with ExperienceStore.create(source, experiment="other", seed=8) as store:
        for n in range(1, episodes + 1):
            store.append(episode(n))
        assert Path(f"{source}-wal").stat().st_size > 0
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(source, dest)
        shutil.copyfile(f"{source}-wal", f"{dest}-wal")


def test_force_removes_a_stale_write_ahead_log(tmp_path: Path, path: Path):
    # The log left by the file being replaced must not be replayed into the new store.
    _live_copy(tmp_path / "other" / "experience.sqlite", 3, path)
    with ExperienceStore.create(path, experiment="new", seed=1, force=True) as store:
        assert len(store) == 0 and store.meta.experiment == "new"
    assert count_episodes(path) == 0


def _hot_journal(tmp_path: Path) -> bytes:
    """The rollback journal of another database, as a crash mid-write leaves it."""
    other = tmp_path / "journalled.sqlite"
    conn = sqlite3.connect(other, isolation_level=None)
    try:
        conn.execute("PRAGMA journal_mode=DELETE")
        conn.execute("CREATE TABLE t (x)")
        conn.execute("BEGIN")
        conn.executemany("INSERT INTO t VALUES (?)", [("y" * 500,)] * 200)
        conn.execute("COMMIT")
        conn.execute("PRAGMA cache_size=1")  # spill: the journal is written now
        conn.execute("BEGIN")
        conn.execute("UPDATE t SET x = 'z'")
        journal = Path(f"{other}-journal").read_bytes()
        conn.execute("ROLLBACK")
    finally:
        conn.close()
    assert len(journal) > 4096
    return journal


def test_force_removes_a_stale_rollback_journal(tmp_path: Path, path: Path):
    # A hot journal beside the new file would be played back into it.
    with ExperienceStore.create(path, experiment="old", seed=0) as store:
        store.append(episode(1))
    Path(f"{path}-journal").write_bytes(_hot_journal(tmp_path))
    with ExperienceStore.create(path, experiment="new", seed=1, force=True) as store:
        store.append(episode(1))
    assert not Path(f"{path}-journal").exists()
    conn = sqlite3.connect(path)
    try:
        assert conn.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
    finally:
        conn.close()
    with ExperienceStore.open(path) as store:
        assert len(store) == 1 and store.meta.experiment == "new"


def test_force_leaves_no_sidecar_behind(path: Path):
    path.parent.mkdir(parents=True)
    path.write_text("not a store")
    for suffix in ("-wal", "-shm", "-journal"):
        Path(f"{path}{suffix}").write_bytes(b"")
    with ExperienceStore.create(path, experiment="x", seed=0, force=True):
        pass
    assert sorted(p.name for p in path.parent.iterdir()) == ["experience.sqlite"]


# ------------------------------------------------------------------- open
def test_open_refusals_name_the_file_and_what_it_is(tmp_path: Path):
    empty = tmp_path / "empty.sqlite"
    empty.write_bytes(b"")
    message = f"{empty} is not an ilrl experience store: it is an empty file"
    with pytest.raises(NotAStoreError, match=exact(message)):
        ExperienceStore.open(empty)
    text = tmp_path / "text.sqlite"
    text.write_text("episode,reward\n1,0.5\n")
    message = f"{text} is not an ilrl experience store: it is not an SQLite database"
    with pytest.raises(NotAStoreError, match=exact(message)):
        ExperienceStore.open(text, read_only=True)
    message = (
        f"{tmp_path} is a directory; give the store's file, e.g. {tmp_path / 'experience.sqlite'}"
    )
    with pytest.raises(IsADirectoryError, match=exact(message)):
        ExperienceStore.open(tmp_path)
    with pytest.raises(IsADirectoryError, match=exact(message)):
        ExperienceStore.create(tmp_path, experiment="x", seed=0)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty.sqlite", "text.sqlite"]


def test_an_sqlite_header_over_garbage_is_refused(tmp_path: Path):
    p = tmp_path / "e.sqlite"
    p.write_bytes(b"SQLite format 3\x00" + b"\x00" * 84)
    message = f"cannot read {p} as an experience store: file is not a database"
    with pytest.raises(StoreError, match=exact(message)):
        ExperienceStore.open(p)


def test_application_id_with_no_schema_version(tmp_path: Path):
    p = tmp_path / "odd.sqlite"
    conn = sqlite3.connect(p)
    conn.execute(f"PRAGMA application_id={APPLICATION_ID}")
    conn.execute("CREATE TABLE x (y)")
    conn.commit()
    conn.close()
    with pytest.raises(NotAStoreError, match=exact(f"{p} has no ilrl schema (user_version 0)")):
        ExperienceStore.open(p)


def test_path_and_repr(path: Path):
    store = ExperienceStore.create(path, experiment="x", seed=0)
    try:
        assert store.path == path
        assert repr(store) == f"ExperienceStore({str(path)!r}, 0 episodes)"
        store.append(episode(1))
        store.append(episode(2))
        assert repr(store) == f"ExperienceStore({str(path)!r}, 2 episodes)"
    finally:
        store.close()
    assert repr(store) == f"ExperienceStore({str(path)!r}, closed)"
    with pytest.raises(StoreError, match=exact(f"the experience store {path} is closed")):
        store.next_episode  # noqa: B018
    with ExperienceStore.open(path, read_only=True) as reader:
        assert reader.path == path
        assert repr(reader) == f"ExperienceStore({str(path)!r}, 2 episodes)"


def test_reading_a_copy_of_a_live_run_changes_none_of_its_files(tmp_path: Path):
    # A read-only open must not write: not even the checkpoint SQLite makes when
    # the last writable connection to a database closes.
    copy = tmp_path / "copy" / "experience.sqlite"
    _live_copy(tmp_path / "live" / "experience.sqlite", 3, copy)
    files = (copy, Path(f"{copy}-wal"))
    before = [p.read_bytes() for p in files]
    with ExperienceStore.open(copy, read_only=True) as reader:
        assert [e.episode for e in reader.episodes()] == [1, 2, 3]
    assert [p.read_bytes() for p in files] == before
    # The file alone does not hold the episodes yet: they are in the log.
    shutil.copyfile(copy, tmp_path / "alone.sqlite")
    assert count_episodes(tmp_path / "alone.sqlite") == 0
    # Opened for writing and closed, the file holds them.
    with ExperienceStore.open(copy) as store:
        assert len(store) == 3
    assert not Path(f"{copy}-wal").exists()
    shutil.copyfile(copy, tmp_path / "alone.sqlite")
    assert count_episodes(tmp_path / "alone.sqlite") == 3


def test_a_store_in_rollback_journal_mode(path: Path):
    # E.g. after "PRAGMA journal_mode=DELETE" by another tool: read-only it is
    # read as it is; opened for writing it is switched back to WAL.
    with ExperienceStore.create(path, experiment="x", seed=0) as store:
        store.append(episode(1))
    conn = sqlite3.connect(path)
    assert conn.execute("PRAGMA journal_mode=DELETE").fetchone() == ("delete",)
    conn.close()
    assert journal_mode_bytes(path) == b"\x01\x01"
    with ExperienceStore.open(path, read_only=True) as reader:
        assert [e.episode for e in reader] == [1]
    assert journal_mode_bytes(path) == b"\x01\x01"
    assert sorted(p.name for p in path.parent.iterdir()) == ["experience.sqlite"]
    with ExperienceStore.open(path) as store:
        store.append(episode(2))
        assert journal_mode_bytes(path) == b"\x02\x02"
    assert count_episodes(path) == 2


# ------------------------------------------------------------------ close
def test_close_moves_the_log_into_the_file_while_others_read(path: Path):
    # With another connection open, SQLite's own checkpoint at the last close
    # does not happen: the store's checkpoint on close must.
    with ExperienceStore.create(path, experiment="x", seed=0):
        pass
    reader = sqlite3.connect(path)
    try:
        assert count_episodes(path) == 0
        reader.execute("SELECT COUNT(*) FROM meta").fetchone()
        store = ExperienceStore.open(path)
        for n in (1, 2, 3):
            store.append(episode(n))
        assert Path(f"{path}-wal").stat().st_size > 0
        store.close()
        assert Path(f"{path}-wal").stat().st_size == 0  # TRUNCATE
        alone = path.with_name("alone.sqlite")
        shutil.copyfile(path, alone)
        assert count_episodes(alone) == 3
        assert reader.execute("SELECT COUNT(*) FROM episodes").fetchone() == (3,)
    finally:
        reader.close()


# ---------------------------------------------------- files it cannot write
@contextlib.contextmanager
def _write_protected(target: Path) -> Iterator[None]:
    """``target`` made unwritable: chmod a-w, and for root (whom modes do not
    stop) the immutable attribute, as on a read-only mount."""
    mode = target.stat().st_mode
    target.chmod(mode & ~0o222)
    immutable = False
    try:
        if os.geteuid() == 0:
            done = subprocess.run(["chattr", "+i", str(target)], capture_output=True, check=False)
            if done.returncode != 0:
                pytest.skip(f"cannot make {target} unwritable for root: no chattr +i")
            immutable = True
        assert not os.access(target, os.W_OK)
        yield
    finally:
        if immutable:
            subprocess.run(["chattr", "-i", str(target)], check=True)
        target.chmod(mode)


@pytest.mark.skipif(shutil.which("chattr") is None and os.geteuid() == 0, reason="root, no chattr")
@pytest.mark.parametrize("what", ["file", "directory"])
def test_an_unwritable_store_is_refused_for_writing_and_read_as_is(path: Path, what: str):
    with ExperienceStore.create(path, experiment="x", seed=0) as store:
        store.append(episode(1))
    before = sorted(p.name for p in path.parent.iterdir())
    target = path if what == "file" else path.parent
    with _write_protected(target):
        message = (
            f"cannot write to {path}: its {what} {target} is read-only; make it writable "
            f"(chmod u+w) to continue the run, or copy the run elsewhere"
        )
        with pytest.raises(StoreError, match=exact(message)):
            ExperienceStore.open(path)
        assert sorted(p.name for p in path.parent.iterdir()) == before
        if what == "file":  # (in an unwritable directory SQLite cannot make the -shm file)
            with ExperienceStore.open(path, read_only=True) as reader:
                assert [e.episode for e in reader] == [1]
