"""Issue 29: a tampered store is refused with one line (a StoreError), never a traceback.

The explicit cases are the probe's (a directory or a FIFO at the store's path,
a dropped table, a renamed column, ``meta.config`` of another JSON type, a
negative seed, JSON nested thousands deep, a blob whose header claims
terabytes, ``"collision": "yes"``); the fuzz edits one cell of meta, an
episode or a demonstration at random and reads the whole store back.
"""

from __future__ import annotations

import io
import json
import os
import sqlite3
import threading
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ilrl.store import ExperienceStore, NotAStoreError, StoreError, StoreIsADirectoryError
from test_store import demo_record, episode

DEEP = "[" * 100_000 + "]" * 100_000


def make_store(path: Path) -> Path:
    with ExperienceStore.create(
        path, experiment="stack", seed=3, config={"learner": {"theta": 0.25}}, run_info={"a": 1}
    ) as store:
        store.append(episode(1, "demonstration"), demo_record())
        store.append(episode(2))
        store.append(episode(3, metrics={"collision": True, "pose": {"z": [1, 2]}}))
    return path


def read_everything(path: Path) -> None:
    """Everything a resume, a replay or a policy map reads of a store."""
    for read_only in (True, False):
        with ExperienceStore.open(path, read_only=read_only) as store:
            _ = store.meta, store.run_info, len(store), store.next_episode, store.last_episode
            list(store.episodes())
            list(store.demonstrations())


def refusal(path: Path) -> str:
    with pytest.raises(StoreError) as caught:
        read_everything(path)
    text = str(caught.value)
    assert "\n" not in text and len(text) < 600, text
    assert str(path) in text, text
    return text


def edit(path: Path, sql: str, *args: object) -> None:
    conn = sqlite3.connect(path)
    try:
        conn.execute("PRAGMA foreign_keys=OFF")
        with conn:
            conn.executescript(sql) if not args else conn.execute(sql, args)
    finally:
        conn.close()


@pytest.fixture
def path(tmp_path: Path) -> Path:
    return make_store(tmp_path / "run" / "experience.sqlite")


def test_the_untampered_store_reads(path: Path):
    read_everything(path)


@pytest.mark.parametrize(
    ("sql", "words"),
    [
        ("UPDATE meta SET value = '[1, 2]' WHERE key = 'config'", "'config' is a JSON list"),
        ("UPDATE meta SET value = '\"x\"' WHERE key = 'config'", "'config' is a JSON str"),
        ("UPDATE meta SET value = '-4' WHERE key = 'seed'", "seed -4 is negative"),
        ("DROP TABLE demonstrations; DROP TABLE episodes", "it has no 'episodes' table"),
        ("ALTER TABLE episodes RENAME COLUMN reward TO rew", "'episodes' table has no column"),
        ("ALTER TABLE demonstrations RENAME COLUMN t TO time", "no column 't'"),
        (f"UPDATE meta SET value = '{{\"a\": {DEEP}}}' WHERE key = 'config'", "32 levels deep"),
        (f"UPDATE meta SET value = '{DEEP}' WHERE key = 'run'", "32 levels deep"),
        (f"UPDATE episodes SET state = '{DEEP}' WHERE episode = 2", "32 levels deep"),
        (f"UPDATE episodes SET metrics = '{{\"a\": {DEEP}}}'", "32 levels deep"),
        (f"UPDATE demonstrations SET boundaries = '{DEEP}'", "32 levels deep"),
        (f'UPDATE demonstrations SET "references" = \'{{"a": {DEEP}}}\'', "32 levels deep"),
        (
            "UPDATE episodes SET metrics = json_set(metrics, '$.collision', 'yes')",
            "metrics['collision'] must be true or false, got str 'yes'",
        ),
        ("UPDATE episodes SET metrics = json_remove(metrics, '$.collision')", None),
        ("UPDATE episodes SET state = '{\"a\": 1}' WHERE episode = 3", "not a list"),
        ("UPDATE demonstrations SET \"references\" = '[1]'", "not an object"),
        ("UPDATE demonstrations SET hand = x'00'", "not a valid .npy array"),
        ("UPDATE demonstrations SET t = 'text'", "not a .npy array"),
    ],
)
def test_a_tampered_store_is_refused_in_one_line(path: Path, sql: str, words: str | None):
    edit(path, sql)
    if words is None:  # a metric left out is no tampering: it was never required
        read_everything(path)
        return
    assert words in refusal(path)


@pytest.mark.parametrize("shape", [(10**13,), (2**40, 3), (10**6, 10**6, 10**6)])
def test_a_blob_whose_header_claims_a_huge_shape_is_refused_before_any_allocation(
    path: Path, shape
):
    buffer = io.BytesIO()
    header = {"descr": "<f8", "fortran_order": False, "shape": shape}
    np.lib.format.write_array_header_1_0(buffer, header)
    edit(path, "UPDATE demonstrations SET t = ?", buffer.getvalue() + b"\0" * 16)
    text = refusal(path)
    assert f"claims shape {shape}" in text and "holds 16" in text


