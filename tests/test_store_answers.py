"""Issue 29: a person's answers are kept in the store's own file before their episode runs.

:meth:`ExperienceStore.record_answer` commits an answer and checkpoints it
into ``experience.sqlite`` itself, so that a copy of that file alone (what is
left when the ``-wal`` file is lost after a kill) holds it;
:meth:`~ExperienceStore.pending_answers` gives back those of the episode not
yet committed, and the episode's commit clears them in its own transaction.
"""

from __future__ import annotations

import shutil
import sqlite3
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from ilrl.actions import ActionSequence
from ilrl.demonstrations import Demonstration
from ilrl.motion import Trajectory
from ilrl.records import Episode
from ilrl.store import (
    SCHEMA_VERSION,
    ExperienceStore,
    OlderSchemaError,
    PendingAnswer,
    StoreError,
    StoreWarning,
)
from ilrl.teaching import Permission

SEQ = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")


def episode(n: int) -> Episode:
    return Episode(
        episode=n,
        state=(0.1, 0.2, 0.3, 0.4, 0.0, 0.0),
        decision="propose",
        approved=True,
        proposal=SEQ,
        executed=SEQ,
        reward=0.75,
        success=True,
        decision_score=0.125,
        time_s=1.5,
        metrics={"collision": False},
    )


def demonstration(intended: ActionSequence | None = SEQ, exact: bool = True) -> Demonstration:
    rng = np.random.default_rng(0)
    trajectory = Trajectory(
        t=np.arange(20) * 0.01,
        hand=rng.normal(size=(20, 3)),
        gripper=rng.random(20) < 0.5,
        references={"start_0": [0.1, 0.2, 0.0], "rest": [0.0, 0.0, 0.3]},
    )
    metadata = {"source": "typed", "task": {"start": [0.1, 0.2]}}
    return Demonstration(trajectory, intended, metadata, exact=exact)


@pytest.fixture
def path(tmp_path: Path) -> Path:
    return tmp_path / "run" / "experience.sqlite"


@pytest.fixture
def store(path: Path):
    with ExperienceStore.create(path, experiment="single-box", seed=0) as s:
        yield s


def the_file_alone(path: Path, tmp_path: Path) -> ExperienceStore:
    """The store's own file copied without its -wal and -shm: what a lost log leaves."""
    copy = tmp_path / "copy" / path.name
    copy.parent.mkdir()
    shutil.copyfile(path, copy)
    return ExperienceStore.open(copy, read_only=True)


def same_demonstration(a: Demonstration, b: Demonstration) -> bool:
    ta, tb = a.trajectory, b.trajectory
    return (
        (a.intended, dict(a.metadata), a.exact) == (b.intended, dict(b.metadata), b.exact)
        and all(np.array_equal(x, y) for x, y in ((ta.t, tb.t), (ta.hand, tb.hand)))
        and np.array_equal(ta.gripper, tb.gripper)
        and ta.t.dtype == tb.t.dtype
        and ta.gripper.dtype == tb.gripper.dtype
        and ta.references.keys() == tb.references.keys()
        and all(np.array_equal(ta.references[k], tb.references[k]) for k in ta.references)
    )


def test_the_schema_version_is_6():
    assert SCHEMA_VERSION == 6


@pytest.mark.parametrize("older", [4, 5])
def test_a_store_without_the_answers_table_is_refused_naming_both_versions(path: Path, older):
    ExperienceStore.create(path, experiment="single-box", seed=0).close()
    with sqlite3.connect(path) as conn:
        conn.execute(f"PRAGMA user_version={older}")
    conn.close()
    with pytest.raises(OlderSchemaError, match=rf"store schema {older}; this ilrl reads schema 6"):
        ExperienceStore.open(path)


