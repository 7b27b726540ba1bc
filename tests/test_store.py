from __future__ import annotations

import contextlib
import csv
import importlib.util
import io
import os
import random
import select
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ilrl import __version__
from ilrl.actions import ActionSequence
from ilrl.decision import Decision
from ilrl.motion import Trajectory
from ilrl.records import DemonstrationRecord, Episode
from ilrl.store import (
    APPLICATION_ID,
    SCHEMA_VERSION,
    ExperienceStore,
    NewerSchemaError,
    NotAStoreError,
    OlderSchemaError,
    StoreError,
)

HERE = Path(__file__).parent
SRC = HERE.parent / "src"
CHILD = HERE / "store_kill_child.py"

_spec = importlib.util.spec_from_file_location("store_kill_child", CHILD)
assert _spec is not None and _spec.loader is not None
child = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(child)

SEQ = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")
PUSH = ActionSequence.parse("grasp:start_0 push:target_0 retract:rest")


#: What each outcome is recorded as: (decision, approved).
OUTCOMES = {
    "autonomous": ("act", None),
    "proposal_accepted": ("propose", True),
    "proposal_rejected": ("propose", False),
    "demonstration": ("demonstrate", None),
}


def episode(n: int, outcome: str = "autonomous", **overrides) -> Episode:
    decision, approved = OUTCOMES[outcome]
    fields = dict(
        episode=n,
        state=(0.1, 0.2, 0.3, 0.4, 0.0, 0.0),
        decision=decision,
        approved=approved,
        proposal=None,
        executed=SEQ,
        reward=0.75,
        success=True,
        decision_score=0.125,
        time_s=1.5,
        metrics={"collision": False, "work": 0.25},
    )
    fields.update(overrides)
    return Episode(**fields)


def demo_record(T: int = 20, seed: int = 0) -> DemonstrationRecord:
    rng = np.random.default_rng(seed)
    trajectory = Trajectory(
        t=np.arange(T) * 0.01,
        hand=rng.normal(size=(T, 3)),
        gripper=rng.random(T) < 0.5,
        references={"start_0": [0.1, 0.2, 0.0], "rest": [0.0, 0.0, 0.3]},
    )
    return DemonstrationRecord(
        intended=SEQ, segmented=SEQ, trajectory=trajectory, boundaries=(0, 7)
    )


@pytest.fixture
def path(tmp_path: Path) -> Path:
    return tmp_path / "run" / "experience.sqlite"


@pytest.fixture
def store(path: Path):
    with ExperienceStore.create(path, experiment="stack", seed=3, config={"a": 1}) as s:
        yield s


