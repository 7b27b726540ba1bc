"""Issue 29 (12): a resume notices deleted or damaged demonstrations (``check_stored``)."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from ilrl.experiments.run import check_stored
from ilrl.store import ExperienceStore, StoreError
from test_store import demo_record, episode


@pytest.fixture
def path(tmp_path: Path) -> Path:
    path = tmp_path / "experience.sqlite"
    with ExperienceStore.create(path, experiment="single-box", seed=0) as store:
        store.append(episode(1, "demonstration"), demo_record())
        store.append(episode(2))
        store.append(episode(3, "proposal_rejected", proposal=episode(1).executed), demo_record())
    return path


def check(path: Path) -> None:
    with ExperienceStore.open(path) as store:
        check_stored(store, list(store.episodes()), object())  # an env that says nothing


def edited(path: Path, sql: str, *args: object) -> str:
    conn = sqlite3.connect(path)
    with conn:
        conn.execute(sql, args)
    conn.close()
    with pytest.raises(StoreError) as caught:
        check(path)
    text = str(caught.value)
    assert "\n" not in text and str(path) in text
    return text


def test_an_untouched_store_passes(path: Path):
    check(path)


def test_a_deleted_demonstration_is_noticed(path: Path):
    text = edited(path, "DELETE FROM demonstrations WHERE episode = 3")
    assert "episode 3 holds a demonstration, but its demonstration row is missing" in text


def test_a_demonstration_of_an_episode_without_one_is_noticed(path: Path):
    conn = sqlite3.connect(path)
    with conn:
        conn.execute(
            "INSERT INTO demonstrations SELECT 2, intended, segmented, boundaries, t, hand, "
            'gripper, "references" FROM demonstrations WHERE episode = 1'
        )
    conn.close()
    with pytest.raises(StoreError, match="episode 2 has a demonstration row, but the episode"):
        check(path)


@pytest.mark.parametrize("column", ["t", "hand", "gripper"])
def test_a_damaged_trajectory_is_noticed(path: Path, column: str):
    text = edited(path, f"UPDATE demonstrations SET {column} = ? WHERE episode = 1", b"\x93NUMPY")
    assert f"demonstration 1 ({column})" in text


def test_a_collision_that_is_no_bool_is_noticed(path: Path):
    text = edited(path, 'UPDATE episodes SET metrics = \'{"collision": "yes"}\' WHERE episode = 2')
    assert "episode 2 cannot be read" in text and "'collision'] must be true or false" in text
