"""Each of the teacher protocol's questions, asked and answered once (:mod:`ilrl.web.teacher`).

The learner's side runs in a thread; a failure there ends the test at once
(it does not wait for a question that will never come), and the console is
stopped without the pause that ``close`` leaves for open pages.
"""

from __future__ import annotations

import io
import threading
import time
from typing import Any

import pytest

sorting = pytest.importorskip("ilrl_sorting")

from ilrl.actions import ActionSequence  # noqa: E402
from ilrl.teaching import Permission, TeacherQuit  # noqa: E402
from ilrl.web.teacher import WebTeacher  # noqa: E402
from ilrl.web.view import GenericView  # noqa: E402

TASK = {"kind": 2, "item": 0.3, "tote": 0.9, "fragile": False}
SLIDE = "grasp:item slide:bin_2 retract:rest"
LIFT = "grasp:item place:bin_2 retract:rest"
WAIT = 10.0


class Learner:
    """Asks ``ask(teacher, env)`` in a thread; what it got, or what it raised."""

    def __init__(self, ask: Any, **kw: Any) -> None:
        self.env = sorting.SortingEnv()
        self.env.reset(seed=0, options=TASK)
        view = GenericView(sorting.SortingSegmenter())
        self.teacher = WebTeacher(view, self.env, port=0, output=io.StringIO(), **kw)
        self.got: list[Any] = []
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, args=(ask,), daemon=True)
        self.thread.start()

    def _run(self, ask: Any) -> None:
        try:
            self.got.append(ask(self.teacher, self.env))
        except TeacherQuit:
            pass
        except BaseException as error:  # reported by the test
            self.error = error

    def question(self) -> dict[str, Any]:
        deadline = time.monotonic() + WAIT
        while time.monotonic() < deadline:
            assert self.error is None, repr(self.error)
            q = self.teacher.snapshot()["question"]
            if q is not None:
                return q
            assert self.thread.is_alive(), f"asked nothing, got {self.got}"
            time.sleep(0.005)
        raise AssertionError("no question")

    def answer(self, job: Any) -> Any:
        reply = self.teacher.submit(job).result(WAIT)
        self.thread.join(WAIT)
        assert self.error is None, repr(self.error)
        return reply

    def stop(self) -> None:
        self.teacher.server.stop()
        self.thread.join(WAIT)


@pytest.fixture
def learner():
    made: list[Learner] = []

    def make(ask: Any, **kw: Any) -> Learner:
        made.append(Learner(ask, **kw))
        return made[-1]

    yield make
    for m in made:
        m.stop()


def test_judge_asks_for_the_proposal_and_returns_the_answer(learner):
    m = learner(lambda t, env: t.judge(env, ActionSequence.parse(LIFT)))
    q = m.question()
    assert q["kind"] == "propose" and q["proposal"]["sequence"] == LIFT
    assert q["proposal"]["success"] is True and q["proposal"]["warnings"] == []
    assert q["id"].startswith("q1-") and q["scene"]["url"] is None
    assert m.answer(m.teacher.job_judge(q["id"], False))["summary"] == f"rejected {LIFT}"
    assert m.got == [False]


def test_demonstrate_asks_for_a_demonstration_and_returns_it(learner):
    m = learner(lambda t, env: t.demonstrate(env))
    q = m.question()
    assert q["kind"] == "demonstrate" and "proposal" not in q
    assert m.teacher.snapshot()["vocabulary"]["example"] == "grasp:item retract:rest"
    reply = m.answer(m.teacher.job_demonstrate(q["id"], LIFT, None))
    assert reply == {"ok": True, "summary": f"demonstrated {LIFT}"}
    (demo,) = m.got
    assert str(demo.intended) == LIFT and demo.exact


def test_permit_asks_while_stepping_through_and_returns_go(learner):
    m = learner(lambda t, env: t.permit(env, ActionSequence.parse(SLIDE)), step_through=True)
    q = m.question()
    assert q["kind"] == "act" and q["proposal"]["sequence"] == SLIDE
    assert len(q["proposal"]["warnings"]) == 2
    assert m.answer(m.teacher.job_permit(q["id"], True))["summary"] == f"let run {SLIDE}"
    assert m.got == [Permission.GO]


def test_after_the_answer_the_robot_works_and_takes_no_jobs(learner):
    m = learner(lambda t, env: t.judge(env, ActionSequence.parse(LIFT)))
    q = m.question()
    m.answer(m.teacher.job_judge(q["id"], True))
    s = m.teacher.snapshot()
    assert s["status"] == "working" and s["question"] is None
    assert s["working"] == f"Answer taken (approved {LIFT}). The robot works."
    assert m.teacher._serving is False and m.teacher._env is None
    assert m.teacher.answered == {q["id"]: f"approved {LIFT}"}
