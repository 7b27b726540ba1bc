"""Issue 29: :class:`DurableTeacher` records a person's answers before the learner uses them,
and gives the kept ones back on a resume without asking the person again."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from ilrl.actions import ActionSequence
from ilrl.decision import Decision
from ilrl.demonstrations import Demonstration
from ilrl.experiments import run as R
from ilrl.experiments.durable import DurableTeacher, describe_answers
from ilrl.motion import Trajectory
from ilrl.store import PendingAnswer, StoreWarning
from ilrl.tasks.contract import ContractError
from ilrl.teaching import CountingTeacher, Permission, Question

SEQ = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")


def demo() -> Demonstration:
    trajectory = Trajectory(
        t=np.arange(3) * 0.1, hand=np.zeros((3, 3)), gripper=np.zeros(3, bool), references={}
    )
    return Demonstration(trajectory, SEQ, {"source": "typed"}, exact=True)


class Person:
    """A person's teacher with every hook; what it was asked, in order, in ``asked``."""

    paced_by_a_person = True

    def __init__(self, judge=True, permit=Permission.GO, mark=None):
        self.asked: list[str] = []
        self.answers = {"judge": judge, "permit": permit, "marked_wrong": mark}
        self.n_demonstrations = 0
        self.demo = demo()

    def on_question(self, question):
        self.asked.append(f"question {question.kind.value}")

    def judge(self, env, sequence):
        self.asked.append("judge")
        return self.answers["judge"]

    def demonstrate(self, env):
        self.asked.append("demonstrate")
        self.n_demonstrations += 1
        return self.demo

    def permit(self, env, sequence):
        self.asked.append("permit")
        return self.answers["permit"]

    def marked_wrong(self):
        self.asked.append("marked_wrong")
        return self.answers["marked_wrong"]

    def close(self, status):
        self.asked.append(f"close {status}")


class Terminal:
    """A teacher with neither ``permit`` nor ``marked_wrong`` (the terminal's)."""

    def judge(self, env, sequence):
        return False

    def demonstrate(self, env):
        return demo()


def question(kind: Decision) -> Question:
    return Question(1, kind, "why", "score")


def test_each_answer_is_recorded_before_it_is_returned():
    person, kept = Person(judge=False, mark=4), []
    teacher = DurableTeacher(person, lambda kind, value: kept.append((kind, value)))
    assert teacher.marked_wrong() == 4 and kept == [("marked_wrong", 4)]
    assert teacher.permit(None, SEQ) is Permission.GO and kept[-1] == ("permit", "go")
    assert teacher.judge(None, SEQ) is False and kept[-1] == ("judge", False)
    assert teacher.demonstrate(None) is person.demo and kept[-1] == ("demonstrate", person.demo)
    assert person.asked == ["marked_wrong", "permit", "judge", "demonstrate"]


def test_no_answer_is_no_record():
    person, kept = Person(permit=Permission.RUN, mark=None), []
    teacher = DurableTeacher(person, lambda kind, value: kept.append((kind, value)))
    assert teacher.marked_wrong() is None and teacher.permit(None, SEQ) is Permission.RUN
    assert kept == []


def test_an_answer_that_cannot_be_kept_is_not_acted_on():
    def full(kind, value):
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError, match="No space left"):
        DurableTeacher(Person(), full).judge(None, SEQ)


def test_a_judgement_is_checked_before_it_is_kept():
    kept = []
    teacher = DurableTeacher(Person(judge="no"), lambda *a: kept.append(a))
    with pytest.raises(TypeError, match=r"Person.judge\(\) answered 'no'"):
        teacher.judge(None, SEQ)
    assert kept == []


def test_kept_answers_are_given_back_without_asking_and_then_the_person_is_asked():
    person, kept = Person(judge=True), []
    pending = [
        PendingAnswer("permit", "stop"),
        PendingAnswer("demonstrate", demo()),
    ]
    teacher = DurableTeacher(person, lambda kind, value: kept.append(kind), pending)
    assert teacher.marked_wrong() is None  # none was kept: there was none
    teacher.on_question(question(Decision.ACT))
    assert teacher.permit(None, SEQ) is Permission.STOP
    teacher.on_question(question(Decision.DEMONSTRATE))
    assert teacher.demonstrate(None) is pending[1].value
    assert person.asked == [] and kept == []
    # As if it had demonstrated, so that a counting teacher's next demonstration is the same.
    assert person.n_demonstrations == 1
    # The kept answers used up, the next question is the person's.
    teacher.on_question(question(Decision.PROPOSE))
    assert teacher.judge(None, SEQ) is True
    assert person.asked == ["question propose", "judge"] and kept == ["judge"]


