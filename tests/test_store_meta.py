"""The ``meta`` table: what the store refuses when it is wrong, and
``StoreMeta.differences``. Damage is made with a separate ``sqlite3``
connection, as another program (or a bad disk) would make it."""

from __future__ import annotations

import re
import sqlite3
from pathlib import Path

import pytest

from ilrl import __version__
from ilrl.store import (
    APPLICATION_ID,
    SCHEMA_VERSION,
    ExperienceStore,
    NotAStoreError,
    OlderSchemaError,
    StoreError,
)


def exact(message: str) -> str:
    return f"^{re.escape(message)}$"


@pytest.fixture
def path(tmp_path: Path) -> Path:
    p = tmp_path / "run" / "experience.sqlite"
    with ExperienceStore.create(p, experiment="stack", seed=3, config={"a": 1}):
        pass
    return p


def sql(path: Path, *statements: str) -> None:
    conn = sqlite3.connect(path)
    try:
        for statement in statements:
            conn.execute(statement)
        conn.commit()
    finally:
        conn.close()


def test_meta_application_must_be_ilrl(path: Path):
    sql(path, "UPDATE meta SET value = 'other.app' WHERE key = 'application'")
    message = (
        f"{path} is not an ilrl experience store (meta application is 'other.app', "
        f"expected 'ilrl.experience')"
    )
    with pytest.raises(NotAStoreError, match=exact(message)):
        ExperienceStore.open(path)
    sql(path, "DELETE FROM meta WHERE key = 'application'")
    message = (
        f"{path} is not an ilrl experience store (meta application is None, "
        f"expected 'ilrl.experience')"
    )
    with pytest.raises(NotAStoreError, match=exact(message)):
        ExperienceStore.open(path, read_only=True)


def test_no_meta_table(path: Path):
    sql(path, "DROP TABLE meta")
    with pytest.raises(
        NotAStoreError, match=exact(f"{path} has no ilrl meta table: no such table: meta")
    ):
        ExperienceStore.open(path)


@pytest.mark.parametrize(
    ("statement", "why"),
    [
        ("DELETE FROM meta WHERE key = 'seed'", "KeyError('seed')"),
        ("DELETE FROM meta WHERE key = 'created'", "KeyError('created')"),
        (
            "UPDATE meta SET value = 'three' WHERE key = 'seed'",
            "ValueError(\"invalid literal for int() with base 10: 'three'\")",
        ),
        (
            "UPDATE meta SET value = '{' WHERE key = 'config'",
            "JSONDecodeError('Expecting property name enclosed in double quotes: "
            "line 1 column 2 (char 1)')",
        ),
    ],
)
def test_damaged_meta_values(path: Path, statement: str, why: str):
    sql(path, statement)
    with pytest.raises(StoreError, match=exact(f"{path} has a damaged meta table: {why}")):
        ExperienceStore.open(path)


def test_meta_schema_version_must_match_the_file(path: Path):
    sql(path, "UPDATE meta SET value = '1' WHERE key = 'schema_version'")
    message = (
        f"{path}: meta schema_version 1 disagrees with the file's user_version {SCHEMA_VERSION}; "
        f"the store is damaged"
    )
    with pytest.raises(StoreError, match=exact(message)):
        ExperienceStore.open(path)


def _older(written_by: str, schema: int = 1) -> str:
    return (
        f"was written by an older ilrl (store schema {schema}; this ilrl reads schema "
        f"{SCHEMA_VERSION}), whose settings meant other things; start a new run "
        f"(or read it with the ilrl that wrote it, {written_by})"
    )


def test_older_schema_names_the_version_that_wrote_it(path: Path):
    sql(path, "PRAGMA user_version=1")
    with pytest.raises(OlderSchemaError, match=exact(f"{path} {_older('version ' + __version__)}")):
        ExperienceStore.open(path)
    sql(path, "UPDATE meta SET value = '0.0.9' WHERE key = 'ilrl_version'")
    with pytest.raises(OlderSchemaError, match=exact(f"{path} {_older('version 0.0.9')}")):
        ExperienceStore.open(path)


def test_a_schema_2_store_of_the_old_parts_is_refused(path: Path):
    # Schema 2 stored the safe set's and broad reach's settings: they mean nothing now.
    sql(path, "PRAGMA user_version=2")
    with pytest.raises(
        OlderSchemaError, match=exact(f"{path} {_older('version ' + __version__, schema=2)}")
    ):
        ExperienceStore.open(path)


def test_older_schema_without_a_version_says_so(path: Path, tmp_path: Path):
    sql(path, "PRAGMA user_version=1", "DELETE FROM meta WHERE key = 'ilrl_version'")
    with pytest.raises(OlderSchemaError, match=exact(f"{path} {_older('an unknown version')}")):
        ExperienceStore.open(path)
    # Not even a meta table.
    bare = tmp_path / "bare.sqlite"
    sql(bare, f"PRAGMA application_id={APPLICATION_ID}", "PRAGMA user_version=1")
    with pytest.raises(OlderSchemaError, match=exact(f"{bare} {_older('an unknown version')}")):
        ExperienceStore.open(bare)


def test_meta_table_holds_what_create_was_given(path: Path):
    conn = sqlite3.connect(path)
    try:
        rows = dict(conn.execute("SELECT key, value FROM meta").fetchall())
    finally:
        conn.close()
    assert rows.pop("created") != ""
    assert rows == {
        "application": "ilrl.experience",
        "schema_version": str(SCHEMA_VERSION),
        "experiment": "stack",
        "seed": "3",
        "config": '{"a": 1}',
        "ilrl_version": __version__,
    }


def test_differences_name_nested_config_keys(tmp_path: Path):
    config = {"model": {"kernel": {"order": 3, "decay": 0.5}, "noise": 0.1}, "episodes": 10}
    with ExperienceStore.create(
        tmp_path / "e.sqlite", experiment="stack", seed=3, config=config
    ) as store:
        meta = store.meta
    assert meta.config == config
    assert meta.differences(experiment="stack", seed=3, config=config) == []
    requested = {"model": {"kernel": {"order": 4, "decay": 0.5}, "noise": 0.1, "x": 1}}
    assert meta.differences(experiment="stack", seed=3, config=requested) == [
        "config episodes: stored 10, requested None",
        "config model.kernel.order: stored 3, requested 4",
        "config model.x: stored None, requested 1",
    ]
    # A section replaced by a value is every key of it.
    assert meta.differences(experiment="stack", seed=3, config={"model": 1, "episodes": 10}) == [
        "config model: stored None, requested 1",
        "config model.kernel.decay: stored 0.5, requested None",
        "config model.kernel.order: stored 3, requested None",
        "config model.noise: stored 0.1, requested None",
    ]
    # Without a config, only the experiment and seed are compared.
    assert meta.differences(experiment="stack", seed=3) == []
    assert meta.differences(experiment="stack", seed=4) == ["seed: stored 3, requested 4"]


def test_differences_refuse_a_config_that_json_cannot_hold(tmp_path: Path):
    with ExperienceStore.create(tmp_path / "e.sqlite", experiment="stack", seed=3) as store:
        with pytest.raises(ValueError, match=r"^config must be JSON-serialisable \(str keys"):
            store.meta.differences(experiment="stack", seed=3, config={"x": float("nan")})
        with pytest.raises(TypeError, match=r"^config must be a mapping with str keys, got int$"):
            store.meta.differences(experiment="stack", seed=3, config=5)  # type: ignore[arg-type]
