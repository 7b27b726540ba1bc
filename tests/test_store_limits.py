"""Limits of the environment: a path SQLite cannot take, a locale that is not UTF-8."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from ilrl.store import ExperienceStore, StoreError
from test_store import _child_env, episode

#: Longer than SQLite's longest path on Unix (512 bytes), well within Linux's (4096).
_DEPTH, _NAME = 3, "d" * 200


def test_a_path_longer_than_sqlite_takes(tmp_path: Path):
    # Made at a short path, then moved deep: the file is fine, its path is not.
    short = tmp_path / "short"
    with ExperienceStore.create(short / "experience.sqlite", experiment="x", seed=0) as store:
        store.append(episode(1))
    deep = tmp_path.joinpath(*[_NAME] * _DEPTH)
    deep.parent.mkdir(parents=True)
    short.rename(deep)
    path = deep / "experience.sqlite"
    assert path.is_file() and len(str(path.resolve())) > 512
    message = f"cannot open {path}: unable to open database file"
    for read_only in (False, True):
        with pytest.raises(StoreError, match=f"^{re.escape(message)}$"):
            ExperienceStore.open(path, read_only=read_only)
    deep.rename(short)  # and moved back, it opens
    with ExperienceStore.open(short / "experience.sqlite", read_only=True) as store:
        assert [e.episode for e in store] == [1]


def test_creating_a_store_at_a_path_longer_than_sqlite_takes_is_a_store_error(tmp_path: Path):
    path = tmp_path.joinpath(*[_NAME] * _DEPTH, "experience.sqlite")
    assert len(str(path)) > 512
    message = f"cannot create {path}: unable to open database file"
    with pytest.raises(StoreError, match=f"^{re.escape(message)}$"):
        ExperienceStore.create(path, experiment="x", seed=0)
    # Nothing is left behind: neither the store nor its temporary sibling.
    assert list(path.parent.iterdir()) == []


_EXPORT = """
import sys
from ilrl.store import ExperienceStore
with ExperienceStore.open(sys.argv[1], read_only=True) as store:
    store.export_csv(sys.argv[2])
"""


def test_csv_is_utf8_whatever_the_locale(tmp_path: Path):
    path = tmp_path / "experience.sqlite"
    with ExperienceStore.create(path, experiment="x", seed=0) as store:
        store.append(episode(1, metrics={"reason": "glissé à côté", "mesure": "µm"}))
        here = store.export_csv(tmp_path / "here.csv")
    text = here.read_bytes().decode("utf-8")
    assert "glissé à côté" in text and "µm" in text
    # An ASCII locale with UTF-8 mode off, where open() defaults to ASCII: the
    # same bytes.
    there = tmp_path / "there.csv"
    env = {**_child_env(), "LC_ALL": "C", "PYTHONUTF8": "0"}
    env.pop("PYTHONIOENCODING", None)
    done = subprocess.run(
        [sys.executable, "-c", _EXPORT, str(path), str(there)],
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert there.read_bytes() == here.read_bytes()