class TestCreateAndOpen:
    def test_meta_and_pragmas(self, store: ExperienceStore, path: Path):
        meta = store.meta
        assert (meta.experiment, meta.seed, meta.config) == ("stack", 3, {"a": 1})
        assert meta.schema_version == SCHEMA_VERSION and meta.ilrl_version == __version__
        assert meta.created.endswith("+00:00")
        assert len(store) == 0 and store.next_episode == 1 and store.last_episode is None
        conn = sqlite3.connect(path)
        try:
            assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
            assert conn.execute("PRAGMA application_id").fetchone()[0] == APPLICATION_ID
            assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
        finally:
            conn.close()
        # No temporary file is left beside the store.
        assert sorted(p.name for p in path.parent.iterdir() if p.name.endswith(".tmp")) == []

    def test_refuses_to_overwrite_without_force(self, store: ExperienceStore, path: Path):
        store.append(episode(1))
        with pytest.raises(FileExistsError, match="--force"):
            ExperienceStore.create(path, experiment="stack", seed=3)
        assert len(store) == 1  # untouched

    def test_force_replaces(self, store: ExperienceStore, path: Path):
        store.append(episode(1))
        store.close()
        with ExperienceStore.create(path, experiment="single-box", seed=9, force=True) as new:
            assert len(new) == 0 and new.meta.experiment == "single-box"

    def test_force_replaces_a_file_that_is_not_a_store(self, path: Path):
        path.parent.mkdir(parents=True)
        path.write_text("not a store")
        with ExperienceStore.create(path, experiment="x", seed=0, force=True) as new:
            assert len(new) == 0

    def test_directory_and_missing_file(self, tmp_path: Path):
        with pytest.raises(IsADirectoryError, match=r"experience\.sqlite"):
            ExperienceStore.create(tmp_path, experiment="x", seed=0)
        with pytest.raises(IsADirectoryError):
            ExperienceStore.open(tmp_path)
        with pytest.raises(FileNotFoundError, match="no experience store"):
            ExperienceStore.open(tmp_path / "missing.sqlite")
        assert not (tmp_path / "missing.sqlite").exists()  # opening created nothing

    @pytest.mark.parametrize("seed", [-1, True, 1.0, "1"])
    def test_bad_seed(self, path: Path, seed):
        with pytest.raises(ValueError, match="seed"):
            ExperienceStore.create(path, experiment="x", seed=seed)

    def test_config_must_be_json(self, path: Path):
        with pytest.raises(ValueError, match="JSON"):
            ExperienceStore.create(path, experiment="x", seed=0, config={"x": float("nan")})
        assert not path.exists()

    def test_a_crash_during_creation_leaves_no_store(self, path: Path):
        # What a kill during create leaves: a temporary file beside the path,
        # never a half-made store at it.
        path.parent.mkdir(parents=True)
        leftover = path.with_name(f".{path.name}.0123456789ab.tmp")
        leftover.write_bytes(b"SQLite format 3\x00" + b"\x00" * 84)
        with pytest.raises(FileNotFoundError):
            ExperienceStore.open(path)
        with ExperienceStore.create(path, experiment="x", seed=0) as s:
            assert len(s) == 0
        assert {p.name for p in path.parent.iterdir()} >= {path.name, leftover.name}

    def test_reopen_roundtrip(self, store: ExperienceStore, path: Path):
        eps = [
            episode(1, "demonstration", decision_score=None),
            episode(2, "proposal_accepted", proposal=PUSH, executed=PUSH),
            episode(3, reward=-1.0, success=False, metrics={"collision": True, "k": (1, 2)}),
            episode(4, "proposal_rejected", proposal=PUSH, reward=0.5),
        ]
        demos = {1: demo_record(seed=1), 4: demo_record(T=33, seed=4)}
        for ep in eps:
            store.append(ep, demos.get(ep.episode))
        store.close()
        with ExperienceStore.open(path) as again:
            assert list(again.episodes()) == eps
            assert list(again) == eps
            assert again.last_episode == eps[-1] and again.next_episode == 5
            assert again.episode(2) == eps[1]
            assert eps[2].metrics == {"collision": True, "k": [1, 2]}  # normalised through JSON
            assert [e.outcome for e in again.episodes()] == [
                "demonstration", "proposal_accepted", "autonomous", "proposal_rejected",
            ]  # fmt: skip
            stored = dict(again.demonstrations())
            assert stored.keys() == {1, 4}
            assert stored[4] == demos[4] and again.demonstration(1) == demos[1]
            assert stored[4].trajectory.gripper.dtype == np.bool_
            with pytest.raises(KeyError, match="episode 9"):
                again.episode(9)
            with pytest.raises(KeyError, match="no demonstration"):
                again.demonstration(2)
            assert eps[3].rejected_proposal == PUSH and eps[1].rejected_proposal is None
            assert eps[0].asked_teacher and not eps[2].asked_teacher

    def test_read_only(self, store: ExperienceStore, path: Path):
        store.append(episode(1))
        with ExperienceStore.open(path, read_only=True) as reader:
            assert len(reader) == 1
            store.append(episode(2))  # WAL: a reader does not block the writer
            assert len(reader) == 2
            with pytest.raises(StoreError, match="read-only"):
                reader.append(episode(3))

    def test_close_is_idempotent(self, store: ExperienceStore):
        store.close()
        store.close()
        assert store.closed and "closed" in repr(store)
        with pytest.raises(StoreError, match="closed"):
            len(store)
        with pytest.raises(StoreError, match="closed"):
            store.append(episode(1))


