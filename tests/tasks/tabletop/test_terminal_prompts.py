"""The terminal teacher's defaults, its quit and help words, and what it shows of a task.

The symbolic tabletop stands in for the env where only the task, its
reference points and its action space are read; the picture window needs a
real rendering, from the PyBullet env.
"""

from __future__ import annotations

import io
import sys

import numpy as np
import pytest

pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

from ilrl.tasks.tabletop import PrimitiveLibrary, TerminalTeacher
from ilrl.tasks.tabletop.sceneinfo import describe_task
from ilrl.tasks.tabletop.synthetic import SymbolicTabletop, TaskState
from ilrl.tasks.tabletop.teachers import workspace_map
from ilrl.teaching import TeacherQuit

PROMPT = "Answer: "
TYPE_QUIT = "Type quit to stop (the run is kept and can be resumed)."


def _terminal(text, picture="none"):
    out = io.StringIO()
    return TerminalTeacher(io.StringIO(text), out, picture=picture), out


@pytest.fixture
def symbolic():
    return SymbolicTabletop(task=TaskState((0.35, -0.125), (-0.2, 0.05), 2, 1))


def test_defaults_are_the_terminal_and_seed_0():
    teacher = TerminalTeacher()
    assert teacher.input is sys.stdin and teacher.output is sys.stdout
    assert teacher.picture == "auto"
    assert teacher.seed == 0 and teacher.view.seed == 0


def test_the_library_and_seed_given_are_the_views():
    own = PrimitiveLibrary.default().replace(tempo=2.0)  # not the shared default
    teacher = TerminalTeacher(io.StringIO(), io.StringIO(), library=own, picture="text", seed=4)
    assert teacher.library is own and teacher.view.library is own
    assert teacher.view.seed == 4 and teacher.picture == "text"


def test_the_end_of_input_ends_the_line_and_quits():
    teacher, out = _terminal("")
    with pytest.raises(TeacherQuit) as info:
        teacher._ask(PROMPT)
    assert str(info.value) == "the teacher's input ended"
    assert out.getvalue() == PROMPT + "\n"


@pytest.mark.parametrize("word", ["q", "Q", "quit", "QUIT", "exit", "Exit", "  exit  "])
def test_each_quit_word_quits(word, symbolic):
    teacher, out = _terminal(word + "\nyes\n")
    with pytest.raises(TeacherQuit) as info:
        teacher._ask(PROMPT, symbolic)
    assert str(info.value) == "the teacher quit"
    assert out.getvalue() == PROMPT


@pytest.mark.parametrize("word", ["help", "HELP", "Help", "?", "h", "H"])
def test_each_help_word_shows_the_vocabulary_and_asks_again(word, symbolic):
    teacher, out = _terminal(f"{word}\n  yes \n")
    assert teacher._ask(PROMPT, symbolic) == "yes"
    words = teacher.view.vocabulary(symbolic).help()
    assert words.startswith("Primitives (a step is primitive:reference")
    assert out.getvalue() == f"{PROMPT}{words}\n{TYPE_QUIT}\n{PROMPT}"


def test_without_an_env_help_is_an_answer():
    teacher, out = _terminal("help\n")
    assert teacher._ask(PROMPT) == "help"
    assert out.getvalue() == PROMPT


def test_the_task_is_described_with_both_coordinates(symbolic):
    assert describe_task(symbolic) == (
        "move box 1 (0 = bottom) of a stack of 2 from (+0.350, -0.125) m to the target at "
        "(-0.200, +0.050) m"
    )


def test_picture_none_shows_the_task_only(symbolic):
    teacher, out = _terminal("")
    teacher._show(symbolic)
    assert out.getvalue() == f"Task: {describe_task(symbolic)}.\n"


def test_picture_text_adds_the_map(symbolic):
    teacher, out = _terminal("", picture="text")
    teacher._show(symbolic)
    art = workspace_map(symbolic)
    assert art.startswith("+---")
    assert out.getvalue() == f"Task: {describe_task(symbolic)}.\n{art}\n"


@pytest.fixture
def agg(monkeypatch):
    plt = pytest.importorskip("matplotlib.pyplot")
    plt.switch_backend("Agg")
    plt.close("all")
    monkeypatch.setenv("DISPLAY", ":0")
    yield plt
    plt.close("all")


# Agg draws off screen and says it cannot show a window; here that is the point.
@pytest.mark.filterwarnings("ignore:FigureCanvasAgg is non-interactive")
@pytest.mark.parametrize("picture", ["auto", "text"])
def test_only_picture_auto_opens_the_envs_rendering(agg, picture):
    pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
    from ilrl.tasks.tabletop import TabletopStackEnv

    env = TabletopStackEnv(render_mode="rgb_array", render_size=(32, 24))
    try:
        env.reset(seed=0)
        teacher, out = _terminal("", picture=picture)
        teacher._show(env)
        assert out.getvalue() == f"Task: {describe_task(env)}.\n{workspace_map(env)}\n"
        if picture == "text":
            assert agg.get_fignums() == []
            return
        assert agg.get_figlabels() == ["ilrl workspace"]
        shown = agg.figure("ilrl workspace").axes[0].images[0].get_array()
        np.testing.assert_array_equal(shown, env.render())
    finally:
        env.close()
