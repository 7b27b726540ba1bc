"""What the web teacher shows and keeps between questions (:mod:`ilrl.web.teacher`).

The page's state (the counts, the last episode, the question and why it is
asked), the marks "that was wrong" and what becomes of them, stepping
through autonomous episodes, the end of the run, and the console's kept
address, each on a real :class:`~ilrl.web.teacher.WebTeacher` of the
sorting example.
"""

from __future__ import annotations

import io
import json
import threading
import time
from typing import Any

import pytest

sorting = pytest.importorskip("ilrl_sorting")

from test_web_teacher_jobs import LIFT, SLIDE, TASK, WAIT, CameraStation  # noqa: E402
from test_web_teacher_jobs import ask as ask  # noqa: E402  (the fixture)

from ilrl.actions import ActionSequence  # noqa: E402
from ilrl.decision import Decision  # noqa: E402
from ilrl.learner import EpisodeOutcome  # noqa: E402
from ilrl.records import Episode  # noqa: E402
from ilrl.teaching import Permission, Question, TeacherQuit  # noqa: E402
from ilrl.web.refusal import Refused  # noqa: E402
from ilrl.web.teacher import WebTeacher  # noqa: E402
from ilrl.web.view import GenericView  # noqa: E402

NOT_PENDING = (
    "This question is no longer pending; nothing was changed. The page now shows the current state."
)


def episode(
    n: int,
    decision: str,
    approved: bool | None = None,
    *,
    success: bool = True,
    reward: float = 1.0,
    collision: bool = False,
    corrects: int | None = None,
) -> Episode:
    seq = ActionSequence.parse(LIFT)
    proposal = seq if decision == "propose" or approved is False else None
    metrics = {"collision": collision} if collision else {}
    return Episode(
        n, (0.0,), decision, approved, proposal, seq, reward, success, None, 1.0, metrics, corrects
    )


def teacher(**kw: Any) -> WebTeacher:
    return WebTeacher(GenericView(), None, port=0, output=kw.pop("output", io.StringIO()), **kw)


@pytest.fixture
def make():
    made: list[WebTeacher] = []

    def build(**kw: Any) -> WebTeacher:
        made.append(teacher(**kw))
        return made[-1]

    yield build
    for t in made:
        t.close()


# ------------------------------------------------------------- the state
def test_a_new_console_shows_nothing_yet(make):
    t = make(title="my run")
    s = t.snapshot()
    assert s == {
        "version": s["version"],
        "title": "my run",
        "status": "starting",
        "working": "The robot is getting ready.",
        "question": None,
        "last": None,
        "vocabulary": None,
        "counts": {
            "episodes": 0,
            "asked": 0,
            "demonstrations": 0,
            "accepted": 0,
            "rejected": 0,
            "autonomous": 0,
            "stopped": 0,
            "marked_wrong": 0,
            "failures": 0,
            "collisions": 0,
            "mean_reward": None,
        },
        "figure": "figure-0.png",
        "step_through": False,
        "marks": [],
        "marked": [],
    }
    assert t.paced_by_a_person is True and t.timings == {"animation": [], "answer": []}


def test_the_default_title(make):
    assert make().snapshot()["title"] == "ilrl teaching console"


def test_the_counts_of_a_resumed_runs_history(make):
    history = [
        episode(1, "demonstrate", reward=2.0),
        episode(2, "propose", True, reward=1.0),
        episode(3, "propose", False, success=False, reward=-1.0, collision=True),
        episode(4, "act", reward=0.5),
        episode(5, "act", False, reward=0.5),
        episode(6, "act", False, reward=3.0, corrects=4),
    ]
    t = make(history=history)
    counts = t.snapshot()["counts"]
    assert counts == {
        "episodes": 6,
        "asked": 5,
        "demonstrations": 4,
        "accepted": 1,
        "rejected": 1,
        "autonomous": 1,
        "stopped": 1,
        "marked_wrong": 1,
        "failures": 1,
        "collisions": 1,
        "mean_reward": pytest.approx(6.0 / 6),
    }
    assert t.snapshot()["figure"] == "figure-6.png"
    # Episode 4 is corrected by a stored episode: it counts as marked, and cannot be again.
    assert t.snapshot()["marked"] == [4]
    with pytest.raises(Refused, match="episode 4 is already marked wrong; nothing was changed"):
        t.mark_wrong(4)
    assert t.episodes_copy() == history and t.episodes_copy() is not t.episodes


