"""What the web teacher's earlier tests left open (:mod:`ilrl.web.teacher`).

The example step a refusal shows for a comma-separated example, the
committed episode's animation captioned with its outcome, the page's
version after a mark, the reply of an autonomous sequence put off by a
mark, the answer times kept for Go/Stop and for a typed demonstration, and
the temporary folder an upload is read from, each on a real
:class:`~ilrl.web.teacher.WebTeacher` of the sorting example.
"""

from __future__ import annotations

import base64
import io
import os
import tempfile
import threading
import time
from typing import Any

import pytest

sorting = pytest.importorskip("ilrl_sorting")

from test_web_asking import learner as learner  # noqa: E402  (the fixture)
from test_web_teacher_jobs import LIFT, SLIDE, TASK, WAIT, CameraStation  # noqa: E402
from test_web_teacher_jobs import ask as ask  # noqa: E402  (the fixture)
from test_web_teacher_state import _ask as _demonstrate  # noqa: E402
from test_web_teacher_state import _question, episode  # noqa: E402

from ilrl.actions import ActionSequence  # noqa: E402
from ilrl.learner import EpisodeOutcome  # noqa: E402
from ilrl.teaching import Permission, Vocabulary  # noqa: E402
from ilrl.web.teacher import WebTeacher, check_steps  # noqa: E402
from ilrl.web.view import GenericView  # noqa: E402

PRIMITIVES = {"grasp": "take", "place": "put", "retract": "back off"}
REFERENCES = {"item": "the item", "bin_2": "bin 2", "rest": "rest pose"}


# ------------------------------------------------------ the example step
@pytest.mark.parametrize("example", ["place:bin_2,retract:rest", "place:bin_2, retract:rest"])
def test_a_comma_separated_example_gives_its_first_step(example):
    """Commas separate the example's steps as they do a typed sequence's.

    The refusal's example is the example's first step, ``place:bin_2``, not
    the first primitive and reference point (``grasp:item``) nor a later step.
    """
    vocabulary = Vocabulary(PRIMITIVES, REFERENCES, example)
    with pytest.raises(ValueError) as caught:
        check_steps("place", vocabulary)
    assert str(caught.value) == (
        "step 1 (place) is malformed: write a step as primitive:reference, e.g. place:bin_2"
    )


# ------------------------------------------------- the episode's picture
def test_the_episodes_animation_is_captioned_with_its_steps_and_outcome(ask):
    """The committed episode's GIF is its frames captioned step by step, the outcome last.

    The expectation is built from the station's own frames of the executed
    sequence and the outcome in words; a caption of ``"done"`` (no outcome)
    or of the outcome's letters as steps is another GIF.
    """
    from ilrl.animation import animation_bytes, caption_frames

    a = ask("propose", env=CameraStation())
    t = a.teacher
    ep = episode(7, "act", reward=0.25)
    t.on_outcome(EpisodeOutcome(ep, None, {"success": True, "reward": 0.25}))
    text = "success: the task is solved (reward +0.250)"
    assert t.snapshot()["last"]["outcome"] == text
    media, data = t.image("episode-7.gif")
    rendering = CameraStation().render_episode(ActionSequence.parse(LIFT))
    expected = animation_bytes(caption_frames(rendering, ActionSequence.parse(LIFT), text), 4.0)
    assert media == "image/gif" and data == expected
    unlabelled = animation_bytes(caption_frames(rendering, ActionSequence.parse(LIFT)), 4.0)
    assert unlabelled != expected  # the outcome's caption shows in the GIF


# ------------------------------------------------------------- the marks
def test_a_mark_moves_the_pages_version_on_by_one(make_teacher):
    """A mark is one change of the page's state: the version goes on by one from where it was."""
    t = make_teacher(history=[episode(2, "act")])
    t.set_step_through(True)
    t.set_step_through(False)
    version = t.version
    assert version >= 2
    t.mark_wrong(2)
    assert t.version == version + 1 and t.snapshot()["version"] == version + 1


