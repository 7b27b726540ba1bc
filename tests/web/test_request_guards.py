"""The console's guards, on the real app and a real web teacher, without a browser (issue 29).

A :class:`~ilrl.web.teacher.WebTeacher` on the sorting example (its env is
cheap) asks questions from a thread that stands in for the learner's; the
requests go to its Starlette app through Starlette's ``TestClient`` (or, for
the race of concurrent answers, to the uvicorn server it started). What a
hostile probe found is checked here: an answer to a proposal that is no
bool, an answer of the other kind, uploads that declare huge arrays, JSON
nested deep or with a lone surrogate, losers of a race for the last
question, and a resumed console's address; the fuzz tests then throw random
bodies, uploads, text and nesting at every route. The property throughout:
never a 5xx, always an answer in bounded time, and a refused request leaves
the pending question and the learner's answers as they were.
"""

from __future__ import annotations

import base64
import concurrent.futures
import contextlib
import io
import json
import socket
import threading
import time
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

sorting = pytest.importorskip("ilrl_sorting")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from numpy.lib import format as npy  # noqa: E402
from starlette.testclient import TestClient  # noqa: E402

from ilrl.actions import ActionSequence  # noqa: E402
from ilrl.web.teacher import WebTeacher  # noqa: E402
from ilrl.web.view import GenericView  # noqa: E402

#: Seconds any request may take here; a refusal takes milliseconds.
BOUND = 5.0
SLIDE = "grasp:item retract:rest"


class Console:
    """A web teacher whose questions a thread asks, as the learner's loop would.

    ``kinds`` are asked in turn (``"propose"``: judge ``SLIDE``), forever
    unless ``once``; each answer the learner's side gets is kept in ``answers``.
    """

    def __init__(self, kinds: tuple[str, ...] = ("propose",), once: bool = False, **kw: Any):
        self.env = sorting.SortingEnv()
        self.env.reset(seed=0)
        view = GenericView(sorting.SortingSegmenter())
        self.teacher = WebTeacher(view, self.env, port=0, output=io.StringIO(), **kw)
        self.answers: list[Any] = []
        self.kinds, self.once = kinds, once
        self.thread = threading.Thread(target=self._learn, daemon=True)
        self.thread.start()
        self.client = TestClient(
            self.teacher.server.app(), headers={"X-Token": self.teacher.server.token}
        )

    def _learn(self) -> None:
        from ilrl.teaching import TeacherQuit

        with contextlib.suppress(TeacherQuit):  # the console closed: the test is over
            self._learn_on()

    def _learn_on(self) -> None:
        for i in range(1 if self.once else 10**9):
            kind = self.kinds[i % len(self.kinds)]
            if kind == "propose":
                answer = self.teacher.judge(self.env, ActionSequence.parse(SLIDE))
            else:
                answer = self.teacher.demonstrate(self.env)
            self.answers.append(answer)
            if self.teacher.server.stopped:
                return

    def question(self) -> dict[str, Any]:
        """The pending question (waits for it)."""
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            q = self.teacher.snapshot()["question"]
            if q is not None:
                return q
            time.sleep(0.01)
        raise AssertionError("no question was asked")

    def post(self, route: str, body: Any = None, raw: bytes | None = None) -> tuple[int, dict]:
        """POST a JSON body (or raw bytes); the status and the JSON answer, timed."""
        t0 = time.monotonic()
        if raw is None:
            raw = json.dumps(body).encode()
        response = self.client.post(route, content=raw)
        assert time.monotonic() - t0 < BOUND, f"{route} took {time.monotonic() - t0:.1f} s"
        return response.status_code, response.json()

    def unchanged(self, before: dict[str, Any], n_answers: int) -> None:
        after = self.teacher.snapshot()
        assert after["question"] == before["question"] and after["version"] == before["version"]
        assert len(self.answers) == n_answers

    def close(self) -> None:
        self.client.close()
        self.teacher.close()
        self.env.close()


@pytest.fixture
def console():
    made: list[Console] = []

    def make(*kinds: str, once: bool = False, **kw: Any) -> Console:
        made.append(Console(kinds or ("propose",), once=once, **kw))
        return made[-1]

    yield make
    for c in made:
        c.close()