def test_a_committed_episode_is_shown_with_its_animation(ask):
    a = ask("propose", env=CameraStation())
    t = a.teacher
    ep = episode(7, "act", reward=0.25)
    info = {"success": True, "reward": 0.25}
    version = t.version
    t.on_outcome(EpisodeOutcome(ep, None, info))
    s = t.snapshot()
    assert s["last"] == {
        "episode": 7,
        "decision": "autonomous",
        "executed": LIFT,
        "outcome": "success: the task is solved (reward +0.250)",
        "success": True,
        "reward": 0.25,
        "animation": "episode-7.gif",
        "markable": True,
        "corrects": None,
    }
    assert s["status"] == "working" and s["question"] is None
    assert s["working"] == "Episode 7 is committed. The robot goes on."
    assert s["version"] == version + 2 and t.episodes_copy() == [ep]
    media, data = t.image("episode-7.gif")
    assert media == "image/gif" and data.startswith(b"GIF8")
    (took,) = t.timings["animation"]
    assert 0 <= took < WAIT


def test_an_episode_that_cannot_be_drawn_is_shown_without_animation(make):
    t = make()
    env = sorting.SortingEnv()
    env.reset(seed=0, options=TASK)
    t.env = env
    ep = episode(2, "act", False, success=False, reward=-1.0, corrects=1)
    t.on_outcome(EpisodeOutcome(ep, None, {"collision": True, "reason": "hit the tote"}))
    last = t.snapshot()["last"]
    assert last["animation"] is None and last["decision"] == "marked wrong"
    assert last["outcome"] == "collided: hit the tote; the robot stopped"
    assert last["markable"] is False and last["corrects"] == 1 and last["success"] is False
    assert last["reward"] == -1.0 and isinstance(last["reward"], float)
    assert len(t.timings["animation"]) == 1


def test_the_question_says_why_it_is_asked():
    env = CameraStation()
    env.reset(seed=0, options=TASK)
    t = teacher()
    try:
        t.on_question(
            Question(
                3,
                Decision.DEMONSTRATE,
                "you rejected it",
                "rejected",
                0.4,
                0.5,
                ActionSequence.parse(SLIDE),
                "score 0.4 < 0.5",
            )
        )
        answers: list[Any] = []
        thread = threading.Thread(target=lambda: answers.append(_ask(t, env)), daemon=True)
        thread.start()
        q = _question(t)
        assert q["episode"] == 3 and q["kind"] == "demonstrate"
        assert q["reason"] == "you rejected it" and q["cause"] == "rejected"
        assert q["details"] == "score 0.4 < 0.5"
        assert q["score"] == 0.4 and q["theta"] == 0.5 and q["rejected"] == SLIDE
        assert q["task"] == GenericView().describe(env)
        assert q["preview"] is True
        assert abs(q["asked_at"] - time.time()) < WAIT
        assert q["scene"]["alt"].startswith("Scene as CameraStation renders it")
        assert q["scene"]["points"] == []
        features = {f["name"]: f["value"] for f in q["scene"]["features"]}
        assert features == {"kind": "2", "item_x": "0.300", "tote_x": "0.900", "fragile": "0"}
        voc = t.snapshot()["vocabulary"]
        assert voc["example"] == "grasp:item retract:rest"
        assert [p["name"] for p in voc["primitives"]] == list(env.action_sequence_space.primitives)
        assert [r["name"] for r in voc["references"]] == list(env.action_sequence_space.references)
        assert all(p["meaning"] for p in voc["primitives"] + voc["references"])
        assert t.snapshot()["status"] == "question" and t.snapshot()["working"] == ""
        assert t.env is env  # the env of the first question draws the episodes
    finally:
        t.close()


def _ask(t: WebTeacher, env: Any) -> Any:
    try:
        return t.demonstrate(env)
    except TeacherQuit as quit_:
        return quit_


def _question(t: WebTeacher) -> dict[str, Any]:
    deadline = time.monotonic() + WAIT
    while time.monotonic() < deadline:
        q = t.snapshot()["question"]
        if q is not None:
            return q
        time.sleep(0.01)
    raise AssertionError("no question")


