"""What the console refuses, and the largest upload it takes.

Shared by the web teacher (:mod:`ilrl.web.teacher`), which refuses bad
answers, and its server (:mod:`ilrl.web.server`), which turns a refusal into
the HTTP answer whose message the page shows.
"""

from __future__ import annotations

__all__ = ["MAX_UPLOAD_BYTES", "Refused"]

#: The largest trajectory file the page may upload.
MAX_UPLOAD_BYTES = 32 * 1024 * 1024


class Refused(Exception):
    """A request the console refuses; its message is shown on the page.

    Attributes:
        status: The HTTP status to answer with (400 bad input, 409 a question
            that is answered or not pending).
    """

    def __init__(self, message: str, status: int = 400) -> None:
        super().__init__(message)
        self.status = status
