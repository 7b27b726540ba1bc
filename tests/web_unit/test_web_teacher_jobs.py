"""The web teacher's answers, job by job, as the learner's thread gets them.

A thread asks one question of a real :class:`~ilrl.web.teacher.WebTeacher`
on the sorting example, as the learner's loop does; the test answers it
through the teacher's jobs (what the server queues for each request) and
checks what the page gets back and what the learner gets: the proposal's
dry run, a typed sequence's check and preview, and a trajectory file read,
confirmed and executed as read or as said.
"""

from __future__ import annotations

import base64
import io
import json
import os
import stat
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

sorting = pytest.importorskip("ilrl_sorting")

from ilrl.actions import ActionSequence  # noqa: E402
from ilrl.teaching import EpisodeFrames, Frame, TeacherQuit  # noqa: E402
from ilrl.web.refusal import MAX_UPLOAD_BYTES, Refused  # noqa: E402
from ilrl.web.teacher import WebTeacher  # noqa: E402
from ilrl.web.view import GenericView  # noqa: E402

#: Kind 2 with the tote in the slide's way: the slide collides at its second step,
#: the lift sorts the item.
TASK = {"kind": 2, "item": 0.3, "tote": 0.9, "fragile": False}
SLIDE = "grasp:item slide:bin_2 retract:rest"
LIFT = "grasp:item place:bin_2 retract:rest"
WAIT = 10.0


class CameraStation(sorting.SortingEnv):
    """The sorting station with a camera: a picture of the scene, and frames of a sequence.

    Each frame is one colour per step (step ``i`` is ``10 * (i + 1)`` in
    red), so a test can tell which frames the preview shows.
    """

    def render(self) -> np.ndarray:
        image = np.zeros((6, 8, 3), dtype=np.uint8)
        image[..., 1] = np.arange(8, dtype=np.uint8)[None, :] * 30
        image[2, 3] = (255, 0, 7)
        return image

    @property
    def render_mode(self) -> str:
        return "rgb_array"

    @render_mode.setter
    def render_mode(self, value: Any) -> None:
        pass

    def render_episode(self, sequence: Any) -> EpisodeFrames:
        frames = []
        for i in range(len(sequence)):
            image = np.zeros((48, 64, 3), dtype=np.uint8)
            image[..., 0] = 10 * (i + 1)
            frames.append(Frame(image, 0.5 * i, i))
        return EpisodeFrames(tuple(frames), {}, fps=4.0)


class Asked:
    """One question of ``kind`` asked by a thread, as the learner asks it."""

    def __init__(self, kind: str, env: Any = None, **kw: Any) -> None:
        self.env = env if env is not None else sorting.SortingEnv()
        self.env.reset(seed=0, options=TASK)
        self.output = io.StringIO()
        view = GenericView(sorting.SortingSegmenter())
        self.teacher = WebTeacher(view, self.env, port=0, output=self.output, **kw)
        self.answer: Any = None
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._ask, args=(kind,), daemon=True)
        self.thread.start()
        self.q = self._question()

    def _ask(self, kind: str) -> None:
        try:
            if kind == "propose":
                self.answer = self.teacher.judge(self.env, ActionSequence.parse(SLIDE))
            else:
                self.answer = self.teacher.demonstrate(self.env)
        except TeacherQuit:
            pass
        except BaseException as error:  # the test reports it
            self.error = error

    def _question(self) -> dict[str, Any]:
        deadline = time.monotonic() + WAIT
        while time.monotonic() < deadline:
            q = self.teacher.snapshot()["question"]
            if q is not None:
                return q
            time.sleep(0.01)
        raise AssertionError(f"no question ({self.error!r})")

    def run(self, job: Any) -> Any:
        """What the page gets for ``job`` (a refusal is raised)."""
        return self.teacher.submit(job).result(WAIT)

    def taken(self) -> Any:
        """The answer the learner's thread got."""
        self.thread.join(WAIT)
        assert not self.thread.is_alive() and self.error is None, self.error
        return self.answer

    def pending(self) -> bool:
        return self.teacher.snapshot()["question"] is not None and self.thread.is_alive()

    def close(self) -> None:
        self.teacher.close()


@pytest.fixture
def ask():
    made: list[Asked] = []

    def make(kind: str, **kw: Any) -> Asked:
        made.append(Asked(kind, **kw))
        return made[-1]

    yield make
    for a in made:
        a.close()


def refused(a: Asked, job: Any) -> Refused:
    with pytest.raises(Refused) as caught:
        a.run(job)
    return caught.value


