"""A person's say over autonomous episodes, through the web teacher without a browser.

The real learner (the ``pure-rl`` baseline, which acts alone from its second
episode) runs the sorting example in its own thread with a real
:class:`~ilrl.web.WebTeacher`; the test answers as the page does, through the
teacher's jobs and calls: step through, Stop (a rejection, then a
demonstration), Go, and "that was wrong" after an autonomous episode (a
correction in that episode's state). The episodes are committed to a real
store, and the store is then resumed (bit for bit the same value model) and
replayed from its CSV as a person's answers.
"""

from __future__ import annotations

import io
import json
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import pytest
import torch

pytest.importorskip("starlette", exc_type=ModuleNotFoundError)
pytest.importorskip("uvicorn", exc_type=ModuleNotFoundError)
pytest.importorskip("imageio", exc_type=ModuleNotFoundError)
pytest.importorskip("ilrl_sorting")

from ilrl.actions import ActionSequence
from ilrl.experiments import run as R
from ilrl.experiments.answers import episodes_from_answers, read_answers
from ilrl.experiments.config import default_config
from ilrl.experiments.summary import summarize
from ilrl.store import ExperienceStore
from ilrl.teaching import Permission
from ilrl.web import WebTeacher
from ilrl.web.refusal import Refused
from ilrl.web.view import GenericView

WAIT = 60.0  # s


def post(url: str, body: dict[str, Any], token: str | None) -> tuple[int, dict[str, Any]]:
    headers = {"Content-Type": "application/json", **({"X-Token": token} if token else {})}
    request = urllib.request.Request(
        url, data=json.dumps(body).encode(), headers=headers, method="POST"
    )
    try:
        with urllib.request.urlopen(request, timeout=20) as response:
            return response.status, json.loads(response.read())
    except urllib.error.HTTPError as error:
        return error.code, json.loads(error.read() or b"{}")


class Session:
    """A pure-rl learner on the sorting example, taught by a WebTeacher, in its own thread.

    With ``resume`` it continues the run stored in ``out`` (its episodes
    replayed, the teacher shown them as history); ``before(teacher)`` is
    called before the first episode.
    """

    def __init__(
        self,
        out: Path,
        episodes: int,
        *,
        step_through: bool = False,
        resume: bool = False,
        before: Any = None,
    ) -> None:
        self.path = out / "experience.sqlite"
        self.config = default_config("sorting")
        self.env = R.make_env(self.config)
        self.segmenter = R.task_of(self.config).make_segmenter()
        history = []
        if resume:
            with ExperienceStore.open(self.path, read_only=True) as store:
                history = list(store)
        else:
            ExperienceStore.create(self.path, experiment="sorting", seed=0).close()
        self.said = io.StringIO()
        self.teacher = WebTeacher(
            GenericView(self.segmenter, 0),
            self.env,
            port=0,
            output=self.said,
            history=history,
            step_through=step_through,
        )
        self.store: ExperienceStore | None = None
        self.learner = self.make_learner(self.teacher)
        self.learner.replay(history)
        if before is not None:
            before(self.teacher)
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, args=(episodes,), daemon=True)
        self.thread.start()

    def make_learner(self, teacher: Any, commit: bool = True) -> Any:
        def append(outcome: Any) -> None:
            assert self.store is not None
            self.store.append(outcome.episode, outcome.demonstration)

        return R.make_learner(
            self.env,
            teacher,
            self.segmenter,
            self.config,
            0,
            append if commit else None,
            learner="pure-rl",
        )

    def _run(self, episodes: int) -> None:
        try:
            # The store's connection belongs to the thread that appends.
            with ExperienceStore.open(self.path) as self.store:
                for _ in self.learner.run(episodes):
                    pass
        except BaseException as error:  # the test reports it
            self.error = error
        finally:
            self.teacher.close()

    def question(self, kind: str, previous: str | None = None) -> dict[str, Any]:
        deadline = time.monotonic() + WAIT
        while time.monotonic() < deadline:
            assert self.error is None, repr(self.error)
            q = self.teacher.snapshot()["question"]
            if q is not None and q["id"] != previous:
                assert q["kind"] == kind, q
                return q
            time.sleep(0.02)
        raise AssertionError(f"no {kind} question in {WAIT} s")

    def answer(self, job: Any) -> dict[str, Any]:
        return self.teacher.submit(job).result(WAIT)

    def demonstrate(self, q: dict[str, Any]) -> str:
        text = self.teacher.snapshot()["vocabulary"]["example"]
        reply = self.answer(self.teacher.job_demonstrate(q["id"], text, None))
        if reply.get("needs_confirmation"):
            reply = self.answer(self.teacher.job_demonstrate(q["id"], text, reply["confirm"]))
        assert reply["ok"], reply
        return text

    def committed(self, episode: int) -> None:
        deadline = time.monotonic() + WAIT
        while len(self.teacher.episodes_copy()) < episode:
            assert self.error is None, repr(self.error)
            assert time.monotonic() < deadline, f"episode {episode} was not committed"
            time.sleep(0.02)

    def end(self) -> None:
        self.thread.join(WAIT)
        assert not self.thread.is_alive()
        if self.error is not None:
            raise self.error