def npz(**members: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **members)
    return buffer.getvalue()


def declaring(shape: tuple[int, ...], descr: str = "<f8", name: str = "t") -> bytes:
    """A zip whose one ``.npy`` member is only a header that declares ``shape`` of ``descr``."""
    header = io.BytesIO()
    npy.write_array_header_1_0(header, {"descr": descr, "fortran_order": False, "shape": shape})
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        archive.writestr(f"{name}.npy", header.getvalue())
    return buffer.getvalue()


def b64(raw: bytes) -> str:
    return base64.b64encode(raw).decode()


# ------------------------------------------------------------- judge
@pytest.mark.parametrize("answer", ["no", "False", "false", "yes", 2, 1, 0, 1.0, None, [], {}])
def test_an_answer_to_a_proposal_that_is_no_bool_is_refused_and_changes_nothing(console, answer):
    c = console()
    q = c.question()
    before = c.teacher.snapshot()
    status, reply = c.post("/api/judge", {"question": q["id"], "approve": answer})
    assert status == 400
    assert reply["error"].startswith("an answer to a proposal is approve (true) or reject (false)")
    assert repr(answer) in reply["error"] and "\n" not in reply["error"]
    c.unchanged(before, 0)
    # The question is still pending: a real answer is taken, and the learner gets a bool.
    assert c.post("/api/judge", {"question": q["id"], "approve": False})[0] == 200
    deadline = time.monotonic() + BOUND
    while not c.answers and time.monotonic() < deadline:
        time.sleep(0.01)
    assert c.answers[0] is False


def test_nan_or_infinity_as_an_answer_is_refused(console):
    c = console()
    q = c.question()
    before = c.teacher.snapshot()
    for constant in ("NaN", "Infinity", "-Infinity"):
        raw = f'{{"question": "{q["id"]}", "approve": {constant}}}'.encode()
        status, reply = c.post("/api/judge", raw=raw)
        assert status == 400 and constant in reply["error"]
    c.unchanged(before, 0)


def test_an_answer_of_the_other_kind_is_refused(console):
    c = console("propose", "demonstrate")
    q = c.question()
    before = c.teacher.snapshot()
    status, reply = c.post("/api/demonstrate", {"question": q["id"], "sequence": SLIDE})
    assert status == 409 and "asks for 'propose'" in reply["error"]
    c.unchanged(before, 0)
    assert c.post("/api/judge", {"question": q["id"], "approve": True})[0] == 200
    q2 = c.question()
    while q2["id"] == q["id"]:
        q2 = c.question()
    assert q2["kind"] == "demonstrate"
    before = c.teacher.snapshot()
    status, reply = c.post("/api/judge", {"question": q2["id"], "approve": True})
    assert status == 409 and "asks for 'demonstrate'" in reply["error"]
    c.unchanged(before, 1)


# ------------------------------------------------------------ limits
def test_a_request_over_32_mib_is_refused_before_it_is_read(console):
    c = console("demonstrate")
    q = c.question()
    before = c.teacher.snapshot()
    data = "A" * (45 * 2**20)  # base64 of a 33.75 MiB file
    status, reply = c.post("/api/upload", {"question": q["id"], "name": "big.npz", "data": data})
    assert status == 413 and "larger than 32 MiB" in reply["error"]
    c.unchanged(before, 0)


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        (declaring((10**12,)), "declares 1,000,000,000,000 samples, more than the 100,000"),
        (declaring((100_001,), "|b1"), "declares 100,001 samples"),
        (declaring((1, 10**7)), "its arrays declare more than 64 MiB"),
        (declaring((), "<U17000000"), "its arrays declare more than 64 MiB"),
        (declaring((2,), "|O"), "holds Python objects"),
        (b"\x00" * 300, "it is not an .npz file"),
        (b"PK\x03\x04" + b"junk" * 50, "truncated or corrupted"),
        (npz(t=np.zeros(3))[:60], "truncated or corrupted"),
    ],
)
def test_an_upload_is_judged_by_what_it_declares_before_anything_is_allocated(
    console, raw, message
):
    c = console("demonstrate")
    q = c.question()
    before = c.teacher.snapshot()
    t0 = time.monotonic()
    status, reply = c.post(
        "/api/upload", {"question": q["id"], "name": "probe.npz", "data": b64(raw)}
    )
    assert time.monotonic() - t0 < 1.0
    assert status == 400 and message in reply["error"], reply
    assert reply["error"].startswith("probe.npz ") and "\n" not in reply["error"]
    assert "allow_pickle" not in reply["error"] and "Error" not in reply["error"]
    c.unchanged(before, 0)