def test_a_kept_mark_is_given_back():
    teacher = DurableTeacher(Person(), lambda *a: None, [PendingAnswer("marked_wrong", 3)])
    assert teacher.marked_wrong() == 3
    assert teacher.marked_wrong() is None and teacher.teacher.asked == ["marked_wrong"]


def test_a_question_no_kept_answer_answers_drops_them_and_asks_the_person():
    person, said = Person(judge=False), []
    teacher = DurableTeacher(
        person, lambda *a: None, [PendingAnswer("demonstrate", demo())], mismatch=said.append
    )
    teacher.on_question(question(Decision.PROPOSE))
    assert teacher.judge(None, SEQ) is False
    assert person.asked == ["question propose", "judge"]
    assert said == [
        f"the resumed episode asks for a judge answer where a demonstration ({SEQ}) was kept; "
        f"the kept answers are not used, and you are asked again"
    ]
    teacher.demonstrate(None)
    assert person.asked[-1] == "demonstrate"  # dropped: asked, not given back


def test_the_hooks_are_those_of_the_teacher_it_wraps():
    terminal = DurableTeacher(Terminal(), lambda *a: None)
    assert getattr(terminal, "permit", None) is None
    assert getattr(terminal, "marked_wrong", None) is None
    assert getattr(terminal, "paced_by_a_person", False) is False
    assert not isinstance(terminal, CountingTeacher)
    terminal.on_question(question(Decision.PROPOSE))  # nobody listens: nothing happens
    person = DurableTeacher(Person(), lambda *a: None)
    assert callable(person.permit) and callable(person.marked_wrong)
    assert person.paced_by_a_person is True and isinstance(person, CountingTeacher)
    person.close("finished")
    assert person.teacher.asked == ["close finished"]
    person.n_demonstrations += 2  # what the learner's replay does
    assert person.teacher.n_demonstrations == 2


def test_describe_answers():
    answers = [
        PendingAnswer("marked_wrong", 3),
        PendingAnswer("permit", "later"),
        PendingAnswer("judge", False),
        PendingAnswer("demonstrate", demo()),
        PendingAnswer("permit", "go"),
        PendingAnswer("judge", True),
    ]
    assert describe_answers(answers) == (
        f"episode 3 marked wrong, then a mark that came first, then a rejection, then a "
        f"demonstration ({SEQ}), then Go, then an approval"
    )


def test_a_store_warning_is_one_line_on_stderr_during_a_run(capsys):
    with R._store_warnings_in_one_line():
        warnings.warn("episode 2's answer is only in the -wal", StoreWarning, stacklevel=1)
        with pytest.warns(UserWarning, match="other"):  # other warnings as before
            warnings.warn("other", UserWarning, stacklevel=1)
    assert capsys.readouterr().err == "warning: episode 2's answer is only in the -wal\n"


def test_a_duck_typed_demonstration_is_kept_as_a_demonstration():
    class Shown:
        trajectory = demo().trajectory
        intended = SEQ
        exact = True

    class Duck(Person):
        def demonstrate(self, env):
            return Shown()

    kept = []
    given = DurableTeacher(Duck(), lambda kind, value: kept.append(value)).demonstrate(None)
    assert isinstance(given, Demonstration) and kept == [given]
    assert given.intended == SEQ and given.exact and given.trajectory is Shown.trajectory


def test_no_demonstration_is_never_kept_and_names_the_persons_teacher():
    class Nothing(Person):
        def demonstrate(self, env):
            return "push:target_0"

    kept = []
    with pytest.raises(ContractError, match=r"^the teacher Nothing: demonstrate\(env\) must"):
        DurableTeacher(Nothing(), lambda *a: kept.append(a)).demonstrate(None)
    assert kept == []
