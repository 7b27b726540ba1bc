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

Episode numbers
    Episodes are numbered from 1, as in the paper ("demonstrations asked in
    episodes 1, 3 and 7"), and must be appended consecutively: 1, 2, 3, ...

Schema (version 1)
    ``PRAGMA application_id`` is ``0x494C524C`` ("ILRL") and
    ``PRAGMA user_version`` the schema version; the ``meta`` table (``key``,
    ``value`` text) repeats both (``application`` = ``ilrl.experience``,
    ``schema_version``) and holds ``experiment``, ``seed``, ``config`` (JSON),
    ``ilrl_version`` and ``created`` (ISO 8601, UTC).

    ``episodes``: one row per committed episode: ``episode`` (integer primary
    key), ``state`` (JSON list of floats), ``decision`` (text), ``proposal``
    and ``executed`` (the :class:`~ilrl.actions.ActionSequence` text form;
    ``proposal`` may be NULL), ``reward``, ``success``, ``collision`` (0/1),
    ``work``, ``decision_score`` (NULL when none), ``time_s``, ``extras``
    (JSON object).

    ``demonstrations``: one row per demonstration, keyed by ``episode``
    (a foreign key into ``episodes``): ``intended`` and ``segmented``
    sequences (text), ``boundaries`` (JSON list of sample indices or NULL),
    the trajectory as ``t``, ``hand`` and ``gripper`` BLOBs, each one array in
    NumPy's ``.npy`` format written with ``allow_pickle=False`` (float64 ``T``,
    float64 ``T x 3``, bool ``T``), and ``references`` (JSON object of name to
    ``[x, y, z]``). Read them with ``numpy.load(io.BytesIO(blob),
    allow_pickle=False)``; no pickle is ever written or read.

Example:
    >>> import tempfile, pathlib
    >>> from ilrl.actions import ActionSequence
from ilrl.files import atomic_output, fsync_directory
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "experience.sqlite"
    >>> with ExperienceStore.create(path, experiment="single-box", seed=0) as store:
    ...     store.append(Episode(
    ...         episode=store.next_episode, state=(0.2, 0.3, 0.8, 0.7, 0.0, 0.0),
    ...         decision="autonomous", proposal=None,
    ...         executed=ActionSequence.parse("grasp:start_0 push:target_0 retract:rest"),
    ...         reward=0.9, success=True, collision=False, work=0.1,
    ...         decision_score=0.05, time_s=1.5))
    >>> with ExperienceStore.open(path) as store:
    ...     len(store), store.next_episode
    (1, 2)
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import secrets
import sqlite3
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from enum import Enum
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from ilrl.actions import ActionSequence
from ilrl.files import atomic_output, fsync_directory
from ilrl.motion import Trajectory

__all__ = [
    "APPLICATION_ID",
    "FIRST_EPISODE",
    "SCHEMA_VERSION",
    "STORE_FILENAME",
    "Decision",
    "DemonstrationRecord",
    "Episode",
    "ExperienceStore",
    "NewerSchemaError",
    "NotAStoreError",
    "OlderSchemaError",
    "StoreError",
    "StoreMeta",
]

#: The schema version this ilrl writes and the newest it reads.
SCHEMA_VERSION = 2
#: SQLite's application id for ilrl stores: the bytes "ILRL".
APPLICATION_ID = 0x494C524C
#: The ``application`` value of the ``meta`` table.
_MAGIC = "ilrl.experience"
#: The file name of a run's store inside its output directory.
STORE_FILENAME = "experience.sqlite"
#: The number of a run's first episode.
FIRST_EPISODE = 1

_SQLITE_HEADER = b"SQLite format 3\x00"

_SCHEMA = """
CREATE TABLE meta (
    key   TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE episodes (
    episode        INTEGER PRIMARY KEY,
    state          TEXT    NOT NULL,
    decision       TEXT    NOT NULL,
    proposal       TEXT,
    executed       TEXT    NOT NULL,
    reward         REAL    NOT NULL,
    success        INTEGER NOT NULL CHECK (success IN (0, 1)),
    collision      INTEGER NOT NULL CHECK (collision IN (0, 1)),
    work           REAL    NOT NULL,
    decision_score REAL,
    time_s         REAL    NOT NULL,
    extras         TEXT    NOT NULL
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
"""


class StoreError(Exception):
    """A problem with an experience store: its file, its contents or its use."""


class NotAStoreError(StoreError):
    """The file is not an ilrl experience store."""


class NewerSchemaError(StoreError):
    """The store was written by a newer ilrl, with a schema this one cannot read."""


