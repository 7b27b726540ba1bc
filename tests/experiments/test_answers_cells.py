"""The cells of a table of answers: every spelling of ``approved``, and corrections' limits.

Written against the mutants that ``scripts/mutate.py experiments-replay`` left
alive: an answers table written by hand (or by a spreadsheet) may say
``TRUE``, ``False`` or ``None``; each must read as the recorded approval, and
each refused correction gets its whole one-line message.
"""

from __future__ import annotations

import locale
from pathlib import Path

import pytest

from ilrl.experiments import run as R
from ilrl.experiments.answers import AnswersError, episodes_from_answers, read_answers
from ilrl.experiments.config import default_config

DEMO = "grasp:start_0 displace:target_0 retract:rest"
OTHER = "grasp:start_0 push:target_0 retract:rest"


@pytest.fixture(scope="module")
def env():
    env = R.make_env(default_config("single-box"))
    yield env
    env.close()


def rows(*lines: str) -> list[dict[str, str]]:
    names = ("episode", "decision", "approved", "proposal", "executed", "corrects")
    return [dict(zip(names, line.split(","), strict=True)) for line in lines]


@pytest.mark.parametrize(
    ("cell", "approved"),
    [
        ("1", True),
        ("true", True),
        ("TRUE", True),
        (" True ", True),
        ("0", False),
        ("false", False),
        ("FALSE", False),
        (" False", False),
    ],
)
def test_every_spelling_of_an_approval_reads_as_it_says(env, cell: str, approved: bool):
    executed = DEMO if approved else OTHER
    (episode,) = episodes_from_answers(env, rows(f"1,propose,{cell},{DEMO},{executed},"), seed=0)
    assert episode.approved is approved
    assert episode.outcome == ("proposal_accepted" if approved else "proposal_rejected")


@pytest.mark.parametrize("cell", ["", " ", "none", "None", "NONE"])
def test_every_spelling_of_no_approval_reads_as_none(env, cell: str):
    (episode,) = episodes_from_answers(env, rows(f"1,demonstrate,{cell},,{DEMO},"), seed=0)
    assert episode.approved is None and episode.outcome == "demonstration"


@pytest.mark.parametrize("cell", ["yes", "2", "t", "nil"])
def test_any_other_approval_is_refused_naming_the_cell(env, cell: str):
    with pytest.raises(AnswersError) as caught:
        episodes_from_answers(env, rows(f"1,propose,{cell},{DEMO},{DEMO},"), seed=0)
    assert str(caught.value) == f"episode 1: approved must be 1, 0 or empty, got {cell!r}"


def test_an_episode_cannot_correct_itself(env):
    answers = rows(f"1,act,,,{DEMO},", f"2,act,0,{DEMO},{DEMO},2")
    with pytest.raises(AnswersError) as caught:
        episodes_from_answers(env, answers, seed=0)
    assert str(caught.value) == ("episode 2: corrects must name an earlier episode (1..1), got 2")


def test_a_correction_of_an_accepted_proposal_names_that_outcome_in_words(env):
    answers = rows(f"1,propose,1,{DEMO},{DEMO},", f"2,act,0,{DEMO},{DEMO},1")
    with pytest.raises(AnswersError) as caught:
        episodes_from_answers(env, answers, seed=0)
    assert str(caught.value) == (
        "episode 2 corrects episode 1, which was proposal accepted; "
        "only an autonomous episode is marked wrong"
    )


def test_a_replayed_answer_took_no_time_and_keeps_the_episodes_own_refusal(env):
    (episode,) = episodes_from_answers(env, rows(f"1,demonstrate,,,{DEMO},"), seed=0)
    assert episode.time_s == 0.0  # nothing was timed: the answers were given before
    with pytest.raises(AnswersError) as caught:
        episodes_from_answers(env, rows(f"1,demonstrate,1,,{DEMO},"), seed=0)
    assert str(caught.value) == (
        "episode 1: only a proposal is approved or rejected; an 'demonstrate' episode has "
        "approved=None, got True"
    )


# --- the file ---------------------------------------------------------------------------


def test_a_table_without_the_columns_names_them_all_and_the_missing(tmp_path: Path):
    path = tmp_path / "answers.csv"
    path.write_text(f"episode,decision,executed\n1,demonstrate,{DEMO}\n")
    with pytest.raises(AnswersError) as caught:
        read_answers(path)
    assert str(caught.value) == (
        f"{path}: the answers need the columns episode, decision, approved, proposal, "
        f"executed; approved, proposal missing"
    )


def test_a_quoted_cell_keeps_its_line_break_as_written(tmp_path: Path):
    # The csv module reads a file opened without newline translation (newline="").
    path = tmp_path / "answers.csv"
    path.write_bytes(b'episode,decision,approved,proposal,executed\r\n1,demonstrate,,,"a\r\nb"\r\n')
    (row,) = read_answers(path)
    assert row["executed"] == "a\r\nb"


def test_an_answers_file_is_read_as_utf8_whatever_the_locale(tmp_path: Path):
    path = tmp_path / "answers.csv"
    path.write_text(
        "episode,decision,approved,proposal,executed,note\n1,demonstrate,,,x,café\n",
        encoding="utf-8",
    )
    before = locale.setlocale(locale.LC_CTYPE)
    locale.setlocale(locale.LC_CTYPE, "C")  # a locale whose encoding is ASCII
    try:
        (row,) = read_answers(path)
    finally:
        locale.setlocale(locale.LC_CTYPE, before)
    assert row["note"] == "café"


# --- the outcome in words of a replay ----------------------------------------------------


def test_a_task_without_a_view_words_the_outcome_from_its_info():
    from ilrl.experiments.replay import _outcome
    from ilrl.tasks.registry import installed_tasks

    plain = installed_tasks()["sorting"]
    assert plain.view is None
    assert _outcome(plain, {"success": True, "reward": 0.5}) == "success (reward +0.500)"
    assert _outcome(plain, {"collision": True, "reward": -1}) == "collision (reward -1.000)"
    assert _outcome(plain, {"reason": "dropped", "reward": 0}) == "failed: dropped"
    assert _outcome(plain, {"reward": 0}) == "failed"