def experiences(learner: Any) -> tuple[torch.Tensor, torch.Tensor]:
    model = learner.model
    return model.train_inputs[0], model.train_targets


def has(learner: Any, state: tuple[float, ...], sequence: ActionSequence, value: float) -> bool:
    X, Y = experiences(learner)
    x = learner._input(learner.features(state), sequence)[0]
    return bool(((X == x).all(-1) & (Y.reshape(-1) == value)).any())


def test_stop_go_and_that_was_wrong_are_rejections_then_demonstrations(tmp_path):
    s = Session(tmp_path, 5)
    q1 = s.question("demonstrate")  # pure-rl has no experience yet
    assert s.teacher.set_step_through(True) == {"ok": True, "step_through": True}
    s.demonstrate(q1)

    q2 = s.question("act", q1["id"])  # step through: the autonomous sequence waits
    assert q2["episode"] == 2 and q2["proposal"]["steps"], q2
    stopped = q2["proposal"]["sequence"]
    assert s.answer(s.teacher.job_permit(q2["id"], False))["summary"] == f"stopped {stopped}"
    q2b = s.question("demonstrate", q2["id"])
    assert (q2b["episode"], q2b["cause"], q2b["rejected"]) == (2, "stopped", stopped)
    s.demonstrate(q2b)

    q3 = s.question("act", q2b["id"])
    let_run = q3["proposal"]["sequence"]
    assert s.answer(s.teacher.job_permit(q3["id"], True))["summary"] == f"let run {let_run}"
    q4 = s.question("act", q3["id"])  # episode 4's sequence waits while the person looks at 3
    s.committed(3)
    assert s.teacher.snapshot()["last"]["markable"]
    with pytest.raises(Refused, match="episode 2 was autonomous stopped, not autonomous"):
        s.teacher.mark_wrong(2)
    with pytest.raises(Refused, match="episode 9 is not an episode of this run"):
        s.teacher.mark_wrong(9)
    with pytest.raises(Refused, match="name the episode to mark wrong by its number"):
        s.teacher.mark_wrong("3")
    assert s.teacher.mark_wrong(3)["ok"]
    with pytest.raises(Refused, match="episode 3 is already marked wrong"):
        s.teacher.mark_wrong(3)
    # The waiting sequence is put off: episode 4 corrects episode 3 in its state.
    q4b = s.question("demonstrate", q4["id"])
    assert (q4b["episode"], q4b["cause"], q4b["rejected"]) == (4, "marked_wrong", let_run)
    assert "episode 3" in q4b["reason"]
    s.demonstrate(q4b)

    q5 = s.question("act", q4b["id"])
    assert s.teacher.set_step_through(False)["step_through"] is False
    s.answer(s.teacher.job_permit(q5["id"], True))
    s.end()

    with ExperienceStore.open(tmp_path / "experience.sqlite", read_only=True) as store:
        eps = list(store)
        demos = [n for n, _ in store.demonstrations()]
    assert [e.outcome for e in eps] == [
        "demonstration", "autonomous_stopped", "autonomous", "marked_wrong", "autonomous",
    ]  # fmt: skip
    assert [e.approved for e in eps] == [None, False, True, False, True]
    assert str(eps[1].proposal) == stopped and str(eps[2].executed) == let_run
    assert eps[3].corrects == 3 and eps[3].state == eps[2].state
    assert eps[3].proposal == eps[2].executed
    assert demos == [1, 2, 4]
    summary = summarize(eps)
    assert (summary["autonomous_stopped"], summary["marked_wrong"]) == (1, 1)
    assert (summary["rejected_proposals"], summary["demonstrations"]) == (0, 3)
    # The paper's -1 for each state and sequence said no to, as for a rejected proposal.
    learner = s.learner
    assert has(learner, eps[1].state, eps[1].proposal, -1.0)
    assert has(learner, eps[2].state, eps[2].executed, -1.0)
    assert has(learner, eps[2].state, eps[2].executed, eps[2].reward)
    counts = s.teacher.snapshot()["counts"]
    assert (counts["stopped"], counts["marked_wrong"], counts["autonomous"]) == (1, 1, 2)

    # Resumed, the model is bit for bit the one the run held.
    scripted = R.make_teacher("scripted", s.segmenter, 0, env=s.env, config=s.config)
    resumed = s.make_learner(scripted, commit=False)
    resumed.replay(eps)
    for a, b in zip(experiences(resumed), experiences(learner), strict=True):
        assert torch.equal(a, b)
    assert resumed.next_episode == 6

    # Replayed from its CSV as a person's answers: the same episodes.
    with ExperienceStore.open(s.path, read_only=True) as store:
        store.export_csv(tmp_path / "episodes.csv")
    again = episodes_from_answers(s.env, read_answers(tmp_path / "episodes.csv"), seed=0)
    fields = ("state", "decision", "approved", "proposal", "executed", "reward", "corrects")
    assert [[getattr(e, f) for f in fields] for e in again] == [
        [getattr(e, f) for f in fields] for e in eps
    ]


