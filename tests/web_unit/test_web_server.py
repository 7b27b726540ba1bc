"""The console's server, route by route (:mod:`ilrl.web.server`), through Starlette's TestClient.

What every request gets: the token's check (a 403 page or JSON), the
security headers, the request's size limit and JSON checks, the long poll of
the state, the images, which route takes which answer from which field, and
what a refusal or an answer the robot does not take in time becomes.
"""

from __future__ import annotations

import io
import json
import socket
import threading
import time
import urllib.request
from typing import Any

import pytest

sorting = pytest.importorskip("ilrl_sorting")
pytest.importorskip("starlette", exc_type=ModuleNotFoundError)

from starlette.testclient import TestClient  # noqa: E402

import ilrl.web.server as server_module  # noqa: E402
from ilrl.actions import ActionSequence  # noqa: E402
from ilrl.records import Episode  # noqa: E402
from ilrl.teaching import Permission, TeacherQuit  # noqa: E402
from ilrl.web.refusal import MAX_UPLOAD_BYTES, Refused  # noqa: E402
from ilrl.web.server import MAX_DEPTH, ConsoleServer, parse_body  # noqa: E402
from ilrl.web.teacher import WebTeacher  # noqa: E402
from ilrl.web.view import GenericView  # noqa: E402

TASK = {"kind": 2, "item": 0.3, "tote": 0.9, "fragile": False}
SLIDE = "grasp:item slide:bin_2 retract:rest"
LIFT = "grasp:item place:bin_2 retract:rest"
WAIT = 10.0
HEADERS = {
    "cache-control": "no-store",
    "referrer-policy": "no-referrer",
    "x-frame-options": "DENY",
    "x-content-type-options": "nosniff",
    "content-security-policy": "default-src 'self'; img-src 'self' data: blob:; "
    "script-src 'self' 'unsafe-inline'; style-src 'self' 'unsafe-inline'; frame-ancestors 'none'",
}


# ----------------------------------------------------------- parse_body
def refusal(raw: bytes) -> str:
    with pytest.raises(Refused) as caught:
        parse_body(raw)
    assert caught.value.status == 400
    return str(caught.value)


def nested(depth: int, leaf: Any = 1) -> Any:
    value: Any = leaf
    for i in range(depth):
        value = {"k": value} if i % 2 else [value]
    return value


def test_a_json_object_is_read_and_no_body_is_an_empty_one():
    assert parse_body(b'{"question": "q1", "approve": true, "n": [1, 2.5]}') == {
        "question": "q1",
        "approve": True,
        "n": [1, 2.5],
    }
    assert parse_body(b"") == {}


@pytest.mark.parametrize("name", ["NaN", "Infinity", "-Infinity"])
def test_nan_and_infinity_are_refused_by_name(name):
    assert refusal(f'{{"approve": {name}}}'.encode()) == (
        f"the request holds {name}, which is no number of the page; reload it"
    )


@pytest.mark.parametrize("raw", [b"{", b"approve", b"\xff\xfe{}", b'{"a": 1} x'])
def test_what_is_no_json_is_refused(raw):
    assert refusal(raw) == "the request is not JSON; reload the page"


@pytest.mark.parametrize("raw", [b"[]", b"1", b'"q1"', b"null", b"true"])
def test_json_that_is_no_object_is_refused(raw):
    assert refusal(raw) == "the request is not a JSON object; reload the page"


def test_nesting_up_to_the_limit_is_read_and_one_level_more_is_refused():
    deep = f"the request is nested deeper than {MAX_DEPTH} levels; reload the page"
    assert MAX_DEPTH == 8
    ok = {"a": nested(MAX_DEPTH - 1)}  # the object itself is level 1
    assert parse_body(json.dumps(ok).encode()) == ok
    assert refusal(json.dumps({"a": nested(MAX_DEPTH)}).encode()) == deep
    assert refusal(json.dumps({"a": nested(MAX_DEPTH, "")}).encode()) == deep
    # Deeper than the parser recurses: refused by the same words, not a crash.
    assert refusal(b'{"a": ' + b"[" * 100_000 + b"]" * 100_000 + b"}") == deep


