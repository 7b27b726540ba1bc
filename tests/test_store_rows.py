"""Episode and demonstration rows: append's refusals and transactions, rows
broken behind SQLite's back (by another program, with a separate connection),
and the export of the rows to records and CSV."""

from __future__ import annotations

import csv
import io
import json
import re
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from ilrl.records import DemonstrationRecord, Episode
from ilrl.store import ExperienceStore, StoreError
from test_store import PUSH, SEQ, demo_record, episode


def exact(message: str) -> str:
    return f"^{re.escape(message)}$"


def sql(path: Path, *statements: str | tuple[str, tuple]) -> None:
    conn = sqlite3.connect(path)
    try:
        conn.execute("PRAGMA ignore_check_constraints = 1")
        for statement in statements:
            if isinstance(statement, tuple):
                conn.execute(*statement)
            else:
                conn.execute(statement)
        conn.commit()
    finally:
        conn.close()


def npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=False)
    return buffer.getvalue()


@pytest.fixture
def path(tmp_path: Path) -> Path:
    return tmp_path / "run" / "experience.sqlite"


@pytest.fixture
def store(path: Path):
    with ExperienceStore.create(path, experiment="stack", seed=3) as s:
        yield s


# ----------------------------------------------------------------- append
def test_numbering_refusals_say_what_is_stored(store: ExperienceStore, path: Path):
    store.append(episode(1))
    store.append(episode(2))
    tail = "the next episode must be 3 (store.next_episode)"
    for n in (1, 2):
        message = (
            f"cannot append episode {n} to {path}: episode {n} is already stored (the store "
            f"holds episodes up to 2); is another run writing to it?; {tail}"
        )
        with pytest.raises(StoreError, match=exact(message)):
            store.append(episode(n))
    message = f"cannot append episode 5 to {path}: episodes 3..4 are missing; {tail}"
    with pytest.raises(StoreError, match=exact(message)):
        store.append(episode(5))
    message = f"cannot append episode 4 to {path}: episodes 3..3 are missing; {tail}"
    with pytest.raises(StoreError, match=exact(message)):
        store.append(episode(4))
    assert [e.episode for e in store] == [1, 2]


def test_append_refusals_name_what_was_given(store: ExperienceStore):
    with pytest.raises(TypeError, match=exact("append takes an Episode, got dict")):
        store.append({"episode": 1})  # type: ignore[arg-type]
    demo = demo_record()
    message = (
        "episode 1 holds a demonstration: pass its DemonstrationRecord to append (got Trajectory)"
    )
    with pytest.raises(StoreError, match=exact(message)):
        store.append(episode(1, "demonstration"), demo.trajectory)  # type: ignore[arg-type]
    message = (
        "episode 1 holds a demonstration: pass its DemonstrationRecord to append (got NoneType)"
    )
    with pytest.raises(StoreError, match=exact(message)):
        store.append(episode(1, "demonstration"))
    message = (
        "episode 1 is 'proposal_accepted'; only an episode in which the teacher "
        "demonstrated carries a demonstration"
    )
    with pytest.raises(StoreError, match=exact(message)):
        store.append(episode(1, "proposal_accepted", proposal=SEQ), demo)
    store.append(episode(1))
    message = "episode 2 has a state of 3 features, the stored episodes have 6"
    with pytest.raises(StoreError, match=exact(message)):
        store.append(episode(2, state=(0.1, 0.2, 0.3)))
    assert len(store) == 1


def test_the_commit_hook_sees_the_episode_inside_the_transaction(store: ExperienceStore, path):
    seen = []

    def hook(ep: Episode) -> None:
        # Inside the transaction: the rows are inserted, another connection sees nothing.
        conn = sqlite3.connect(path)
        try:
            outside = conn.execute("SELECT COUNT(*) FROM episodes").fetchone()[0]
        finally:
            conn.close()
        seen.append((ep, store._db.in_transaction, outside))

    store._before_commit = hook
    first = episode(1, "demonstration", decision_score=None)
    store.append(first, demo_record())
    store.append(episode(2))
    assert seen == [(first, True, 0), (episode(2), True, 1)]