# --------------------------------------------------------------- proposals
def test_a_proposal_is_shown_with_its_dry_run(ask):
    a = ask("propose")
    q = a.q
    assert q["kind"] == "propose" and a.teacher.snapshot()["status"] == "question"
    proposal = q["proposal"]
    assert proposal["sequence"] == SLIDE
    assert [s["step"] for s in proposal["steps"]] == SLIDE.split()
    assert [s["ran"] for s in proposal["steps"]] == [True, True, False]
    assert [s["stops"] for s in proposal["steps"]] == [False, True, False]
    assert proposal["success"] is False and proposal["simulated"] is True
    assert proposal["outcome"].startswith("collided at step 2 (slide:bin_2)")
    assert proposal["reward"] == -1.0 and proposal["idle"] == 0
    assert proposal["warnings"][0] == (
        "step 2 slide:bin_2 collides during this step; the robot stops; step 3 will not run"
    )


@pytest.mark.parametrize(("approve", "what"), [(True, "approved"), (False, "rejected")])
def test_an_approval_or_a_rejection_is_taken_once(ask, approve, what):
    a = ask("propose")
    reply = a.run(a.teacher.job_judge(a.q["id"], approve))
    assert reply == {"ok": True, "summary": f"{what} {SLIDE}"}
    assert a.taken() is approve
    (waited,) = a.teacher.timings["answer"]
    assert 0 <= waited < WAIT
    again = a.teacher.job_judge(a.q["id"], not approve)
    error = refused_at_once(a, again)
    assert error.status == 409
    assert str(error) == (
        f"This question was already answered (from another tab or window): {what} {SLIDE}. "
        "Nothing was changed; the page now shows the current state."
    )


def refused_at_once(a: Asked, job: Any) -> Refused:
    """A job's refusal, whether the teacher still takes jobs or not."""
    with pytest.raises(Refused) as caught:
        job()
    return caught.value


@pytest.mark.parametrize(
    ("answer", "shown"),
    [
        ("no", "'no'"),
        (1, "1"),
        (None, "None"),
        ("x" * 38, repr("x" * 38)),  # 40 characters: shown whole
        ("x" * 39, repr("x" * 39)[:37] + "..."),  # 41: cut to 40
    ],
)
def test_an_answer_that_is_no_bool_is_refused_before_it_is_queued(ask, answer, shown):
    a = ask("propose")
    with pytest.raises(Refused) as caught:
        a.teacher.job_judge(a.q["id"], answer)
    assert str(caught.value) == (
        f"an answer to a proposal is approve (true) or reject (false), not {shown}; reload the page"
    )
    assert caught.value.status == 400 and a.pending()


def test_a_proposals_answer_to_a_demonstration_is_refused(ask):
    a = ask("demonstrate")
    error = refused(a, a.teacher.job_judge(a.q["id"], True))
    assert error.status == 409
    assert str(error) == "this question asks for 'demonstrate', not this answer"
    assert a.pending()


# ----------------------------------------------------- check and preview
def test_check_is_the_dry_run_of_the_typed_sequence_and_takes_nothing(ask):
    a = ask("demonstrate")
    reply = a.run(a.teacher.job_check(a.q["id"], LIFT))
    dry = reply["dry_run"]
    assert list(reply) == ["dry_run"]
    assert dry["sequence"] == LIFT and dry["success"] is True and dry["warnings"] == []
    assert [s["stops"] for s in dry["steps"]] == [False, False, False]
    assert a.pending() and a.teacher.timings["answer"] == []
    slide = a.run(a.teacher.job_check(a.q["id"], SLIDE))["dry_run"]
    assert slide["success"] is False and len(slide["warnings"]) == 2


def test_check_refuses_what_is_no_sequence_by_the_tasks_words(ask):
    a = ask("propose")
    error = refused(a, a.teacher.job_check(a.q["id"], "grasp:moon"))
    assert str(error).startswith(
        "Not a valid sequence: step 1 (grasp:moon) has unknown reference point 'moon'"
    )
    error = refused(a, a.teacher.job_check(a.q["id"], 3))
    assert str(error) == "give the demonstration as text, e.g. grasp:item retract:rest"
    assert error.status == 400 and a.pending()