def test_nesting_is_counted_down_every_branch():
    wide = {"a": 1, "b": [1, 2, {"c": "x"}], "d": nested(MAX_DEPTH - 1)}
    assert parse_body(json.dumps(wide).encode()) == wide
    wide["b"] = [1, nested(MAX_DEPTH - 1), 3]
    assert refusal(json.dumps(wide).encode()).startswith("the request is nested deeper")


@pytest.mark.parametrize(
    "raw",
    [
        b'{"sequence": "\\ud800"}',
        b'{"\\udfff": 1}',  # a key
        b'{"a": [1, {"b": ["x", "\\ud800"]}]}',  # deep in a list
    ],
)
def test_a_lone_surrogate_anywhere_is_refused(raw):
    assert refusal(raw) == (
        "the request has text that is not valid Unicode (a lone surrogate such as \\ud800); "
        "type it again or choose the file again"
    )


def test_a_surrogate_pair_is_text():
    assert parse_body(b'{"name": "\\ud83d\\ude00.npz"}') == {"name": "\U0001f600.npz"}


# ------------------------------------------------------------ addresses
@pytest.mark.parametrize("port", [True, -1, 65536, "8000", 80.0, None])
def test_a_port_that_is_no_port_is_refused(port):
    with pytest.raises(ValueError) as caught:
        ConsoleServer(None, port=port)
    assert str(caught.value) == f"--port must be an integer in 0..65535, got {port!r}"


def test_a_taken_port_is_refused_with_what_to_do():
    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen(1)
    port = taken.getsockname()[1]
    try:
        with pytest.raises(ValueError) as caught:
            ConsoleServer(None, port=port)
    finally:
        taken.close()
    assert str(caught.value) == (
        f"the teaching console cannot listen on 127.0.0.1:{port} (Address already in use); "
        "choose another --port (--port 0 picks a free one) or another --host"
    )


def test_a_host_that_is_no_address_is_refused():
    with pytest.raises(ValueError, match=r"cannot listen on no\.such\.host\.invalid:0 \("):
        ConsoleServer(None, host="no.such.host.invalid", port=0)


def test_the_url_names_the_address_the_port_and_the_token():
    s = ConsoleServer(None, port=0, token="t" * 22)
    try:
        assert s.port > 0 and s.host == "127.0.0.1" and s.token == "t" * 22
        assert s.url == f"http://127.0.0.1:{s.port}/?token={'t' * 22}"
        assert s._socket.getsockname() == ("127.0.0.1", s.port)
        assert s._socket.getsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR)
        assert not s.stopped
    finally:
        s.stop()


def test_a_random_token_is_128_bits_of_url_safe_text_per_server():
    a, b = ConsoleServer(None, port=0), ConsoleServer(None, port=0)
    try:
        assert len(a.token) == 22 and a.token != b.token
        assert a.token.replace("-", "").replace("_", "").isalnum()
        assert a.url.endswith(f"/?token={a.token}")
    finally:
        a.stop()
        b.stop()


def test_an_ipv6_host_is_bracketed_in_the_url():
    try:
        s = ConsoleServer(None, host="::1", port=0)
    except ValueError:
        pytest.skip("no IPv6 loopback here")
    try:
        assert s._socket.family == socket.AF_INET6
        assert s.url.startswith(f"http://[::1]:{s.port}/?token=")
    finally:
        s.stop()


@pytest.mark.parametrize("host", ["0.0.0.0", ""])
def test_every_interface_is_named_by_this_machine(host):
    s = ConsoleServer(None, host=host, port=0)
    try:
        assert s.url == f"http://{socket.gethostname()}:{s.port}/?token={s.token}"
    finally:
        s.stop()


def test_stop_closes_the_socket_and_is_idempotent():
    s = ConsoleServer(None, port=0)
    s.stop()
    assert s.stopped and s._socket.fileno() == -1
    s.stop()
    assert s.stopped


