"""``ilrl replay``: a stored episode re-simulated bit for bit, written as a GIF or an MP4."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)
pytest.importorskip("imageio", exc_type=ModuleNotFoundError)
import imageio.v3 as iio

from ilrl.cli import main
from ilrl.experiments.replay import ReplayError, replay_episode
from ilrl.experiments.run import run_experiment
from ilrl.store import ExperienceStore


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    # ilrl's own learner, and pure RL, which fails and collides now and then.
    out = {}
    for learner in ("ilrl", "pure-rl"):
        path = tmp_path_factory.mktemp(learner)
        run_experiment("single-box", path, seed=3, episodes=6, learner=learner, figures=False)
        out[learner] = path
    return out


@pytest.mark.parametrize("learner", ["ilrl", "pure-rl"])
def test_every_episode_replays_bit_for_bit(runs, learner, tmp_path):
    with ExperienceStore.open(runs[learner] / "experience.sqlite", read_only=True) as store:
        stored = list(store.episodes())
    for ep in stored:
        result = replay_episode(runs[learner], ep.episode, tmp_path / f"ep{ep.episode}.gif")
        assert result.reward == ep.reward and result.executed == str(ep.executed)
        frames = iio.imread(result.path, index=None)
        assert frames.shape[0] == result.frames >= 2 and frames.shape[-1] in (3, 4)
        assert ("success" in result.outcome) == ep.success


def test_an_mp4_too(runs, tmp_path):
    result = replay_episode(runs["ilrl"], 2, tmp_path / "ep.mp4")
    frames = iio.imread(result.path, index=None)
    assert frames.shape[0] == result.frames and frames.shape[1] % 2 == 0


def test_a_store_that_does_not_replay_is_an_error(runs, tmp_path):
    copy = tmp_path / "run"
    copy.mkdir()
    (copy / "experience.sqlite").write_bytes((runs["ilrl"] / "experience.sqlite").read_bytes())
    with sqlite3.connect(copy / "experience.sqlite") as db:
        db.execute("UPDATE episodes SET reward = reward + 1e-12 WHERE episode = 2")
    with pytest.raises(ReplayError, match=r"episode 2"):
        replay_episode(copy, 2, tmp_path / "ep.gif")
    assert not (tmp_path / "ep.gif").exists()


def test_the_command(runs, tmp_path, capsys):
    out = tmp_path / "ep.gif"
    assert main(["replay", str(runs["ilrl"]), "--episode", "1", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "episode 1: executed" in text and "replayed bit for bit" in text and out.exists()
    for argv, message in [
        (["--episode", "7", "--out", str(out)], "holds episodes 1 to 6; there is no episode 7"),
        (["--episode", "1", "--out", str(tmp_path / "ep.png")], "give a .gif or .mp4 file"),
        (["--episode", "1", "--out", str(tmp_path / "no" / "ep.gif")], "does not exist"),
    ]:
        assert main(["replay", str(runs["ilrl"]), *argv]) == 2
        assert message in capsys.readouterr().err
    assert main(["replay", str(tmp_path / "nothing"), "--episode", "1", "--out", str(out)]) == 2
    assert "no experience store" in capsys.readouterr().err