@pytest.mark.parametrize("how", ["ABORT", "ROLLBACK"])
def test_a_failed_insert_leaves_no_transaction_open(store: ExperienceStore, path: Path, how):
    # A trigger (another program's) refuses the insert. ROLLBACK ends the
    # transaction itself, so the store's own ROLLBACK fails and must not hide
    # the real error.
    store.append(episode(1))
    sql(
        path,
        f"CREATE TRIGGER refuse BEFORE INSERT ON demonstrations "
        f"BEGIN SELECT RAISE({how}, 'no more demonstrations'); END",
    )
    with pytest.raises(sqlite3.IntegrityError, match=r"^no more demonstrations$"):
        store.append(episode(2, "demonstration"), demo_record())
    assert not store._db.in_transaction
    assert [e.episode for e in store] == [1] and list(store.demonstrations()) == []
    sql(path, "DROP TRIGGER refuse")
    store.append(episode(2, "demonstration"), demo_record())
    assert [n for n, _ in store.demonstrations()] == [2]


# ------------------------------------------------------------- broken rows
def test_a_damaged_store_names_up_to_five_problems_and_rows(store: ExperienceStore, path):
    for n in range(1, 9):
        store.append(episode(n))
    store.close()
    sql(path, "UPDATE episodes SET success = 7 WHERE episode IN (2, 5)")
    problem = "CHECK constraint failed in episodes"
    message = f"{path} is damaged: {problem}; {problem} (episodes 2, 5)"
    with pytest.raises(StoreError, match=exact(message)):
        ExperienceStore.open(path)
    sql(path, "UPDATE episodes SET decision = 'guess' WHERE episode = 5")
    sql(path, "UPDATE episodes SET success = 1 WHERE episode = 2")
    message = f"{path} is damaged: {problem} (episode 5)"
    with pytest.raises(StoreError, match=exact(message)):
        ExperienceStore.open(path)
    sql(path, "UPDATE episodes SET approved = 3 WHERE episode > 1")
    message = f"{path} is damaged: {'; '.join([problem] * 5)} (episodes 2, 3, 4, 5, 6)"
    with pytest.raises(StoreError, match=exact(message)):
        ExperienceStore.open(path)


def _null_in_meta(path: Path) -> None:
    """Put a NULL into ``meta.value`` (NOT NULL) by editing the schema around it."""
    conn = sqlite3.connect(path, isolation_level=None)
    try:
        (schema,) = conn.execute("SELECT sql FROM sqlite_schema WHERE name = 'meta'").fetchone()
        conn.execute("PRAGMA writable_schema=ON")
        conn.execute(
            "UPDATE sqlite_schema SET sql = ? WHERE name = 'meta'",
            (schema.replace("NOT NULL", ""),),
        )
    finally:
        conn.close()
    conn = sqlite3.connect(path, isolation_level=None)
    try:
        conn.execute("INSERT INTO meta VALUES ('note', NULL)")
        conn.execute("PRAGMA writable_schema=ON")
        conn.execute("UPDATE sqlite_schema SET sql = ? WHERE name = 'meta'", (schema,))
    finally:
        conn.close()


def test_damage_outside_the_episodes_names_no_rows(store: ExperienceStore, path: Path):
    store.append(episode(1))
    store.close()
    _null_in_meta(path)
    with pytest.raises(StoreError, match=exact(f"{path} is damaged: NULL value in meta.value")):
        ExperienceStore.open(path)
    # Nor when the episodes cannot be queried at all.
    sql(path, "DROP TABLE demonstrations", "DROP TABLE episodes")
    with pytest.raises(StoreError, match=exact(f"{path} is damaged: NULL value in meta.value")):
        ExperienceStore.open(path)