# ---------------------------------------------------------------- routes
class Console:
    """A web teacher with a thread that asks ``kinds`` in turn, as the learner does."""

    def __init__(self, *kinds: str) -> None:
        self.env = sorting.SortingEnv()
        self.env.reset(seed=0, options=TASK)
        view = GenericView(sorting.SortingSegmenter())
        self.teacher = WebTeacher(view, self.env, port=0, output=io.StringIO())
        self.answers: list[Any] = []
        self.server = self.teacher.server
        self.client = TestClient(self.server.app(), headers={"X-Token": self.server.token})
        if kinds:
            threading.Thread(target=self._learn, args=(kinds,), daemon=True).start()

    def _learn(self, kinds: tuple[str, ...]) -> None:
        try:
            for kind in kinds:
                if kind == "propose":
                    self.answers.append(self.teacher.judge(self.env, ActionSequence.parse(SLIDE)))
                elif kind == "act":
                    with self.teacher._lock:
                        self.teacher.step_through = True
                    self.answers.append(self.teacher.permit(self.env, ActionSequence.parse(LIFT)))
                else:
                    self.answers.append(self.teacher.demonstrate(self.env))
        except TeacherQuit:
            pass

    def question(self, previous: str | None = None) -> dict[str, Any]:
        deadline = time.monotonic() + WAIT
        while time.monotonic() < deadline:
            q = self.teacher.snapshot()["question"]
            if q is not None and q["id"] != previous:
                return q
            time.sleep(0.01)
        raise AssertionError("no question was asked")

    def post(self, route: str, body: Any) -> tuple[int, dict[str, Any]]:
        response = self.client.post(route, content=json.dumps(body).encode())
        assert {k: response.headers[k] for k in HEADERS} == HEADERS
        return response.status_code, response.json()

    def close(self) -> None:
        self.client.close()
        self.teacher.close()


@pytest.fixture
def console():
    made: list[Console] = []

    def make(*kinds: str) -> Console:
        made.append(Console(*kinds))
        return made[-1]

    yield make
    for c in made:
        c.close()


def test_every_route_needs_the_token(console):
    c = console()
    bare = TestClient(c.server.app())
    for path in ("/", "/img/figure-0.png", "/nothing"):
        for query in ("", "?token=wrong", f"?token={c.server.token}x"):
            response = bare.get(path + query)
            assert response.status_code == 403
            assert response.headers["content-type"].startswith("text/html")
            assert response.text == server_module._FORBIDDEN
            assert {k: response.headers[k] for k in HEADERS} == HEADERS
    for path in ("/api/state", "/api/judge"):
        response = bare.get(path, headers={"X-Token": "wrong"})
        assert response.status_code == 403
        assert response.json() == {"error": "403: the console's token is missing or wrong"}
        assert {k: response.headers[k] for k in HEADERS} == HEADERS
    assert bare.get(f"/?token={c.server.token}").status_code == 200
    assert bare.get("/", headers={"X-Token": c.server.token}).status_code == 200
    # The query's token is read first: a wrong one is not saved by a right header.
    wrong_query = bare.get("/?token=wrong", headers={"X-Token": c.server.token})
    assert wrong_query.status_code == 403
    assert bare.get("/?token=", headers={"X-Token": c.server.token}).status_code == 200


def test_the_page_is_the_packaged_html_with_the_security_headers(console):
    from importlib import resources

    c = console()
    response = c.client.get("/")
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("text/html")
    assert response.text == resources.files("ilrl.web").joinpath("page.html").read_text("utf-8")
    assert {k: response.headers[k] for k in HEADERS} == HEADERS


def test_the_state_is_the_teachers_snapshot(console):
    c = console()
    for since in ("", "?since=-1", "?since=x", "?since=1.5"):
        response = c.client.get("/api/state" + since)
        assert response.status_code == 200
        assert response.json() == c.teacher.snapshot()
        assert {k: response.headers[k] for k in HEADERS} == HEADERS


