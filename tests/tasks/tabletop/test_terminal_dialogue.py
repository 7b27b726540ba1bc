"""The terminal teacher's questions and answers in the real env, prompt by prompt."""

from __future__ import annotations

import io

import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

from ilrl.actions import ActionSequence
from ilrl.tasks.tabletop import TerminalTeacher
from ilrl.tasks.tabletop.console import TabletopView
from ilrl.teaching import TeacherQuit

S = ActionSequence.parse
LIFT = "grasp:start_0 displace:target_0 retract:rest"
IDLE_FIRST = "push:target_0 " + LIFT  # an empty hand's push only moves it
HELP = "Primitives (a step is primitive:reference, steps separated by spaces):"


def _terminal(text):
    out = io.StringIO()
    return TerminalTeacher(io.StringIO(text), out, picture="none"), out


@pytest.fixture
def one_box(env):
    env.reset(seed=0, options={"n_boxes": 1})
    return env


@pytest.mark.parametrize(
    ("answers", "verdict"),
    [
        ("y\n", True),
        ("yes\n", True),
        ("Y\n", True),
        ("n\n", False),
        ("no\n", False),
        ("N\n", False),
    ],
)
def test_judge_takes_each_spelling_of_yes_and_no(one_box, answers, verdict):
    teacher, out = _terminal(answers)
    assert teacher.judge(one_box, S(LIFT)) is verdict
    assert out.getvalue().endswith("Approve it? [y/n, ? for help] ")
    assert "Please answer" not in out.getvalue()


def test_judge_shows_the_dry_run_and_helps_on_request(one_box):
    teacher, out = _terminal("?\nmaybe\ny\n")
    assert teacher.judge(one_box, S(LIFT)) is True
    text = out.getvalue()
    assert f"Proposed sequence: {LIFT}\n" in text
    assert TabletopView().dry_run(one_box, S(LIFT)).text() + "\n" in text
    assert text.count("Approve it? [y/n, ? for help] ") == 3
    assert HELP in text  # "?" is help, not an answer
    assert "Please answer y or n (or quit), not '?'" not in text
    assert "Please answer y or n (or quit), not 'maybe'.\n" in text


def test_a_typed_sequence_with_idle_steps_is_confirmed_first(one_box):
    teacher, out = _terminal(f"{IDLE_FIRST}\n?\nN\n{IDLE_FIRST}\nyes\n")
    demo = teacher.demonstrate(one_box)
    text = out.getvalue()
    prompt = "1 step(s) do nothing. Use this sequence anyway? [y/n] "
    assert text.count(prompt) == 3  # asked, helped, refused; asked again, accepted
    assert f"{prompt}{HELP}" in text
    assert demo.intended == S(IDLE_FIRST) and demo.exact
    assert demo.metadata["teacher"] == "TerminalTeacher"
    assert demo.metadata["source"] == "typed"


def test_a_typed_sequence_without_idle_steps_is_not_questioned(one_box):
    teacher, out = _terminal(f"\n{LIFT}\n")
    demo = teacher.demonstrate(one_box)
    text = out.getvalue()
    assert "Nothing typed; please give a sequence or a file path (? for help).\n" in text
    assert "do nothing" not in text
    assert f"On a copy of the scene, {LIFT} will do:\n" in text
    assert demo.intended == S(LIFT) and demo.exact


def test_an_invalid_sequence_is_explained_and_asked_again(one_box):
    teacher, out = _terminal(f"grasp:moon\n{LIFT}\n")
    assert teacher.demonstrate(one_box).intended == S(LIFT)
    assert "Not a valid sequence: " in out.getvalue()
    assert out.getvalue().count("Demonstrate: type a sequence (e.g. '") == 2


def test_a_refused_confirmation_with_no_more_input_ends_the_session(one_box):
    teacher, _ = _terminal(f"{IDLE_FIRST}\nn\n")
    with pytest.raises(TeacherQuit, match="input ended"):
        teacher.demonstrate(one_box)