def test_an_episode_row_that_breaks_the_episode_rules(store: ExperienceStore, path: Path):
    store.append(episode(1))
    sql(path, ("UPDATE episodes SET proposal = ?", (str(PUSH),)))
    message = (
        f"{path}: episode 1 cannot be read (episode 1: only a proposal episode has a "
        f"proposal, not an 'act' one; got proposal {str(PUSH)!r}); was it written by a "
        f"newer ilrl?"
    )
    with pytest.raises(StoreError, match=exact(message)):
        store.episode(1)
    sql(path, "UPDATE episodes SET proposal = NULL, approved = 1")
    with pytest.raises(StoreError, match=r"an 'act' episode that was let run or stopped needs"):
        store.last_episode  # noqa: B018


def _demo_store(store: ExperienceStore) -> None:
    store.append(episode(1, "demonstration"), demo_record(T=8))


@pytest.mark.parametrize(
    ("column", "array", "expected"),
    [
        ("t", np.zeros((8, 1)), "float64 with 1"),
        ("hand", np.zeros((8, 3), bool), "float64 with 2"),
        ("hand", np.zeros(24), "float64 with 2"),
        ("gripper", np.zeros(8), "bool with 1"),
        ("gripper", np.zeros((8, 1), bool), "bool with 1"),
    ],
)
def test_a_trajectory_array_of_the_wrong_kind(store, path, column, array, expected):
    _demo_store(store)
    sql(path, (f"UPDATE demonstrations SET {column} = ?", (npy(array),)))
    message = (
        f"{path}: the trajectory of demonstration 1 ({column}) has dtype {array.dtype} and "
        f"{array.ndim} dimension(s), expected {expected}"
    )
    with pytest.raises(StoreError, match=exact(message)):
        store.demonstration(1)
    with pytest.raises(StoreError, match=exact(message)):
        list(store.demonstrations())


def test_a_trajectory_blob_that_is_not_npy(store: ExperienceStore, path: Path):
    _demo_store(store)
    sql(path, ("UPDATE demonstrations SET gripper = ?", (b"\x93NUMPY nonsense",)))
    what = f"{path}: the trajectory of demonstration 1 (gripper) is not a valid .npy array: "
    with pytest.raises(StoreError, match=f"^{re.escape(what)}"):
        store.demonstration(1)


def test_a_demonstration_the_trajectory_refuses(store: ExperienceStore, path: Path):
    _demo_store(store)
    sql(path, ('UPDATE demonstrations SET "references" = ?', ('{"rest": [0, 3]}',)))
    # Stored as ints, read as floats.
    message = (
        f"{path}: the trajectory of demonstration 1 cannot be read: reference point 'rest' "
        f"must be 3 finite numbers, got array([0., 3.])"
    )
    with pytest.raises(StoreError, match=exact(message)):
        store.demonstration(1)


def test_a_demonstration_without_boundaries(store: ExperienceStore, path: Path):
    base = demo_record(T=9, seed=5)
    demo = DemonstrationRecord(
        intended=SEQ, segmented=PUSH, trajectory=base.trajectory, boundaries=None
    )
    store.append(episode(1, "demonstration"), demo)
    conn = sqlite3.connect(path)
    try:
        row = conn.execute(
            'SELECT intended, segmented, boundaries, t, hand, gripper, "references" '
            "FROM demonstrations"
        ).fetchone()
    finally:
        conn.close()
    assert row[:3] == (str(SEQ), str(PUSH), None)
    t, hand, gripper = (np.load(io.BytesIO(b), allow_pickle=False) for b in row[3:6])
    assert t.dtype == np.float64 and np.array_equal(t, base.trajectory.t)
    assert hand.dtype == np.float64 and np.array_equal(hand, base.trajectory.hand)
    assert gripper.dtype == np.bool_ and np.array_equal(gripper, base.trajectory.gripper)
    assert json.loads(row[6]) == {"start_0": [0.1, 0.2, 0.0], "rest": [0.0, 0.0, 0.3]}
    got = store.demonstration(1)
    assert got == demo and got.boundaries is None
    assert dict(store.demonstrations()) == {1: demo}