def test_let_run_asks_nothing_and_a_resumed_run_corrects_an_episode_marked_before(tmp_path):
    s = Session(tmp_path, 2)
    s.demonstrate(s.question("demonstrate"))
    s.end()  # episode 2 ran alone: nothing was asked
    with ExperienceStore.open(s.path, read_only=True) as store:
        first = list(store)
    assert [(e.outcome, e.approved) for e in first] == [
        ("demonstration", None), ("autonomous", None),
    ]  # fmt: skip

    # Resumed, the page shows episode 2 as the last one: the person marks it wrong.
    again = Session(tmp_path, 1, resume=True, before=lambda teacher: teacher.mark_wrong(2))
    q = again.question("demonstrate")
    assert (q["episode"], q["cause"], q["rejected"]) == (3, "marked_wrong", str(first[1].executed))
    again.demonstrate(q)
    again.end()
    with ExperienceStore.open(s.path, read_only=True) as store:
        third = store.episode(3)
    assert (third.corrects, third.state, third.proposal) == (2, first[1].state, first[1].executed)
    assert has(again.learner, first[1].state, first[1].executed, -1.0)
    assert "Not kept" not in again.said.getvalue()


def test_the_teacher_answers_run_unasked_and_refuses_bad_toggles(tmp_path):
    config = default_config("sorting")
    env = R.make_env(config)
    segmenter = R.task_of(config).make_segmenter()
    teacher = WebTeacher(GenericView(segmenter, 0), env, port=0, output=io.StringIO())
    try:
        env.reset(seed=0)
        sequence = ActionSequence.parse(teacher.view.vocabulary(env).example)
        assert teacher.permit(env, sequence) is Permission.RUN
        assert teacher.snapshot()["step_through"] is False
        assert teacher.marked_wrong() is None
        with pytest.raises(Refused, match="step_through is true"):
            teacher.set_step_through("yes")
        # Through the server: the token, then one line that says what is wrong.
        base = teacher.url.partition("/?token=")[0]
        token = teacher.server.token
        assert post(f"{base}/api/mode", {"step_through": True}, None)[0] == 403
        status, reply = post(f"{base}/api/mode", {"step_through": "yes"}, token)
        assert status == 400 and "\n" not in reply["error"], reply
        status, reply = post(f"{base}/api/wrong", {"episode": 1}, token)
        assert status == 409 and "episode 1 is not an episode of this run" in reply["error"]
        status, reply = post(f"{base}/api/permit", {"question": "q0", "go": True}, token)
        assert status == 409 and "no longer pending" in reply["error"], reply
        assert post(f"{base}/api/mode", {"step_through": True}, token) == (
            200,
            {"ok": True, "step_through": True},
        )
        assert teacher.snapshot()["step_through"] is True
    finally:
        teacher.close()
    with pytest.raises(Refused, match="the run has ended"):
        teacher.mark_wrong(1)