def test_limits_of_what_a_file_may_declare_are_where_they_are_documented():
    from ilrl.web.refusal import Refused
    from ilrl.web.upload import check_npz

    check_npz(declaring((100_000, 3)), "ok.npz")  # 2.4 MB of samples: a long recording
    check_npz(declaring((), "<U16000000"), "ok.npz")  # 61 MiB: under the limit
    with pytest.raises(Refused, match="100,001 samples"):
        check_npz(declaring((100_001,)), "long.npz")
    with pytest.raises(Refused, match="more than 64 MiB"):
        check_npz(declaring((), "<U17000000"), "big.npz")
    many = io.BytesIO()
    with zipfile.ZipFile(many, "w") as archive:
        for i in range(65):
            archive.writestr(f"m{i}.npy", npy.magic(1, 0))
    with pytest.raises(Refused, match="65 members"):
        check_npz(many.getvalue(), "many.npz")


def test_a_real_trajectory_file_passes_the_checks_and_is_read(console, tmp_path: Path):
    from ilrl.demonstrations import save_demonstration

    c = console("demonstrate")
    q = c.question()
    demo = sorting.SortingTeacher().demonstrate(c.env)
    raw = save_demonstration(tmp_path / "shown.npz", demo).read_bytes()
    status, reply = c.post(
        "/api/upload", {"question": q["id"], "name": "shown.npz", "data": b64(raw)}
    )
    assert status == 200, reply


@pytest.mark.parametrize(
    "raw",
    [
        b"[" * 50_000 + b"]" * 50_000,
        b'{"question": ' + b'{"a": ' * 3000 + b"1" + b"}" * 3001,
        b'{"question": [[[[[[[[[["deep"]]]]]]]]]]}',
    ],
    ids=["array", "object", "ten-levels"],
)
def test_json_nested_deep_is_refused(console, raw):
    c = console()
    c.question()
    before = c.teacher.snapshot()
    status, reply = c.post("/api/judge", raw=raw)
    assert status == 400, reply
    assert reply["error"] in (
        "the request is nested deeper than 8 levels; reload the page",
        "the request is not a JSON object; reload the page",
    )
    c.unchanged(before, 0)


@pytest.mark.parametrize(
    ("route", "field"),
    [("/api/check", "sequence"), ("/api/demonstrate", "sequence"), ("/api/upload", "name")],
)
def test_a_lone_surrogate_is_refused_in_one_line(console, route, field):
    c = console("demonstrate")
    q = c.question()
    before = c.teacher.snapshot()
    body = {"question": q["id"], "sequence": SLIDE, "name": "a.npz", "data": b64(b"x")}
    body[field] = "grasp:\ud800 retract:rest" if field == "sequence" else "\udfff.npz"
    status, reply = c.post(route, raw=json.dumps(body).encode())  # ensure_ascii: \\udfff
    assert status == 400 and "lone surrogate" in reply["error"], reply
    c.unchanged(before, 0)


# --------------------------------------------------------------- races
def test_concurrent_answers_to_the_last_question_get_one_taken_and_the_rest_409_at_once(console):
    import urllib.error
    import urllib.request

    c = console(once=True)  # the run's last question: nobody asks after it
    q = c.question()
    url = f"http://127.0.0.1:{c.teacher.server.port}/api/judge"
    headers = {"X-Token": c.teacher.server.token, "Content-Type": "application/json"}
    barrier = threading.Barrier(20)

    def answer(i: int) -> tuple[int, float, str]:
        body = json.dumps({"question": q["id"], "approve": i % 2 == 0}).encode()
        request = urllib.request.Request(url, data=body, headers=headers, method="POST")
        barrier.wait()
        t0 = time.monotonic()
        try:
            with urllib.request.urlopen(request, timeout=30) as response:
                status, reply = response.status, json.loads(response.read())
        except urllib.error.HTTPError as error:
            status, reply = error.code, json.loads(error.read())
        return status, time.monotonic() - t0, reply.get("error", "")

    with concurrent.futures.ThreadPoolExecutor(20) as pool:
        results = list(pool.map(answer, range(20)))
    statuses = sorted(s for s, _, _ in results)
    assert statuses == [200] + [409] * 19, results
    assert max(t for _, t, _ in results) < BOUND
    assert all("already answered" in e for s, _, e in results if s == 409)
    c.thread.join(BOUND)
    assert len(c.answers) == 1