class OlderSchemaError(StoreError):
    """The store was written by an older ilrl, whose episodes and settings this one does
    not read (there are no legacy modes: start a new run)."""


class Decision(str, Enum):
    """How the learner chose what to execute in an episode (paper eq. 4).

    New kinds (for instance a baseline's that never asks) are added here; a
    store holding a kind this ilrl does not know is refused on reading with a
    clear error rather than misread.
    """

    #: The learner acted on its own, by expected deviation (paper eq. 5).
    AUTONOMOUS = "autonomous"
    #: The learner proposed a sequence and the teacher approved it.
    PROPOSAL_ACCEPTED = "proposal_accepted"
    #: The teacher demonstrated: directly, or after rejecting the proposal.
    DEMONSTRATION = "demonstration"

    def __str__(self) -> str:
        return self.value


def _finite(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__} {value!r}")
    out = float(value)
    if not math.isfinite(out):
        # SQLite stores NaN as NULL: refuse it here rather than lose it there.
        raise ValueError(f"{name} must be finite, got {out}")
    return out


def _flag(name: str, value: object) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be a bool, got {type(value).__name__} {value!r}")
    return bool(value)


def _sequence(name: str, value: object, *, optional: bool) -> ActionSequence | None:
    if value is None and optional:
        return None
    if isinstance(value, str):
        return ActionSequence.parse(value)
    if not isinstance(value, ActionSequence):
        kind = "an ActionSequence or None" if optional else "an ActionSequence"
        raise TypeError(f"{name} must be {kind}, got {type(value).__name__} {value!r}")
    return value


def _json_object(name: str, value: object) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise TypeError(f"{name} must be a mapping with str keys, got {type(value).__name__}")
    try:
        text = json.dumps(dict(value), sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"{name} must be JSON-serialisable (str keys; numbers, str, bool, None, lists, "
            f"dicts; no NaN or infinity): {exc}"
        ) from None
    # Normalise through JSON (tuples become lists, ...) so that an episode
    # equals the one read back from the store.
    return json.loads(text)


@dataclass(frozen=True)
class Episode:
    """One committed episode of a run: what was decided, executed and obtained.

    Args:
        episode: The episode number, from :data:`FIRST_EPISODE` (1).
        state: The state features the decision was made in (:ref:`method-vocabulary`).
        decision: A :class:`Decision` or its value, e.g. ``"autonomous"``.
        proposal: The sequence proposed to the teacher; ``None`` when nothing
            was proposed. For ``"proposal_accepted"`` it is the executed
            sequence; for ``"demonstration"`` it is the rejected proposal (the
            learner also records ``(state, proposal, -1)``), or ``None`` when
            the teacher was asked for a demonstration directly.
        executed: The sequence that was executed (for a demonstration, the
            one segmentation recovered).
        reward: The reward of the executed sequence (paper eq. 7).
        success: Whether the task was achieved.
        collision: Whether anything hit the obstacle.
        work: The work ``W`` of paper eq. (6).
        decision_score: The score of paper eq. (4) that decided, ``None`` when
            there was none (no positive example yet).
        time_s: Wall time the episode took, in seconds.
        extras: Anything else worth keeping, JSON-serialisable (e.g. the time
            per phase, the rejected proposal's reward).

    Raises:
        TypeError, ValueError: Naming the field that is wrong.
    """

    episode: int
    state: tuple[float, ...]
    decision: Decision
    proposal: ActionSequence | None
    executed: ActionSequence
    reward: float
    success: bool
    collision: bool
    work: float
    decision_score: float | None
    time_s: float
    extras: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if isinstance(self.episode, bool) or not isinstance(self.episode, (int, np.integer)):
            raise TypeError(f"Episode.episode must be an int, got {self.episode!r}")
        if self.episode < FIRST_EPISODE:
            raise ValueError(
                f"Episode.episode must be >= {FIRST_EPISODE} (episodes are numbered from "
                f"{FIRST_EPISODE}), got {self.episode}"
            )
        set_(self, "episode", int(self.episode))
        if isinstance(self.state, (str, bytes)) or not isinstance(
            self.state, (Sequence, np.ndarray)
        ):
            raise TypeError(f"Episode.state must be a sequence of floats, got {self.state!r}")
        state = tuple(_finite(f"Episode.state[{i}]", v) for i, v in enumerate(self.state))
        if not state:
            raise ValueError("Episode.state must hold at least one feature, got none")
        set_(self, "state", state)
        try:
            set_(self, "decision", Decision(self.decision))
        except ValueError:
            raise ValueError(
                f"Episode.decision must be one of {[d.value for d in Decision]}, got "
                f"{self.decision!r}"
            ) from None
        set_(self, "proposal", _sequence("Episode.proposal", self.proposal, optional=True))
        set_(self, "executed", _sequence("Episode.executed", self.executed, optional=False))
        for name in ("reward", "work", "time_s"):
            set_(self, name, _finite(f"Episode.{name}", getattr(self, name)))
        if self.time_s < 0:
            raise ValueError(f"Episode.time_s must be >= 0, got {self.time_s}")
        if self.decision_score is not None:
            set_(self, "decision_score", _finite("Episode.decision_score", self.decision_score))
        set_(self, "success", _flag("Episode.success", self.success))
        set_(self, "collision", _flag("Episode.collision", self.collision))
        set_(self, "extras", _json_object("Episode.extras", self.extras))
        if self.decision is Decision.AUTONOMOUS and self.proposal is not None:
            raise ValueError(
                f"episode {self.episode}: an autonomous episode has no proposal; got "
                f"proposal {str(self.proposal)!r}"
            )
        if self.decision is Decision.PROPOSAL_ACCEPTED and self.proposal != self.executed:
            raise ValueError(
                f"episode {self.episode}: an accepted proposal is what is executed, but "
                f"proposal={_text(self.proposal)!r} and executed={str(self.executed)!r}"
            )

    # Episodes hold a dict; equality is by value, hashing is not offered.
    __hash__ = None  # type: ignore[assignment]

    @property
    def asked_teacher(self) -> bool:
        """Whether the teacher was involved (a proposal or a demonstration)."""
        return self.decision is not Decision.AUTONOMOUS

    @property
    def rejected_proposal(self) -> ActionSequence | None:
        """The proposal the teacher rejected in this episode, if any."""
        return self.proposal if self.decision is Decision.DEMONSTRATION else None


