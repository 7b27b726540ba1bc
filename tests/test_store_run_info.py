"""``ExperienceStore.run_info`` and ``update_run_info``: the meta key ``run``.

Each check reads what SQLite holds with a connection of its own, beside what
the store says.
"""

from __future__ import annotations

import json
import re
import sqlite3
from pathlib import Path

import pytest

from ilrl.store import ExperienceStore, StoreError
from test_store import episode


def stored_run(path: Path) -> str | None:
    """The ``run`` value of the meta table, read with a separate connection."""
    conn = sqlite3.connect(path)
    try:
        row = conn.execute("SELECT value FROM meta WHERE key = 'run'").fetchone()
    finally:
        conn.close()
    return None if row is None else row[0]


@pytest.fixture
def path(tmp_path: Path) -> Path:
    return tmp_path / "run" / "experience.sqlite"


def test_create_writes_run_info_in_the_meta_table(path: Path):
    info = {"requested_episodes": 40, "note": {"b": [1, 2], "a": None}}
    with ExperienceStore.create(path, experiment="stack", seed=1, run_info=info) as store:
        assert store.run_info == info
    # Canonical JSON: sorted keys at every level.
    assert stored_run(path) == '{"note": {"a": null, "b": [1, 2]}, "requested_episodes": 40}'
    with ExperienceStore.open(path, read_only=True) as store:
        assert store.run_info == info


def test_no_run_info_writes_no_row(path: Path):
    with ExperienceStore.create(path, experiment="stack", seed=1) as store:
        assert store.run_info == {}
    assert stored_run(path) is None
    with ExperienceStore.create(path, experiment="stack", seed=1, run_info={}, force=True) as s:
        assert s.run_info == {}
    assert stored_run(path) is None


def test_update_sets_replaces_and_removes_keys(path: Path):
    with ExperienceStore.create(path, experiment="stack", seed=1, run_info={"z": 1}) as store:
        store.update_run_info(requested_episodes=30, crash={"episode": 4, "error": "boom"})
        assert store.run_info == {
            "z": 1,
            "requested_episodes": 30,
            "crash": {"episode": 4, "error": "boom"},
        }
        # Keys written in any order are stored sorted.
        assert stored_run(path) == (
            '{"crash": {"episode": 4, "error": "boom"}, "requested_episodes": 30, "z": 1}'
        )
        store.update_run_info(requested_episodes=50, z=None)  # None removes a key
        assert store.run_info == {
            "requested_episodes": 50,
            "crash": {"episode": 4, "error": "boom"},
        }
        store.update_run_info(absent=None, crash=None)  # removing a missing key is a no-op
        assert store.run_info == {"requested_episodes": 50}
        store.update_run_info(steps=(1, 2))
        assert store.run_info == {"requested_episodes": 50, "steps": [1, 2]}
        store.update_run_info()  # no change, still one valid row
        assert json.loads(stored_run(path) or "") == {"requested_episodes": 50, "steps": [1, 2]}
    with ExperienceStore.open(path) as store:
        assert store.run_info == {"requested_episodes": 50, "steps": [1, 2]}
        assert len(store) == 0  # run_info is not an episode


def test_update_is_committed_at_once(path: Path):
    with ExperienceStore.create(path, experiment="stack", seed=1) as store:
        store.update_run_info(requested_episodes=12)
        # Another connection sees it before the store is closed.
        assert stored_run(path) == '{"requested_episodes": 12}'
        assert not store._db.in_transaction
        store.append(episode(1))  # and the store can go on writing
        assert len(store) == 1


def test_update_refuses_what_json_cannot_hold(path: Path):
    with ExperienceStore.create(path, experiment="stack", seed=1, run_info={"a": 1}) as store:
        with pytest.raises(ValueError, match=r"^run must be JSON-serialisable \(str keys"):
            store.update_run_info(loss=float("nan"))
        with pytest.raises(ValueError, match=r"^run must be JSON-serialisable"):
            store.update_run_info(thing=object())
        assert store.run_info == {"a": 1}
    assert stored_run(path) == '{"a": 1}'


def test_create_refuses_run_info_that_json_cannot_hold(path: Path):
    with pytest.raises(ValueError, match=r"^run_info must be JSON-serialisable \(str keys"):
        ExperienceStore.create(path, experiment="x", seed=0, run_info={"x": float("inf")})
    with pytest.raises(TypeError, match=r"^run_info must be a mapping with str keys, got list$"):
        ExperienceStore.create(path, experiment="x", seed=0, run_info=[1])  # type: ignore[arg-type]
    assert not path.exists()


def test_read_only_store_refuses_updates(path: Path):
    with ExperienceStore.create(path, experiment="stack", seed=1, run_info={"a": 1}):
        pass
    with ExperienceStore.open(path, read_only=True) as reader:
        message = f"{path} was opened read-only; open it with read_only=False"
        with pytest.raises(StoreError, match=f"^{re.escape(message)}$"):
            reader.update_run_info(a=2)
        assert reader.run_info == {"a": 1}
    assert stored_run(path) == '{"a": 1}'


def test_closed_store_refuses_updates(path: Path):
    store = ExperienceStore.create(path, experiment="stack", seed=1)
    store.close()
    with pytest.raises(
        StoreError, match=f"^the experience store {re.escape(str(path))} is closed$"
    ):
        store.update_run_info(a=1)


def _refuse_meta_writes(path: Path, how: str) -> None:
    """A trigger (another program's) that makes every write to ``meta`` fail."""
    conn = sqlite3.connect(path)
    conn.execute(
        f"CREATE TRIGGER refuse BEFORE INSERT ON meta "
        f"BEGIN SELECT RAISE({how}, 'meta is frozen'); END"
    )
    conn.commit()
    conn.close()


@pytest.mark.parametrize("how", ["ABORT", "ROLLBACK"])
def test_a_failed_update_leaves_no_transaction_open(path: Path, how: str):
    # ABORT ends the statement and leaves the transaction for the store to roll
    # back; ROLLBACK ends it too, so the store's own ROLLBACK fails and must not
    # hide the real error.
    with ExperienceStore.create(path, experiment="stack", seed=1, run_info={"a": 1}) as store:
        _refuse_meta_writes(path, how)
        with pytest.raises(sqlite3.IntegrityError, match=r"^meta is frozen$"):
            store.update_run_info(a=2)
        assert not store._db.in_transaction
        assert store.run_info == {"a": 1}
        store.append(episode(1))  # the write lock was released
        assert len(store) == 1
    assert stored_run(path) == '{"a": 1}'


def test_run_info_that_is_not_an_object_is_refused(path: Path):
    with ExperienceStore.create(path, experiment="stack", seed=1, run_info={"a": 1}):
        pass
    for text, why in (("[1, 2]", "is not a JSON object"), ("{oops", "is not JSON")):
        conn = sqlite3.connect(path)
        conn.execute("UPDATE meta SET value = ? WHERE key = 'run'", (text,))
        conn.commit()
        conn.close()
        with ExperienceStore.open(path) as store:
            with pytest.raises(StoreError, match=f"^{re.escape(str(path))}: meta 'run' {why}"):
                store.run_info  # noqa: B018
            with pytest.raises(StoreError, match=why):
                store.update_run_info(a=2)