def test_a_job_submitted_when_no_question_is_pending_is_refused_not_queued(console):
    # The race the drain cannot see: a request checked while its question was
    # pending, submitted just after the learner took another answer to it.
    from ilrl.web.refusal import Refused

    c = console(once=True)
    q = c.question()
    assert c.post("/api/judge", {"question": q["id"], "approve": True})[0] == 200
    c.thread.join(BOUND)
    future = c.teacher.submit(lambda: {"ok": True})
    with pytest.raises(Refused, match="no longer pending") as refusal:
        future.result(timeout=0)
    assert refusal.value.status == 409


def test_an_answer_after_the_run_has_ended_is_refused_at_once(console):
    c = console(once=True)
    q = c.question()
    c.teacher.close()
    c.thread.join(BOUND)  # the question it waited on ended: TeacherQuit
    assert not c.thread.is_alive() and not c.answers
    # The server is stopped: its app is still callable, and refuses.
    status, reply = c.post("/api/judge", {"question": q["id"], "approve": True})
    assert status == 409 and "The run has finished" in reply["error"], reply


def test_an_answer_the_robot_does_not_take_in_time_gets_a_503_not_a_hang(console, monkeypatch):
    import ilrl.web.server as server

    c = console("demonstrate")
    q = c.question()
    slow = c.teacher.view.dry_run

    def dry_run(env, sequence):
        time.sleep(1.0)  # a dry run stuck longer than the wait
        return slow(env, sequence)

    monkeypatch.setattr(server, "ANSWER_WAIT", 0.2)
    monkeypatch.setattr(c.teacher.view, "dry_run", dry_run)
    status, reply = c.post("/api/check", {"question": q["id"], "sequence": SLIDE})
    assert status == 503 and "did not take the answer in time" in reply["error"]
    assert "look before answering again" in reply["error"]
    # A job the request gave up on before it ran is not run, and the learner's
    # thread goes on: the next answer is taken.
    for _ in range(2):
        assert c.post("/api/check", {"question": q["id"], "sequence": SLIDE})[0] == 503
    monkeypatch.setattr(server, "ANSWER_WAIT", 60)
    plan = str(sorting.SortingTeacher().plan(c.env))
    status, reply = c.post("/api/demonstrate", {"question": q["id"], "sequence": plan})
    assert status == 200 and reply.get("ok"), reply
    c.thread.join(0.1)
    assert c.thread.is_alive()
    deadline = time.monotonic() + BOUND
    while not c.answers and time.monotonic() < deadline:
        time.sleep(0.01)
    assert len(c.answers) == 1


# -------------------------------------------------------------- resume
def test_a_resumed_console_keeps_its_address_so_an_open_page_reconnects(tmp_path: Path):
    address = tmp_path / "console.json"
    env = sorting.SortingEnv()
    view = GenericView(sorting.SortingSegmenter())
    first = WebTeacher(view, env, port=0, output=io.StringIO(), address=address)
    url = first.url
    first.close()
    assert address.stat().st_mode & 0o077 == 0  # the token is a password
    again = WebTeacher(view, env, port=0, output=io.StringIO(), address=address)
    assert again.url == url
    again.close()
    # Its port taken since: a new port, the same token; the printed URL is the new one.
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", again.server.port))
        taken.listen(1)
        moved = WebTeacher(view, env, port=0, output=io.StringIO(), address=address)
        assert moved.server.port != again.server.port
        assert moved.server.token == again.server.token
        moved.close()
    # A damaged file is no reason to stop: a new address.
    address.write_text("{not json")
    fresh = WebTeacher(view, env, port=0, output=io.StringIO(), address=address)
    assert fresh.server.token != again.server.token
    fresh.close()
    env.close()