class TestRefusals:
    def test_empty_file(self, tmp_path: Path):
        p = tmp_path / "e.sqlite"
        p.write_bytes(b"")
        with pytest.raises(NotAStoreError, match="empty file"):
            ExperienceStore.open(p)

    def test_not_sqlite(self, tmp_path: Path):
        p = tmp_path / "e.sqlite"
        p.write_text("episode,reward\n1,0.5\n")
        with pytest.raises(NotAStoreError, match="not an SQLite database"):
            ExperienceStore.open(p)

    def test_foreign_sqlite_is_refused_and_left_untouched(self, tmp_path: Path):
        p = tmp_path / "other.sqlite"
        conn = sqlite3.connect(p)
        conn.execute("CREATE TABLE meta (key TEXT, value TEXT)")
        conn.execute("INSERT INTO meta VALUES ('application', 'ilrl.experience')")
        conn.commit()
        conn.close()
        before = p.read_bytes()
        with pytest.raises(NotAStoreError, match="application id"):
            ExperienceStore.open(p)
        assert p.read_bytes() == before  # not switched to WAL, nothing written
        assert not Path(str(p) + "-wal").exists()

    def test_application_id_without_meta(self, tmp_path: Path):
        p = tmp_path / "odd.sqlite"
        conn = sqlite3.connect(p)
        conn.execute(f"PRAGMA application_id={APPLICATION_ID}")
        conn.execute(f"PRAGMA user_version={SCHEMA_VERSION}")
        conn.execute("CREATE TABLE x (y)")
        conn.commit()
        conn.close()
        with pytest.raises(NotAStoreError, match="meta"):
            ExperienceStore.open(p)

    def test_newer_schema(self, store: ExperienceStore, path: Path):
        store.close()
        conn = sqlite3.connect(path)
        conn.execute(f"PRAGMA user_version={SCHEMA_VERSION + 1}")
        conn.commit()
        conn.close()
        with pytest.raises(NewerSchemaError, match=r"newer ilrl.*upgrade"):
            ExperienceStore.open(path)

    def test_older_schema(self, store: ExperienceStore, path: Path):
        store.close()
        conn = sqlite3.connect(path)
        conn.execute(f"PRAGMA user_version={SCHEMA_VERSION - 1}")
        conn.commit()
        conn.close()
        message = (
            rf"older ilrl \(store schema {SCHEMA_VERSION - 1}; this ilrl reads schema "
            rf"{SCHEMA_VERSION}\).*the ilrl that wrote it, version {__version__}"
        )
        with pytest.raises(OlderSchemaError, match=message):
            ExperienceStore.open(path)

    def test_damaged_file(self, store: ExperienceStore, path: Path):
        for n in range(1, 40):
            store.append(episode(n, metrics={"pad": "x" * 400, "more": "y" * 400}))
        store.close()
        data = bytearray(path.read_bytes())
        assert len(data) > 8 * 4096
        noise = np.random.default_rng(20130).integers(0, 256, 4096 * 3, dtype=np.uint8)
        data[4096 * 3 : 4096 * 6] = noise.tobytes()
        path.write_bytes(bytes(data))
        with pytest.raises(StoreError):
            with ExperienceStore.open(path) as s:
                list(s.episodes())

    def test_unknown_decision_on_reading(self, store: ExperienceStore, path: Path):
        store.append(episode(1))
        conn = sqlite3.connect(path)
        with pytest.raises(sqlite3.IntegrityError, match="CHECK constraint"):
            conn.execute("UPDATE episodes SET decision = 'telepathy'")
        # A writer that ignores the schema's checks (another program, a damaged file).
        conn.execute("PRAGMA ignore_check_constraints = 1")
        conn.execute("UPDATE episodes SET decision = 'telepathy'")
        conn.commit()
        conn.close()
        with pytest.raises(StoreError, match=r"episode 1 cannot be read.*newer ilrl"):
            list(store.episodes())
        # Opened again, SQLite's own check finds the broken row, and says which.
        store.append(episode(2))
        store.close()
        with pytest.raises(StoreError, match=r"is damaged: CHECK constraint.*\(episode 1\)$"):
            ExperienceStore.open(path)

    def test_a_pickled_blob_is_never_unpickled(self, store: ExperienceStore, path: Path):
        store.append(episode(1, "demonstration"), demo_record())
        buffer = io.BytesIO()
        np.save(buffer, np.array([object()], dtype=object), allow_pickle=True)
        conn = sqlite3.connect(path)
        conn.execute("UPDATE demonstrations SET t = ?", (buffer.getvalue(),))
        conn.commit()
        conn.close()
        with pytest.raises(StoreError, match=r"\(t\) is not a valid \.npy array"):
            store.demonstration(1)


