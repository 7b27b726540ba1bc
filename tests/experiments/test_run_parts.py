"""The run's own parts, one at a time: the web console it builds, its progress counts,
SIGTERM, and the crash message (the end-to-end runs are in test_run.py and
test_reliability.py)."""

from __future__ import annotations

import io
import json
import re
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from ilrl.experiments.run import (
    RunCrash,
    RunError,
    Terminated,
    _crash_message,
    _nothing_to_resume,
    _Progress,
    _Signals,
    _web_teacher,
)
from ilrl.tasks.base import TeacherRequest
from ilrl.web.view import GenericView


class _Segmenter:
    """A segmenter that is told apart from another only by identity."""


def request(**kw):
    base = dict(kind="web", env=None, segmenter=_Segmenter(), seed=7, output=io.StringIO())
    base.update(kw)
    return TeacherRequest(**base)


def test_the_web_teacher_refuses_options_other_than_host_and_port_by_name():
    task = SimpleNamespace(view=None)
    with pytest.raises(ValueError) as info:
        _web_teacher(task, request(options={"zeta": 1, "host": "127.0.0.1", "alpha": 2}))
    assert str(info.value) == "the web teacher takes host and port, not alpha, zeta"


def test_a_task_without_a_view_gets_the_generic_console_with_the_runs_segmenter_and_seed(
    tmp_path: Path,
):
    history = (SimpleNamespace(corrects=None),)
    address = tmp_path / "console.json"
    env = object()
    options = {"port": 0, "host": "localhost"}
    req = request(env=env, options=options, history=history, address=address)
    teacher = _web_teacher(SimpleNamespace(view=None), req)
    try:
        assert teacher.env is env
        assert type(teacher.view) is GenericView
        assert teacher.view.segmenter is req.segmenter and teacher.view.seed == 7
        assert teacher.output is req.output
        assert teacher.episodes == list(history)
        # the options reach the console: the host asked for, a free port (not the default 8000)
        assert teacher.server.host == "localhost" and teacher.server.port not in (0, 8000)
        # the address file keeps the port and token the console listens with
        kept = json.loads(address.read_text(encoding="utf-8"))
        assert kept == {"port": teacher.server.port, "token": teacher.server.token}
        assert req.output.getvalue() == f"Teach in the browser: {teacher.url}\n"
    finally:
        teacher.close()


def test_a_task_with_a_view_gets_its_own_view_built_from_the_segmenter_and_seed():
    built = []

    class View(GenericView):
        def __init__(self, segmenter, seed):
            built.append((segmenter, seed))
            super().__init__(segmenter, seed)

    req = request(options={"port": 0})
    teacher = _web_teacher(SimpleNamespace(view=View), req)
    try:
        assert type(teacher.view) is View
        assert built == [(req.segmenter, 7)]
        assert teacher.env is None and teacher.episodes == []
    finally:
        teacher.close()


def episode(**kw):
    base = dict(
        asked_teacher=False,
        demonstrated=False,
        collision=False,
        reward=0.0,
        episode=1,
        outcome="act",
        executed="a b",
        success=True,
    )
    base.update(kw)
    return SimpleNamespace(**base)


def test_the_bar_counts_what_was_done_before_and_after_and_shows_the_mean_reward():
    stream = io.StringIO()
    done = [episode(asked_teacher=True, demonstrated=True, reward=0.5), episode(reward=0.25)]
    progress = _Progress(5, done, "bar", "stack", stream)
    try:
        assert (progress.n, progress.asked, progress.demos, progress.collisions) == (2, 1, 1, 0)
        assert progress.bar.n == 2 and progress.bar.total == 5
        assert progress.bar.postfix == ("asked 1, demos 1, collisions 0, mean reward 0.375")
        progress.update(episode(asked_teacher=True, collision=True, reward=-1.0))
        assert progress.bar.n == 3
        assert progress.bar.postfix == ("asked 2, demos 1, collisions 1, mean reward -0.083")
        # the bar's rate is in episodes per second (or seconds per episode)
        progress.bar.refresh()
        assert re.search(r"ep/s|s/ep", stream.getvalue()), stream.getvalue()
    finally:
        progress.bar.close()


def test_a_bar_with_no_episode_yet_shows_no_mean():
    progress = _Progress(3, [], "bar", "stack", io.StringIO())
    try:
        assert progress.bar.postfix == "asked 0, demos 0, collisions 0, mean reward nan"
    finally:
        progress.bar.close()


def test_a_bar_paced_by_a_person_shows_no_rate():
    stream = io.StringIO()
    progress = _Progress(4, [episode()], "bar", "stack", stream, paced_by_a_person=True)
    try:
        progress.update(episode(episode=2))
        progress.bar.refresh()
        shown = stream.getvalue()
        assert "2/4" in shown and not re.search(r"ep/s|s/ep|<", shown), shown
    finally:
        progress.bar.close()


def test_sigterm_is_raised_while_armed_and_remembered_once_disarmed():
    handler = _Signals()
    assert handler.armed and not handler.pending
    with pytest.raises(Terminated):
        handler(15, None)
    # the first signal disarms: a second is only remembered, not raised mid-cleanup
    assert handler.armed is False and handler.pending is False
    handler(15, None)
    assert handler.pending is True and handler.armed is False


def test_a_run_crash_is_a_run_error_that_names_its_episode():
    crash = RunCrash("episode 4 crashed", 4)
    assert isinstance(crash, RunError)
    assert crash.episode == 4 and str(crash) == "episode 4 crashed"


def test_the_crash_message_names_the_error_where_it_was_raised_and_what_to_do(tmp_path: Path):
    try:
        raise ZeroDivisionError("boom\nsecond line")
    except ZeroDivisionError as exc:
        line = sys.exc_info()[2].tb_lineno
        message = _crash_message(exc, 3, 2, tmp_path)
    assert message == (
        f"episode 3 crashed: ZeroDivisionError: boom (at test_run_parts.py:{line}). The 2 "
        f"committed episodes and the outputs in {tmp_path} are kept; every episode is "
        f"deterministic, so --resume would crash at episode 3 again: change the settings "
        f"and start anew (--force), or report the bug with this message"
    )


def test_the_crash_message_of_an_error_without_text_or_traceback():
    message = _crash_message(KeyError(), 1, 0, Path("out"))
    assert message.startswith("episode 1 crashed: KeyError: . The 0 committed episodes")


def test_nothing_to_resume_names_the_missing_store_and_a_missing_folder(tmp_path: Path):
    with pytest.raises(RunError) as info:
        _nothing_to_resume(tmp_path)
    assert str(info.value) == (
        f"nothing to resume: {tmp_path} holds no experience.sqlite; start the run without --resume"
    )
    missing = tmp_path / "nowhere"
    with pytest.raises(RunError) as info:
        _nothing_to_resume(missing)
    assert str(info.value) == (
        f"nothing to resume: {missing} holds no experience.sqlite ({missing} does not exist); "
        f"start the run without --resume"
    )
