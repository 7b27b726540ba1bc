"""The teaching console: a person teaches a run from the browser (``pip install 'ilrl[web]'``).

``ilrl run EXPERIMENT --teacher web`` starts :class:`WebTeacher`, which serves
one page (:mod:`ilrl.web.server`) and prints its URL with the run's token.
The page shows the scene, the task, the learner's question and why it asks,
proposals step by step with a preview, a sequence builder, a text field and a
trajectory upload for demonstrations, the last episode's animation and
outcome, the running counts and the decisions figure. Everything the page
shows of the task comes from the task's :class:`~ilrl.teaching.TeachingView`;
this package never names a task's words.
"""

from __future__ import annotations

from ilrl.web.refusal import MAX_UPLOAD_BYTES, Refused
from ilrl.web.teacher import WebTeacher

__all__ = ["MAX_UPLOAD_BYTES", "Refused", "WebTeacher"]