@pytest.mark.parametrize("cause", ["score", "no_success", "policy"])
def test_only_a_rejected_stopped_or_marked_proposal_is_shown_as_rejected(make, cause):
    t = make()
    env = sorting.SortingEnv()
    env.reset(seed=0, options=TASK)
    t.on_question(Question(1, Decision.PROPOSE, "r", cause, proposal=ActionSequence.parse(SLIDE)))
    threading.Thread(target=_ask, args=(t, env), daemon=True).start()
    q = _question(t)
    assert q["rejected"] is None and q["preview"] is False and q["scene"]["url"] is None


@pytest.mark.parametrize("cause", ["stopped", "marked_wrong"])
def test_a_stopped_or_marked_proposal_is_shown(make, cause):
    t = make()
    env = sorting.SortingEnv()
    env.reset(seed=0, options=TASK)
    t.on_question(
        Question(1, Decision.DEMONSTRATE, "r", cause, proposal=ActionSequence.parse(SLIDE))
    )
    threading.Thread(target=_ask, args=(t, env), daemon=True).start()
    assert _question(t)["rejected"] == SLIDE


def test_a_question_without_a_reason_says_none(make):
    t = make()
    env = sorting.SortingEnv()
    env.reset(seed=0, options=TASK)
    threading.Thread(target=_ask, args=(t, env), daemon=True).start()
    q = _question(t)
    assert (q["episode"], q["reason"], q["details"], q["cause"]) == (None, "", "", "")
    assert (q["score"], q["theta"], q["rejected"]) == (None, None, None)


# -------------------------------------------------------------- the jobs
def test_a_job_that_fails_is_refused_with_a_500_and_the_question_stays(ask):
    a = ask("propose")

    def broken() -> Any:
        raise KeyError("oops")

    with pytest.raises(Refused) as caught:
        a.run(broken)
    assert str(caught.value) == "KeyError: 'oops'" and caught.value.status == 500
    assert a.pending()
    assert a.run(lambda: {"fine": 1}) == {"fine": 1}


def test_a_cancelled_job_is_not_run(ask):
    a = ask("propose")
    ran: list[int] = []
    blocker = threading.Event()
    first = a.teacher.submit(lambda: blocker.wait(WAIT) and {})
    second = a.teacher.submit(lambda: ran.append(1) or {})
    assert second.cancel()
    blocker.set()
    assert first.result(WAIT) == {}
    assert a.run(lambda: {"after": True}) == {"after": True}
    assert ran == [] and a.pending()


def test_a_job_when_no_question_is_pending_is_refused_at_once(make):
    t = make()
    future = t.submit(lambda: {})
    with pytest.raises(Refused) as caught:
        future.result(0)
    assert str(caught.value) == NOT_PENDING and caught.value.status == 409


def test_jobs_queued_behind_the_answer_are_refused_with_it(ask):
    a = ask("propose")
    blocker = threading.Event()
    a.teacher.submit(lambda: blocker.wait(WAIT) and {})
    answer = a.teacher.submit(a.teacher.job_judge(a.q["id"], True))
    late = a.teacher.submit(lambda: {"never": 1})
    blocker.set()
    assert answer.result(WAIT)["summary"] == f"approved {SLIDE}"
    with pytest.raises(Refused) as caught:
        late.result(WAIT)
    assert str(caught.value).startswith(
        f"This question was already answered (from another tab or window): approved {SLIDE}."
    )
    assert caught.value.status == 409
    assert a.taken() is True
    s = a.teacher.snapshot()
    assert s["status"] == "working" and s["question"] is None
    assert s["working"] == f"Answer taken (approved {SLIDE}). The robot works."
    assert a.teacher.answered == {a.q["id"]: f"approved {SLIDE}"}


def test_an_unknown_or_unnamed_question_is_refused(ask):
    a = ask("propose")
    with pytest.raises(Refused) as caught:
        a.teacher._pending(None, ("propose",))
    assert str(caught.value) == "the request names no question; reload the page"
    assert caught.value.status == 400
    with pytest.raises(Refused) as caught:
        a.teacher._pending("q999-1", ("propose",))
    assert str(caught.value) == NOT_PENDING and caught.value.status == 409
    assert a.teacher._pending(a.q["id"], ("act", "propose")) == a.q


