"""Check and preview while an autonomous sequence waits for Go or Stop, and what a preview shows.

A person stepping through autonomous episodes may try other sequences
before answering: check and preview are answers to every kind of question.
A preview is the env's frames with the step being run and, on the last
frame, the dry run's outcome captioned in, as
:func:`ilrl.animation.caption_frames` draws them.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
import pytest

sorting = pytest.importorskip("ilrl_sorting")

from test_web_teacher_jobs import LIFT, SLIDE, TASK, WAIT, CameraStation  # noqa: E402
from test_web_teacher_jobs import ask as ask  # noqa: E402  (the fixture)

from ilrl.actions import ActionSequence  # noqa: E402
from ilrl.animation import animation_bytes, caption_frames  # noqa: E402
from ilrl.teaching import Permission, TeacherQuit  # noqa: E402
from ilrl.web.view import GenericView  # noqa: E402


class Stepping:
    """A web teacher stepping through: the learner's thread waits for Go or Stop on LIFT."""

    def __init__(self) -> None:
        import io

        from ilrl.web.teacher import WebTeacher

        self.env = CameraStation()
        self.env.reset(seed=0, options=TASK)
        self.teacher = WebTeacher(
            GenericView(sorting.SortingSegmenter()),
            self.env,
            port=0,
            output=io.StringIO(),
            step_through=True,
        )
        self.got: list[Any] = []
        threading.Thread(target=self._permit, daemon=True).start()
        deadline = time.monotonic() + WAIT
        while (q := self.teacher.snapshot()["question"]) is None:
            assert time.monotonic() < deadline, "no question"
            time.sleep(0.01)
        self.q = q

    def _permit(self) -> None:
        try:
            self.got.append(self.teacher.permit(self.env, ActionSequence.parse(LIFT)))
        except TeacherQuit:
            pass

    def run(self, job: Any) -> Any:
        return self.teacher.submit(job).result(WAIT)


@pytest.fixture
def stepping():
    made: list[Stepping] = []

    def make() -> Stepping:
        made.append(Stepping())
        return made[-1]

    yield make
    for s in made:
        s.teacher.close()


def test_check_and_preview_answer_an_autonomous_sequence_waiting_for_go(stepping):
    s = stepping()
    assert s.q["kind"] == "act"
    dry = s.run(s.teacher.job_check(s.q["id"], SLIDE))["dry_run"]
    assert dry["sequence"] == SLIDE and not dry["success"]
    reply = s.run(s.teacher.job_preview(s.q["id"], SLIDE))
    assert reply["frames"] == 3 and reply["animation"].startswith(f"preview-{s.q['id']}-")
    # Neither is an answer: Go or Stop is still awaited.
    assert s.teacher.snapshot()["question"]["id"] == s.q["id"] and s.got == []
    assert s.run(s.teacher.job_permit(s.q["id"], True))["summary"] == f"let run {LIFT}"
    deadline = time.monotonic() + WAIT
    while not s.got and time.monotonic() < deadline:
        time.sleep(0.01)
    assert s.got == [Permission.GO]


@pytest.mark.parametrize("text", [LIFT, SLIDE])
def test_a_preview_is_the_frames_captioned_with_each_step_and_the_outcome(ask, text):
    a = ask("demonstrate", env=CameraStation())
    name = a.run(a.teacher.job_preview(a.q["id"], text))["animation"]
    media, data = a.teacher.image(name)
    assert media == "image/gif"
    sequence = ActionSequence.parse(text)
    view = GenericView()
    rendering = view.render_episode(a.env, sequence)
    outcome = view.dry_run(a.env, sequence).outcome
    expected = caption_frames(rendering, sequence, outcome)
    assert data == animation_bytes(expected, rendering.fps)
    # Not the caption without the outcome ("done"), nor without the steps.
    assert data != animation_bytes(caption_frames(rendering, sequence), rendering.fps)
    assert not np.array_equal(expected[-1], caption_frames(rendering, sequence)[-1])
