"""Writing files so that a crash or a kill never leaves a half-written one.

Every file ilrl writes goes through :func:`atomic_output`: the content is
written to a fresh temporary file beside the destination (a unique name from
``tempfile.mkstemp``, so a symlink planted under a predictable name is
never followed), flushed to disk, and moved over the destination with
:func:`os.replace`. Readers see the old file or the new one, never a mixture.
:func:`remove_stale_temporaries` clears what a kill left behind.

Example:
    >>> from ilrl.files import atomic_write_text
    >>> path = atomic_write_text(tmp_path / "summary.json", "{}\\n")  # doctest: +SKIP
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

__all__ = [
    "LOCK_FILENAME",
    "TEMPORARY_SUFFIX",
    "DirectoryBusy",
    "atomic_output",
    "atomic_write",
    "atomic_write_text",
    "directory_lock",
    "fsync_directory",
    "hold_directory",
    "remove_stale_temporaries",
]

#: Every temporary file ends so, and starts with a dot and the destination's name.
TEMPORARY_SUFFIX = ".tmp"
#: The lock file :func:`directory_lock` holds inside a run's (or a sweep's) directory.
LOCK_FILENAME = ".lock"
#: What SQLite adds to a database's name for its side files (a store built at a
#: temporary name has them too).
_SQLITE_SIDECARS = ("-wal", "-shm", "-journal")


class DirectoryBusy(RuntimeError):
    """Another process holds the directory's lock; the message names its pid."""


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextmanager
def atomic_output(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary path to build ``path`` at; moved into place when the block succeeds.

    Args:
        path: The destination. Its directory must exist.

    Yields:
        The temporary file's path (created empty, with the umask's mode). If
        the block raises, the temporary file is removed and the destination
        is left as it was.
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    # Beside the destination: os.replace is atomic only within one file system.
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=TEMPORARY_SUFFIX, dir=directory)
    os.close(fd)
    tmp = Path(name)
    try:
        # mkstemp makes the file private (0600); give it the mode a plain
        # open() would have, so the result is an ordinary file.
        os.chmod(tmp, 0o666 & ~_umask())
        yield tmp
        with open(tmp, "rb+") as handle:
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    finally:
        # Never leave the temporary file behind, whatever interrupted us.
        tmp.unlink(missing_ok=True)


def atomic_write(path: str | os.PathLike[str], write: Callable[[IO[bytes]], Any]) -> Path:
    """Write a file atomically: ``write(fileobj)`` into a temporary file, then rename.

    Args:
        path: The destination. Its directory must exist.
        write: Called with a binary file object open for writing.

    Returns:
        The destination as a :class:`~pathlib.Path`.
    """
    with atomic_output(path) as tmp, open(tmp, "wb") as handle:
        write(handle)
    return Path(path)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    return atomic_write(path, lambda handle: handle.write(text.encode("utf-8")))


def fsync_directory(directory: str | os.PathLike[str]) -> None:
    """Make a new directory entry durable (against power loss; a kill needs nothing)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # pragma: no cover - e.g. Windows cannot open a directory
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - some file systems refuse fsync on directories
        pass
    finally:
        os.close(fd)


def remove_stale_temporaries(directory: str | os.PathLike[str]) -> list[Path]:
    """Delete the temporary files a killed writer left in ``directory``; returns them.

    Only names of :func:`atomic_output`'s form (``.NAME.XXXXXXXX.tmp``)
    are touched, and only regular files, never links.
    """
    removed = []
    for suffix in ("", *_SQLITE_SIDECARS):
        for entry in sorted(Path(directory).glob(".*" + TEMPORARY_SUFFIX + suffix)):
            if entry.is_file() and not entry.is_symlink():
                entry.unlink(missing_ok=True)
                removed.append(entry)
    return removed


def _holder(fd: int) -> str:
    try:
        text = os.pread(fd, 64, 0).decode("ascii", "replace").strip()
    except OSError:  # pragma: no cover - unreadable lock file
        text = ""
    return f"pid {text}" if text.isdigit() else "a process whose pid it did not record"


@contextmanager
def directory_lock(directory: str | os.PathLike[str], what: str = "run") -> Iterator[Path]:
    """Hold an exclusive lock on a directory while the block runs.

    The lock is ``fcntl.flock`` on ``DIRECTORY/.lock`` (created if missing,
    never through a symlink), which holds the holder's pid. The kernel drops
    the lock when its holder exits, however it exits (even ``kill -9``), so a
    stale lock file never blocks anyone. Without ``fcntl`` (Windows) no lock
    is taken.

    Args:
        directory: The directory; created (with its parents) if missing.
        what: What the directory holds, for the message (``"run"``, ``"sweep"``).

    Yields:
        The lock file's path.

    Raises:
        DirectoryBusy: If another process (or another open in this one) holds it.
        OSError: If the lock file cannot be created (e.g. a symlink stands there).
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / LOCK_FILENAME
    try:
        import fcntl
    except ModuleNotFoundError:  # pragma: no cover - Windows
        yield path
        return
    flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags, 0o644)
    except OSError as exc:
        raise OSError(
            exc.errno,
            f"cannot open the lock file {path}: {exc.strerror} (remove what stands there)",
        ) from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise DirectoryBusy(
                f"{directory} is in use: another ilrl {what} ({_holder(fd)}) is writing to it; "
                f"wait for it to end (or stop it), or choose another --out"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        yield path
    finally:
        os.close(fd)  # releases the lock


def hold_directory(
    directory: str | os.PathLike[str], what: str, error: type[Exception]
) -> contextlib.ExitStack:
    """Take :func:`directory_lock` now, with its failures as ``error``; close it to release.

    For a caller that checks the lock before its block begins, and reports a
    busy directory (or one that cannot be used) in its own error type: an
    ``error`` is raised with the holder's pid, or with why the directory
    cannot be used.
    """
    stack = contextlib.ExitStack()
    try:
        stack.enter_context(directory_lock(directory, what))
    except DirectoryBusy as exc:
        raise error(str(exc)) from None
    except OSError as exc:
        raise error(f"cannot use --out {directory}: {exc}") from None
    return stack