def test_a_store_whose_answers_table_was_dropped_is_refused(path: Path):
    ExperienceStore.create(path, experiment="single-box", seed=0).close()
    conn = sqlite3.connect(path)
    conn.execute("DROP TABLE answers")
    conn.commit()
    conn.close()
    with pytest.raises(StoreError, match=r"damaged: it has no 'answers' table"):
        ExperienceStore.open(path)


def test_every_kind_of_answer_comes_back_as_given_in_order(store: ExperienceStore):
    demo = demonstration()
    store.record_answer(1, "marked_wrong", 3)
    store.record_answer(1, "permit", Permission.STOP)
    store.record_answer(1, "demonstrate", demo)
    store.record_answer(1, "judge", np.bool_(False))
    store.record_answer(1, "permit", "later")
    answers = store.pending_answers()
    assert [(a.kind, a.value) for a in answers if a.kind != "demonstrate"] == [
        ("marked_wrong", 3),
        ("permit", "stop"),
        ("judge", False),
        ("permit", "later"),
    ]
    assert answers[2].kind == "demonstrate" and same_demonstration(answers[2].value, demo)
    assert type(answers[3].value) is bool and type(answers[0].value) is int


def test_a_demonstration_without_an_intended_sequence_comes_back(store: ExperienceStore):
    demo = demonstration(intended=None, exact=False)
    store.record_answer(1, "demonstrate", demo)
    (answer,) = store.pending_answers()
    assert answer.value.intended is None and same_demonstration(answer.value, demo)


def test_an_answer_is_in_the_stores_own_file_when_record_answer_returns(
    store: ExperienceStore, path: Path, tmp_path: Path
):
    store.append(episode(1))  # in the -wal only: no checkpoint asked
    store.record_answer(2, "judge", True)
    wal = path.with_name(path.name + "-wal")
    assert not wal.exists() or wal.stat().st_size == 0  # the log was emptied into the file
    with the_file_alone(path, tmp_path) as copy:
        assert len(copy) == 1 and copy.pending_answers() == [PendingAnswer("judge", True)]


def test_the_commit_of_the_episode_clears_its_answers(store: ExperienceStore):
    store.record_answer(1, "judge", False)
    store.record_answer(1, "demonstrate", demonstration())
    assert len(store.pending_answers()) == 2
    store.append(episode(1))
    assert store.pending_answers() == []
    assert store._db.execute("SELECT COUNT(*) FROM answers").fetchone() == (0,)


def test_an_episode_that_does_not_commit_keeps_its_answers(store: ExperienceStore):
    store.record_answer(1, "judge", True)

    def die(_):
        raise KeyboardInterrupt

    store._before_commit = die  # the process dies inside the episode's transaction
    with pytest.raises(KeyboardInterrupt):
        store.append(episode(1))
    assert len(store) == 0 and store.pending_answers() == [PendingAnswer("judge", True)]


def test_answers_survive_reopening(store: ExperienceStore, path: Path):
    store.append(episode(1))
    store.record_answer(2, "permit", "go")
    store.close()
    with ExperienceStore.open(path) as again:
        assert again.next_episode == 2
        assert again.pending_answers() == [PendingAnswer("permit", "go")]
        again.record_answer(2, "judge", True)  # the next answer of the same episode
        assert [a.kind for a in again.pending_answers()] == ["permit", "judge"]


@pytest.mark.parametrize("number", [0, 2, True, "1", 1.0])
def test_an_answer_belongs_to_the_episode_being_run(store: ExperienceStore, number):
    with pytest.raises(StoreError, match=r"the episode being run is 1 \(store.next_episode\)"):
        store.record_answer(number, "judge", True)
    assert store.pending_answers() == []