def test_a_preview_is_the_envs_frames_captioned_and_kept_by_name(ask):
    a = ask("demonstrate", env=CameraStation())
    reply = a.run(a.teacher.job_preview(a.q["id"], LIFT))
    assert reply["dry_run"]["sequence"] == LIFT and reply["dry_run"]["success"] is True
    assert reply["frames"] == 3
    name = reply["animation"]
    assert name.startswith(f"preview-{a.q['id']}-") and name.endswith(".gif")
    media, data = a.teacher.image(name)
    assert media == "image/gif" and data.startswith(b"GIF8")
    import imageio.v3 as iio

    frames = iio.imread(data, index=None)
    assert frames.shape[0] == 3
    # The three steps' frames, in order, above their caption band.
    assert [int(f[0, 0, 0]) for f in frames] == [10, 20, 30]
    second = a.run(a.teacher.job_preview(a.q["id"], SLIDE))["animation"]
    assert second != name and a.teacher.image(second) is not None
    assert a.pending()


def test_a_preview_of_a_station_that_draws_nothing_says_so(ask):
    a = ask("demonstrate")
    error = refused(a, a.teacher.job_preview(a.q["id"], LIFT))
    assert str(error) == (
        "SortingEnv draws no episodes (it has no render_episode(sequence)), so there is no "
        "preview; Check lists what each step will do"
    )
    assert error.status == 400
    error = refused(a, a.teacher.job_preview(a.q["id"], "jump:item"))
    assert str(error).startswith("Not a valid sequence: step 1 (jump:item)")


def test_the_scene_picture_is_kept_as_a_png_of_the_envs_pixels(ask):
    import imageio.v3 as iio

    a = ask("demonstrate", env=CameraStation())
    scene = a.q["scene"]
    assert scene["url"] == f"scene-{a.q['id']}.png"
    assert (scene["width"], scene["height"]) == (8, 6)
    media, data = a.teacher.image(scene["url"])
    assert media == "image/png"
    assert np.array_equal(iio.imread(data, extension=".png"), CameraStation().render())


def test_a_station_without_a_picture_has_none(ask):
    a = ask("demonstrate")
    scene = a.q["scene"]
    assert scene["url"] is None and (scene["width"], scene["height"]) == (0, 0)


def test_the_last_two_scenes_and_the_last_eight_animations_are_kept(ask):
    a = ask("propose")
    t = a.teacher
    before = set(t.images)
    for i in range(4):
        t._keep(f"scene-x{i}.png", "image/png", b"s%d" % i)
    for i in range(10):
        t._keep(f"preview-y{i}.gif", "image/gif", b"p%d" % i)
    kept = [k for k in t.images if k not in before]
    assert [k for k in kept if k.startswith("scene-x")] == ["scene-x2.png", "scene-x3.png"]
    assert [k for k in kept if k.startswith("preview-")] == [
        f"preview-y{i}.gif" for i in range(2, 10)
    ]
    assert t.image("preview-y9.gif") == ("image/gif", b"p9")
    assert t.image("preview-y1.gif") is None and t.image("scene-x1.png") is None


# ---------------------------------------------------------- uploads
def saved(tmp_path: Path, sequence: str | None, *, intended: str | None = None) -> str:
    """A demonstration file of the station performing ``sequence``, as base64."""
    from ilrl.demonstrations import Demonstration, save_demonstration

    env = sorting.SortingEnv()
    env.reset(seed=0, options=TASK)
    trajectory = env.simulate(ActionSequence.parse(sequence))["trajectory"]
    stated = None if intended is None else ActionSequence.parse(intended)
    path = save_demonstration(tmp_path / "d.npz", Demonstration(trajectory, stated, {"by": "me"}))
    return base64.b64encode(path.read_bytes()).decode()


def segmented(data: str) -> str:
    import tempfile

    from ilrl.demonstrations import load_demonstration

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "f.npz")
        Path(path).write_bytes(base64.b64decode(data))
        return str(sorting.SortingSegmenter().segment(load_demonstration(path).trajectory))


def test_a_file_read_as_what_it_shows_is_the_demonstration(ask, tmp_path):
    a = ask("demonstrate")
    data = saved(tmp_path, LIFT)
    assert segmented(data) == LIFT
    reply = a.run(a.teacher.job_upload(a.q["id"], "lift.npz", data, "", None))
    assert reply == {"ok": True, "summary": f"trajectory lift.npz, read as {LIFT}"}
    demo = a.taken()
    assert demo.intended is None and not demo.exact
    assert demo.metadata["file"] == "lift.npz" and demo.metadata["by"] == "me"
    assert demo.metadata["segmented"] == LIFT and "chosen" not in demo.metadata
    assert len(a.teacher.timings["answer"]) == 1