def test_the_last_fifty_answers_are_remembered(make):
    t = make()
    env = sorting.SortingEnv()
    env.reset(seed=0, options=TASK)
    ids = []

    def learn() -> None:
        for _ in range(51):
            t.judge(env, ActionSequence.parse(LIFT))

    thread = threading.Thread(target=learn, daemon=True)
    thread.start()
    previous = None
    for _ in range(51):
        deadline = time.monotonic() + WAIT
        while True:
            q = t.snapshot()["question"]
            if q is not None and q["id"] != previous:
                break
            assert time.monotonic() < deadline
            time.sleep(0.005)
        previous = q["id"]
        ids.append(q["id"])
        t.submit(t.job_judge(q["id"], False)).result(WAIT)
    thread.join(WAIT)
    assert len(t.answered) == 50 and list(t.answered) == ids[1:]
    with pytest.raises(Refused, match="no longer pending"):
        t._pending(ids[0], ("propose",))
    with pytest.raises(Refused, match="already answered"):
        t._pending(ids[1], ("propose",))


def test_a_console_closed_while_asking_ends_the_wait(make):
    t = make()
    env = sorting.SortingEnv()
    env.reset(seed=0, options=TASK)
    got: list[Any] = []
    thread = threading.Thread(target=lambda: got.append(_ask(t, env)), daemon=True)
    thread.start()
    _question(t)
    t.server.stop()
    thread.join(WAIT)
    assert not thread.is_alive()
    (quit_,) = got
    assert isinstance(quit_, TeacherQuit) and str(quit_) == "the teaching console was closed"


# ------------------------------------------------------- demonstrations
def test_a_typed_demonstration_with_warnings_is_confirmed_by_its_own_text(ask):
    a = ask("demonstrate")
    job = a.teacher.job_demonstrate
    reply = a.run(job(a.q["id"], SLIDE, None))
    assert reply["needs_confirmation"] is True and reply["confirm"] == SLIDE
    assert reply["dry_run"]["sequence"] == SLIDE and len(reply["dry_run"]["warnings"]) == 2
    for wrong in (True, LIFT, SLIDE + " "):
        assert a.run(job(a.q["id"], SLIDE, wrong))["needs_confirmation"] is True
    assert a.pending() and a.teacher.timings["answer"] == []
    assert a.run(job(a.q["id"], SLIDE, SLIDE)) == {"ok": True, "summary": f"demonstrated {SLIDE}"}
    demo = a.taken()
    assert demo.exact and str(demo.intended) == SLIDE and demo.metadata["source"] == "typed"
    assert len(a.teacher.timings["answer"]) == 1


def test_a_safe_typed_demonstration_is_taken_at_once(ask):
    a = ask("demonstrate")
    reply = a.run(a.teacher.job_demonstrate(a.q["id"], f"  {LIFT} ", None))
    assert reply == {"ok": True, "summary": f"demonstrated {LIFT}"}
    assert str(a.taken().intended) == LIFT


def test_a_demonstration_to_a_proposal_is_refused(ask):
    a = ask("propose")
    with pytest.raises(Refused, match="this question asks for 'propose', not this answer"):
        a.run(a.teacher.job_demonstrate(a.q["id"], LIFT, None))


# ---------------------------------------------------- stepping through
def test_an_autonomous_sequence_runs_unasked_unless_the_person_steps_through(make):
    t = make()
    env = sorting.SortingEnv()
    env.reset(seed=0, options=TASK)
    assert t.permit(env, ActionSequence.parse(LIFT)) is Permission.RUN
    assert t.set_step_through(True) == {"ok": True, "step_through": True}
    assert t.snapshot()["step_through"] is True
    for bad in (1, "true", None):
        with pytest.raises(Refused) as caught:
            t.set_step_through(bad)
        assert str(caught.value) == (
            "step_through is true (pause before each autonomous episode) or false"
        )
    got: list[Any] = []
    thread = threading.Thread(
        target=lambda: got.append(t.permit(env, ActionSequence.parse(LIFT))), daemon=True
    )
    thread.start()
    q = _question(t)
    assert q["kind"] == "act" and q["proposal"]["sequence"] == LIFT
    assert q["proposal"]["warnings"] == []
    with pytest.raises(Refused) as caught:
        t.submit(t.job_permit(q["id"], "go")).result(WAIT)
    assert str(caught.value) == "an answer is go (true) or stop (false)"
    assert t.submit(t.job_permit(q["id"], False)).result(WAIT) == {
        "ok": True,
        "summary": f"stopped {LIFT}",
    }
    thread.join(WAIT)
    assert got == [Permission.STOP] and len(t.timings["answer"]) == 1
    assert t.set_step_through(False)["step_through"] is False
    assert t.permit(env, ActionSequence.parse(LIFT)) is Permission.RUN