class TestAppend:
    def test_gap_and_duplicate(self, store: ExperienceStore):
        with pytest.raises(StoreError, match=r"episodes 1\.\.2 are missing.*must be 1"):
            store.append(episode(3))
        store.append(episode(1))
        with pytest.raises(StoreError, match=r"episode 1 is already stored.*must be 2"):
            store.append(episode(1))
        assert len(store) == 1

    def test_second_writer_is_detected(self, store: ExperienceStore, path: Path):
        with ExperienceStore.open(path) as other:
            store.append(episode(1))
            with pytest.raises(StoreError, match=r"already stored.*another run"):
                other.append(episode(1))
            other.append(episode(2))
        assert [e.episode for e in store.episodes()] == [1, 2]

    def test_state_dimension_is_fixed(self, store: ExperienceStore):
        store.append(episode(1))
        with pytest.raises(StoreError, match=r"3 features.*have 6"):
            store.append(episode(2, state=(0.1, 0.2, 0.3)))

    def test_demonstration_pairing(self, store: ExperienceStore):
        with pytest.raises(StoreError, match="pass its DemonstrationRecord"):
            store.append(episode(1, "demonstration"))
        with pytest.raises(StoreError, match="holds a demonstration"):
            store.append(episode(1, "proposal_rejected", proposal=PUSH))
        with pytest.raises(StoreError, match="only an episode in which the teacher demonstrated"):
            store.append(episode(1), demo_record())
        with pytest.raises(StoreError, match="only an episode in which the teacher demonstrated"):
            store.append(episode(1, "proposal_accepted", proposal=SEQ), demo_record())
        assert len(store) == 0

    def test_failure_inside_the_transaction_rolls_back(self, store: ExperienceStore):
        def fail(ep: Episode) -> None:
            raise RuntimeError("boom")

        store._before_commit = fail
        with pytest.raises(RuntimeError, match="boom"):
            store.append(episode(1, "demonstration"), demo_record())
        store._before_commit = None
        assert len(store) == 0 and list(store.demonstrations()) == []
        store.append(episode(1, "demonstration"), demo_record())
        assert len(store) == 1 and len(list(store.demonstrations())) == 1