# ----------------------------------------------------------------- export
def test_one_episode_exports_its_own_columns(store: ExperienceStore, tmp_path: Path):
    store.append(episode(1, decision_score=0.25, time_s=2.5, metrics={"work": 1}))
    assert store.to_records() == [
        {
            "episode": 1,
            **{f"state_{i}": x for i, x in enumerate((0.1, 0.2, 0.3, 0.4, 0.0, 0.0))},
            "decision": "act",
            "approved": None,
            "proposal": None,
            "executed": str(SEQ),
            "corrects": None,
            "reward": 0.75,
            "success": True,
            "work": 1,
            "decision_score": 0.25,
            "time_s": 2.5,
        }
    ]
    out = store.export_csv(tmp_path / "one.csv", state_names=list("abcdef"))
    assert out.read_text(encoding="utf-8").splitlines() == [
        "episode,a,b,c,d,e,f,decision,approved,proposal,executed,corrects,reward,success,work,"
        "decision_score,time_s",
        f"1,0.1,0.2,0.3,0.4,0.0,0.0,act,,,{SEQ},,0.75,1,1,0.25,2.5",
    ]


def test_a_metric_named_like_a_column_keeps_both(store: ExperienceStore):
    store.append(episode(1, reward=0.5, metrics={"reward": 9.0, "episode": "x", "ok": True}))
    store.append(episode(2, reward=0.25, metrics={"ok": False}))
    records = store.to_records()
    assert [
        (r["reward"], r["metric_reward"], r["episode"], r["metric_episode"]) for r in records
    ] == [
        (0.5, 9.0, 1, "x"),
        (0.25, None, 2, None),
    ]
    assert [r["ok"] for r in records] == [True, False]
    assert list(records[0])[-5:] == [
        "metric_episode",
        "ok",
        "metric_reward",
        "decision_score",
        "time_s",
    ]


def test_nested_metrics_are_canonical_json_cells(store: ExperienceStore, path, tmp_path):
    store.append(episode(1, metrics={"pose": {"z": 1.5, "a": [1, 2]}, "n": 3}))
    store.append(episode(2, metrics={"pose": {"b": None}}))
    # A row written by another program, with its keys in another order.
    sql(
        path, ("UPDATE episodes SET metrics = ? WHERE episode = 2", ('{"pose": {"y": 1, "b": 2}}',))
    )
    out = store.export_csv(tmp_path / "e.csv")
    with out.open(newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert [r["pose"] for r in rows] == ['{"a": [1, 2], "z": 1.5}', '{"b": 2, "y": 1}']
    assert [r["n"] for r in rows] == ["3", ""]


def test_states_of_unequal_length_are_refused_not_cut(store: ExperienceStore, path: Path):
    # The store refuses them on append; a row written behind its back is not
    # silently cut to the names.
    store.append(episode(1))
    store.append(episode(2))
    sql(path, "UPDATE episodes SET state = '[0.5, 0.25]' WHERE episode = 2")
    with pytest.raises(ValueError, match=r"^zip\(\) argument 2 is shorter than argument 1$"):
        store.to_records()
    sql(path, "UPDATE episodes SET state = '[1, 2, 3, 4, 5, 6, 7]' WHERE episode = 2")
    with pytest.raises(ValueError, match=r"^zip\(\) argument 2 is longer than argument 1$"):
        store.to_records(state_names=list("abcdef"))


def test_an_empty_store_exports_a_header_only(store: ExperienceStore, tmp_path: Path):
    assert store.to_records() == [] and store.to_records(state_names=["x"]) == []
    out = store.export_csv(tmp_path / "e.csv", state_names=["x", "y"])
    assert out.read_bytes() == b"episode,decision,reward\r\n"