def test_a_permit_to_a_proposal_is_refused(ask):
    a = ask("propose")
    with pytest.raises(Refused, match="this question asks for 'propose', not this answer"):
        a.run(a.teacher.job_permit(a.q["id"], True))


# ---------------------------------------------------------------- marks
def test_only_an_autonomous_episode_of_this_run_is_marked_once(make):
    t = make(history=[episode(1, "demonstrate"), episode(2, "act"), episode(3, "act", False)])
    for bad in (True, "2", 2.0, None):
        with pytest.raises(Refused) as caught:
            t.mark_wrong(bad)
        assert str(caught.value) == "name the episode to mark wrong by its number"
        assert caught.value.status == 400
    cases = {
        1: "episode 1 was demonstration, not autonomous",
        3: "episode 3 was autonomous stopped, not autonomous",
        9: "episode 9 is not an episode of this run",
    }
    for n, what in cases.items():
        with pytest.raises(Refused) as caught:
            t.mark_wrong(n)
        assert str(caught.value) == f"{what}; only an autonomous episode can be marked wrong"
        assert caught.value.status == 409
    version = t.version
    assert t.mark_wrong(2) == {
        "ok": True,
        "summary": "episode 2 marked wrong: you will be asked to show how",
    }
    assert t.version == version + 1
    s = t.snapshot()
    assert s["marks"] == [2] and s["marked"] == [2]
    with pytest.raises(Refused) as caught:
        t.mark_wrong(2)
    assert str(caught.value) == "episode 2 is already marked wrong; nothing was changed"
    assert caught.value.status == 409
    assert t.marked_wrong() == 2 and t.version == version + 2
    assert t.marked_wrong() is None and t.version == version + 2
    assert t.snapshot()["marks"] == [] and t.snapshot()["marked"] == [2]


def test_marks_are_taken_oldest_first_and_put_off_an_autonomous_sequence(make):
    t = make(history=[episode(4, "act"), episode(5, "act"), episode(6, "act")])
    env = sorting.SortingEnv()
    env.reset(seed=0, options=TASK)
    t.set_step_through(True)
    assert t.mark_wrong(6)["ok"] and t.mark_wrong(4)["ok"]
    assert t.permit(env, ActionSequence.parse(LIFT)) is Permission.LATER  # not even asked
    assert t.marked_wrong() == 6 and t.marked_wrong() == 4
    got: list[Any] = []
    thread = threading.Thread(
        target=lambda: got.append(t.permit(env, ActionSequence.parse(LIFT))), daemon=True
    )
    thread.start()
    q = _question(t)
    t.mark_wrong(5)  # while Go or Stop is awaited: the wait ends
    thread.join(WAIT)
    assert got == [Permission.LATER]
    assert t.answered[q["id"]] == "put off: episode 5 was marked wrong first"
    assert t.snapshot()["marks"] == [5]


def test_a_put_off_that_finds_no_autonomous_sequence_waiting_answers_nothing(ask):
    a = ask("propose")
    t = a.teacher
    t.episodes.append(episode(8, "act"))
    t.mark_wrong(8)  # a proposal is pending: nothing is put off
    assert a.pending() and t.marks == [8]
    assert t._job_later()() is None
    assert a.run(t._job_later()) is None and a.pending()
    with t._lock:
        t.marks.clear()
    a.q["kind"] = "act"
    t.question = {**a.q, "kind": "act"}
    assert t._job_later()() is None  # no mark left to put it off for