class TestEpisodeValidation:
    @pytest.mark.parametrize(
        ("overrides", "error", "match"),
        [
            ({"episode": 0}, ValueError, "numbered from 1"),
            ({"episode": True}, TypeError, "episode must be an int"),
            ({"decision": "ask"}, ValueError, "must be one of"),
            ({"reward": float("nan")}, ValueError, "reward must be finite"),
            ({"reward": True}, TypeError, "reward must be a real number"),
            ({"metrics": {"x": float("nan")}}, ValueError, "no NaN"),
            ({"time_s": -1.0}, ValueError, "time_s must be >= 0"),
            ({"success": 1}, TypeError, "success must be a bool"),
            ({"state": ()}, ValueError, "at least one feature"),
            ({"state": "abc"}, TypeError, "sequence of floats"),
            ({"state": (0.1, float("inf"))}, ValueError, r"state\[1\] must be finite"),
            ({"proposal": PUSH}, ValueError, "only a proposal episode has a proposal"),
            ({"approved": True}, ValueError, "'act' episode that was let run or stopped needs"),
            ({"decision": "demonstrate", "approved": False}, ValueError, "only a proposal is"),
            ({"approved": True, "proposal": PUSH}, ValueError, "let run is what is executed"),
            ({"corrects": 1}, ValueError, "corrects must name an earlier episode"),
            ({"episode": 3, "corrects": True}, TypeError, "corrects must be an int"),
            ({"episode": 3, "corrects": 1}, ValueError, "'act' episode with approved=False"),
            ({"decision": "propose", "approved": True, "proposal": PUSH}, ValueError, "approved"),
            ({"decision": "propose", "approved": True}, ValueError, "needs its proposal"),
            ({"decision": "propose", "approved": None, "proposal": SEQ}, TypeError, "bool"),
            ({"metrics": {"x": object()}}, ValueError, "JSON"),
            ({"metrics": [1]}, TypeError, "mapping"),
            ({"executed": None}, TypeError, "executed must be an ActionSequence"),
        ],
    )
    def test_refused(self, overrides, error, match):
        with pytest.raises(error, match=match):
            episode(1, **overrides)

    def test_conversions(self):
        ep = episode(
            np.int64(2),
            state=np.array([0.5, 0.25]),
            decision=Decision.DEMONSTRATE,
            success=np.bool_(True),
            executed=str(SEQ),
            reward=np.float32(0.5),
        )
        assert ep.episode == 2 and type(ep.episode) is int
        assert ep.state == (0.5, 0.25) and ep.decision is Decision.DEMONSTRATE
        assert ep.success is True and ep.executed == SEQ and ep.reward == 0.5
        assert str(Decision.ACT) == "act" and ep.outcome == "demonstration"


finite = st.floats(allow_nan=False, allow_infinity=False)


@settings(max_examples=40, deadline=None)
@given(
    state=st.lists(finite, min_size=1, max_size=8),
    reward=finite,
    score=st.none() | finite,
    time_s=st.floats(min_value=0, max_value=1e9),
    flags=st.tuples(st.booleans(), st.booleans()),
    metrics=st.dictionaries(
        st.text(max_size=5), st.integers() | st.text(max_size=5) | finite | st.booleans()
    ),
)
def test_every_value_roundtrips_exactly(
    tmp_path_factory, state, reward, score, time_s, flags, metrics
):
    path = tmp_path_factory.mktemp("h") / "experience.sqlite"
    ep = episode(
        1,
        state=state,
        reward=reward,
        decision_score=score,
        time_s=time_s,
        success=flags[0],
        metrics=metrics,
    )
    if flags[1]:
        ep = episode(1, "proposal_accepted", proposal=SEQ, state=state, metrics=metrics)
    with ExperienceStore.create(path, experiment="x", seed=0) as s:
        s.append(ep)
    with ExperienceStore.open(path, read_only=True) as s:
        assert s.last_episode == ep


def test_autonomous_episodes_let_run_stopped_and_corrected_round_trip(tmp_path: Path):
    """Go, Stop and a correction of an episode marked wrong are stored and read back as given."""
    path = tmp_path / "experience.sqlite"
    with ExperienceStore.create(path, experiment="single-box", seed=0) as s:
        s.append(episode(1))
        s.append(episode(2, approved=True, proposal=SEQ))  # Go: let run
        s.append(episode(3, approved=False, proposal=PUSH), demo_record())  # Stop, then shown
        s.append(
            episode(4, approved=False, proposal=SEQ, corrects=2, decision_score=None),
            demo_record(),
        )
        s.export_csv(tmp_path / "episodes.csv")
    with ExperienceStore.open(path, read_only=True) as s:
        eps = list(s)
        assert [e.outcome for e in eps] == [
            "autonomous", "autonomous", "autonomous_stopped", "marked_wrong",
        ]  # fmt: skip
        assert [e.rejected_proposal for e in eps] == [None, None, PUSH, SEQ]
        assert [e.demonstrated for e in eps] == [False, False, True, True]
        assert [e.asked_teacher for e in eps] == [False, False, True, True]
        assert eps[3].corrects == 2 and eps[2].corrects is None
        assert [n for n, _ in s.demonstrations()] == [3, 4]
    with (tmp_path / "episodes.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["approved"], r["corrects"]) for r in rows] == [
        ("", ""), ("1", ""), ("0", ""), ("0", "2"),
    ]  # fmt: skip