def _text(seq: ActionSequence | None) -> str | None:
    return None if seq is None else str(seq)


@dataclass(frozen=True, eq=False)
class DemonstrationRecord:
    """A demonstration as stored: what the teacher meant, what was recovered, and the motion.

    Args:
        intended: The sequence the teacher meant to perform.
        segmented: The sequence segmentation recovered from the trajectory.
        trajectory: The demonstrated hand trajectory.
        boundaries: Optional sample indices where segmentation put the starts
            of the segments.
    """

    intended: ActionSequence
    segmented: ActionSequence
    trajectory: Trajectory
    boundaries: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "intended", _sequence("intended", self.intended, optional=False))
        object.__setattr__(
            self, "segmented", _sequence("segmented", self.segmented, optional=False)
        )
        if not isinstance(self.trajectory, Trajectory):
            raise TypeError(
                f"DemonstrationRecord.trajectory must be an ilrl.motion.Trajectory, got "
                f"{type(self.trajectory).__name__}"
            )
        if self.boundaries is not None:
            bounds = []
            for b in self.boundaries:
                if isinstance(b, bool) or not isinstance(b, (int, np.integer)):
                    raise TypeError(f"DemonstrationRecord.boundaries must be ints, got {b!r}")
                if not 0 <= b < len(self.trajectory):
                    raise ValueError(
                        f"DemonstrationRecord.boundaries: index {b} is outside the "
                        f"trajectory's {len(self.trajectory)} samples"
                    )
                bounds.append(int(b))
            object.__setattr__(self, "boundaries", tuple(bounds))

    @classmethod
    def from_demonstration(
        cls,
        demonstration: Any,
        segmented: ActionSequence,
        boundaries: Sequence[int] | None = None,
    ) -> DemonstrationRecord:
        """Build a record from a teacher's demonstration (anything with
        ``trajectory`` and ``intended`` attributes) and its segmentation."""
        return cls(
            intended=demonstration.intended,
            segmented=segmented,
            trajectory=demonstration.trajectory,
            boundaries=None if boundaries is None else tuple(boundaries),
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, DemonstrationRecord):
            return NotImplemented
        a, b = self.trajectory, other.trajectory
        return (
            self.intended == other.intended
            and self.segmented == other.segmented
            and self.boundaries == other.boundaries
            and np.array_equal(a.t, b.t)
            and np.array_equal(a.hand, b.hand)
            and np.array_equal(a.gripper, b.gripper)
            and a.references.keys() == b.references.keys()
            and all(np.array_equal(a.references[k], b.references[k]) for k in a.references)
        )

    __hash__ = None  # type: ignore[assignment]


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
    buffer = io.BytesIO()
    np.save(buffer, np.ascontiguousarray(array), allow_pickle=False)
    return buffer.getvalue()