def test_a_file_said_to_show_what_it_shows_is_taken_with_what_was_said(ask, tmp_path):
    a = ask("demonstrate")
    reply = a.run(a.teacher.job_upload(a.q["id"], "lift.npz", saved(tmp_path, LIFT), LIFT, None))
    assert reply["summary"] == f"trajectory lift.npz, read as {LIFT}"
    demo = a.taken()
    assert str(demo.intended) == LIFT and not demo.exact


def test_what_the_file_says_it_shows_stands_when_the_person_says_nothing(ask, tmp_path):
    a = ask("demonstrate")
    data = saved(tmp_path, LIFT, intended=SLIDE)
    reply = a.run(a.teacher.job_upload(a.q["id"], "f.npz", data, "  ", None))
    assert reply == {"mismatch": True, "segmented": LIFT, "said": SLIDE}
    assert a.pending()


def test_a_mismatch_is_shown_until_the_person_chooses(ask, tmp_path):
    a = ask("demonstrate")
    data = saved(tmp_path, LIFT)
    for choice in (None, "", "both"):
        reply = a.run(a.teacher.job_upload(a.q["id"], None, data, SLIDE, choice))
        assert reply == {"mismatch": True, "segmented": LIFT, "said": SLIDE}
    assert a.pending() and a.teacher.timings["answer"] == []


def test_executed_as_read_the_segmentation_runs_and_the_statement_is_kept(ask, tmp_path):
    a = ask("demonstrate")
    data = saved(tmp_path, LIFT)
    reply = a.run(a.teacher.job_upload(a.q["id"], "f.npz", data, SLIDE, "segmented"))
    # The lift that runs has no warnings: no confirmation is asked.
    assert reply == {"ok": True, "summary": f"trajectory f.npz: executed as read, {LIFT}"}
    demo = a.taken()
    assert str(demo.intended) == SLIDE and not demo.exact
    assert demo.metadata["chosen"] == "segmented" and demo.metadata["file"] == "f.npz"


def test_executed_as_said_a_colliding_sequence_is_confirmed_first(ask, tmp_path):
    a = ask("demonstrate")
    data = saved(tmp_path, LIFT)
    reply = a.run(a.teacher.job_upload(a.q["id"], "f.npz", data, SLIDE, "said"))
    assert reply["needs_confirmation"] is True and reply["confirm"] == f"said {SLIDE}"
    assert reply["dry_run"]["sequence"] == SLIDE and reply["dry_run"]["warnings"]
    for wrong in (None, True, f"said {LIFT}", f"segmented {SLIDE}", SLIDE):
        again = a.run(a.teacher.job_upload(a.q["id"], "f.npz", data, SLIDE, "said", wrong))
        assert again["needs_confirmation"] is True
    assert a.pending()
    reply = a.run(a.teacher.job_upload(a.q["id"], "f.npz", data, SLIDE, "said", f"said {SLIDE}"))
    assert reply == {"ok": True, "summary": f"trajectory f.npz: executed as said, {SLIDE}"}
    demo = a.taken()
    assert str(demo.intended) == SLIDE and demo.exact
    assert demo.metadata["chosen"] == "said" and demo.metadata["file"] == "f.npz"


def test_a_file_read_as_a_colliding_sequence_is_confirmed_as_read(ask, tmp_path):
    a = ask("demonstrate")
    data = saved(tmp_path, SLIDE)
    read = segmented(data)
    reply = a.run(a.teacher.job_upload(a.q["id"], "s.npz", data, None, None))
    assert reply["needs_confirmation"] is True and reply["confirm"] == f"read {read}"
    assert reply["dry_run"]["sequence"] == read
    reply = a.run(a.teacher.job_upload(a.q["id"], "s.npz", data, None, None, f"read {read}"))
    assert reply == {"ok": True, "summary": f"trajectory s.npz, read as {read}"}
    assert a.taken().intended is None


@pytest.mark.parametrize("data", [None, "", 7, b"abc"])
def test_no_file_is_refused_naming_it(ask, data):
    a = ask("demonstrate")
    error = refused(a, a.teacher.job_upload(a.q["id"], "x.npz", data, None, None))
    assert str(error) == "x.npz: the file is empty or missing; choose a trajectory file"
    error = refused(a, a.teacher.job_upload(a.q["id"], "", data, None, None))
    assert str(error) == "the file: the file is empty or missing; choose a trajectory file"
    error = refused(a, a.teacher.job_upload(a.q["id"], 5, data, None, None))
    assert str(error).startswith("the file: ") and a.pending()