def test_an_autonomous_sequence_put_off_by_a_mark_replies_ok(make_teacher):
    """The put-off job answers the waiting Go or Stop with LATER, and its reply says it is ok."""
    t = make_teacher(history=[episode(5, "act")], step_through=True)
    env = sorting.SortingEnv()
    env.reset(seed=0, options=TASK)
    got: list[Any] = []
    thread = threading.Thread(
        target=lambda: got.append(t.permit(env, ActionSequence.parse(LIFT))), daemon=True
    )
    thread.start()
    q = _question(t)
    assert q["kind"] == "act"
    with t._lock:  # a mark the learner has not taken, as mark_wrong leaves it
        t.marks.append(5)
    reply = t.submit(t._job_later()).result(WAIT)
    assert reply == {"ok": True, "summary": "put off: episode 5 was marked wrong first"}
    thread.join(WAIT)
    assert got == [Permission.LATER]


# ------------------------------------------------------ the answer times
def test_go_or_stop_keeps_the_seconds_since_the_question(learner):
    """Go's answer time is seconds from the question to the answer: at least 0, under the wait."""
    m = learner(lambda t, env: t.permit(env, ActionSequence.parse(SLIDE)), step_through=True)
    q = m.question()
    before = time.time()
    assert m.answer(m.teacher.job_permit(q["id"], True))["summary"] == f"let run {SLIDE}"
    (waited,) = m.teacher.timings["answer"]
    assert isinstance(waited, float)
    assert 0 <= waited <= time.time() - q["asked_at"] and waited >= before - q["asked_at"]


def test_a_typed_demonstration_keeps_the_seconds_since_the_question(ask):
    """A demonstration's answer time is seconds from the question to the answer."""
    a = ask("demonstrate")
    before = time.time()
    reply = a.run(a.teacher.job_demonstrate(a.q["id"], LIFT, None))
    assert reply == {"ok": True, "summary": f"demonstrated {LIFT}"}
    (waited,) = a.teacher.timings["answer"]
    assert isinstance(waited, float)
    assert before - a.q["asked_at"] <= waited <= time.time() - a.q["asked_at"] < WAIT


# ------------------------------------------------------------- an upload
class Watching(GenericView):
    """The sorting view, noting where each file it reads lies and what is beside it."""

    def __init__(self) -> None:
        super().__init__(sorting.SortingSegmenter())
        self.seen: list[tuple[str, list[str]]] = []

    def read_file(self, env: Any, path: str) -> Any:
        self.seen.append((path, os.listdir(os.path.dirname(path))))
        return super().read_file(env, path)


def test_an_upload_is_read_from_a_fresh_ilrl_folder_that_goes_afterwards(tmp_path):
    """The upload lies alone in a new folder of the system's temporary folder.

    Its name starts ``ilrl-upload-`` (whose it is, should a crash leave it),
    and it is gone once the file is read.
    """
    from ilrl.demonstrations import Demonstration, save_demonstration

    env = sorting.SortingEnv()
    env.reset(seed=0, options=TASK)
    trajectory = env.simulate(ActionSequence.parse(LIFT))["trajectory"]
    saved = save_demonstration(tmp_path / "d.npz", Demonstration(trajectory, None, {}))
    data = base64.b64encode(saved.read_bytes()).decode()
    view = Watching()
    t = WebTeacher(view, env, port=0, output=io.StringIO())
    got: list[Any] = []
    thread = threading.Thread(target=lambda: got.append(_demonstrate(t, env)), daemon=True)
    thread.start()
    try:
        q = _question(t)
        reply = t.submit(t.job_upload(q["id"], "d.npz", data, None, None)).result(WAIT)
        assert reply == {"ok": True, "summary": f"trajectory d.npz, read as {LIFT}"}
    finally:
        t.server.stop()
        thread.join(WAIT)
    ((path, beside),) = view.seen
    folder = os.path.dirname(path)
    assert os.path.dirname(folder) == tempfile.gettempdir()
    assert os.path.basename(folder).startswith("ilrl-upload-")
    assert beside == [os.path.basename(path)]
    assert not os.path.exists(folder)
    (demo,) = got
    assert demo.intended is None and demo.metadata["file"] == "d.npz"  # read, as said nothing


# -------------------------------------------------------------- helpers
@pytest.fixture
def make_teacher():
    made: list[WebTeacher] = []

    def build(**kw: Any) -> WebTeacher:
        made.append(WebTeacher(GenericView(), None, port=0, output=io.StringIO(), **kw))
        return made[-1]

    yield build
    for t in made:
        t.server.stop()