def test_a_schema_4_store_is_refused_naming_both_versions(tmp_path: Path):
    path = tmp_path / "experience.sqlite"
    ExperienceStore.create(path, experiment="single-box", seed=0).close()
    conn = sqlite3.connect(path)
    conn.execute("PRAGMA user_version=4")
    conn.close()
    with pytest.raises(OlderSchemaError, match=r"store schema 4; this ilrl reads schema 6"):
        ExperienceStore.open(path)


class TestExport:
    def test_records_and_csv(self, store: ExperienceStore, tmp_path: Path):
        store.append(episode(1, "demonstration", decision_score=None), demo_record())
        store.append(episode(2, "proposal_accepted", proposal=PUSH, executed=PUSH))
        store.append(episode(3, reward=0.1 + 0.2, metrics={"work": 0.5, "reason": "ok"}))
        store.append(episode(4, "proposal_rejected", proposal=PUSH), demo_record())
        records = store.to_records()
        assert [r["episode"] for r in records] == [1, 2, 3, 4]
        assert records[0]["state_3"] == 0.4 and records[0]["decision_score"] is None
        assert records[1]["proposal"] == str(PUSH) and records[0]["proposal"] is None
        names = ("start_x", "start_y", "target_x", "target_y", "n_boxes", "box")
        out = store.export_csv(tmp_path / "episodes.csv", state_names=names)
        with out.open(newline="") as f:
            rows = list(csv.DictReader(f))
        assert list(rows[0]) == [
            "episode", *names, "decision", "approved", "proposal", "executed", "corrects",
            "reward", "success", "collision", "work", "reason", "decision_score", "time_s",
        ]  # fmt: skip
        assert rows[0]["decision_score"] == "" and rows[0]["proposal"] == ""
        assert rows[1]["decision"] == "propose" and rows[1]["approved"] == "1"
        assert rows[1]["success"] == "1" and rows[0]["approved"] == ""
        # Rejected, then demonstrated: the file says both.
        assert (rows[3]["decision"], rows[3]["approved"]) == ("propose", "0")
        assert rows[3]["proposal"] == str(PUSH) and rows[3]["executed"] == str(SEQ)
        assert float(rows[2]["reward"]) == 0.1 + 0.2  # exact
        assert (rows[2]["collision"], rows[2]["work"], rows[2]["reason"]) == ("", "0.5", "ok")
        with pytest.raises(ValueError, match="give 6 state names"):
            store.export_csv(tmp_path / "x.csv", state_names=("a", "b"))
        assert ActionSequence.parse(rows[1]["executed"]) == PUSH
        assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]

    def test_empty_csv(self, store: ExperienceStore, tmp_path: Path):
        out = store.export_csv(tmp_path / "episodes.csv")
        assert out.read_text().splitlines() == ["episode,decision,reward"]


def test_meta_differences(store: ExperienceStore):
    meta = store.meta
    assert meta.differences(experiment="stack", seed=3, config={"a": 1}) == []
    diffs = meta.differences(experiment="single-box", seed=4, config={"a": 2, "b": 1})
    assert diffs == [
        "experiment: stored 'stack', requested 'single-box'",
        "seed: stored 3, requested 4",
        "config a: stored 1, requested 2",
        "config b: stored None, requested 1",
    ]