def _from_npy(blob: bytes, what: str, dtype: type, ndim: int) -> np.ndarray:
    try:
        array = np.load(io.BytesIO(blob), allow_pickle=False)
    except (ValueError, OSError) as exc:
        raise StoreError(f"{what} is not a valid .npy array: {exc}") from None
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


def _sibling(path: Path) -> Path:
    """A fresh temporary name beside ``path``, to build a file and move it into place.

    Opened with mode ``"x"`` the file gets the umask's permissions (mkstemp
    would make it private to its owner).
    """
    return path.with_name(f".{path.name}.{secrets.token_hex(6)}.tmp")


def _written_by(conn: sqlite3.Connection) -> str:
    try:
        row = conn.execute("SELECT value FROM meta WHERE key = 'ilrl_version'").fetchone()
    except sqlite3.Error:
        row = None
    return f"version {row[0]}" if row else "an unknown version"


def _sidecars(path: Path) -> list[Path]:
    return [path.with_name(path.name + suffix) for suffix in ("-wal", "-shm", "-journal")]


def _connect(path: Path, *, read_only: bool) -> sqlite3.Connection:
    # mode=rw / mode=ro never create a file, unlike a plain connect.
    mode = "ro" if read_only else "rw"
    uri = f"{path.resolve().as_uri()}?mode={mode}"
    # isolation_level=None: no implicit transactions; we BEGIN and COMMIT ourselves.
    return sqlite3.connect(uri, uri=True, isolation_level=None, timeout=30.0)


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
        if path.is_dir():
            raise IsADirectoryError(
                f"{path} is a directory; give the store's file, e.g. {path / STORE_FILENAME}"
            )
        if path.exists() and not force:
            raise FileExistsError(
                f"{path} already exists; refusing to overwrite it. Resume the run with "
                f"--resume (ExperienceStore.open), choose another output directory, or "
                f"pass --force (force=True) to replace it"
            )
        path.parent.mkdir(parents=True, exist_ok=True)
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
        if path.is_dir():
            raise IsADirectoryError(
                f"{path} is a directory; give the store's file, e.g. {path / STORE_FILENAME}"
            )
        if not path.exists():
            raise FileNotFoundError(f"no experience store at {path}")
        with path.open("rb") as f:
            header = f.read(len(_SQLITE_HEADER))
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
                raise StoreError(f"{path} is damaged: {problems}")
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
            meta = StoreMeta(
                experiment=rows["experiment"],
                seed=int(rows["seed"]),
                config=json.loads(rows["config"]),
                ilrl_version=rows["ilrl_version"],
                created=rows["created"],
                schema_version=version,
            )
        except (KeyError, ValueError) as exc:
            raise StoreError(f"{self._path} has a damaged meta table: {exc!r}") from None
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
        """Close the store; further use raises :class:`StoreError`. Safe to call twice."""
        if self._conn is not None:
            conn, self._conn = self._conn, None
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
    def append(self, episode: Episode, demonstration: DemonstrationRecord | None = None) -> None:
        """Commit one episode, and the demonstration taken in it, in one transaction.

        When this returns the episode is on disk; if the process dies before,
        neither the episode nor its demonstration is stored.

        Args:
            episode: The episode; its number must be :attr:`next_episode`.
            demonstration: The demonstration, required exactly when
                ``episode.decision`` is ``"demonstration"``.

        Raises:
            StoreError: For a gap or a duplicate in the episode numbers, a state
                of another dimension than the stored ones, or a read-only store.
        """
        if self._read_only:
            raise StoreError(f"{self._path} was opened read-only; open it with read_only=False")
        if not isinstance(episode, Episode):
            raise TypeError(f"append takes an Episode, got {type(episode).__name__}")
        if episode.decision is Decision.DEMONSTRATION:
            if not isinstance(demonstration, DemonstrationRecord):
                raise StoreError(
                    f"episode {episode.episode} is a demonstration: pass its "
                    f"DemonstrationRecord to append (got {type(demonstration).__name__})"
                )
        elif demonstration is not None:
            raise StoreError(
                f"episode {episode.episode} has decision {episode.decision.value!r}; only a "
                f"'demonstration' episode carries a demonstration"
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
            if first is not None and len(json.loads(first[0])) != len(episode.state):
                raise StoreError(
                    f"episode {episode.episode} has a state of {len(episode.state)} "
                    f"features, the stored episodes have {len(json.loads(first[0]))}"
                )
            db.execute(f"INSERT INTO episodes ({_COLUMNS}) VALUES ({_MARKS})", row)
            if demo_row is not None:
                db.execute(
                    f"INSERT INTO demonstrations ({_DEMO_COLUMNS}) VALUES ({_DEMO_MARKS})",
                    demo_row,
                )
            if self._before_commit is not None:
                self._before_commit(episode)
            db.execute("COMMIT")
        except BaseException:
            # Also on KeyboardInterrupt: leave no transaction open.
            with contextlib.suppress(sqlite3.Error):
                db.execute("ROLLBACK")
            raise

    # --------------------------------------------------------------- reading
    def _episode(self, row: tuple[Any, ...]) -> Episode:
        number = row[0]
        try:
            return Episode(
                episode=number,
                state=tuple(json.loads(row[1])),
                decision=row[2],
                proposal=None if row[3] is None else ActionSequence.parse(row[3]),
                executed=ActionSequence.parse(row[4]),
                reward=row[5],
                success=bool(row[6]),
                collision=bool(row[7]),
                work=row[8],
                decision_score=row[9],
                time_s=row[10],
                extras=json.loads(row[11]),
            )
        except (TypeError, ValueError) as exc:
            raise StoreError(
                f"{self._path}: episode {number} cannot be read ({exc}); was it written by a "
                f"newer ilrl?"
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
            references = {k: np.asarray(v, float) for k, v in json.loads(row[7]).items()}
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
                boundaries=None if row[3] is None else tuple(json.loads(row[3])),
            )
        except (TypeError, ValueError) as exc:
            raise StoreError(f"{what} cannot be read: {exc}") from None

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
    def to_records(self) -> list[dict[str, Any]]:
        """One flat dict per episode, the columns of :meth:`export_csv`.

        Keys: ``episode``, ``state_0`` ... ``state_{d-1}``, ``decision``,
        ``proposal`` (text or ``None``), ``executed`` (text), ``reward``,
        ``success``, ``collision`` (bool), ``work``, ``decision_score``
        (float or ``None``), ``time_s``, ``extras`` (dict).
        """
        records = []
        for ep in self.episodes():
            record: dict[str, Any] = {"episode": ep.episode}
            record.update({f"state_{i}": v for i, v in enumerate(ep.state)})
            record.update(
                decision=ep.decision.value,
                proposal=_text(ep.proposal),
                executed=str(ep.executed),
                reward=ep.reward,
                success=ep.success,
                collision=ep.collision,
                work=ep.work,
                decision_score=ep.decision_score,
                time_s=ep.time_s,
                extras=ep.extras,
            )
            records.append(record)
        return records

    def export_csv(self, path: str | os.PathLike[str]) -> Path:
        """Write the episodes as CSV, one row per episode (``episodes.csv``).

        Columns as :meth:`to_records`; booleans as ``0``/``1``, ``None`` as an
        empty cell, floats in their shortest exact form, ``extras`` as JSON.
        The file is written beside ``path`` and moved into place, so a reader
        never sees half of it.

        Returns:
            The path written.
        """
        path = _check_path(path)
        records = self.to_records()
        dim = len(self.last_episode.state) if records else 0  # type: ignore[union-attr]
        header = ["episode", *(f"state_{i}" for i in range(dim)), *_CSV_TAIL]
        with atomic_output(path) as tmp, tmp.open("w", newline="", encoding="utf-8") as f:
            writer = csv.writer(f)
            writer.writerow(header)
            for record in records:
                writer.writerow([_csv_cell(record[k]) for k in header])
        return path


_CSV_TAIL = (
    "decision",
    "proposal",
    "executed",
    "reward",
    "success",
    "collision",
    "work",
    "decision_score",
    "time_s",
    "extras",
)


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
    "proposal",
    "executed",
    "reward",
    "success",
    "collision",
    "work",
    "decision_score",
    "time_s",
    "extras",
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


def _episode_row(ep: Episode) -> tuple[Any, ...]:
    return (
        ep.episode,
        json.dumps(list(ep.state)),
        ep.decision.value,
        _text(ep.proposal),
        str(ep.executed),
        ep.reward,
        int(ep.success),
        int(ep.collision),
        ep.work,
        ep.decision_score,
        ep.time_s,
        json.dumps(ep.extras, sort_keys=True, allow_nan=False),
    )


def _demonstration_row(ep: Episode, demo: DemonstrationRecord) -> tuple[Any, ...]:
    traj = demo.trajectory
    return (
        ep.episode,
        str(demo.intended),
        str(demo.segmented),
        None if demo.boundaries is None else json.dumps(list(demo.boundaries)),
        _npy(np.asarray(traj.t, np.float64)),
        _npy(np.asarray(traj.hand, np.float64)),
        _npy(np.asarray(traj.gripper, np.bool_)),
        json.dumps({k: [float(x) for x in v] for k, v in traj.references.items()}),
    )
