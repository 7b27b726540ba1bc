"""Which question each route answers over HTTP, and how soon the state's long poll answers.

Check and preview answer every kind of question (a proposal, an autonomous
sequence waiting for Go or Stop, a demonstration); the state's long poll
answers a change within one look (40 ms) and a bad ``since`` at once; a
console on every IPv6 interface is named by this machine.
"""

from __future__ import annotations

import socket
import threading
import time

import pytest

sorting = pytest.importorskip("ilrl_sorting")
pytest.importorskip("starlette", exc_type=ModuleNotFoundError)

from test_web_server import LIFT, SLIDE, Console  # noqa: E402
from test_web_server import console as console  # noqa: E402  (the fixture)

from ilrl.web.server import ConsoleServer  # noqa: E402


@pytest.mark.parametrize("kind", ["act", "demonstrate"])
def test_check_and_preview_answer_an_autonomous_sequence_and_a_demonstration(console, kind):
    c: Console = console(kind)
    q = c.question()
    assert q["kind"] == kind
    status, reply = c.post("/api/check", {"question": q["id"], "sequence": SLIDE})
    assert status == 200 and reply["dry_run"]["sequence"] == SLIDE
    status, reply = c.post("/api/preview", {"question": q["id"], "sequence": LIFT})
    # The sorting station draws no frames: refused by the view, not by the route.
    assert status == 400 and reply["error"].startswith("SortingEnv draws no episodes")
    assert c.teacher.snapshot()["question"]["id"] == q["id"]


def test_a_since_that_is_no_number_is_answered_at_once_whatever_the_version(console):
    c = console()
    for _ in range(2):  # versions 1 and 2: neither is waited on
        c.teacher._publish(working="x")
        t0 = time.monotonic()
        response = c.client.get("/api/state?since=soon")
        assert response.status_code == 200 and time.monotonic() - t0 < 1.0
        assert response.json()["version"] == c.teacher.version


def test_the_long_poll_answers_a_change_within_a_look(console):
    c = console()
    version = c.teacher.version
    changed = threading.Timer(0.1, lambda: c.teacher._publish(working="changed"))
    changed.start()
    t0 = time.monotonic()
    response = c.client.get(f"/api/state?since={version}")
    waited = time.monotonic() - t0
    changed.join()
    assert response.json()["version"] == version + 1
    assert waited < 0.9, waited  # looked at every 40 ms, not every second


def test_every_ipv6_interface_is_named_by_this_machine():
    try:
        s = ConsoleServer(None, host="::", port=0)
    except ValueError:
        pytest.skip("no IPv6 here")
    try:
        assert s._socket.family == socket.AF_INET6
        assert s.url == f"http://{socket.gethostname()}:{s.port}/?token={s.token}"
    finally:
        s.stop()