# --------------------------------------------------------------------- kill -9
def _child_env() -> dict[str, str]:
    paths = [str(SRC), *filter(None, [os.environ.get("PYTHONPATH")])]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(paths)}


class _Lines:
    """Lines from a child's stdout, with a timeout (unbuffered, so select sees all)."""

    def __init__(self, proc: subprocess.Popen) -> None:
        assert proc.stdout is not None
        self.proc, self.fd, self.buffer = proc, proc.stdout.fileno(), b""

    def next(self, timeout: float = 60.0) -> str:
        deadline = time.monotonic() + timeout
        while b"\n" not in self.buffer:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self.fd], [], [], left)[0]:
                self.proc.kill()
                raise AssertionError(f"the child said nothing for {timeout} s")
            chunk = os.read(self.fd, 65536)
            if not chunk:
                self.proc.wait()
                err = self.proc.stderr.read().decode() if self.proc.stderr else ""
                raise AssertionError(f"the child exited ({self.proc.returncode}): {err}")
            self.buffer += chunk
        line, self.buffer = self.buffer.split(b"\n", 1)
        return line.decode().strip()


def _kill_fresh_process(path: Path, seed: int, after: float) -> None:
    """Start a fresh interpreter on the run and SIGKILL it ``after`` seconds later."""
    cmd = [sys.executable, str(CHILD), str(path), str(10**9), str(seed)]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=_child_env()
    )
    time.sleep(after)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    err = proc.stderr.read().decode() if proc.stderr else ""
    proc.stderr.close()  # type: ignore[union-attr]
    assert proc.returncode == -signal.SIGKILL, f"the run ended by itself: {err}"


