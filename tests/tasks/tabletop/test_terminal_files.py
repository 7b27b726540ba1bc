"""The terminal teacher's trajectory files and messages, word for word.

A file whose label differs from its segmentation makes the teacher choose;
each choice is checked against what the file holds.
"""

from __future__ import annotations

import io
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

from ilrl.actions import ActionSequence
from ilrl.demonstrations import Demonstration, save_demonstration
from ilrl.tasks.tabletop import ScriptedTeacher, SymbolicTabletop, TaskState, TerminalTeacher

S = ActionSequence.parse
CLEAR = ((-0.25, -0.2), (0.25, -0.2))
SPLIT = S(
    "grasp:start_1 displace:store_a_0 grasp:start_0 push:target_0 "
    "grasp:store_a_0 displace:target_1 retract:rest"
)
WRONG_LABEL = S("grasp:start_0 displace:target_0 retract:rest")


def _env():
    return SymbolicTabletop(None, TaskState(*CLEAR, 3, 0))


def _terminal(text, library):
    out = io.StringIO()
    return TerminalTeacher(io.StringIO(text), out, library=library, picture="none"), out


@pytest.fixture
def recorded():
    demo = ScriptedTeacher(seed=3).demonstrate(_env())
    assert demo.intended == SPLIT
    return demo


def _save(tmp_path, recorded, intended, name="demo.npz"):
    demo = Demonstration(recorded.trajectory, intended, dict(recorded.metadata))
    return save_demonstration(tmp_path / name, demo)


@pytest.mark.parametrize(
    ("answer", "chosen", "exact"), [("1", "segmented", False), ("2", "said", True)]
)
def test_a_file_whose_label_differs_asks_which_to_execute(
    library, recorded, tmp_path, monkeypatch, answer, chosen, exact
):
    _save(tmp_path, recorded, WRONG_LABEL)
    monkeypatch.chdir(tmp_path)
    teacher, out = _terminal(f"demo.npz\n3\n\n{answer}\n", library)
    demo = teacher.demonstrate(_env())
    text = out.getvalue()
    assert f"The trajectory reads as: {SPLIT}\n" in text
    assert (
        f"It differs from what the file says it shows: {WRONG_LABEL}\n"
        f"  1. execute the segmentation: {SPLIT}\n"
        f"  2. execute what the file says: {WRONG_LABEL}\n"
    ) in text
    assert "Which one? [1/2] Please answer 1 or 2 (or quit), not '3'.\n" in text
    assert "Please answer 1 or 2 (or quit), not ''.\n" in text
    assert text.count("Which one? [1/2] ") == 3
    assert demo.intended == WRONG_LABEL and demo.exact is exact
    assert demo.metadata["chosen"] == chosen
    assert demo.metadata["path"] == str(tmp_path / "demo.npz")  # made absolute
    assert demo.metadata["source"] == "file"
    np.testing.assert_array_equal(demo.trajectory.hand, recorded.trajectory.hand)


def test_a_file_that_agrees_or_says_nothing_is_taken_as_it_is(library, recorded, tmp_path):
    for intended, name in ((SPLIT, "same.npz"), (None, "unlabelled.npz")):
        path = _save(tmp_path, recorded, intended, name)
        teacher, out = _terminal(f"{path}\n", library)
        demo = teacher.demonstrate(_env())
        assert "Which one?" not in out.getvalue()
        assert demo.intended == intended and demo.exact is False
        assert "chosen" not in demo.metadata
        assert demo.metadata["path"] == str(path)


def test_an_unreadable_file_is_reported_and_asked_again(library, recorded, tmp_path):
    broken = tmp_path / "broken.npz"
    broken.write_bytes(b"not a zip file")
    good = _save(tmp_path, recorded, SPLIT)
    teacher, out = _terminal(f"{broken}\n{good}\n", library)
    demo = teacher.demonstrate(_env())
    assert f"Cannot use {broken}: " in out.getvalue()
    assert demo.intended == SPLIT


def test_questions_and_outcomes_are_announced(library):
    teacher, out = _terminal("", library)
    teacher.on_question(SimpleNamespace(episode=4, reason="no plan is safe", details=""))
    teacher.on_question(SimpleNamespace(episode=5, reason="it is unsure", details="p = 0.4"))
    episode = SimpleNamespace(episode=6, outcome="demonstrated_failure", executed="retract:rest")
    teacher.on_outcome(SimpleNamespace(episode=episode, info={"success": True, "reward": 0.5}))
    assert out.getvalue() == (
        "--- Episode 4: the robot asks because no plan is safe.\n"
        "--- Episode 5: the robot asks because it is unsure.\n"
        "    (the numbers: p = 0.4)\n"
        "--- Episode 6 (demonstrated failure): executed retract:rest: "
        "success: the task is solved (reward +0.500).\n"
    )
