"""``ilrl replay`` against a store: which episodes it holds, and what differs on replay.

Written against the mutants that ``scripts/mutate.py experiments-replay`` left
alive. A short run is copied and edited through SQLite (an episode removed, a
state or a reward changed); each refusal is checked by its whole message, and
a good replay by every field of its result.
"""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("imageio", exc_type=ModuleNotFoundError)
import imageio.v3 as iio

from ilrl.experiments.replay import ReplayError, replay_episode
from ilrl.experiments.run import run_experiment
from ilrl.store import ExperienceStore


@pytest.fixture(scope="module")
def original(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("run")
    run_experiment("single-box", path, seed=3, episodes=3, figures=False)
    return path


@pytest.fixture
def run(original: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "run"
    copy.mkdir()
    (copy / "experience.sqlite").write_bytes((original / "experience.sqlite").read_bytes())
    return copy


def refusal(run: Path, episode, out: Path) -> str:
    with pytest.raises(ReplayError) as caught:
        replay_episode(run, episode, out)
    assert not out.exists()
    return str(caught.value)


def test_a_replay_says_what_it_replayed(run: Path, tmp_path: Path):
    with ExperienceStore.open(run / "experience.sqlite", read_only=True) as store:
        stored = store.episode(3)
    out = tmp_path / "ep3.gif"
    result = replay_episode(run, 3, out)
    assert (result.path, result.episode) == (out, 3)
    assert (result.executed, result.reward) == (str(stored.executed), stored.reward)
    assert type(result.reward) is float
    assert result.frames == iio.imread(out, index=None).shape[0] >= 2


@pytest.mark.parametrize("episode", [0, 4, -1, True, 1.0, "1"])
def test_only_a_stored_episodes_number_is_replayed(run: Path, tmp_path: Path, episode):
    store = run / "experience.sqlite"
    assert refusal(run, episode, tmp_path / "ep.gif") == (
        f"{store} holds episodes 1 to 3; there is no episode {episode}"
    )


def test_a_store_with_an_episode_missing_is_refused(run: Path, tmp_path: Path):
    store = run / "experience.sqlite"
    with sqlite3.connect(store) as db:
        db.execute("DELETE FROM demonstrations WHERE episode = 2")
        db.execute("DELETE FROM episodes WHERE episode = 2")
    assert refusal(run, 1, tmp_path / "ep.gif") == (
        f"{store} holds 2 episodes numbered up to 3: some are missing, so the store was "
        f"edited or damaged; restore it from a copy"
    )


def test_a_file_that_is_not_a_store_is_a_replay_error(run: Path, tmp_path: Path):
    store = run / "experience.sqlite"
    store.write_bytes(b"not a database")
    message = refusal(run, 1, tmp_path / "ep.gif")
    assert str(store) in message and "\n" not in message


def test_a_stored_state_the_env_does_not_draw_is_named(run: Path, tmp_path: Path):
    store = run / "experience.sqlite"
    with sqlite3.connect(store) as db:
        (text,) = db.execute("SELECT state FROM episodes WHERE episode = 2").fetchone()
        state = json.loads(text)
        edited = [state[0] + 0.5, *state[1:]]
        db.execute("UPDATE episodes SET state = ? WHERE episode = 2", (json.dumps(edited),))
    assert refusal(run, 2, tmp_path / "ep.gif") == (
        f"{store}: episode 2: the env draws the state {state}, the store holds {edited}; "
        f"was the store written by another version of the task?"
    )


def test_a_reward_that_does_not_replay_is_named_with_both_values(run: Path, tmp_path: Path):
    store = run / "experience.sqlite"
    with sqlite3.connect(store) as db:
        (reward,) = db.execute("SELECT reward FROM episodes WHERE episode = 1").fetchone()
        db.execute("UPDATE episodes SET reward = ? WHERE episode = 1", (reward + 0.25,))
    assert refusal(run, 1, tmp_path / "ep.gif") == (
        f"{store}: episode 1 does not replay bit for bit: "
        f"reward: stored {reward + 0.25!r}, replayed {reward!r}"
    )


def test_every_difference_is_named_a_metric_after_the_reward(run: Path, tmp_path: Path):
    store = run / "experience.sqlite"
    with sqlite3.connect(store) as db:
        reward, text = db.execute(
            "SELECT reward, metrics FROM episodes WHERE episode = 1"
        ).fetchone()
        metrics = json.loads(text)
        key = next(k for k, v in metrics.items() if type(v) is float)
        edited = {**metrics, key: metrics[key] + 1.0}
        db.execute(
            "UPDATE episodes SET reward = ?, metrics = ? WHERE episode = 1",
            (reward + 0.25, json.dumps(edited, sort_keys=True)),
        )
    assert refusal(run, 1, tmp_path / "ep.gif") == (
        f"{store}: episode 1 does not replay bit for bit: "
        f"reward: stored {reward + 0.25!r}, replayed {reward!r}; "
        f"{key}: stored {edited[key]!r}, replayed {metrics[key]!r}"
    )


def test_a_task_whose_env_draws_no_frames_is_named(tmp_path: Path):
    run = tmp_path / "sorting"
    run_experiment("sorting", run, seed=0, episodes=1, figures=False)
    assert refusal(run, 1, tmp_path / "ep.gif") == (
        "the 'sorting' task's env gives no frames (no render_episode)"
    )