def test_the_state_waits_for_a_change_and_answers_it_at_once(console):
    c = console()
    version = c.teacher.version
    changed = threading.Timer(0.3, lambda: c.teacher._publish(working="changed"))
    changed.start()
    t0 = time.monotonic()
    response = c.client.get(f"/api/state?since={version}")
    waited = time.monotonic() - t0
    changed.join()
    assert response.json()["version"] == version + 1
    assert response.json()["working"] == "changed"
    assert 0.25 <= waited < 1.5, waited


def test_the_state_of_a_stopped_console_is_answered_without_waiting(console):
    c = console()
    c.server.stopped = True
    try:
        t0 = time.monotonic()
        response = c.client.get(f"/api/state?since={c.teacher.version}")
        assert response.status_code == 200 and time.monotonic() - t0 < 1.0
    finally:
        c.server.stopped = False


def test_images_by_name_and_a_missing_one_is_a_404(console):
    c = console()
    c.teacher._keep("scene-q1.png", "image/png", b"\x89PNG data")
    response = c.client.get("/img/scene-q1.png")
    assert response.status_code == 200 and response.content == b"\x89PNG data"
    assert response.headers["content-type"] == "image/png"
    assert {k: response.headers[k] for k in HEADERS} == HEADERS
    missing = c.client.get("/img/scene-q0.png")
    assert missing.status_code == 404
    assert missing.text == "no such image (it may be an old one)"
    assert {k: missing.headers[k] for k in HEADERS} == HEADERS


def episode(n: int) -> Episode:
    seq = ActionSequence.parse(LIFT)
    return Episode(n, (0.0,), "demonstrate", None, None, seq, 1.0, True, None, 1.0, {})


def test_the_figure_is_drawn_once_per_count_of_episodes(console):
    from ilrl.web.figure import decisions_png

    c = console()
    response = c.client.get("/img/figure-0.png")
    assert response.status_code == 200 and response.headers["content-type"] == "image/png"
    assert response.content == decisions_png([])
    first = c.server.figure()
    assert c.server.figure() is first  # the cached bytes, not drawn again
    c.teacher.episodes.append(episode(1))
    second = c.server.figure()
    assert second != first and second == decisions_png([episode(1)])
    assert c.server._figure == (1, second)
    assert c.client.get("/img/figure-whatever.png").content == second


# ---------------------------------------------------------- request size
def test_a_declared_length_over_the_limit_is_refused_before_it_is_read(console):
    c = console("demonstrate")
    limit = MAX_UPLOAD_BYTES * 4 // 3 + 4096
    message = "the request is larger than 32 MiB (a trajectory file takes well under 1 MiB)"
    response = c.client.post(
        "/api/upload", content=b"{}", headers={"Content-Length": str(limit + 1)}
    )
    assert response.status_code == 413 and response.json() == {"error": message}


def test_the_size_limit_is_counted_on_what_arrives(console):
    c = console("demonstrate")
    q = c.question()
    limit = MAX_UPLOAD_BYTES * 4 // 3 + 4096
    message = "the request is larger than 32 MiB (a trajectory file takes well under 1 MiB)"
    head = json.dumps({"question": q["id"], "name": "f.npz", "data": ""})[:-3].encode()
    # Exactly the limit, no length declared: read, and refused for its (empty) file.
    body = head + b'"' + b"A" * (limit - len(head) - 4) + b'"}'
    assert len(body) == limit - 1

    def chunks(data: bytes):
        for i in range(0, len(data), 2**20):
            yield data[i : i + 2**20]

    at = c.client.post("/api/upload", content=chunks(body + b" "))
    assert at.status_code == 400, at.json()
    over = c.client.post("/api/upload", content=chunks(body + b"  "))
    assert over.status_code == 413 and over.json() == {"error": message}
    declared = c.client.post("/api/upload", content=body + b" ")
    assert declared.status_code == 400  # its declared length is the limit: read
    assert c.teacher.snapshot()["question"]["id"] == q["id"]


