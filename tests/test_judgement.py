"""A teacher's answer to ``judge`` is a bool, checked where it is taken, never coerced (issue 29).

``bool()`` of ``"no"``, ``"False"``, ``2`` or ``nan`` is ``True``: a teacher
object that answered so would approve what it meant to reject, without a
word. The learner and the wrappers of :mod:`ilrl.teaching` take only
``True``, ``False`` and NumPy's booleans, and raise one clear ``TypeError``
naming the teacher for anything else. (The web teacher refuses such answers
from the page with a 400: tests/web/test_request_guards.py.)
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

if importlib.util.find_spec("ilrl_sorting") is None:  # as tests/examples/conftest.py does
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples/ilrl-sorting/src"))

from ilrl_sorting import SortingSegmenter, SortingTable, SortingTeacher, make_env

from ilrl.actions import ActionSequence
from ilrl.learner import InteractiveLearner
from ilrl.teaching import Fallible, OwnPlan, judgement

NOT_BOOLS = ["no", "False", "", 2, 1, 0, math.nan, 1.0, None, [], np.int64(1), np.array([True])]


class Saying(SortingTeacher):
    """A sorting teacher whose every judgement is ``answer``."""

    def __init__(self, answer):
        super().__init__()
        self.answer = answer

    def judge(self, env, sequence):
        return self.answer


@pytest.mark.parametrize("answer", [True, False, np.bool_(True), np.bool_(False)])
def test_a_bool_is_a_judgement(answer):
    assert judgement(Saying(answer), answer) is bool(answer)


@pytest.mark.parametrize("answer", NOT_BOOLS, ids=repr)
def test_anything_else_is_refused_naming_the_teacher(answer):
    with pytest.raises(TypeError) as error:
        judgement(Saying(answer), answer)
    message = str(error.value)
    assert message.startswith("Saying.judge() answered ") and "\n" not in message
    assert message.endswith("a judgement is True (approve) or False (reject): return a bool")


def test_a_long_answer_is_cut_in_the_message():
    with pytest.raises(TypeError, match=r"answered 'xxxx.*\.\.\. \(str\)"):
        judgement(Saying("x" * 500), "x" * 500)


@pytest.mark.parametrize("answer", ["no", 2, math.nan])
def test_the_learner_refuses_a_judgement_that_is_no_bool(answer):
    learner = InteractiveLearner(make_env(SortingTable()), Saying(answer), SortingSegmenter())
    with pytest.raises(TypeError, match=r"^Saying\.judge\(\) answered "):
        list(learner.run(100))  # it proposes within 100 episodes (after about 20), and is refused


@pytest.mark.parametrize("wrap", [lambda t: Fallible(t, 0.5, seed=0), OwnPlan])
def test_the_wrappers_refuse_it_too_naming_the_wrapped_teacher(wrap):
    env = make_env(SortingTable())
    env.reset(seed=0)
    teacher = wrap(Saying("False"))
    sequence = ActionSequence.parse("grasp:item slide:bin_0 retract:rest")
    if isinstance(teacher, OwnPlan):  # it judges by its plan, never asking the teacher's judge
        assert teacher.judge(env, sequence) in (True, False)
        return
    with pytest.raises(TypeError, match=r"^Saying\.judge\(\) answered 'False' \(str\)"):
        for _ in range(20):  # a flip or not, the answer is checked first
            teacher.judge(env, sequence)
