"""Silencing what C extensions print to the process's stdout and stderr.

PyBullet writes a build-time banner when it is imported and ``argv[0]=`` when
it connects, with C's ``printf``. Python's ``sys.stdout`` and
``contextlib.redirect_stdout`` never see that output, so it can only be
silenced at the file-descriptor level: fds 1 and 2 point to ``/dev/null``
while the C code runs and are restored afterwards, even when it raises.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator

__all__ = ["silence_c_output"]


def _flush_c_stdio() -> None:
    """Flush C's stdio buffers, so buffered C output goes where fd 1 points now.

    Without it, text a C library ``printf``-ed to a pipe or file stays in its
    buffer and is written after the fds are restored, i.e. printed after all.
    """
    try:
        libc = ctypes.CDLL(None)
        libc.fflush(None)
    except (OSError, AttributeError, TypeError):  # pragma: no cover - no C library to call
        pass


@contextlib.contextmanager
def silence_c_output() -> Iterator[None]:
    """Send everything written to fds 1 and 2 to ``/dev/null`` inside the block.

    Python's own streams are flushed first, so that nothing printed before the
    block is lost. Output of other threads during the block is lost as well;
    keep the block short (one ``import`` or ``connect``).
    """
    for stream in (sys.stdout, sys.stderr):
        if stream is not None:
            with contextlib.suppress(OSError, ValueError):
                stream.flush()
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
    except OSError:  # pragma: no cover - no /dev/null: leave the output alone
        yield
        return
    saved: list[tuple[int, int]] = []
    try:
        for fd in (1, 2):
            try:
                saved.append((fd, os.dup(fd)))
            except OSError:  # the fd is closed (a daemon): nothing to silence or restore
                continue
            os.dup2(devnull, fd)
        yield
    finally:
        _flush_c_stdio()
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)