# ------------------------------------------------------ answers by route
def test_a_proposal_is_judged_by_its_approve_field(console):
    c = console("propose", "propose")
    q = c.question()
    status, reply = c.post("/api/judge", {"question": q["id"], "approve": True})
    assert (status, reply) == (200, {"ok": True, "summary": f"approved {SLIDE}"})
    q2 = c.question(q["id"])
    status, reply = c.post("/api/judge", {"question": q2["id"], "approve": False})
    assert status == 200 and reply["summary"] == f"rejected {SLIDE}"
    deadline = time.monotonic() + WAIT
    while len(c.answers) < 2 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert c.answers == [True, False]


def test_an_autonomous_sequence_is_permitted_by_its_go_field(console):
    c = console("act", "act")
    q = c.question()
    assert q["kind"] == "act"
    status, reply = c.post("/api/judge", {"question": q["id"], "approve": True})
    assert status == 409 and reply["error"] == "this question asks for 'act', not this answer"
    status, reply = c.post("/api/permit", {"question": q["id"], "go": True})
    assert (status, reply) == (200, {"ok": True, "summary": f"let run {LIFT}"})
    q2 = c.question(q["id"])
    status, reply = c.post("/api/permit", {"question": q2["id"], "go": False})
    assert (status, reply) == (200, {"ok": True, "summary": f"stopped {LIFT}"})
    deadline = time.monotonic() + WAIT
    while len(c.answers) < 2 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert c.answers == [Permission.GO, Permission.STOP]


def test_only_a_proposal_is_judged_and_only_a_demonstration_demonstrated(console):
    c = console("demonstrate")
    q = c.question()
    for route, body in [
        ("/api/judge", {"approve": True}),
        ("/api/permit", {"go": True}),
    ]:
        status, reply = c.post(route, {"question": q["id"], **body})
        assert status == 409
        assert reply["error"] == "this question asks for 'demonstrate', not this answer"


def test_check_and_preview_read_the_sequence_field_for_every_question(console):
    c = console("propose")
    q = c.question()
    status, reply = c.post("/api/check", {"question": q["id"], "sequence": LIFT})
    assert status == 200 and reply["dry_run"]["sequence"] == LIFT
    status, reply = c.post("/api/preview", {"question": q["id"], "sequence": LIFT})
    assert status == 400 and reply["error"].startswith("SortingEnv draws no episodes")
    status, reply = c.post("/api/preview", {"question": q["id"], "sequence": 5})
    assert status == 400 and reply["error"].startswith("give the demonstration as text")
    status, reply = c.post("/api/demonstrate", {"question": q["id"], "sequence": LIFT})
    assert status == 409 and reply["error"] == "this question asks for 'propose', not this answer"
    status, reply = c.post("/api/upload", {"question": q["id"], "data": "x"})
    assert status == 409 and reply["error"] == "this question asks for 'propose', not this answer"


def test_a_demonstration_reads_the_sequence_and_confirm_fields(console):
    c = console("demonstrate")
    q = c.question()
    status, reply = c.post("/api/demonstrate", {"question": q["id"], "sequence": SLIDE})
    assert status == 200 and reply["needs_confirmation"] is True and reply["confirm"] == SLIDE
    status, reply = c.post(
        "/api/demonstrate", {"question": q["id"], "sequence": SLIDE, "confirm": SLIDE}
    )
    assert (status, reply) == (200, {"ok": True, "summary": f"demonstrated {SLIDE}"})
    deadline = time.monotonic() + WAIT
    while not c.answers and time.monotonic() < deadline:
        time.sleep(0.01)
    (demo,) = c.answers
    assert str(demo.intended) == SLIDE and demo.exact


