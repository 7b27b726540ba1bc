"""A person's answers, kept before the robot acts on them and given back on ``--resume``.

A person cannot be asked the same question again and be counted on to answer
the same way, so ``ilrl run`` wraps every teacher but the scripted one in a
:class:`DurableTeacher`. Each answer it is given (an approval or a
rejection, a demonstration, Go, Stop, a mark "that was wrong") is handed to
``record`` before the learner sees it; the run's ``record`` is
:meth:`ExperienceStore.record_answer <ilrl.store.ExperienceStore.record_answer>`,
which commits the answer and checkpoints it into the store's own file. So a
run killed while the robot executes an answered episode, even with ``kill
-9`` and its ``-wal`` file lost afterwards, keeps the answer.

On ``--resume`` the answers kept for the episode that did not commit
(:meth:`ExperienceStore.pending_answers <ilrl.store.ExperienceStore.pending_answers>`)
are given back in the order they were given: the learner, rebuilt exactly
from the store, asks the same questions in the same order, and each one
answered before is answered from the store, without showing it to the
person again (nor its reason: ``on_question`` is not passed on for it). The
resumed episode is then the one an uninterrupted run with the same answers
would have had. Questions after the kept answers are asked as usual.

``marked_wrong`` is called at the start of every episode, and ``permit``
before every autonomous sequence, where the person is mostly not asked at
all (no mark; ``Permission.RUN`` when not stepping through): those
non-answers are not kept, and while kept answers remain, a ``marked_wrong``
that none of them answers gives ``None`` again, as it did.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Sequence
from typing import Any

from ilrl.decision import Decision
from ilrl.demonstrations import Demonstration
from ilrl.tasks.contract import ContractError, demonstration_problem
from ilrl.teaching import CountingTeacher, Permission, Question, judgement

__all__ = ["DurableTeacher", "describe_answers"]

#: The teacher call that answers a question of each kind.
_ANSWERED_BY = {
    Decision.PROPOSE: "judge",
    Decision.DEMONSTRATE: "demonstrate",
    Decision.ACT: "permit",
}


def describe_answers(answers: Sequence[Any]) -> str:
    """Kept answers in a few words, e.g. ``"a rejection, then a demonstration (push:...)"``."""
    words = []
    for answer in answers:
        kind, value = answer.kind, answer.value
        if kind == "judge":
            words.append("an approval" if value else "a rejection")
        elif kind == "demonstrate":
            shown = "" if value.intended is None else f" ({value.intended})"
            words.append(f"a demonstration{shown}")
        elif kind == "permit":
            words.append({"go": "Go", "stop": "Stop"}.get(value, "a mark that came first"))
        else:
            words.append(f"episode {value} marked wrong")
    return ", then ".join(words)


class DurableTeacher:
    """A person's teacher whose every answer is recorded before the learner uses it.

    Every call and hook of the teacher it wraps is passed through
    (``permit`` and ``marked_wrong`` only where that teacher has them), so
    that the learner sees the same teacher.

    Args:
        teacher: The person's teacher (the terminal, the web console, ...).
        record: Called as ``record(kind, value)`` with each answer, before it
            is returned: it keeps the answer durably (and raises if it cannot,
            so that no answer is acted on that was not kept).
        pending: Answers kept for the first episode to run (objects with
            ``kind`` and ``value``, as :class:`~ilrl.store.PendingAnswer`):
            given back instead of asking, in order.
        mismatch: Called with a line of text if the learner asks something
            else than a kept answer answers (it never should: a resume
            replays the learner exactly); the kept answers are then dropped
            and the person is asked.
    """

    def __init__(
        self,
        teacher: Any,
        record: Callable[[str, Any], None],
        pending: Sequence[Any] = (),
        *,
        mismatch: Callable[[str], None] | None = None,
    ) -> None:
        self._teacher = teacher
        self._record = record
        self._pending = list(pending)
        self._mismatch = mismatch

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__") or name in ("_teacher", "_pending"):
            raise AttributeError(name)
        attr = getattr(self._teacher, name)
        if name == "permit" and callable(attr):
            return self._permit
        if name == "marked_wrong" and callable(attr):
            return self._marked_wrong
        return attr

    @property
    def teacher(self) -> Any:
        """The teacher it wraps."""
        return self._teacher

    @property
    def n_demonstrations(self) -> int:
        """The wrapped teacher's count of demonstrations, where it keeps one."""
        return self._teacher.n_demonstrations

    @n_demonstrations.setter
    def n_demonstrations(self, value: int) -> None:
        self._teacher.n_demonstrations = value

    # ------------------------------------------------------------ answers
    def _kept(self, kind: str) -> tuple[bool, Any]:
        """The kept answer to a call of ``kind`` if the next one answers it: ``(True, value)``."""
        if not self._pending:
            return False, None
        if self._pending[0].kind == kind:
            return True, self._pending.pop(0).value
        if kind == "marked_wrong":
            return True, None  # asked at every episode's start, and not kept when there was none
        left = describe_answers(self._pending)
        self._pending.clear()
        if self._mismatch is not None:
            self._mismatch(
                f"the resumed episode asks for a {kind} answer where {left} was kept; "
                f"the kept answers are not used, and you are asked again"
            )
        return False, None

    def on_question(self, question: Question) -> None:
        """Pass the question on, unless a kept answer answers it (the person is not asked)."""
        if self._pending and self._pending[0].kind == _ANSWERED_BY.get(question.kind):
            return
        listener = getattr(self._teacher, "on_question", None)
        if callable(listener):
            listener(question)

    def judge(self, env: Any, sequence: Any) -> bool:
        """The teacher's judgement of ``sequence``, recorded; or the kept one."""
        kept, value = self._kept("judge")
        if kept:
            return bool(value)
        answer = judgement(self._teacher, self._teacher.judge(env, sequence))
        self._record("judge", answer)
        return answer

    def demonstrate(self, env: Any) -> Any:
        """The teacher's demonstration, recorded; or the kept one."""
        kept, value = self._kept("demonstrate")
        if kept:
            if isinstance(self._teacher, CountingTeacher):
                # As if it had demonstrated: the next demonstration is the one an
                # uninterrupted run would get.
                self._teacher.n_demonstrations += 1
            return value
        demo = self._teacher.demonstrate(env)
        problem = demonstration_problem(demo)
        if problem is not None:  # never kept; named as the learner would name it unwrapped
            raise ContractError(f"the teacher {type(self._teacher).__name__}: {problem}")
        if not isinstance(demo, Demonstration):
            # A duck-typed demonstration: kept as the learner reads it. One without a
            # Trajectory is refused by the store, loudly, as its commit would be.
            with contextlib.suppress(TypeError, ValueError):
                demo = Demonstration(
                    demo.trajectory,
                    demo.intended,
                    dict(getattr(demo, "metadata", None) or {}),
                    exact=getattr(demo, "exact", False) is True,
                )
        self._record("demonstrate", demo)
        return demo

    def _permit(self, env: Any, sequence: Any) -> Permission:
        kept, value = self._kept("permit")
        if kept:
            return Permission(value)
        answer = Permission(self._teacher.permit(env, sequence))
        if answer is not Permission.RUN:
            self._record("permit", answer.value)
        return answer

    def _marked_wrong(self) -> int | None:
        kept, value = self._kept("marked_wrong")
        if kept:
            return value
        number = self._teacher.marked_wrong()
        if number is not None:
            self._record("marked_wrong", number)
        return number