# ------------------------------------------------------------ the end
def test_closing_refuses_what_comes_after_and_names_marks_not_kept(make):
    out = io.StringIO()
    t = make(output=out, history=[episode(1, "act"), episode(2, "act")])
    t.mark_wrong(1)
    t.mark_wrong(2)
    t.close("stopped")
    assert out.getvalue().splitlines()[-1] == (
        "Not kept: episodes 1, 2 marked wrong after the run's last episode (continue it with "
        "--resume and mark again)"
    )
    s = t.snapshot()
    assert s["status"] == "stopped" and s["question"] is None and s["working"] == ""
    with pytest.raises(Refused) as caught:
        t.submit(lambda: {}).result(0)
    assert str(caught.value) == "The run has stopped; nothing was changed."
    assert caught.value.status == 409
    with pytest.raises(Refused) as caught:
        t.mark_wrong(1)
    assert str(caught.value) == (
        "the run has ended, so no demonstration can follow; continue it with ilrl run ... "
        "--resume --episodes N to mark an episode it runs then"
    )
    assert caught.value.status == 409
    assert t.server.stopped
    version = t.version
    t.close()  # again: nothing more happens
    assert t.version == version and t.snapshot()["status"] == "stopped"


def test_one_mark_not_kept_is_named_in_the_singular(make):
    out = io.StringIO()
    t = make(output=out, history=[episode(3, "act")])
    t.mark_wrong(3)
    t.close()
    assert "Not kept: episode 3 marked wrong after" in out.getvalue()
    assert t.snapshot()["status"] == "finished"
    with pytest.raises(Refused, match="the run has ended"):
        t.mark_wrong(3)


def test_a_run_closed_without_marks_says_nothing_more(make):
    out = io.StringIO()
    t = make(output=out)
    t.close()
    assert out.getvalue() == f"Teach in the browser: {t.url}\n"
    with pytest.raises(Refused, match=r"^The run has finished; nothing was changed\.$"):
        t.submit(lambda: {}).result(0)


# ----------------------------------------------------------- the address
@pytest.mark.parametrize(
    "kept",
    [
        {"port": True, "token": "a" * 22},
        {"port": 0, "token": "a" * 22},
        {"port": 65536, "token": "a" * 22},
        {"port": "8000", "token": "a" * 22},
        {"token": "a" * 22},
        {"port": 1, "token": "a" * 15},
        {"port": 1, "token": "a" * 129},
        {"port": 1, "token": "a" * 21 + "!"},
        {"port": 1, "token": 12345678901234567},
        {"port": 1},
        ["port", "token"],
    ],
)
def test_a_kept_address_that_is_no_address_is_ignored(tmp_path, kept):
    path = tmp_path / "console.json"
    path.write_text(json.dumps(kept))
    t = teacher(address=path)
    try:
        assert t.server.token not in ("a" * 22, "a" * 15, "a" * 129, "a" * 21 + "!")
        assert json.loads(path.read_text()) == {"port": t.server.port, "token": t.server.token}
    finally:
        t.close()


@pytest.mark.parametrize("text", ["", "{", "\xff"])
def test_a_damaged_address_file_is_replaced(tmp_path, text):
    path = tmp_path / "console.json"
    path.write_bytes(text.encode("latin-1"))
    t = teacher(address=path)
    try:
        assert json.loads(path.read_text())["token"] == t.server.token
    finally:
        t.close()


@pytest.mark.parametrize("length", [16, 128])
def test_a_kept_token_and_free_port_are_taken_again(tmp_path, length):
    import socket

    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    path = tmp_path / "console.json"
    token = "A-_z9" * 26
    token = token[:length]
    path.write_text(json.dumps({"port": port, "token": token}))
    t = teacher(address=path)
    try:
        assert (t.server.port, t.server.token) == (port, token)
        assert t.url == f"http://127.0.0.1:{port}/?token={token}"
    finally:
        t.close()


def test_a_kept_port_taken_since_gets_a_free_one_with_the_kept_token(tmp_path):
    import socket

    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen(1)
    port = taken.getsockname()[1]
    path = tmp_path / "console.json"
    path.write_text(json.dumps({"port": port, "token": "k" * 30}))
    try:
        t = teacher(address=path)
        try:
            assert t.server.port != port and t.server.token == "k" * 30
        finally:
            t.close()
    finally:
        taken.close()


def test_a_given_port_or_token_is_not_replaced_by_the_kept_one(tmp_path):
    import socket

    path = tmp_path / "console.json"
    first = teacher(address=path)
    kept_port = first.server.port
    first.close()
    t = teacher(address=path, token="g" * 20)
    try:
        assert t.server.token == "g" * 20
    finally:
        t.close()
    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    free = probe.getsockname()[1]
    probe.close()
    t = WebTeacher(GenericView(), None, port=free, output=io.StringIO(), address=path)
    try:
        assert t.server.port == free != kept_port
    finally:
        t.close()
