"""A real ``ilrl`` command that stops at a named point, for the kill tests of a whole run.

:mod:`store_kill_child` stands in for a run to kill the store alone; this runs
``ilrl`` itself (:func:`ilrl.cli.main`), so that the test can SIGKILL a real
run at a point it chooses, however fast or slow the machine. Run as::

    python run_kill_child.py POINT ILRL-ARGUMENTS...

When the run reaches ``POINT`` it prints ``paused POINT`` on stdout (run it
with ``--quiet``, so that nothing else is printed there) and sleeps there
until it is killed. ``POINT`` is one of:

- ``txn:N``: inside the transaction of episode ``N``, after its rows are
  inserted and before the commit;
- ``commit:N``: just after episode ``N`` was committed;
- ``answer:N`` / ``answer:N:K``: just after a person's first (``K``-th) answer
  in episode ``N`` was kept (``ExperienceStore.record_answer``), before the
  robot acts on it;
- ``before:OP:NAME`` / ``after:OP:NAME``: just before or after ``os.OP``
  (``link`` or ``replace``) moves a file to the name ``NAME`` in the run's
  directory: ``experience.sqlite`` (the store's creation, built at a temporary
  name beside it), ``episodes.csv``, ``config.toml``, ``summary.json`` or a
  figure (every output is written to a temporary file and moved into place);
- ``-``: nowhere (the run goes to its end).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path


def _pause(point: str) -> None:
    os.write(1, f"paused {point}\n".encode())
    time.sleep(600)
    os._exit(99)  # never reached when the test kills us in time


def _hook(point: str) -> None:
    from ilrl.store import ExperienceStore

    real_append = ExperienceStore.append

    def append(self, episode, demonstration=None, **options):  # type: ignore[no-untyped-def]
        if point == f"txn:{episode.episode}":
            self._before_commit = lambda _: _pause(point)
        real_append(self, episode, demonstration, **options)
        if point == f"commit:{episode.episode}":
            _pause(point)

    ExperienceStore.append = append  # type: ignore[method-assign]

    real_record = ExperienceStore.record_answer
    kept: dict[int, int] = {}

    def record_answer(self, episode, kind, value):  # type: ignore[no-untyped-def]
        real_record(self, episode, kind, value)
        n = kept[episode] = kept.get(episode, 0) + 1
        if point == f"answer:{episode}:{n}" or (point == f"answer:{episode}" and n == 1):
            _pause(point)

    ExperienceStore.record_answer = record_answer  # type: ignore[method-assign]

    def moving(op: str):  # type: ignore[no-untyped-def]
        real = getattr(os, op)

        def move(src, dst, *args, **kwargs):  # type: ignore[no-untyped-def]
            name = Path(dst).name
            if point == f"before:{op}:{name}":
                _pause(point)
            real(src, dst, *args, **kwargs)
            if point == f"after:{op}:{name}":
                _pause(point)

        return move

    for op in ("link", "replace"):
        setattr(os, op, moving(op))


def main() -> int:
    point, *argv = sys.argv[1:]
    if point != "-":
        _hook(point)
    from ilrl.cli import main as ilrl

    return ilrl(argv)


if __name__ == "__main__":
    sys.exit(main())