@pytest.mark.parametrize(
    ("kind", "value", "message"),
    [
        ("judge", "no", r"'no' is no judge answer \(str\)"),
        ("judge", 1, r"1 is no judge answer \(int\)"),
        ("permit", "run", r"'run' is no permit answer"),
        ("permit", Permission.RUN, r"is no permit answer"),
        ("marked_wrong", True, r"True is no marked_wrong answer"),
        ("marked_wrong", 0, r"0 is no marked_wrong answer"),
        ("demonstrate", "push:target_0", r"is no demonstrate answer \(str\)"),
        ("approve", True, r"'approve' is no kind of answer; the kinds are judge, demonstrate"),
    ],
)
def test_an_answer_that_is_not_of_its_kind_is_refused(store, kind, value, message):
    with pytest.raises(StoreError, match=message):
        store.record_answer(1, kind, value)
    assert store.pending_answers() == []


def test_a_demonstration_whose_metadata_is_no_json_is_refused(store: ExperienceStore):
    demo = demonstration()
    object.__setattr__(demo, "metadata", {"bad": float("nan")})
    with pytest.raises(StoreError, match=r"metadata must be JSON-serialisable"):
        store.record_answer(1, "demonstrate", demo)


def test_a_read_only_store_keeps_no_answer(store: ExperienceStore, path: Path):
    with (
        ExperienceStore.open(path, read_only=True) as reader,
        pytest.raises(StoreError, match=r"opened read-only"),
    ):
        reader.record_answer(1, "judge", True)


@pytest.mark.parametrize(
    ("kind", "value", "message"),
    [
        ("judge", "1", r"answer 0 of episode 1 is no judge answer ilrl writes: 1"),
        ("permit", '"run"', r"is no permit answer ilrl writes"),
        ("marked_wrong", "1.0", r"is no marked_wrong answer ilrl writes"),
        ("demonstrate", "{}", r"answer 0 of episode 1 cannot be read: 'references'"),
        ("judge", "[[[[" * 20 + "]]]]" * 20, r"nests lists or objects more than 32 levels"),
    ],
)
def test_a_tampered_answer_is_refused_in_one_line(store: ExperienceStore, kind, value, message):
    store._db.execute(
        "INSERT INTO answers (episode, position, kind, value) VALUES (1, 0, ?, ?)", (kind, value)
    )
    with pytest.raises(StoreError, match=message) as caught:
        store.pending_answers()
    assert "\n" not in str(caught.value)


def test_a_reader_of_an_older_snapshot_is_warned_of_in_one_line(
    store: ExperienceStore, path: Path, tmp_path: Path
):
    reader = sqlite3.connect(path, isolation_level=None)
    reader.execute("BEGIN")
    reader.execute("SELECT COUNT(*) FROM answers").fetchone()  # holds the snapshot before it
    try:
        t0 = time.monotonic()
        with pytest.warns(StoreWarning) as caught:
            store.record_answer(1, "judge", True)
        assert time.monotonic() - t0 < 5  # the person's run waits a second, not more
        (warning,) = caught
        text = str(warning.message)
        assert "\n" not in text
        assert "kept episode 1's answer from its own file for 1 s" in text
        assert "only in experience.sqlite-wal" in text
        with the_file_alone(path, tmp_path) as copy:
            assert copy.pending_answers() == []  # what the warning says: not in the file yet
    finally:
        reader.execute("COMMIT")
        reader.close()
    assert store.checkpoint()  # the reader is gone: the next checkpoint moves it
    with ExperienceStore.open(path, read_only=True) as again:
        assert again.pending_answers() == [PendingAnswer("judge", True)]


def test_a_reader_of_the_newest_snapshot_leaves_every_page_copied(
    store: ExperienceStore, path: Path, tmp_path: Path
):
    # The reader keeps SQLite from emptying the log (busy), but not from copying
    # every page into the file: nothing is lost with the -wal, so no warning.
    store.append(episode(1))
    reader = sqlite3.connect(path, isolation_level=None)
    reader.execute("BEGIN")
    reader.execute("SELECT COUNT(*) FROM episodes").fetchone()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", StoreWarning)
            assert store.checkpoint()
        with the_file_alone(path, tmp_path) as copy:
            assert len(copy) == 1
    finally:
        reader.execute("COMMIT")
        reader.close()