def test_an_upload_reads_its_name_data_said_choice_and_confirm_fields(console, tmp_path):
    import base64

    from ilrl.demonstrations import Demonstration, save_demonstration

    c = console("demonstrate")
    q = c.question()
    env = sorting.SortingEnv()
    env.reset(seed=0, options=TASK)
    trajectory = env.simulate(ActionSequence.parse(LIFT))["trajectory"]
    path = save_demonstration(tmp_path / "d.npz", Demonstration(trajectory, None, {}))
    data = base64.b64encode(path.read_bytes()).decode()
    body = {"question": q["id"], "name": "mine.npz", "data": data, "said": SLIDE}
    status, reply = c.post("/api/upload", body)
    assert (status, reply) == (200, {"mismatch": True, "segmented": LIFT, "said": SLIDE})
    status, reply = c.post("/api/upload", {**body, "choice": "said"})
    assert status == 200 and reply["confirm"] == f"said {SLIDE}"
    status, reply = c.post("/api/upload", {**body, "choice": "said", "confirm": f"said {SLIDE}"})
    assert (status, reply) == (
        200,
        {"ok": True, "summary": f"trajectory mine.npz: executed as said, {SLIDE}"},
    )


def test_an_answer_to_no_question_or_an_old_one_is_refused(console):
    c = console("propose")
    q = c.question()
    status, reply = c.post("/api/judge", {"approve": True})
    assert (status, reply) == (400, {"error": "the request names no question; reload the page"})
    status, reply = c.post("/api/judge", {"question": "q0-1", "approve": True})
    assert status == 409 and reply["error"].startswith("This question is no longer pending")
    status, reply = c.post("/api/judge", {"question": q["id"], "approve": "yes"})
    assert status == 400 and reply["error"].startswith("an answer to a proposal is approve")
    response = c.client.post("/api/judge", content=b"{nope")
    assert response.status_code == 400
    assert response.json() == {"error": "the request is not JSON; reload the page"}
    assert c.client.get("/api/judge").status_code == 405
    assert c.teacher.snapshot()["question"]["id"] == q["id"]


def test_an_answer_the_robot_does_not_take_in_time_gets_a_503(console, monkeypatch):
    c = console("propose")
    q = c.question()
    monkeypatch.setattr(server_module, "ANSWER_WAIT", 0.3)
    # The learner's thread is busy with a job that takes 1.5 s.
    c.teacher.submit(lambda: time.sleep(1.5) or {})
    t0 = time.monotonic()
    status, reply = c.post("/api/judge", {"question": q["id"], "approve": True})
    assert time.monotonic() - t0 < 1.4
    assert (status, reply) == (
        503,
        {
            "error": "the robot did not take the answer in time; the page shows whether it "
            "was taken: look before answering again"
        },
    )


def test_the_toggle_and_the_mark_are_answered_without_a_question(console):
    c = console()
    status, reply = c.post("/api/mode", {"step_through": True})
    assert (status, reply) == (200, {"ok": True, "step_through": True})
    assert c.teacher.step_through is True
    status, reply = c.post("/api/mode", {"step_through": "yes"})
    assert status == 400
    assert reply["error"] == (
        "step_through is true (pause before each autonomous episode) or false"
    )
    status, reply = c.post("/api/wrong", {"episode": 3})
    assert status == 409
    assert reply["error"] == (
        "episode 3 is not an episode of this run; only an autonomous episode can be marked wrong"
    )
    response = c.client.post("/api/mode", content=b"[1]")
    assert response.status_code == 400
    assert response.json() == {"error": "the request is not a JSON object; reload the page"}
    assert c.client.get("/api/mode").status_code == 405


# --------------------------------------------------------------- serving
def test_the_console_serves_over_http_in_a_daemon_thread(console):
    c = console()
    thread = c.server._thread
    assert thread is not None and thread.name == "ilrl-web" and thread.daemon
    with urllib.request.urlopen(c.teacher.url, timeout=10) as response:
        assert response.status == 200 and response.headers["X-Frame-Options"] == "DENY"
    c.close()
    assert not thread.is_alive() and c.server.stopped


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")
def test_start_says_so_when_the_server_cannot_run():
    s = ConsoleServer(None, port=0)
    s._socket.close()  # uvicorn cannot serve a closed socket
    try:
        with pytest.raises(ValueError) as caught:
            s.start()
        assert str(caught.value) == f"the teaching console could not start on 127.0.0.1:{s.port}"
    finally:
        s.stop()