# ------------------------------------------------------------------ fuzz
ROUTES = ["/api/judge", "/api/check", "/api/preview", "/api/demonstrate", "/api/upload"]
#: Text of every kind, lone surrogates included (json.dumps writes them as \\udXXX escapes).
TEXT = st.one_of(
    st.text(max_size=40),
    st.text(st.characters(categories=["Cs", "Co", "Zs", "Mn", "So"]), max_size=10),
    st.sampled_from([SLIDE, "grasp:item", "grasp:item:rest", "x" * 5000, "\ud800", ""]),
)
JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | TEXT,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(TEXT, inner, max_size=4),
    max_leaves=12,
)
HEADERS = st.builds(
    lambda shape, descr: declaring(tuple(shape), descr),
    st.lists(st.integers(0, 10**13), max_size=3),
    st.sampled_from(["<f8", "|b1", "<U9", "|O", "<i8", "|V8", "<c16", "S3"]),
)
UPLOAD = st.one_of(
    st.binary(max_size=300).map(b64),
    HEADERS.map(b64),
    st.binary(max_size=300).map(lambda b: b64(b"PK\x03\x04" + b)),
    TEXT,
    JSON,
)
FUZZ = settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@pytest.fixture(scope="module")
def fuzzed():
    c = Console(("propose", "demonstrate"))
    yield c
    c.close()


def check(c: Console, route: str, raw: bytes) -> None:
    before, n = c.teacher.snapshot(), len(c.answers)
    t0 = time.monotonic()
    response = c.client.post(route, content=raw)
    assert time.monotonic() - t0 < BOUND
    assert response.status_code < 500, response.text
    if response.status_code >= 400:
        error = response.json()["error"]
        assert error and "\n" not in error and "Traceback" not in error
        c.unchanged(before, n)


@FUZZ
@given(route=st.sampled_from(ROUTES), raw=st.binary(max_size=200))
def test_fuzz_raw_bodies(fuzzed, route, raw):
    fuzzed.question()
    check(fuzzed, route, raw)


@FUZZ
@given(route=st.sampled_from(ROUTES), body=JSON)
def test_fuzz_json_values(fuzzed, route, body):
    fuzzed.question()
    check(fuzzed, route, json.dumps(body).encode())


@FUZZ
@given(
    route=st.sampled_from(ROUTES),
    real_id=st.booleans(),
    fields=st.fixed_dictionaries(
        {},
        optional={
            "approve": JSON,
            "sequence": TEXT,
            "confirm": JSON,
            "name": TEXT,
            "data": UPLOAD,
            "said": TEXT,
            "choice": st.sampled_from(["said", "segmented", None, 1]),
        },
    ),
)
def test_fuzz_answers_to_the_pending_question(fuzzed, route, real_id, fields):
    q = fuzzed.question()
    body = {"question": q["id"] if real_id else f"{q['id']}x", **fields}
    check(fuzzed, route, json.dumps(body).encode())


@FUZZ
@given(
    depth=st.integers(1, 3000),
    opener=st.sampled_from(["[", '{"a":']),
    route=st.sampled_from(ROUTES),
)
def test_fuzz_nesting(fuzzed, depth, opener, route):
    fuzzed.question()
    closer = "]" if opener == "[" else "}"
    inner = '"x"' if opener == "[" else "1"
    raw = ('{"question": ' + opener * depth + inner + closer * depth + "}").encode()
    check(fuzzed, route, raw)


@FUZZ
@given(
    name=st.text(max_size=30),
    since=st.text(max_size=12).filter(lambda t: not t.strip().lstrip("+-").isdigit()),
)
def test_fuzz_the_get_routes(fuzzed, name, since):
    from urllib.parse import quote

    fuzzed.question()
    for path in (f"/img/{quote(name, safe='')}", f"/api/state?since={quote(since)}"):
        t0 = time.monotonic()
        response = fuzzed.client.get(path)
        assert time.monotonic() - t0 < BOUND  # a since that is no version: no long poll
        assert response.status_code in (200, 404), (path, response.status_code)
