"""The teaching console's web server: Starlette routes served by uvicorn in a thread.

Why Starlette and uvicorn: the console is one page and a handful of JSON
routes, so a small, well-kept ASGI toolkit is enough; Starlette is what
FastAPI is built on (without the request models we do not need: the
teacher validates every answer itself and says what is wrong in words), and
uvicorn runs it in a background thread of the ``ilrl run`` process, so the
learner's loop stays in the main thread with its env. The page is plain
HTML and JavaScript (:file:`page.html`): no build step, no CDN, nothing to
download, and it works offline.

Security model (as Jupyter's):

- the server binds ``127.0.0.1`` by default: only this machine reaches it;
- every request needs the run's random token (``secrets.token_urlsafe``,
  128 bits), from the printed URL (``?token=``) or the ``X-Token`` header
  that the page sends; without it the answer is 403, and tokens are compared
  in constant time;
- the page is sent with ``no-store``, ``no-referrer`` (the token does not leak
  into other sites' logs), ``DENY`` framing and a same-origin content policy.

Anyone who has the URL can teach the run: share it like a password. Over a
network (``--host 0.0.0.0 --public``: ``ilrl run`` refuses such a host
without ``--public``) the traffic is plain HTTP; tunnel it (``ssh -L``)
instead.
"""

from __future__ import annotations

import asyncio
import hmac
import json
import secrets
import socket
import threading
import time
from importlib import resources
from typing import Any

from ilrl.web.refusal import MAX_UPLOAD_BYTES, Refused

__all__ = ["ConsoleServer"]

_HEADERS = {
    "Cache-Control": "no-store",
    "Referrer-Policy": "no-referrer",
    "X-Frame-Options": "DENY",
    "X-Content-Type-Options": "nosniff",
    "Content-Security-Policy": "default-src 'self'; img-src 'self' data: blob:; "
    "script-src 'self' 'unsafe-inline'; style-src 'self' 'unsafe-inline'; frame-ancestors 'none'",
}
_FORBIDDEN = (
    "<!doctype html><title>403 Forbidden</title><h1>403 Forbidden</h1>"
    "<p>This teaching console needs the token of its URL. Open the full URL that "
    "<code>ilrl run</code> printed (it ends with <code>?token=...</code>).</p>"
)
#: The longest a state request waits for a change (s); the page asks again.
_LONG_POLL = 15.0
#: The longest an answer waits for the learner's thread (s). It takes jobs
#: only while a question is pending and runs one in seconds (a dry run, a
#: preview's frames, a demonstration); past this the request gets a 503
#: rather than hanging.
ANSWER_WAIT = 120.0
#: The deepest nesting of a request's JSON: the page sends flat objects.
MAX_DEPTH = 8


def parse_body(raw: bytes) -> dict[str, Any]:
    """A request's JSON object, or a :class:`~ilrl.web.refusal.Refused` naming what is wrong.

    Beyond what :func:`json.loads` refuses, it refuses what would otherwise
    end in a 500 later: ``NaN`` and ``Infinity`` (no answer of the page, and
    no JSON a reply can carry), nesting deeper than :data:`MAX_DEPTH` (the
    parser's recursion), and text with a lone surrogate (``"\\ud800"``: no
    Unicode, so neither a sequence nor a message that names it can be
    encoded).
    """

    deep = f"the request is nested deeper than {MAX_DEPTH} levels; reload the page"

    def constant(name: str) -> Any:
        raise Refused(f"the request holds {name}, which is no number of the page; reload it")

    try:
        data = json.loads(raw or b"{}", parse_constant=constant)
    except RecursionError:
        raise Refused(deep) from None
    except (ValueError, UnicodeDecodeError):
        raise Refused("the request is not JSON; reload the page") from None
    if not isinstance(data, dict):
        raise Refused("the request is not a JSON object; reload the page")
    # Iteratively: the check must not recurse as deep as the request does.
    todo: list[tuple[Any, int]] = [(data, 1)]
    while todo:
        value, depth = todo.pop()
        if isinstance(value, str):
            try:
                value.encode("utf-8")
            except UnicodeEncodeError:
                raise Refused(
                    "the request has text that is not valid Unicode (a lone surrogate such as "
                    "\\ud800); type it again or choose the file again"
                ) from None
        elif isinstance(value, dict | list):
            if depth > MAX_DEPTH:
                raise Refused(deep)
            items = value.items() if isinstance(value, dict) else enumerate(value)
            for key, item in items:
                todo.append((key, depth + 1))
                todo.append((item, depth + 1))
    return data


