"""A person's recorded answers, replayed: the regression of a real browser session."""

from __future__ import annotations

from pathlib import Path

import pytest

from ilrl.actions import ActionSequence
from ilrl.decision import Decision
from ilrl.experiments import run as R
from ilrl.experiments.answers import (
    AnswersError,
    episodes_from_answers,
    read_answers,
    replay_answers,
)
from ilrl.experiments.config import default_config

PERSON = Path(__file__).resolve().parents[1] / "data" / "person_single_box_seed0.csv"


def single_box(seed=0):
    cfg = default_config("single-box")
    env = R.make_env(cfg)
    library = R.task_of(cfg).make_segmenter()
    teacher = R.make_teacher("scripted", library, seed, env=env, config=cfg)
    return R.make_learner(env, teacher, library, cfg, seed)


def test_the_person_session_replays_as_recorded():
    rows = read_answers(PERSON)
    learner = single_box()
    episodes = episodes_from_answers(learner.env, rows, seed=0)
    assert [e.episode for e in episodes] == list(range(1, 22))
    assert [str(e.executed) for e in episodes] == [row["executed"] for row in rows]
    assert [e.decision.value for e in episodes] == [row["decision"] for row in rows]
    # the one demonstration that collided: the push of episode 8
    assert [e.episode for e in episodes if e.collision] == [8]
    assert episodes[7].demonstrated and "push" in str(episodes[7].executed)


@pytest.mark.slow
def test_after_the_person_the_learner_acts_alone_within_10_episodes_and_never_collides():
    learner = single_box()
    replay_answers(learner, read_answers(PERSON))
    assert learner.next_episode == 22
    after = [outcome.episode for outcome in learner.run(15)]
    alone = [e for e in after if e.decision is Decision.ACT]
    assert alone and alone[0].episode <= 21 + 10
    assert not any(e.collision for e in alone)


def write(tmp_path, text):
    path = tmp_path / "answers.csv"
    path.write_text(text)
    return path


HEADER = "episode,decision,approved,proposal,executed\n"
DEMO = "grasp:start_0 displace:target_0 retract:rest"


@pytest.mark.parametrize(
    "body, message",
    [
        (f"2,demonstrate,,,{DEMO}\n", "consecutive from episode 1: expected 1, got 2"),
        (f"1,ask,,,{DEMO}\n", "episode 1: decision must be act, propose or demonstrate"),
        (f"1,propose,yes,{DEMO},{DEMO}\n", "episode 1: approved must be 1, 0 or empty"),
        ("1,demonstrate,,,fly:moon\n", "episode 1: "),
        (f"x,demonstrate,,,{DEMO}\n", "row 1: episode must be an integer"),
    ],
)
def test_bad_answers_get_one_line_naming_the_row(tmp_path, body, message):
    learner = single_box()
    with pytest.raises(AnswersError, match=message) as info:
        replay_answers(learner, read_answers(write(tmp_path, HEADER + body)))
    assert "\n" not in str(info.value)


def test_a_table_without_the_columns_is_refused(tmp_path):
    with pytest.raises(AnswersError, match="approved, proposal missing"):
        read_answers(write(tmp_path, f"episode,decision,executed\n1,demonstrate,{DEMO}\n"))


WITH_CORRECTS = "episode,decision,approved,proposal,executed,corrects\n"
OTHER = "grasp:start_0 push:target_0 retract:rest"


@pytest.mark.parametrize(
    "body, message",
    [
        (
            f"1,demonstrate,,,{DEMO},\n2,act,0,{DEMO},{DEMO},1\n",
            "episode 2 corrects episode 1, which was demonstration; only an autonomous",
        ),
        (
            f"1,act,,,{DEMO},\n2,act,0,{OTHER},{DEMO},1\n",
            f"episode 2 corrects episode 1: its proposal must be what that episode executed, "
            f"{DEMO}",
        ),
        (f"1,act,,,{DEMO},\n2,act,0,{DEMO},{DEMO},x\n", "episode 2: corrects must be an earlier"),
        (f"1,act,,,{DEMO},\n2,act,0,{DEMO},{DEMO},5\n", r"earlier episode \(1..1\), got 5"),
    ],
)
def test_bad_corrections_get_one_line_naming_the_row(tmp_path, body, message):
    learner = single_box()
    with pytest.raises(AnswersError, match=message) as info:
        replay_answers(learner, read_answers(write(tmp_path, WITH_CORRECTS + body)))
    assert "\n" not in str(info.value)


def test_go_stop_and_a_correction_replay_as_the_person_answered(tmp_path):
    """Let run, stopped, and marked wrong: each -1 where the person said no, in its state."""
    rows = read_answers(
        write(
            tmp_path,
            WITH_CORRECTS
            + f"1,demonstrate,,,{DEMO},\n"
            + f"2,act,1,{DEMO},{DEMO},\n"
            + f"3,act,0,{OTHER},{DEMO},\n"
            + f"4,act,0,{DEMO},{DEMO},2\n",
        )
    )
    learner = single_box()
    episodes = replay_answers(learner, rows)
    assert [e.outcome for e in episodes] == [
        "demonstration", "autonomous", "autonomous_stopped", "marked_wrong",
    ]  # fmt: skip
    assert episodes[3].state == episodes[1].state != episodes[2].state
    assert episodes[3].corrects == 2 and learner.next_episode == 5
    X, Y = learner.model.train_inputs[0], learner.model.train_targets.reshape(-1)
    for ep, seq in ((episodes[2], OTHER), (episodes[3], DEMO)):
        x = learner._input(learner.features(ep.state), ActionSequence.parse(seq))[0]
        assert bool(((X == x).all(-1) & (Y == -1.0)).any()), ep.episode