class _Survivors:
    """Checks after each kill that the store holds exactly the committed episodes.

    Each episode is compared with ``make_episode`` (what an uninterrupted run
    stores for that number) when it first appears; every check also re-reads the
    numbering and integrity of the whole file, and :meth:`full` re-reads all.
    """

    def __init__(self, path: Path, seed: int) -> None:
        self.path, self.seed, self.count = path, seed, 0

    def check(self) -> int:
        if not self.path.exists():
            assert self.count == 0, "the store vanished"
            return 0
        conn = sqlite3.connect(self.path)
        try:
            assert conn.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
        finally:
            conn.close()
        with ExperienceStore.open(self.path) as s:
            numbers = [r[0] for r in s._db.execute("SELECT episode FROM episodes ORDER BY 1")]
            demos = {r[0] for r in s._db.execute("SELECT episode FROM demonstrations")}
            assert numbers == list(range(1, len(numbers) + 1)), "a gap in the episodes"
            assert len(numbers) >= self.count, "a kill lost committed episodes"
            for n in range(max(1, self.count - 2), len(numbers) + 1):
                self._compare(s, n, demos)
        self.count = len(numbers)
        return self.count

    def _compare(self, s: ExperienceStore, n: int, demos: set[int]) -> None:
        want, want_demo = child.make_episode(self.seed, n)
        assert s.episode(n) == want
        # No partial episode: its demonstration is there exactly when it should be.
        assert (n in demos) == (want_demo is not None)
        if want_demo is not None:
            assert s.demonstration(n) == want_demo

    def full(self) -> int:
        with ExperienceStore.open(self.path) as s:
            episodes = list(s.episodes())
            demos = dict(s.demonstrations())
        assert [e.episode for e in episodes] == list(range(1, len(episodes) + 1))
        assert demos.keys() == {e.episode for e in episodes if e.demonstrated}
        for ep in episodes:
            want, want_demo = child.make_episode(self.seed, ep.episode)
            assert ep == want and demos.get(ep.episode) == want_demo
        return len(episodes)


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs POSIX fork and signals")
def test_kill_9_loses_no_committed_episode_and_resume_matches(tmp_path: Path):
    """A stand-in run is killed with SIGKILL again and again, and resumed each time.

    Kills land (1) in fresh interpreters at a random moment after start: while
    importing, while creating the store, or while appending; (2) inside an
    episode's open transaction, after its rows are inserted and before the
    commit; (3) at random moments while episodes are appended as fast as they
    can be, so some land inside SQLite's commit. (2) and (3) run in processes
    forked from a zygote that has imported ilrl once, so that each costs
    milliseconds. After each kill the file must open cleanly and hold exactly the
    episodes committed before, each equal to what an uninterrupted run stores for
    its number; the run finally resumed to its end must hold all of them.
    """
    # ILRL_KILL_TEST_SEED varies the kill points, for stress runs in a loop.
    rng = random.Random(int(os.environ.get("ILRL_KILL_TEST_SEED", "20130")))
    seed = 11
    path = tmp_path / "run" / "experience.sqlite"
    path.parent.mkdir()
    survivors = _Survivors(path, seed)
    log = []

    for _ in range(2):  # (1)
        _kill_fresh_process(path, seed, after=rng.uniform(0.05, 1.6))
        log.append(("fresh", survivors.check()))

    zygote = subprocess.Popen(
        [sys.executable, str(CHILD), "--zygote"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=_child_env(),
        bufsize=0,
    )
    assert zygote.stdin is not None
    lines = _Lines(zygote)
    assert lines.next() == "zygote ready"

    running: list[int] = []

    def start(episodes: int, pause_at: int | None, progress: bool = False) -> tuple[int, str]:
        flags = " progress" if progress else ""
        zygote.stdin.write(f"{path} {episodes} {seed} {pause_at or '-'}{flags}\n".encode())
        got = sorted([lines.next(), lines.next()])  # the two processes race to print
        assert got[0].startswith("forked ") and got[1].startswith("ready "), got
        running[:] = [int(got[0].split()[1])]
        return running[0], got[1]

    def kill(pid: int) -> None:
        os.kill(pid, signal.SIGKILL)
        line = lines.next()
        while not line.startswith("exit "):  # e.g. an in-transaction line racing us
            line = lines.next()
        _, reaped, status = line.split()
        assert int(reaped) == pid
        assert os.WIFSIGNALED(int(status)) and os.WTERMSIG(int(status)) == signal.SIGKILL
        running.clear()

    try:
        for cycle in range(30):
            stored = survivors.count
            if cycle % 3 == 0:  # (2)
                pause_at = stored + 1 + rng.randrange(0, 20)
                pid, ready = start(10**9, pause_at)
                assert ready == f"ready {stored + 1}"
                assert lines.next() == f"in-transaction {pause_at}"
                kill(pid)
                # Everything before the paused episode was committed; it was not.
                assert survivors.check() == pause_at - 1
                log.append(("transaction", survivors.count))
            else:  # (3)
                pid, ready = start(10**9, None, progress=True)
                assert ready == f"ready {stored + 1}"
                # Wait for a random number of commits (progress, however slow the
                # machine), then kill at a random moment of the appends after it.
                wait_for = stored + rng.randint(1, 12)
                line = lines.next()
                while line != f"committed {wait_for}":
                    assert line.startswith("committed "), line
                    line = lines.next()
                time.sleep(rng.uniform(0.0, 0.005))
                kill(pid)
                log.append(("random", survivors.check()))
                assert survivors.count >= wait_for, f"a kill lost committed episodes: {log}"

        # Resume to the end, undisturbed.
        total = survivors.count + 50
        pid, ready = start(total, None)
        assert ready == f"ready {total - 49}"
        assert lines.next() == "done"
        assert lines.next() == f"exit {pid} 0"
        running.clear()
    finally:
        for pid in running:  # a failed check must not leave a run appending forever
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        zygote.stdin.close()
        zygote.wait(timeout=30)
        zygote.stdout.close()  # type: ignore[union-attr]
        zygote.stderr.close()  # type: ignore[union-attr]
    assert zygote.returncode == 0
    assert survivors.full() == total
    print("kills (kind, episodes stored after it):", log)