def test_the_upload_limit_is_the_base64_of_32_mib(ask):
    a = ask("demonstrate")
    limit = MAX_UPLOAD_BYTES * 4 // 3 + 4
    over = refused(a, a.teacher.job_upload(a.q["id"], "big.npz", "A" * (limit + 1), None, None))
    assert str(over) == "big.npz: larger than 32 MiB; not a trajectory of this task"
    # At the limit it is decoded (and this one is no base64 of a whole file).
    at = refused(a, a.teacher.job_upload(a.q["id"], "big.npz", "A" * limit, None, None))
    assert str(at) == "big.npz: the upload is damaged; choose the file again"


@pytest.mark.parametrize("data", ["not base64!", "QUJDR", "QUJ"])
def test_damaged_base64_is_refused(ask, data):
    a = ask("demonstrate")
    error = refused(a, a.teacher.job_upload(a.q["id"], "d.npz", data, None, None))
    assert str(error) == "d.npz: the upload is damaged; choose the file again"


def test_a_file_is_judged_by_its_headers_before_it_is_read(ask):
    a = ask("demonstrate")
    data = base64.b64encode(b"\x00" * 64).decode()
    error = refused(a, a.teacher.job_upload(a.q["id"], "zeros.bin", data, None, None))
    assert str(error).startswith("zeros.bin is no usable trajectory: it is not an .npz file")


def test_an_npz_that_is_no_trajectory_is_named_by_its_label_not_the_temporary_path(ask):
    a = ask("demonstrate")
    buffer = io.BytesIO()
    np.savez(buffer, numbers=np.arange(3))
    data = base64.b64encode(buffer.getvalue()).decode()
    error = refused(a, a.teacher.job_upload(a.q["id"], "mine.npz", data, None, None))
    message = str(error)
    assert message.startswith("mine.npz is no usable trajectory: mine.npz")
    assert "ilrl-upload-" not in message and "upload.npz" not in message
    assert a.pending()


def test_a_motion_read_as_no_sequence_is_named_by_its_label_not_the_temporary_file(ask, tmp_path):
    from ilrl.demonstrations import Demonstration, save_demonstration
    from ilrl.motion import Trajectory

    a = ask("demonstrate")
    # The hand standing still for two samples: a trajectory, but no sequence of the task.
    still = Trajectory(t=np.array([0.0, 0.1]), hand=np.zeros((2, 3)), gripper=np.zeros(2, bool))
    path = save_demonstration(tmp_path / "d.npz", Demonstration(still, None, {}))
    data = base64.b64encode(path.read_bytes()).decode()
    error = refused(a, a.teacher.job_upload(a.q["id"], "still.npz", data, None, None))
    message = str(error)
    assert message.startswith("still.npz is no usable trajectory: still.npz")
    assert "upload.npz" not in message and "ilrl-upload-" not in message
    assert a.pending()


def test_what_the_person_says_is_checked_as_typed_text(ask, tmp_path):
    a = ask("demonstrate")
    data = saved(tmp_path, LIFT)
    error = refused(a, a.teacher.job_upload(a.q["id"], "f.npz", data, "grasp:moon", "said"))
    assert str(error).startswith("Not a valid sequence: step 1 (grasp:moon)")


def test_an_upload_to_a_proposal_is_refused(ask, tmp_path):
    a = ask("propose")
    error = refused(a, a.teacher.job_upload(a.q["id"], "f.npz", saved(tmp_path, LIFT), None, None))
    assert str(error) == "this question asks for 'propose', not this answer"


# ------------------------------------------------------------ address
def test_the_address_is_kept_for_this_user_only_and_taken_again(tmp_path):
    address = tmp_path / "console.json"
    out = io.StringIO()
    first = WebTeacher(GenericView(), None, port=0, output=out, address=address)
    try:
        port, token = first.server.port, first.server.token
        assert address.read_text() == json.dumps({"port": port, "token": token}) + "\n"
        assert stat.S_IMODE(address.stat().st_mode) == 0o600
        assert out.getvalue() == f"Teach in the browser: {first.url}\n"
    finally:
        first.close()
    again = WebTeacher(GenericView(), None, port=0, output=io.StringIO(), address=address)
    try:
        assert again.server.token == token
    finally:
        again.close()


def test_an_address_that_cannot_be_written_stops_nothing(tmp_path):
    address = tmp_path / "no such folder" / "console.json"
    teacher = WebTeacher(GenericView(), None, port=0, output=io.StringIO(), address=address)
    try:
        assert teacher.server.port > 0 and not address.exists()
    finally:
        teacher.close()