def test_a_directory_at_the_stores_path_is_refused(tmp_path: Path):
    path = tmp_path / "experience.sqlite"
    path.mkdir()
    with pytest.raises(StoreIsADirectoryError, match="is a directory"):
        ExperienceStore.open(path)
    with pytest.raises(IsADirectoryError):  # as before: it is also an IsADirectoryError
        ExperienceStore.open(path, read_only=True)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_a_fifo_at_the_stores_path_is_refused_without_waiting_for_a_writer(tmp_path: Path):
    path = tmp_path / "experience.sqlite"
    os.mkfifo(path)
    caught: list[BaseException] = []

    def open_it() -> None:
        try:
            ExperienceStore.open(path, read_only=True)
        except BaseException as exc:  # reported by the test below
            caught.append(exc)

    thread = threading.Thread(target=open_it, daemon=True)
    thread.start()
    thread.join(timeout=10)
    if thread.is_alive():  # unblock the thread's open() before failing
        os.close(os.open(path, os.O_WRONLY | os.O_NONBLOCK))
        pytest.fail("opening a FIFO store blocked")
    assert len(caught) == 1 and isinstance(caught[0], NotAStoreError), caught
    assert "a FIFO (named pipe), not a regular file" in str(caught[0])


# --------------------------------------------------------------------- fuzz
json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=10),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner),
    max_leaves=12,
)


def _nested(depth: int) -> str:
    return "[" * depth + "]" * depth


def _npy(shape: tuple[int, ...], descr: str, data: int) -> bytes:
    buffer = io.BytesIO()
    header = {"descr": descr, "fortran_order": False, "shape": shape}
    np.lib.format.write_array_header_1_0(buffer, header)
    return buffer.getvalue() + b"\0" * data


texts = st.one_of(
    json_values.map(json.dumps),
    st.integers(1, 5000).map(_nested),
    st.integers(1, 50).map(lambda d: '{"a": ' * d + "1" + "}" * d),
    st.text(max_size=20),
    st.sampled_from(["", "null", "[]", "{}", "[NaN]", "[1e999]", '{"collision": "yes"}']),
)
blobs = st.one_of(
    st.binary(max_size=64),
    st.builds(
        _npy,
        st.lists(st.integers(0, 2**40), max_size=3).map(tuple),
        st.sampled_from(["<f8", "|b1", "<i4", "|O", "<U3"]),
        st.integers(0, 64),
    ),
)
#: (table, column, key or None): the cells of the fuzz, each with its kind of value.
CELLS = [
    ("meta", "config", texts),
    ("meta", "run", texts),
    ("meta", "seed", st.one_of(texts, st.integers().map(str))),
    ("meta", "experiment", st.one_of(texts, st.binary(max_size=8))),
    ("meta", "schema_version", st.one_of(texts, st.integers(-5, 10).map(str))),
    ("episodes", "state", texts),
    ("episodes", "metrics", texts),
    ("demonstrations", "boundaries", st.none() | texts),
    ("demonstrations", '"references"', texts),
    ("demonstrations", "t", blobs),
    ("demonstrations", "hand", blobs),
    ("demonstrations", "gripper", blobs),
]


@settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(cell=st.sampled_from(range(len(CELLS))), data=st.data())
def test_any_edited_cell_reads_or_is_refused_in_one_line(tmp_path_factory, cell, data):
    table, column, values = CELLS[cell]
    value = data.draw(values)
    path = make_store(tmp_path_factory.mktemp("fuzz") / "experience.sqlite")
    if table == "meta":
        edit(path, "UPDATE meta SET value = ? WHERE key = ?", value, column)
    else:
        try:
            edit(path, f"UPDATE {table} SET {column} = ?", value)
        except sqlite3.IntegrityError:
            return  # the schema itself refused the edit (NOT NULL)
    try:
        read_everything(path)
    except StoreError as exc:  # the only way a tampered store may fail
        text = str(exc)
        assert "\n" not in text and len(text) < 1000, text
        assert str(path) in text, text


# --------------------------------------------------------------- checkpoint
def test_a_checkpoint_moves_every_episode_into_the_file(tmp_path: Path):
    path = tmp_path / "experience.sqlite"
    with ExperienceStore.create(path, experiment="stack", seed=0) as store:
        store.append(episode(1))
        store.append(episode(2), checkpoint=True)
        assert Path(f"{path}-wal").stat().st_size == 0  # truncated: nothing only there
        copy = tmp_path / "copy.sqlite"
        copy.write_bytes(path.read_bytes())  # the .sqlite file alone, as a careless copy
        with ExperienceStore.open(copy, read_only=True) as alone:
            assert len(alone) == 2


def test_a_checkpoint_that_a_reader_blocks_waits_a_second_at_most(tmp_path: Path):
    import time

    path = tmp_path / "experience.sqlite"
    with ExperienceStore.create(path, experiment="stack", seed=0) as store:
        store.append(episode(1))
        reader = sqlite3.connect(path)
        reader.execute("BEGIN")
        reader.execute("SELECT COUNT(*) FROM episodes").fetchone()  # holds a snapshot
        try:
            store.append(episode(2))
            t0 = time.perf_counter()
            assert store.checkpoint() is False  # not every page: the reader needs them
            assert time.perf_counter() - t0 < 5
        finally:
            reader.close()
        assert store.checkpoint() is True
    with ExperienceStore.open(path, read_only=True) as store, pytest.raises(StoreError):
        store.checkpoint()  # read-only
