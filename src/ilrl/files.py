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
import errno
import os
import sqlite3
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
    "check_path",
    "describe_os_error",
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


#: What each errno that a file system's state (not a bug) causes means, and what to do.
_OS_REASONS = {
    errno.ENOSPC: "no space left on the device; free some space and try again",
    errno.EDQUOT: "the disk quota is exceeded; free some space and try again",
    errno.EROFS: "the file system is read-only; choose a writable place",
    errno.EACCES: "permission denied; it is not writable (or readable) by this user",
    errno.EPERM: "the operation is not permitted here; choose another place",
    errno.ENAMETOOLONG: "a name in the path is longer than the file system allows "
    "(usually 255 bytes a name); choose a shorter one",
    errno.ELOOP: "the path has too many (or looping) symbolic links",
    errno.ENOTDIR: "a part of the path is not a directory",
    errno.EISDIR: "a directory stands where a file is wanted",
    errno.EIO: "an input/output error of the device",
}


def describe_os_error(exc: BaseException) -> str:
    """One line for an error of the file system (an OSError or SQLite's): what and what to do.

    SQLite reports a full disk as ``database or disk is full`` (or, when it
    cannot even create its files, ``disk I/O error``), without an errno.
    """
    if isinstance(exc, sqlite3.Error):
        text = str(exc)
        if "full" in text:
            return f"the disk is full (SQLite: {text}); free some space and try again"
        if "disk I/O error" in text:
            return (
                "SQLite reports a disk I/O error: is the disk full, or unable to hold "
                "SQLite's files? Free some space or choose another place"
            )
        return text
    number = getattr(exc, "errno", None)
    reason = _OS_REASONS.get(number) if number is not None else None
    where = getattr(exc, "filename", None)
    # A path can be as long as the file system takes, and more: keep the line short.
    shown = f" ({_clip(os.fsdecode(where), 200)})" if isinstance(where, (str, bytes)) else ""
    if reason is None:
        reason = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
    return f"{reason}{shown}"


def _clip(text: str, limit: int) -> str:
    return text if len(text) <= limit else f"{text[: limit - 20]}...{text[-17:]}"


def _is_dir(path: Path) -> bool:
    try:
        return path.is_dir()
    except OSError:  # a name too long, say: not a directory that can be asked
        return False


def check_path(path: str | os.PathLike[str], what: str) -> Path:
    """``path``, if the file system can name it: no empty path, no NUL, no name too long.

    Every path an ilrl command takes goes through here first, so that a name
    over the file system's limit (``NAME_MAX``, usually 255 bytes) is refused
    with what to do instead of an ``OSError`` wherever the path is first used.

    Raises:
        ValueError: Naming ``what`` (e.g. ``"--out"``) and the problem.
    """
    text = os.fspath(path)
    raw = os.fsencode(text)
    if not raw.strip():
        raise ValueError(f"{what} is empty; give a path")
    if b"\0" in raw:
        raise ValueError(f"{what} holds a NUL character, which no file name may")
    result = Path(text)
    existing = result.parent
    while not _is_dir(existing) and existing != existing.parent:
        existing = existing.parent
    try:
        name_max = os.pathconf(existing, "PC_NAME_MAX")
        path_max = os.pathconf(existing, "PC_PATH_MAX")
    except (OSError, ValueError):  # no answer: the common limits
        name_max, path_max = 255, 4096
    for part in result.parts:
        size = len(os.fsencode(part))
        if size > name_max:
            raise ValueError(
                f"{what} {_clip(text, 120)}: the name {_clip(part, 60)!r} is {size} bytes long, "
                f"and this file system takes at most {name_max} bytes a name; choose a "
                f"shorter name"
            )
    if len(raw) >= path_max:
        raise ValueError(
            f"{what} {_clip(text, 120)}: the path is {len(raw)} bytes long, and this system "
            f"takes paths of fewer than {path_max} bytes; choose a shorter path"
        )
    return result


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

    Only names of :func:`atomic_output`'s form (``.NAME.<8 random characters>.tmp``)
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
        if exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
            why = f"{directory} is not writable: {_OS_REASONS.get(exc.errno, exc.strerror)}"
        elif exc.errno == errno.ELOOP:
            why = "a symbolic link stands there; remove it"
        elif exc.errno == errno.EISDIR:
            why = "a directory stands there; remove it"
        else:
            why = describe_os_error(exc)
        raise OSError(exc.errno, f"cannot create the lock file {path}: {why}") from None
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
        # The lock's own errors carry their whole message; others say what and where.
        text = exc.strerror if exc.filename is None and exc.strerror else describe_os_error(exc)
        raise error(f"cannot use --out {directory}: {text}") from None
    return stack