def _page() -> str:
    return resources.files("ilrl.web").joinpath("page.html").read_text(encoding="utf-8")


class ConsoleServer:
    """Serves a :class:`~ilrl.web.teacher.WebTeacher`'s page in a background thread.

    Args:
        teacher: The web teacher whose state and jobs it serves.
        host: The address to listen on.
        port: The port (``0``: a free one, chosen by the system).
        token: The secret every request needs (default: a random one).

    Raises:
        ValueError: If ``host:port`` cannot be listened on (the message says
            why and what to do).
    """

    def __init__(
        self, teacher: Any, host: str = "127.0.0.1", port: int = 8000, token: str | None = None
    ) -> None:
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise ValueError(f"--port must be an integer in 0..65535, got {port!r}")
        self.teacher = teacher
        self.host = host
        self.token = token if token is not None else secrets.token_urlsafe(16)
        self.page = _page()
        self._figure: tuple[int, bytes] | None = None
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self._socket = socket.socket(family, socket.SOCK_STREAM)
        self._socket.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._socket.bind((host, port))
        except (OSError, OverflowError) as error:
            self._socket.close()
            reason = getattr(error, "strerror", None) or str(error)
            raise ValueError(
                f"the teaching console cannot listen on {host}:{port} ({reason}); choose "
                f"another --port (--port 0 picks a free one) or another --host"
            ) from None
        self._socket.listen(64)
        self.port = int(self._socket.getsockname()[1])
        shown = f"[{host}]" if family == socket.AF_INET6 else host
        if host.strip("[]") in ("", "0.0.0.0", "::"):
            # Every interface: a URL of no address ("http://:8000") opens nothing;
            # this machine's name is how another one reaches it.
            shown = socket.gethostname() or "localhost"
        self.url = f"http://{shown}:{self.port}/?token={self.token}"
        self._server: Any = None
        self._thread: threading.Thread | None = None
        self.stopped = False

    # ------------------------------------------------------------ app
    def app(self) -> Any:
        """The Starlette application."""
        from starlette.applications import Starlette
        from starlette.responses import HTMLResponse, JSONResponse, Response
        from starlette.routing import Route

        teacher = self.teacher

        def allowed(request: Any) -> bool:
            given = request.query_params.get("token") or request.headers.get("x-token") or ""
            return hmac.compare_digest(given.encode(), self.token.encode())

        def refuse(message: str, status: int) -> Any:
            return JSONResponse({"error": message}, status, headers=_HEADERS)

        async def page(request: Any) -> Any:
            return HTMLResponse(self.page, headers=_HEADERS)

        async def state(request: Any) -> Any:
            try:
                since = int(request.query_params.get("since", "-1"))
            except ValueError:
                since = -1
            # Long polling without a thread per waiting page: look every 40 ms.
            deadline = time.monotonic() + _LONG_POLL
            while teacher.version == since and time.monotonic() < deadline and not self.stopped:
                await asyncio.sleep(0.04)
            return JSONResponse(teacher.snapshot(), headers=_HEADERS)

        async def image(request: Any) -> Any:
            name = request.path_params["name"]
            if name.startswith("figure-"):
                data = await asyncio.to_thread(self.figure)
                return Response(data, media_type="image/png", headers=_HEADERS)
            found = teacher.image(name)
            if found is None:
                return Response("no such image (it may be an old one)", 404, headers=_HEADERS)
            return Response(found[1], media_type=found[0], headers=_HEADERS)

        async def body(request: Any) -> dict[str, Any]:
            length = request.headers.get("content-length")
            limit = MAX_UPLOAD_BYTES * 4 // 3 + 4096
            too_large = Refused(
                f"the request is larger than {MAX_UPLOAD_BYTES // 2**20} MiB (a trajectory "
                f"file takes well under 1 MiB)",
                413,
            )
            if length is not None and length.isdigit() and int(length) > limit:
                raise too_large
            chunks, size = [], 0
            async for chunk in request.stream():
                size += len(chunk)
                if size > limit:
                    raise too_large
                chunks.append(chunk)
            return parse_body(b"".join(chunks))

        def endpoint(make_job: Any, kinds: tuple[str, ...]) -> Any:
            async def handle(request: Any) -> Any:
                try:
                    data = await body(request)
                    qid = data.get("question")
                    # Refuse at once what the learner's thread would refuse anyway.
                    teacher._pending(qid, kinds)
                    future = teacher.submit(make_job(data))
                    result = await asyncio.wait_for(asyncio.wrap_future(future), ANSWER_WAIT)
                except Refused as refusal:
                    return refuse(str(refusal), refusal.status)
                except TimeoutError:
                    return refuse(
                        "the robot did not take the answer in time; the page shows whether "
                        "it was taken: look before answering again",
                        503,
                    )
                return JSONResponse(result, headers=_HEADERS)

            return handle

        def direct(answer: Any) -> Any:
            # A setting or a mark that needs no env: answered here, never queued.
            async def handle(request: Any) -> Any:
                try:
                    result = answer(await body(request))
                except Refused as refusal:
                    return refuse(str(refusal), refusal.status)
                return JSONResponse(result, headers=_HEADERS)

            return handle

        both = ("propose", "act", "demonstrate")
        routes = [
            Route("/", page),
            Route("/api/state", state),
            Route("/img/{name}", image),
            Route(
                "/api/judge",
                endpoint(
                    lambda d: teacher.job_judge(d.get("question"), d.get("approve")), ("propose",)
                ),
                methods=["POST"],
            ),
            Route(
                "/api/permit",
                endpoint(lambda d: teacher.job_permit(d.get("question"), d.get("go")), ("act",)),
                methods=["POST"],
            ),
            Route(
                "/api/mode",
                direct(lambda d: teacher.set_step_through(d.get("step_through"))),
                methods=["POST"],
            ),
            Route(
                "/api/wrong",
                direct(lambda d: teacher.mark_wrong(d.get("episode"))),
                methods=["POST"],
            ),
            Route(
                "/api/check",
                endpoint(lambda d: teacher.job_check(d.get("question"), d.get("sequence")), both),
                methods=["POST"],
            ),
            Route(
                "/api/preview",
                endpoint(lambda d: teacher.job_preview(d.get("question"), d.get("sequence")), both),
                methods=["POST"],
            ),
            Route(
                "/api/demonstrate",
                endpoint(
                    lambda d: teacher.job_demonstrate(
                        d.get("question"), d.get("sequence"), d.get("confirm")
                    ),
                    ("demonstrate",),
                ),
                methods=["POST"],
            ),
            Route(
                "/api/upload",
                endpoint(
                    lambda d: teacher.job_upload(
                        d.get("question"),
                        d.get("name"),
                        d.get("data"),
                        d.get("said"),
                        d.get("choice"),
                        d.get("confirm"),
                    ),
                    ("demonstrate",),
                ),
                methods=["POST"],
            ),
        ]
        inner = Starlette(routes=routes)

        async def guarded(scope: Any, receive: Any, send: Any) -> None:
            # Every request, the page included, needs the token.
            if scope["type"] == "http":
                from starlette.requests import Request

                if not allowed(Request(scope)):
                    wants_json = scope["path"].startswith("/api/")
                    response = (
                        JSONResponse(
                            {"error": "403: the console's token is missing or wrong"},
                            403,
                            headers=_HEADERS,
                        )
                        if wants_json
                        else HTMLResponse(_FORBIDDEN, 403, headers=_HEADERS)
                    )
                    await response(scope, receive, send)
                    return
            await inner(scope, receive, send)

        return guarded

    def figure(self) -> bytes:
        """The decisions figure of the episodes so far (drawn again only when they change)."""
        from ilrl.web.figure import decisions_png

        episodes = self.teacher.episodes_copy()
        cached = self._figure
        if cached is not None and cached[0] == len(episodes):
            return cached[1]
        data = decisions_png(episodes)
        self._figure = (len(episodes), data)
        return data

    # -------------------------------------------------------- running
    def start(self) -> None:
        """Serve in a daemon thread; returns once the server accepts connections."""
        import uvicorn

        # A bounded shutdown: a page's open long poll must not hold the run's exit.
        config = uvicorn.Config(
            self.app(),
            log_level="warning",
            access_log=False,
            lifespan="off",
            timeout_graceful_shutdown=2,
        )
        self._server = uvicorn.Server(config)
        self._thread = threading.Thread(
            target=self._server.run,
            kwargs={"sockets": [self._socket]},
            name="ilrl-web",
            daemon=True,
        )
        self._thread.start()
        deadline = time.monotonic() + 20
        while not self._server.started:
            if not self._thread.is_alive() or time.monotonic() > deadline:
                raise ValueError(f"the teaching console could not start on {self.host}:{self.port}")
            time.sleep(0.01)

    def stop(self) -> None:
        """Stop serving (idempotent)."""
        if self.stopped:
            return
        self.stopped = True
        if self._server is not None:
            self._server.should_exit = True
        if self._thread is not None:
            self._thread.join(10)
        self._socket.close()
