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


def test_a_correction_replays_in_the_state_of_the_episode_it_corrects(runs, tmp_path):
    """An episode marked wrong is corrected in its own state: the replay resets with its seed."""
    from ilrl.experiments.answers import episodes_from_answers, read_answers
    from ilrl.experiments.run import make_env, stored_config

    copy = tmp_path / "run"
    copy.mkdir()
    (copy / "experience.sqlite").write_bytes((runs["pure-rl"] / "experience.sqlite").read_bytes())
    with ExperienceStore.open(copy / "experience.sqlite") as store:
        store.export_csv(tmp_path / "episodes.csv")
        config, _ = stored_config(store)
        demo = store.demonstration(1)  # pure RL demonstrates once, then acts alone
        marked = store.episode(4)
        assert marked.outcome == "autonomous"
        rows = read_answers(tmp_path / "episodes.csv")
        rows.append(
            {
                "episode": "7",
                "decision": "act",
                "approved": "0",
                "proposal": str(marked.executed),
                "executed": str(demo.segmented),
                "corrects": "4",
            }
        )
        env = make_env(config)
        try:
            correction = episodes_from_answers(env, rows, seed=3)[-1]
        finally:
            env.close()
        store.append(correction, demo)
    assert correction.state == marked.state and correction.outcome == "marked_wrong"
    result = replay_episode(copy, 7, tmp_path / "ep7.gif")
    assert result.reward == correction.reward and result.executed == str(demo.segmented)
