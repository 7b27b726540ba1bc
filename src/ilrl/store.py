r"""The experience store: every episode of a run, durably, in one SQLite file.

One run writes one file, ``experience.sqlite`` in its output directory. Each
episode (and the demonstration taken in it, if any) is committed in one
transaction before :meth:`ExperienceStore.append` returns, so a run killed at
any point, even with ``kill -9`` in the middle of a write, keeps every episode
that was appended and never shows a half-written one; ``ilrl run --resume``
reopens the file and continues at :attr:`ExperienceStore.next_episode`.

Durability
    The file is in WAL mode with ``PRAGMA synchronous=FULL``. A commit appends
    the transaction's pages to the write-ahead log and fsyncs it before
    returning. Surviving ``kill -9`` of the process needs only the write to
    reach the OS (``NORMAL`` would do); ``FULL`` also survives an OS crash or a
    power cut, at the price of one fsync per episode, which is milliseconds
    against an episode's seconds of simulation.

Copying a live run
    While a run is going, committed episodes may still be in
    ``experience.sqlite-wal`` (SQLite moves them into the main file from time
    to time, and always when the store is closed: :meth:`ExperienceStore.close`
    checkpoints the log). A copy of a live or killed run must take
    ``experience.sqlite`` together with its ``-wal`` file (and ``-shm``), or be
    made with ``sqlite3 experience.sqlite ".backup copy.sqlite"``; after a
    clean end (or Ctrl-C) the ``.sqlite`` file alone holds every episode.

A person's answers: what is durable when
    A person cannot be asked the same question again, so their answers are
    kept in the ``.sqlite`` file itself, not only in the log (``ilrl run``
    does this for every teacher but the scripted one, whose answers are
    simply given again on a resume):

    - *as each answer is given*, before the robot acts on it:
      :meth:`ExperienceStore.record_answer` commits it to the ``answers``
      table and checkpoints the log into the file before it returns. A run
      killed while its episode runs (``kill -9`` included), even with its
      ``-wal`` file removed afterwards, keeps the answer;
      :meth:`~ExperienceStore.pending_answers` gives it back, and ``ilrl run
      --resume`` reruns the episode with it instead of asking again
      (:mod:`ilrl.experiments.durable`);
    - *when the episode commits*: :meth:`~ExperienceStore.append` clears its
      answers in the transaction that stores the episode, and with
      ``checkpoint=True`` (an episode that holds a person's answer) moves
      the episode into the file too.

    Either way a lost ``-wal`` file never takes an answer: where it takes an
    episode that was not yet in the file, the file still holds that
    episode's answers as pending, and the resume runs it again with them, to
    the same result. A checkpoint waits at most a second for
    another process that reads the store (``sqlite3``, a report); one that
    holds a snapshot from before the answer longer keeps it in the log,
    committed but not yet in the file: a :class:`StoreWarning` says so (``ilrl
    run`` prints it as one ``warning:`` line), and the next checkpoint (the
    next answer, the episode's commit, or the end of the run) moves it.

Refusals
    A store is checked when it is opened (a regular file, never a FIFO or a
    directory; the application id, the schema version, ``quick_check``, and
    every table and column of the schema) and row by row as it is read: JSON
    nested deeper than :data:`~ilrl.records.MAX_NESTING` levels, a ``.npy``
    header that claims more data than its blob holds, or a value of the
    wrong type is a :class:`StoreError` of one line that names the store and
    the row, never another exception.

Episode numbers
    Episodes are numbered from 1, as in the paper ("demonstrations asked in
    episodes 1, 3 and 7"), and must be appended consecutively: 1, 2, 3, ...

Schema (version 6)
    A store of an older schema is refused, with a message naming both
    versions: schema 2 holds learner settings of another method
    (``meta.config``), schema 4 has no ``corrects`` column, nor
    autonomous episodes that a person let run, stopped or marked wrong, and
    schema 5 has no ``answers`` table (a person's answers were stored only
    with their episode, once the robot had executed it).

    ``PRAGMA application_id`` is ``0x494C524C`` ("ILRL") and
    ``PRAGMA user_version`` the schema version; the ``meta`` table (``key``,
    ``value`` text) repeats both (``application`` = ``ilrl.experience``,
    ``schema_version``) and holds ``experiment``, ``seed``, ``config`` (JSON),
    ``ilrl_version`` and ``created`` (ISO 8601, UTC), all fixed at creation,
    and ``run`` (JSON, :attr:`ExperienceStore.run_info`): what the run says
    about itself as it goes (``requested_episodes``, ``crash``).

    ``episodes``: one row per committed episode (:class:`~ilrl.records.Episode`):
    ``episode`` (integer primary key), ``state`` (JSON list of floats),
    ``decision`` (``act``, ``propose`` or ``demonstrate``), ``approved``
    (0/1 for a proposal, and for an autonomous sequence a person was shown:
    Go, or Stop and marked wrong; else NULL), ``proposal`` and ``executed`` (the
    :class:`~ilrl.actions.ActionSequence` text form; ``proposal`` may be
    NULL), ``reward``, ``success`` (0/1), ``decision_score`` (NULL when
    none), ``time_s``, ``metrics``: the task's per-episode metrics, a JSON
    object (for the tabletop ``collision``, ``collapsed``, ``work``, ...),
    and ``corrects``: the earlier autonomous episode a person marked wrong
    and this one corrects, else NULL (:attr:`~ilrl.records.Episode.corrects`).

    ``demonstrations``: one row per demonstration, keyed by ``episode``
    (a foreign key into ``episodes``): ``intended`` and ``segmented``
    sequences (text), ``boundaries`` (JSON list of sample indices or NULL),
    the trajectory as ``t``, ``hand`` and ``gripper`` BLOBs, each one array in
    NumPy's ``.npy`` format written with ``allow_pickle=False`` (float64 ``T``,
    float64 ``T x 3``, bool ``T``), and ``references`` (JSON object of name to
    ``[x, y, z]``). Read them with ``numpy.load(io.BytesIO(blob),
    allow_pickle=False)``; no pickle is ever written or read.

    ``answers``: a person's answers in the episode being run, kept until it
    commits (:class:`PendingAnswer`), keyed by ``episode`` and ``position``
    (0, 1, ... in the order given): ``kind`` (one of :data:`ANSWER_KINDS`),
    ``value`` (JSON: ``true``/``false`` for ``judge``, ``"go"``, ``"stop"``
    or ``"later"`` for ``permit``, the episode number for ``marked_wrong``;
    for ``demonstrate`` an object of ``intended`` (text or ``null``),
    ``exact``, ``metadata`` and ``references``), and for a demonstration its
    trajectory as ``t``, ``hand`` and ``gripper`` ``.npy`` BLOBs, as in
    ``demonstrations`` (else NULL).

Example:
    >>> import tempfile, pathlib
    >>> from ilrl.actions import ActionSequence
    >>> from ilrl.records import Episode
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "experience.sqlite"
    >>> with ExperienceStore.create(path, experiment="single-box", seed=0) as store:
    ...     store.append(Episode(
    ...         episode=store.next_episode, state=(0.2, 0.3, 0.8, 0.7, 0.0, 0.0),
    ...         decision="act", approved=None, proposal=None,
    ...         executed=ActionSequence.parse("grasp:start_0 push:target_0 retract:rest"),
    ...         reward=0.9, success=True, decision_score=0.05, time_s=1.5,
    ...         metrics={"collision": False, "work": 0.1}))
    >>> with ExperienceStore.open(path) as store:
    ...     len(store), store.next_episode
    (1, 2)
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import secrets
import sqlite3
import stat
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from ilrl.actions import ActionSequence
from ilrl.demonstrations.trajectory import Demonstration
from ilrl.files import atomic_output, describe_os_error, fsync_directory
from ilrl.motion import Trajectory
from ilrl.records import (
    FIRST_EPISODE,
    MAX_NESTING,
    DemonstrationRecord,
    Episode,
    _json_object,
    _text,
    nesting_depth,
)

__all__ = [
    "ANSWER_KINDS",
    "APPLICATION_ID",
    "LOCK_TIMEOUT_S",
    "SCHEMA_VERSION",
    "STORE_FILENAME",
    "ExperienceStore",
    "NewerSchemaError",
    "NotAStoreError",
    "OlderSchemaError",
    "PendingAnswer",
    "StoreError",
    "StoreIsADirectoryError",
    "StoreMeta",
    "StoreWarning",
]

#: The schema version this ilrl writes and the newest it reads.
SCHEMA_VERSION = 6
#: SQLite's application id for ilrl stores: the bytes "ILRL".
APPLICATION_ID = 0x494C524C
#: The ``application`` value of the ``meta`` table.
_MAGIC = "ilrl.experience"
#: The file name of a run's store inside its output directory.
STORE_FILENAME = "experience.sqlite"

_SQLITE_HEADER = b"SQLite format 3\x00"

#: The teacher calls whose answers a person gives (:mod:`ilrl.teaching`), which
#: :meth:`ExperienceStore.record_answer` keeps until their episode commits.
ANSWER_KINDS = ("judge", "demonstrate", "permit", "marked_wrong")
#: The ``permit`` answers a person gives (:class:`~ilrl.teaching.Permission`'s
#: values; ``run`` is no answer: nobody was asked).
_PERMISSIONS = ("go", "stop", "later")

_SCHEMA = """
CREATE TABLE meta (
    key   TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE episodes (
    episode        INTEGER PRIMARY KEY,
    state          TEXT    NOT NULL,
    decision       TEXT    NOT NULL CHECK (decision IN ('act', 'propose', 'demonstrate')),
    approved       INTEGER CHECK (approved IN (0, 1)),
    proposal       TEXT,
    executed       TEXT    NOT NULL,
    reward         REAL    NOT NULL,
    success        INTEGER NOT NULL CHECK (success IN (0, 1)),
    decision_score REAL,
    time_s         REAL    NOT NULL,
    metrics        TEXT    NOT NULL,
    corrects       INTEGER REFERENCES episodes (episode)
);
CREATE TABLE demonstrations (
    episode    INTEGER PRIMARY KEY REFERENCES episodes (episode),
    intended   TEXT NOT NULL,
    segmented  TEXT NOT NULL,
    boundaries TEXT,
    t          BLOB NOT NULL,
    hand       BLOB NOT NULL,
    gripper    BLOB NOT NULL,
    "references" TEXT NOT NULL
);
CREATE TABLE answers (
    episode  INTEGER NOT NULL,
    position INTEGER NOT NULL,
    kind     TEXT    NOT NULL CHECK (kind IN ('judge', 'demonstrate', 'permit', 'marked_wrong')),
    value    TEXT    NOT NULL,
    t        BLOB,
    hand     BLOB,
    gripper  BLOB,
    PRIMARY KEY (episode, position)
);
"""


class StoreError(Exception):
    """A problem with an experience store: its file, its contents or its use."""


class NotAStoreError(StoreError):
    """The file is not an ilrl experience store."""


class StoreIsADirectoryError(NotAStoreError, IsADirectoryError):
    """A directory stands where the store's file should be."""


class NewerSchemaError(StoreError):
    """The store was written by a newer ilrl, with a schema this one cannot read."""


class StoreWarning(UserWarning):
    """Something a person should know of the store, though nothing was lost (yet): a
    person's answer that a reader kept in the ``-wal`` file, for example."""


class OlderSchemaError(StoreError):
    """The store was written by an older ilrl, whose episodes and settings this one does
    not read (there are no legacy modes: start a new run)."""


@dataclass(frozen=True)
class StoreMeta:
    """What a store says about the run that wrote it.

    Attributes:
        experiment: The experiment's name, e.g. ``"stack"``.
        seed: The run's seed.
        config: The run's configuration as a JSON object.
        ilrl_version: The version of ilrl that created the store.
        created: When the store was created (ISO 8601, UTC).
        schema_version: The store's schema version.
    """

    experiment: str
    seed: int
    config: dict[str, Any]
    ilrl_version: str
    created: str
    schema_version: int

    def differences(
        self, *, experiment: str, seed: int, config: Mapping[str, Any] | None = None
    ) -> list[str]:
        """How a run about to resume this store differs from the run that wrote it.

        Returns:
            One line per difference (empty if the run may resume).
        """
        out = []
        if experiment != self.experiment:
            out.append(f"experiment: stored {self.experiment!r}, requested {experiment!r}")
        if seed != self.seed:
            out.append(f"seed: stored {self.seed}, requested {seed}")
        if config is not None:
            stored, requested = _flatten(self.config), _flatten(_json_object("config", config))
            for key in sorted(stored.keys() | requested.keys()):
                old, new = stored.get(key), requested.get(key)
                if old != new:
                    out.append(f"config {key}: stored {old!r}, requested {new!r}")
        return out


@dataclass(frozen=True)
class PendingAnswer:
    """A person's answer in an episode that is not committed yet.

    Attributes:
        kind: The teacher call it answers, one of :data:`ANSWER_KINDS`.
        value: The answer: a bool (``judge``), a
            :class:`~ilrl.demonstrations.Demonstration` (``demonstrate``), the
            :class:`~ilrl.teaching.Permission`'s value ``"go"``, ``"stop"`` or
            ``"later"`` (``permit``), or the number of the episode marked
            wrong (``marked_wrong``).
    """

    kind: str
    value: Any


def _flatten(obj: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in obj.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def _npy(array: np.ndarray) -> bytes:
    # A Trajectory's arrays are float64 or bool: nothing that np.save would pickle.
    buffer = io.BytesIO()
    np.save(buffer, np.ascontiguousarray(array))
    return buffer.getvalue()


def _clip(text: str, limit: int = 300) -> str:
    """A message's part that quotes stored data, cut so that the message stays one short line."""
    text = text.replace("\n", " ")
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _json(text: Any, what: str) -> Any:
    """A stored JSON text, decoded; a damaged or deeply nested one is a :class:`StoreError`.

    ilrl writes a few levels at most; a deeper value (a tampered row) would
    end in a RecursionError, here or in the code that walks it.
    """
    if not isinstance(text, str):
        raise StoreError(f"{what} is not JSON text (it is {type(text).__name__})")
    try:
        return _decode(text)
    except ValueError as exc:
        raise StoreError(f"{what} is not JSON ({_clip(str(exc), 200)})") from None


def _decode(text: str) -> Any:
    """``json.loads`` whose every failure, a nesting too deep included, is a ValueError."""
    try:
        value = json.loads(text)
    except RecursionError:
        value, depth = None, MAX_NESTING + 1
    else:
        depth = nesting_depth(value)
    if depth > MAX_NESTING:
        raise ValueError(
            f"it nests lists or objects more than {MAX_NESTING} levels deep; ilrl never "
            f"writes that: the store was edited or damaged"
        )
    return value


def _from_npy(blob: bytes, what: str, dtype: type, ndim: int) -> np.ndarray:
    if not isinstance(blob, bytes):
        raise StoreError(f"{what} is not a .npy array (a {type(blob).__name__}, not a BLOB)")
    # Read the header first: a tampered one may claim a shape of terabytes, which
    # np.load would try to allocate (a MemoryError) before finding the data short.
    try:
        buffer = io.BytesIO(blob)
        version = np.lib.format.read_magic(buffer)
        read_header = {
            (1, 0): np.lib.format.read_array_header_1_0,
            (2, 0): np.lib.format.read_array_header_2_0,
        }.get(version)
        if read_header is None:
            raise ValueError(f"format version {version} is not one ilrl writes")
        shape, _, header_dtype = read_header(buffer, max_header_size=10_000)
        if header_dtype.hasobject:
            raise ValueError("it holds Python objects (a pickle), which ilrl never reads")
        claimed = int(np.prod(shape, dtype=object)) * header_dtype.itemsize
    except (ValueError, OSError, TypeError, OverflowError) as exc:
        raise StoreError(f"{what} is not a valid .npy array: {str(exc)[:200]}") from None
    held = len(blob) - buffer.tell()
    if claimed != held:
        raise StoreError(
            f"{what} is damaged: its header claims shape {shape} ({claimed} bytes of data), "
            f"but it holds {held}"
        )
    try:
        array = np.load(io.BytesIO(blob), allow_pickle=False)
    except (ValueError, OSError, MemoryError) as exc:
        raise StoreError(f"{what} is not a valid .npy array: {str(exc)[:200]}") from None
    if array.dtype != np.dtype(dtype) or array.ndim != ndim:
        raise StoreError(
            f"{what} has dtype {array.dtype} and {array.ndim} dimension(s), expected "
            f"{np.dtype(dtype)} with {ndim}"
        )
    return array


def _check_path(path: str | os.PathLike[str]) -> Path:
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"a store path must be a str or a path, got {type(path).__name__}")
    return Path(path)


def _name_max(directory: Path) -> int:
    """The longest file name (in bytes) that ``directory``'s file system takes."""
    try:
        return os.pathconf(directory, "PC_NAME_MAX")
    except (OSError, ValueError):  # no answer: the common limit
        return 255


def _sibling(path: Path) -> Path:
    """A fresh temporary name beside ``path``, to build a file and move it into place.

    Opened with mode ``"x"`` the file gets the umask's permissions (mkstemp
    would make it private to its owner). The store's name is cut short in it,
    so that the temporary name and its ``-journal`` fit wherever the store's
    own name does.
    """
    return path.with_name(f".{path.name[:64]}.{secrets.token_hex(6)}.tmp")


#: The CHECK constraints of the ``episodes`` table, as a query for the rows that break them.
_BROKEN_EPISODES = (
    "SELECT episode FROM episodes WHERE decision NOT IN ('act', 'propose', 'demonstrate') "
    "OR (approved IS NOT NULL AND approved NOT IN (0, 1)) OR success NOT IN (0, 1) "
    "ORDER BY episode LIMIT 5"
)


def _broken_rows(conn: sqlite3.Connection) -> str:
    """Which episodes break the schema's checks (written behind SQLite's back), if any."""
    try:
        rows = [int(r[0]) for r in conn.execute(_BROKEN_EPISODES).fetchall()]
    except (sqlite3.Error, TypeError, ValueError):
        return ""
    if not rows:
        return ""
    which = ", ".join(str(n) for n in rows)
    return f" (episode{'s' if len(rows) > 1 else ''} {which})"


def _file_kind(mode: int) -> str:
    for test, kind in (
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
    ):
        if test(mode):
            return kind
    return "not a regular file"


#: Each table of the schema and its columns (the field lists are defined below).
def _tables() -> dict[str, tuple[str, ...]]:
    return {
        "meta": ("key", "value"),
        "episodes": _EPISODE_FIELDS,
        "demonstrations": tuple(name.strip('"') for name in _DEMO_FIELDS),
        "answers": _ANSWER_FIELDS,
    }


def _schema_problems(conn: sqlite3.Connection) -> str:
    """What the store's tables lack of the schema (a table dropped, a column renamed), if
    anything, so that it is refused when opened rather than failing at its first query."""
    problems = []
    for table, columns in _tables().items():
        found = {row[1] for row in conn.execute(f"PRAGMA table_info({table})").fetchall()}
        if not found:
            problems.append(f"it has no {table!r} table")
            continue
        lacking = [c for c in columns if c not in found]
        if lacking:
            problems.append(f"its {table!r} table has no column {', '.join(map(repr, lacking))}")
    return "; ".join(problems)


def _written_by(conn: sqlite3.Connection) -> str:
    try:
        row = conn.execute("SELECT value FROM meta WHERE key = 'ilrl_version'").fetchone()
    except sqlite3.Error:
        row = None
    return f"version {row[0]}" if row else "an unknown version"


def _sidecars(path: Path) -> list[Path]:
    return [path.with_name(path.name + suffix) for suffix in ("-wal", "-shm", "-journal")]


#: How long a statement waits for another connection's lock before it fails, in seconds.
LOCK_TIMEOUT_S = 30.0


#: How long :meth:`ExperienceStore.checkpoint` waits for other readers, in milliseconds.
_CHECKPOINT_WAIT_MS = 1000


def _connect(path: Path, *, read_only: bool) -> sqlite3.Connection:
    # mode=rw / mode=ro never create a file, unlike a plain connect.
    mode = "ro" if read_only else "rw"
    uri = f"{path.resolve().as_uri()}?mode={mode}"
    # isolation_level=None: no implicit transactions; we BEGIN and COMMIT ourselves.
    return sqlite3.connect(uri, uri=True, isolation_level=None, timeout=LOCK_TIMEOUT_S)


def _configure(conn: sqlite3.Connection, *, read_only: bool) -> None:
    if not read_only:
        mode = conn.execute("PRAGMA journal_mode=WAL").fetchone()[0]
        if str(mode).lower() != "wal":
            raise StoreError(
                f"could not switch the store to WAL mode (got {mode!r}); is it on a file "
                f"system without shared-memory support (e.g. a network share)?"
            )
    conn.execute("PRAGMA synchronous=FULL")
    conn.execute("PRAGMA foreign_keys=ON")


class ExperienceStore:
    """A run's episodes in one SQLite file; see the module docstring for the format.

    Make one with :meth:`create` or :meth:`open`, not with the constructor.
    Use it as a context manager, or call :meth:`close` (idempotent).
    """

    def __init__(self, conn: sqlite3.Connection, path: Path, *, read_only: bool) -> None:
        self._conn: sqlite3.Connection | None = conn
        self._path = path
        self._read_only = read_only
        self._meta = self._read_meta()
        # Called inside append's transaction, after the inserts and before the
        # COMMIT; the kill test uses it to die mid-transaction. Not public API.
        self._before_commit: Callable[[Episode], None] | None = None

    # ---------------------------------------------------------------- opening
    @classmethod
    def create(
        cls,
        path: str | os.PathLike[str],
        *,
        experiment: str,
        seed: int,
        config: Mapping[str, Any] | None = None,
        force: bool = False,
        run_info: Mapping[str, Any] | None = None,
    ) -> ExperienceStore:
        """Create a new, empty store for a run.

        The file is built beside ``path`` and moved into place when complete,
        so a crash during creation never leaves a half-made store at ``path``.

        Args:
            path: The store's file, normally ``DIR/experience.sqlite``. Missing
                parent directories are created.
            experiment: The experiment's name.
            seed: The run's seed (a non-negative int).
            config: The run's configuration as a JSON object (e.g.
                ``ExperimentConfig.to_dict()``).
            force: Replace an existing file at ``path``. Without it an
                existing file is never touched.
            run_info: The first :attr:`run_info` (e.g. ``requested_episodes``),
                written in the same transaction as the rest.

        Raises:
            FileExistsError: If ``path`` exists and ``force`` is false.
        """
        from ilrl import __version__

        path = _check_path(path)
        if not isinstance(experiment, str) or not experiment:
            raise TypeError(f"experiment must be a non-empty str, got {experiment!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative int, got {seed!r}")
        config_json = _json_object("config", {} if config is None else config)
        info_json = _json_object("run_info", {} if run_info is None else run_info)
        try:
            is_dir, exists = path.is_dir(), path.exists()
        except OSError as exc:  # e.g. a name longer than the file system allows
            raise StoreError(f"cannot create {path}: {exc.strerror or exc}") from None
        if is_dir:
            raise StoreIsADirectoryError(
                f"{path} is a directory; give the store's file, e.g. {path / STORE_FILENAME}"
            )
        if exists and not force:
            raise FileExistsError(
                f"{path} already exists; refusing to overwrite it. Resume the run with "
                f"--resume (ExperienceStore.open), choose another output directory, or "
                f"pass --force (force=True) to replace it"
            )
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            longest = _name_max(path.parent) - len("-wal")
            if len(os.fsencode(path.name)) > longest:
                raise StoreError(
                    f"cannot create {path}: its name is {len(os.fsencode(path.name))} bytes long, "
                    f"and SQLite's files beside it (its name with -wal and -shm added) would not "
                    f"fit this file system's names; choose a name of at most {longest} bytes"
                )
            tmp = _sibling(path)
            tmp.open("xb").close()
            try:
                conn = _connect(tmp, read_only=False)
                try:
                    _configure(conn, read_only=False)
                    conn.execute("BEGIN IMMEDIATE")
                    for statement in _SCHEMA.split(";"):
                        if statement.strip():
                            conn.execute(statement)
                    meta = {
                        "application": _MAGIC,
                        "schema_version": str(SCHEMA_VERSION),
                        "experiment": experiment,
                        "seed": str(int(seed)),
                        "config": json.dumps(config_json, sort_keys=True),
                        "ilrl_version": __version__,
                        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                    }
                    if info_json:
                        meta["run"] = json.dumps(info_json, sort_keys=True)
                    conn.executemany("INSERT INTO meta (key, value) VALUES (?, ?)", meta.items())
                    conn.execute(f"PRAGMA application_id={APPLICATION_ID}")
                    conn.execute(f"PRAGMA user_version={SCHEMA_VERSION}")
                    conn.execute("COMMIT")
                finally:
                    # Closing the last connection checkpoints the WAL into the file.
                    conn.close()
                if force:
                    for sidecar in _sidecars(path):
                        sidecar.unlink(missing_ok=True)
                    os.replace(tmp, path)
                else:
                    try:
                        # A hard link fails if path exists: an atomic "create, never
                        # overwrite", even against a concurrent create.
                        os.link(tmp, path)
                    except FileExistsError:
                        raise FileExistsError(
                            f"{path} appeared while the store was being created; refusing to "
                            f"overwrite it"
                        ) from None
                    except OSError:
                        # No hard links on this file system: check, then move.
                        if path.exists():
                            raise FileExistsError(f"{path} already exists") from None
                        os.replace(tmp, path)
            finally:
                tmp.unlink(missing_ok=True)
                for sidecar in _sidecars(tmp):
                    sidecar.unlink(missing_ok=True)
            fsync_directory(path.parent)
        except (FileExistsError, StoreError):
            raise
        except (OSError, sqlite3.Error) as exc:
            # A full disk, a file system that cannot hold SQLite's files, ...: nothing
            # is left at path (the store is built beside it and moved in when whole).
            raise StoreError(f"cannot create {path}: {describe_os_error(exc)}") from None
        return cls.open(path)

    @classmethod
    def open(cls, path: str | os.PathLike[str], *, read_only: bool = False) -> ExperienceStore:
        """Open an existing store, to resume its run or to read it.

        Nothing is written to a file before it is known to be an ilrl store of
        a schema this ilrl reads.

        Args:
            path: The store's file.
            read_only: Open without write access (no :meth:`append`).

        Raises:
            FileNotFoundError: If there is no file at ``path``.
            NotAStoreError: If the file is not an ilrl store.
            NewerSchemaError: If a newer ilrl wrote it.
            StoreError: If it is damaged.
        """
        path = _check_path(path)
        try:
            mode = path.stat().st_mode
        except FileNotFoundError:
            raise FileNotFoundError(f"no experience store at {path}") from None
        except OSError as exc:
            raise StoreError(f"cannot open {path}: {describe_os_error(exc)}") from None
        if stat.S_ISDIR(mode):
            raise StoreIsADirectoryError(
                f"{path} is a directory; give the store's file, e.g. {path / STORE_FILENAME}"
            )
        if not stat.S_ISREG(mode):
            # Opening a FIFO would wait for a writer for ever; a device is no store either.
            raise NotAStoreError(
                f"{path} is not an ilrl experience store: it is {_file_kind(mode)}, not a "
                f"regular file; remove it, or give the path of a run's store"
            )
        try:
            with path.open("rb") as f:
                header = f.read(len(_SQLITE_HEADER))
        except OSError as exc:
            raise StoreError(f"cannot read {path}: {describe_os_error(exc)}") from None
        if not read_only:
            # SQLite would open a read-only file for reading, then fail on the first
            # write (and leave -wal and -shm files behind): refuse before touching it.
            for what, target in (("file", path), ("directory", path.parent)):
                if not os.access(target, os.W_OK):
                    raise StoreError(
                        f"cannot write to {path}: its {what} {target} is read-only; make it "
                        f"writable (chmod u+w) to continue the run, or copy the run elsewhere"
                    )
        if header != _SQLITE_HEADER:
            what = "an empty file" if not header else "not an SQLite database"
            raise NotAStoreError(f"{path} is not an ilrl experience store: it is {what}")
        try:
            conn = _connect(path, read_only=read_only)
        except sqlite3.Error as exc:
            raise StoreError(f"cannot open {path}: {exc}") from None
        try:
            app_id = conn.execute("PRAGMA application_id").fetchone()[0]
            version = conn.execute("PRAGMA user_version").fetchone()[0]
            if app_id != APPLICATION_ID:
                raise NotAStoreError(
                    f"{path} is an SQLite database but not an ilrl experience store "
                    f"(application id {app_id:#x}, expected {APPLICATION_ID:#x})"
                )
            if version > SCHEMA_VERSION:
                raise NewerSchemaError(
                    f"{path} was written by a newer ilrl (store schema {version}; this ilrl "
                    f"reads up to {SCHEMA_VERSION}); upgrade ilrl to read it"
                )
            if version < 1:
                raise NotAStoreError(f"{path} has no ilrl schema (user_version {version})")
            if version < SCHEMA_VERSION:
                raise OlderSchemaError(
                    f"{path} was written by an older ilrl (store schema {version}; this ilrl "
                    f"reads schema {SCHEMA_VERSION}), whose settings meant other things; "
                    f"start a new run (or read it with the ilrl that wrote it, "
                    f"{_written_by(conn)})"
                )
            check = conn.execute("PRAGMA quick_check").fetchall()
            if check != [("ok",)]:
                problems = "; ".join(str(row[0]) for row in check[:5])
                raise StoreError(f"{path} is damaged: {problems}{_broken_rows(conn)}")
            missing = _schema_problems(conn)
            if "no 'meta' table" in missing:
                raise NotAStoreError(f"{path} has no ilrl meta table: no such table: meta")
            if missing:
                raise StoreError(
                    f"{path} is damaged: {missing}; ilrl never changes a store's tables: it "
                    f"was edited (restore it from a copy, or start the run again with --force)"
                )
            _configure(conn, read_only=read_only)
            return cls(conn, path, read_only=read_only)
        except sqlite3.DatabaseError as exc:
            conn.close()
            raise StoreError(f"cannot read {path} as an experience store: {exc}") from None
        except BaseException:
            conn.close()
            raise

    def _read_meta(self) -> StoreMeta:
        try:
            rows = dict(self._db.execute("SELECT key, value FROM meta").fetchall())
        except sqlite3.OperationalError as exc:
            raise NotAStoreError(f"{self._path} has no ilrl meta table: {exc}") from None
        if rows.get("application") != _MAGIC:
            raise NotAStoreError(
                f"{self._path} is not an ilrl experience store (meta application is "
                f"{rows.get('application')!r}, expected {_MAGIC!r})"
            )
        try:
            version = int(rows["schema_version"])
            seed = int(rows["seed"])
            meta = StoreMeta(
                experiment=str(rows["experiment"]),
                seed=seed,
                config=_decode(rows["config"]),
                ilrl_version=str(rows["ilrl_version"]),
                created=str(rows["created"]),
                schema_version=version,
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise StoreError(f"{self._path} has a damaged meta table: {_clip(repr(exc))}") from None
        if seed < 0:
            raise StoreError(
                f"{self._path} has a damaged meta table: seed {seed} is negative, and ilrl "
                f"writes only seeds >= 0"
            )
        if not isinstance(meta.config, dict):
            raise StoreError(
                f"{self._path} has a damaged meta table: 'config' is a JSON "
                f"{type(meta.config).__name__}, not the object ilrl writes"
            )
        if version != SCHEMA_VERSION:
            raise StoreError(
                f"{self._path}: meta schema_version {version} disagrees with the file's "
                f"user_version {SCHEMA_VERSION}; the store is damaged"
            )
        return meta

    # ------------------------------------------------------------- lifecycle
    @property
    def _db(self) -> sqlite3.Connection:
        if self._conn is None:
            raise StoreError(f"the experience store {self._path} is closed")
        return self._conn

    def close(self) -> None:
        """Close the store; further use raises :class:`StoreError`. Safe to call twice.

        A writable store checkpoints its write-ahead log first
        (``PRAGMA wal_checkpoint(TRUNCATE)``), so that after a clean close
        ``experience.sqlite`` alone holds every episode.
        """
        if self._conn is not None:
            conn, self._conn = self._conn, None
            if not self._read_only:
                # Move every committed episode from the -wal file into the store's
                # own file, so that experience.sqlite alone holds the whole run.
                with contextlib.suppress(sqlite3.Error):
                    conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
            conn.close()

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has been called."""
        return self._conn is None

    def __enter__(self) -> ExperienceStore:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self.closed else f"{len(self)} episodes"
        return f"ExperienceStore({str(self._path)!r}, {state})"

    # -------------------------------------------------------------- metadata
    @property
    def path(self) -> Path:
        """The store's file."""
        return self._path

    @property
    def meta(self) -> StoreMeta:
        """The run's metadata, as written at creation."""
        return self._meta

    @property
    def run_info(self) -> dict[str, Any]:
        """What the run has said about itself since creation (meta key ``run``, JSON).

        Unlike :attr:`meta`, which is fixed at creation, this changes as the run
        goes: ``requested_episodes`` (the episode count the run was asked for)
        and ``crash`` (the episode that last crashed, with the error), for example.
        """
        row = self._db.execute("SELECT value FROM meta WHERE key = 'run'").fetchone()
        if row is None:
            return {}
        info = _json(row[0], f"{self._path}: meta 'run'")
        if not isinstance(info, dict):
            raise StoreError(f"{self._path}: meta 'run' is not a JSON object")
        return info

    def update_run_info(self, **changes: Any) -> None:
        """Set keys of :attr:`run_info` (a value of ``None`` removes its key), in one commit.

        Raises:
            StoreError: If the store is read-only.
        """
        if self._read_only:
            raise StoreError(f"{self._path} was opened read-only; open it with read_only=False")
        info = self.run_info
        for key, value in changes.items():
            if value is None:
                info.pop(key, None)
            else:
                info[key] = value
        text = json.dumps(_json_object("run", info), sort_keys=True)
        db = self._db
        db.execute("BEGIN IMMEDIATE")
        try:
            db.execute("INSERT OR REPLACE INTO meta (key, value) VALUES ('run', ?)", (text,))
            db.execute("COMMIT")
        except BaseException:
            with contextlib.suppress(sqlite3.Error):
                db.execute("ROLLBACK")
            raise

    def __len__(self) -> int:
        return int(self._db.execute("SELECT COUNT(*) FROM episodes").fetchone()[0])

    @property
    def next_episode(self) -> int:
        """The number of the episode to run next: 1 for an empty store."""
        last = self._db.execute("SELECT MAX(episode) FROM episodes").fetchone()[0]
        return FIRST_EPISODE if last is None else int(last) + 1

    @property
    def last_episode(self) -> Episode | None:
        """The last committed episode, or ``None`` if there is none."""
        row = self._db.execute(
            f"SELECT {_COLUMNS} FROM episodes ORDER BY episode DESC LIMIT 1"
        ).fetchone()
        return None if row is None else self._episode(row)

    # --------------------------------------------------------------- writing
    def append(
        self,
        episode: Episode,
        demonstration: DemonstrationRecord | None = None,
        *,
        checkpoint: bool = False,
    ) -> None:
        """Commit one episode, and the demonstration taken in it, in one transaction.

        When this returns the episode is on disk; if the process dies before,
        neither the episode nor its demonstration is stored.

        Args:
            episode: The episode; its number must be :attr:`next_episode`.
            demonstration: The demonstration, required exactly when the
                teacher demonstrated (``episode.demonstrated``).
            checkpoint: Also move the write-ahead log into the store's own file
                (:meth:`checkpoint`) before returning, so that the episode
                survives the loss of the ``-wal`` file too: for an episode that
                holds a person's answer, which cannot be asked again.

        Raises:
            StoreError: For a gap or a duplicate in the episode numbers, a state
                of another dimension than the stored ones, or a read-only store.
        """
        if self._read_only:
            raise StoreError(f"{self._path} was opened read-only; open it with read_only=False")
        if not isinstance(episode, Episode):
            raise TypeError(f"append takes an Episode, got {type(episode).__name__}")
        if episode.demonstrated:
            if not isinstance(demonstration, DemonstrationRecord):
                raise StoreError(
                    f"episode {episode.episode} holds a demonstration: pass its "
                    f"DemonstrationRecord to append (got {type(demonstration).__name__})"
                )
        elif demonstration is not None:
            raise StoreError(
                f"episode {episode.episode} is {episode.outcome!r}; only an episode in which "
                f"the teacher demonstrated carries a demonstration"
            )
        row = _episode_row(episode)
        demo_row = None if demonstration is None else _demonstration_row(episode, demonstration)
        db = self._db
        # IMMEDIATE takes the write lock now, so the numbering check below and
        # the insert see the same store even if another process writes to it.
        db.execute("BEGIN IMMEDIATE")
        try:
            expected = self.next_episode
            if episode.episode != expected:
                if episode.episode < expected:
                    why = (
                        f"episode {episode.episode} is already stored (the store holds "
                        f"episodes up to {expected - 1}); is another run writing to it?"
                    )
                else:
                    why = f"episodes {expected}..{episode.episode - 1} are missing"
                raise StoreError(
                    f"cannot append episode {episode.episode} to {self._path}: {why}; "
                    f"the next episode must be {expected} (store.next_episode)"
                )
            first = db.execute("SELECT state FROM episodes ORDER BY episode LIMIT 1").fetchone()
            stored = None if first is None else _json(first[0], f"{self._path}: episode 1's state")
            if stored is not None and (
                not isinstance(stored, list) or len(stored) != len(episode.state)
            ):
                width = len(stored) if isinstance(stored, list) else "?"
                raise StoreError(
                    f"episode {episode.episode} has a state of {len(episode.state)} "
                    f"features, the stored episodes have {width}"
                )
            db.execute(f"INSERT INTO episodes ({_COLUMNS}) VALUES ({_MARKS})", row)
            if demo_row is not None:
                db.execute(
                    f"INSERT INTO demonstrations ({_DEMO_COLUMNS}) VALUES ({_DEMO_MARKS})",
                    demo_row,
                )
            # The episode now holds its answers: they are no longer pending.
            db.execute("DELETE FROM answers WHERE episode <= ?", (episode.episode,))
            if self._before_commit is not None:
                self._before_commit(episode)
            db.execute("COMMIT")
        except BaseException:
            # Also on KeyboardInterrupt: leave no transaction open.
            with contextlib.suppress(sqlite3.Error):
                db.execute("ROLLBACK")
            raise
        if checkpoint:
            self._checkpoint_or_warn(f"episode {episode.episode}")

    def record_answer(self, episode: int, kind: str, value: Any) -> None:
        """Keep a person's answer in episode ``episode``, which is about to run, durably.

        Committed and checkpointed into the store's own file (:meth:`checkpoint`)
        before this returns, so that neither ``kill -9`` nor the loss of the
        ``-wal`` file afterwards takes it: a person cannot be asked again the
        same way. The answers of an episode are kept in the order given and
        cleared in the transaction that commits the episode (:meth:`append`);
        until then :meth:`pending_answers` gives them back, for a resumed run
        to use instead of asking again.

        Args:
            episode: The episode being run: :attr:`next_episode`.
            kind: The teacher call answered, one of :data:`ANSWER_KINDS`.
            value: The answer, as :class:`PendingAnswer` describes it.

        Raises:
            StoreError: For another episode than the next, a read-only store,
                or an answer that is not of its kind.
        """
        if self._read_only:
            raise StoreError(f"{self._path} was opened read-only; open it with read_only=False")
        row = _answer_row(kind, value)
        db = self._db
        db.execute("BEGIN IMMEDIATE")
        try:
            expected = self.next_episode
            if isinstance(episode, bool) or not isinstance(episode, int) or episode != expected:
                raise StoreError(
                    f"cannot keep an answer of episode {episode!r} in {self._path}: the "
                    f"episode being run is {expected} (store.next_episode)"
                )
            (position,) = db.execute(
                "SELECT COUNT(*) FROM answers WHERE episode = ?", (episode,)
            ).fetchone()
            db.execute(
                f"INSERT INTO answers ({_ANSWER_COLUMNS}) VALUES ({_ANSWER_MARKS})",
                (episode, position, *row),
            )
            db.execute("COMMIT")
        except BaseException:
            with contextlib.suppress(sqlite3.Error):
                db.execute("ROLLBACK")
            raise
        self._checkpoint_or_warn(f"episode {episode}'s answer")

    def pending_answers(self) -> list[PendingAnswer]:
        """A person's answers kept for :attr:`next_episode`, in the order given (empty if none).

        Answers of episodes already committed are never pending (:meth:`append`
        clears them).

        Raises:
            StoreError: For a row that cannot be read (the message names it).
        """
        rows = self._db.execute(
            f"SELECT {_ANSWER_COLUMNS} FROM answers WHERE episode = ? ORDER BY position",
            (self.next_episode,),
        ).fetchall()
        return [self._answer(row) for row in rows]

    def _checkpoint_or_warn(self, what: str) -> None:
        """Checkpoint for a person's answer; tell the person, in one line, when it cannot be."""
        if self.checkpoint():
            return
        warnings.warn(
            f"{self._path}: another process reading the store kept {what} from its own file "
            f"for {_CHECKPOINT_WAIT_MS / 1000:g} s: it is committed, but only in "
            f"{self._path.name}-wal until the next checkpoint (the next answer, the next "
            f"episode, or the end of the run): do not remove or leave behind that file",
            StoreWarning,
            stacklevel=3,
        )

    def checkpoint(self) -> bool:
        """Move every committed episode from the ``-wal`` file into the store's own file.

        Until SQLite does so by itself (every 1000 pages or so, and at
        :meth:`close`), committed episodes live in ``experience.sqlite-wal``
        alone: a copy of the ``.sqlite`` file without it, or a ``-wal`` removed
        after a kill, loses them. With ``synchronous=FULL`` the file is
        fsynced before this returns.

        Returns:
            Whether every committed page reached the file (``False`` when another
            connection's read transaction, begun before the last commit, kept
            SQLite from copying all of them for a second; they stay in the log,
            as durable as before, and the next checkpoint copies them).

        Raises:
            StoreError: If the store is read-only.
        """
        if self._read_only:
            raise StoreError(f"{self._path} was opened read-only; open it with read_only=False")
        db = self._db
        # TRUNCATE also empties the -wal file: nothing is left that a loss of it could
        # take. It waits for other connections' readers (the busy handler): at most a
        # second here, not LOCK_TIMEOUT_S, so that a reader never stalls a person's run.
        db.execute(f"PRAGMA busy_timeout={_CHECKPOINT_WAIT_MS}")
        try:
            busy, logged, copied = db.execute("PRAGMA wal_checkpoint(TRUNCATE)").fetchone()
        finally:
            db.execute(f"PRAGMA busy_timeout={int(LOCK_TIMEOUT_S * 1000)}")
        # A reader of the newest snapshot lets every page be copied (and the file
        # fsynced) but keeps the log from being emptied: busy, yet nothing is lost
        # with the -wal file. Only pages left uncopied are.
        return not busy or (logged >= 0 and copied == logged)

    # --------------------------------------------------------------- reading
    def _episode(self, row: tuple[Any, ...]) -> Episode:
        number = row[0]
        state = _json(row[1], f"{self._path}: episode {number}'s state")
        metrics = _json(row[10], f"{self._path}: episode {number}'s metrics")
        try:
            if not isinstance(state, list):
                raise TypeError(f"its state is a JSON {type(state).__name__}, not a list")
            return Episode(
                episode=number,
                state=tuple(state),
                decision=row[2],
                approved=None if row[3] is None else bool(row[3]),
                proposal=None if row[4] is None else ActionSequence.parse(row[4]),
                executed=ActionSequence.parse(row[5]),
                reward=row[6],
                success=bool(row[7]),
                decision_score=row[8],
                time_s=row[9],
                metrics=metrics,
                corrects=row[11],
            )
        except (TypeError, ValueError) as exc:
            raise StoreError(
                f"{self._path}: episode {number} cannot be read ({_clip(str(exc))}); was it "
                f"written by a newer ilrl?"
            ) from None

    def episodes(self) -> Iterator[Episode]:
        """Every committed episode, in order of episode number."""
        rows = self._db.execute(f"SELECT {_COLUMNS} FROM episodes ORDER BY episode").fetchall()
        for row in rows:
            yield self._episode(row)

    def __iter__(self) -> Iterator[Episode]:
        return self.episodes()

    def episode(self, number: int) -> Episode:
        """The episode of a given number.

        Raises:
            KeyError: If it is not stored.
        """
        row = self._db.execute(
            f"SELECT {_COLUMNS} FROM episodes WHERE episode = ?", (int(number),)
        ).fetchone()
        if row is None:
            raise KeyError(f"episode {number} is not in {self._path} (it holds {len(self)})")
        return self._episode(row)

    def _demonstration(self, row: tuple[Any, ...]) -> DemonstrationRecord:
        number = row[0]
        what = f"{self._path}: the trajectory of demonstration {number}"
        try:
            stored = _json(row[7], f"{what} (references)")
            if not isinstance(stored, dict):
                raise TypeError(f"its references are a JSON {type(stored).__name__}, not an object")
            references = {k: np.asarray(v, float) for k, v in stored.items()}
            trajectory = Trajectory(
                t=_from_npy(row[4], f"{what} (t)", np.float64, 1),
                hand=_from_npy(row[5], f"{what} (hand)", np.float64, 2),
                gripper=_from_npy(row[6], f"{what} (gripper)", np.bool_, 1),
                references=references,
            )
            return DemonstrationRecord(
                intended=ActionSequence.parse(row[1]),
                segmented=ActionSequence.parse(row[2]),
                trajectory=trajectory,
                boundaries=None if row[3] is None else tuple(_json(row[3], f"{what} (boundaries)")),
            )
        except (TypeError, ValueError) as exc:
            raise StoreError(f"{what} cannot be read: {_clip(str(exc))}") from None

    def _answer(self, row: tuple[Any, ...]) -> PendingAnswer:
        episode, position, kind = row[0], row[1], row[2]
        what = f"{self._path}: answer {position} of episode {episode}"
        value = _json(row[3], what)
        try:
            if kind == "judge" and isinstance(value, bool):
                return PendingAnswer(kind, value)
            if kind == "permit" and value in _PERMISSIONS:
                return PendingAnswer(kind, value)
            if kind == "marked_wrong" and type(value) is int:
                return PendingAnswer(kind, value)
            if kind == "demonstrate" and isinstance(value, dict):
                refs = value["references"]
                if not isinstance(refs, dict):
                    raise TypeError(f"its references are a JSON {type(refs).__name__}")
                trajectory = Trajectory(
                    t=_from_npy(row[4], f"{what} (t)", np.float64, 1),
                    hand=_from_npy(row[5], f"{what} (hand)", np.float64, 2),
                    gripper=_from_npy(row[6], f"{what} (gripper)", np.bool_, 1),
                    references={k: np.asarray(v, float) for k, v in refs.items()},
                )
                intended = value["intended"]
                return PendingAnswer(
                    kind,
                    Demonstration(
                        trajectory,
                        None if intended is None else ActionSequence.parse(intended),
                        value["metadata"],
                        exact=value["exact"],
                    ),
                )
        except (KeyError, TypeError, ValueError) as exc:
            raise StoreError(f"{what} cannot be read: {_clip(str(exc))}") from None
        raise StoreError(f"{what} is no {kind} answer ilrl writes: {_clip(str(row[3]))}")

    def demonstrations(self) -> Iterator[tuple[int, DemonstrationRecord]]:
        """Every stored demonstration as ``(episode number, record)``, in order."""
        rows = self._db.execute(
            f"SELECT {_DEMO_COLUMNS} FROM demonstrations ORDER BY episode"
        ).fetchall()
        for row in rows:
            yield int(row[0]), self._demonstration(row)

    def demonstration(self, number: int) -> DemonstrationRecord:
        """The demonstration taken in episode ``number``.

        Raises:
            KeyError: If that episode has no demonstration.
        """
        row = self._db.execute(
            f"SELECT {_DEMO_COLUMNS} FROM demonstrations WHERE episode = ?", (int(number),)
        ).fetchone()
        if row is None:
            raise KeyError(f"episode {number} has no demonstration in {self._path}")
        return self._demonstration(row)

    # ---------------------------------------------------------------- export
    def to_records(self, state_names: Sequence[str] | None = None) -> list[dict[str, Any]]:
        """One flat dict per episode, the columns of :meth:`export_csv`.

        Keys: ``episode``, one per state feature (``state_names``, default
        ``state_0`` ...), ``decision``, ``approved`` (bool or ``None``),
        ``proposal`` (text or ``None``), ``executed`` (text), ``corrects``
        (the episode a correction corrects, or ``None``), ``reward``,
        ``success``, one per metric the task reported (``None`` where an
        episode lacks it), ``decision_score`` (float or ``None``), ``time_s``.

        Raises:
            ValueError: If ``state_names`` does not name every feature.
        """
        episodes = list(self.episodes())
        dim = len(episodes[0].state) if episodes else 0
        names = [f"state_{i}" for i in range(dim)] if state_names is None else list(state_names)
        if episodes and len(names) != dim:
            raise ValueError(f"give {dim} state names, one per feature; got {len(names)}")
        metrics = list(dict.fromkeys(k for ep in episodes for k in ep.metrics))
        records = []
        for ep in episodes:
            record: dict[str, Any] = {"episode": ep.episode}
            record.update(zip(names, ep.state, strict=True))
            record.update(
                decision=ep.decision.value,
                approved=ep.approved,
                proposal=_text(ep.proposal),
                executed=str(ep.executed),
                corrects=ep.corrects,
                reward=ep.reward,
                success=ep.success,
            )
            # A metric named like a fixed column keeps its own column.
            record.update(
                {k if k not in record else f"metric_{k}": ep.metrics.get(k) for k in metrics}
            )
            record.update(decision_score=ep.decision_score, time_s=ep.time_s)
            records.append(record)
        return records

    def export_csv(
        self, path: str | os.PathLike[str], state_names: Sequence[str] | None = None
    ) -> Path:
        """Write the episodes as CSV, one row per episode (``episodes.csv``).

        Columns as :meth:`to_records`; booleans as ``0``/``1``, ``None`` as an
        empty cell, floats in their shortest exact form. The file is written
        beside ``path`` and moved into place, so a reader never sees half of it.

        Args:
            path: The CSV file.
            state_names: The state features' names (the env's
                :attr:`~ilrl.tasks.layout.StateLayout.feature_names`).

        Returns:
            The path written.
        """
        path = _check_path(path)
        records = self.to_records(state_names)
        header = list(records[0]) if records else ["episode", "decision", "reward"]
        with atomic_output(path) as tmp, tmp.open("w", newline="", encoding="utf-8") as f:
            writer = csv.writer(f)
            writer.writerow(header)
            for record in records:
                writer.writerow([_csv_cell(record.get(k)) for k in header])
        return path


def _csv_cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, dict):
        return json.dumps(value, sort_keys=True)
    return str(value)


_EPISODE_FIELDS = (
    "episode",
    "state",
    "decision",
    "approved",
    "proposal",
    "executed",
    "reward",
    "success",
    "decision_score",
    "time_s",
    "metrics",
    "corrects",
)
_COLUMNS = ", ".join(_EPISODE_FIELDS)
_MARKS = ", ".join("?" for _ in _EPISODE_FIELDS)
_DEMO_FIELDS = (
    "episode",
    "intended",
    "segmented",
    "boundaries",
    "t",
    "hand",
    "gripper",
    '"references"',
)
_DEMO_COLUMNS = ", ".join(_DEMO_FIELDS)
_DEMO_MARKS = ", ".join("?" for _ in _DEMO_FIELDS)
_ANSWER_FIELDS = ("episode", "position", "kind", "value", "t", "hand", "gripper")
_ANSWER_COLUMNS = ", ".join(_ANSWER_FIELDS)
_ANSWER_MARKS = ", ".join("?" for _ in _ANSWER_FIELDS)


def _episode_row(ep: Episode) -> tuple[Any, ...]:
    return (
        ep.episode,
        json.dumps(list(ep.state)),
        ep.decision.value,
        None if ep.approved is None else int(ep.approved),
        _text(ep.proposal),
        str(ep.executed),
        ep.reward,
        int(ep.success),
        ep.decision_score,
        ep.time_s,
        json.dumps(ep.metrics, sort_keys=True, allow_nan=False),
        ep.corrects,
    )


def _demonstration_row(ep: Episode, demo: DemonstrationRecord) -> tuple[Any, ...]:
    traj = demo.trajectory
    return (
        ep.episode,
        str(demo.intended),
        str(demo.segmented),
        None if demo.boundaries is None else json.dumps(list(demo.boundaries)),
        # Trajectory holds t and hand as float64, gripper as bool (it converts them).
        _npy(traj.t),
        _npy(traj.hand),
        _npy(traj.gripper),
        json.dumps({k: [float(x) for x in v] for k, v in traj.references.items()}),
    )


def _answer_row(kind: str, value: Any) -> tuple[Any, ...]:
    """An answer's ``kind``, ``value``, ``t``, ``hand`` and ``gripper`` columns.

    Raises:
        StoreError: For an unknown kind or a value that is not of its kind.
    """
    if kind not in ANSWER_KINDS:
        raise StoreError(f"{kind!r} is no kind of answer; the kinds are {', '.join(ANSWER_KINDS)}")
    blobs: tuple[Any, ...] = (None, None, None)
    if kind == "judge" and isinstance(value, bool | np.bool_):
        text = json.dumps(bool(value))
    elif kind == "permit" and str(getattr(value, "value", value)) in _PERMISSIONS:
        text = json.dumps(str(getattr(value, "value", value)))
    elif (
        kind == "marked_wrong"
        and isinstance(value, int | np.integer)
        and not isinstance(value, bool)
        and value >= FIRST_EPISODE
    ):
        text = json.dumps(int(value))
    elif kind == "demonstrate" and isinstance(value, Demonstration):
        traj = value.trajectory
        try:
            metadata = _json_object("a demonstration's metadata", value.metadata)
        except (TypeError, ValueError) as exc:
            raise StoreError(str(exc)) from None
        text = json.dumps(
            {
                "intended": _text(value.intended),
                "exact": value.exact,
                "metadata": metadata,
                "references": {k: [float(x) for x in v] for k, v in traj.references.items()},
            },
            sort_keys=True,
        )
        blobs = (_npy(traj.t), _npy(traj.hand), _npy(traj.gripper))
    else:
        shown = _clip(repr(value), 80)
        raise StoreError(f"{shown} is no {kind} answer ({type(value).__name__})")
    return (kind, text, *blobs)
