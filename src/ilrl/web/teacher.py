"""The web teacher: a person answers the learner's questions in the browser.

:class:`WebTeacher` implements the teacher protocol (:mod:`ilrl.teaching`),
so the learner's loop is the same as with any teacher. It starts a
:class:`~ilrl.web.server.ConsoleServer` and prints its URL, with the run's
token, on one line. The learner's thread owns the env; the server's requests
that need it (a dry run, a preview, a demonstration) are queued as jobs that
the learner's thread runs while it waits for the answer, so PyBullet is only
ever touched by one thread and the episode is never changed by them (every
simulation runs on a copy of the scene).

The rules the page relies on:

- one question is answered once: each has an id; an answer to a question that
  is not the pending one, or that has been answered (from another tab), is
  refused with a message that says what the answer was;
- jobs are taken only while a question is pending: once an answer is taken
  (or the run ends) the jobs still queued are refused with that answer, and
  later ones at once, so no request waits on a question nobody will ask;
- an answer to a proposal is a JSON bool: ``"no"`` or ``2`` is refused, not
  taken for ``bool("no")``, an approval;
- an uploaded file's arrays are judged by their ``.npy`` headers
  (:mod:`ilrl.web.upload`) before numpy allocates them;
- bad input (an unknown primitive or reference point, an empty sequence, a
  file that is no trajectory) is refused with the task view's message and
  changes nothing: the question stays pending;
- a typed or built sequence is dry-run first, and a sequence that collides,
  fails or has steps that do nothing is executed only after the teacher has
  seen what will happen and confirmed that very sequence; it is executed
  exactly as given (an exact demonstration);
- a trajectory file whose segmentation differs from what the teacher says it
  shows is not used until the teacher chooses which one is executed, and
  what will be executed is confirmed as a typed sequence is;
- closing the browser changes nothing: the run waits for an answer;
- autonomous episodes run without asking unless the person steps through
  them (a toggle on the page, off by default): then each autonomous sequence
  is shown with its dry run and waits for Go or Stop. Stop is a rejection,
  followed by a demonstration. After an autonomous episode the person may
  mark it "that was wrong": the learner's next episode corrects it (the
  rejection of its sequence in its state, then a demonstration there). A
  mark is taken at the start of the next episode, or at once where an
  autonomous sequence waits for Go or Stop; it is stored with the episode
  that corrects it, so a mark given after the run's last episode is not
  kept (the page offers none then, and ``close`` names any left).
"""

from __future__ import annotations

import base64
import binascii
import concurrent.futures
import contextlib
import itertools
import os
import queue
import re
import sys
import tempfile
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import asdict
from typing import IO, Any

from ilrl.actions import ActionSequence
from ilrl.teaching import DryRun, Permission, Question, TeacherQuit, TeachingView, Vocabulary
from ilrl.web.refusal import MAX_UPLOAD_BYTES, Refused
from ilrl.web.upload import check_npz

__all__ = ["MAX_UPLOAD_BYTES", "Refused", "WebTeacher", "check_steps", "dry_run_warnings"]

#: Animations kept in memory (the last episodes' and previews').
_KEEP = 8


class _Answer:
    """What a job hands back to end the wait in ``judge``/``demonstrate``."""

    def __init__(self, value: Any, reply: dict[str, Any]) -> None:
        self.value = value
        self.reply = reply


def _stop(dry: DryRun) -> int | None:
    """The index of the step where the robot stops: the last that runs when later ones do not."""
    ran = [s.ran for s in dry.steps]
    if all(ran) or not any(ran):
        return None
    return max(i for i, r in enumerate(ran) if r)


def dry_run_warnings(dry: DryRun) -> list[str]:
    """What a dry run says will go wrong, one sentence each, steps numbered from 1.

    The robot stopping at a step (a collision), the task not being solved,
    and every step that does nothing; empty when the sequence is safe to
    execute without asking. A dry run that could not try the sequence
    (``simulated`` false) knows of nothing that will go wrong: its outcome
    says so, and it warns of nothing.
    """
    if not dry.simulated:
        return []
    out = []
    n = len(dry.steps)
    stop = _stop(dry)
    if stop is not None:
        s = dry.steps[stop]
        later = f"step {stop + 2}" if stop + 2 == n else f"steps {stop + 2}-{n}"
        out.append(f"step {stop + 1} {s.step} {s.does}; {later} will not run")
    if not dry.success:
        out.append(f"the task will not be solved: {dry.outcome}")
    for i, s in enumerate(dry.steps, start=1):
        if s.does_nothing:
            out.append(f"step {i} {s.step} does nothing: {s.does}")
    return out


def _dry(dry: DryRun) -> dict[str, Any]:
    stop = _stop(dry)
    return {
        "sequence": dry.sequence,
        "steps": [{**asdict(s), "stops": i == stop} for i, s in enumerate(dry.steps)],
        "success": dry.success,
        "outcome": dry.outcome,
        "reward": dry.reward,
        "idle": len(dry.idle_steps),
        "simulated": dry.simulated,
        "warnings": dry_run_warnings(dry),
    }


def check_steps(text: str, vocabulary: Vocabulary) -> None:
    """Refuse a typed sequence whose steps are not of ``vocabulary``, naming the first bad one.

    Steps are counted from 1, as the dry run counts them, and the example of
    a well-formed step is the task's own (the first step of its example).

    Raises:
        ValueError: For a malformed step or an unknown primitive or reference point.
    """
    example = _example_step(vocabulary)
    for i, token in enumerate(text.replace(",", " ").split(), start=1):
        primitive, colon, reference = token.partition(":")
        if not colon or not primitive or not reference or ":" in reference:
            raise ValueError(
                f"step {i} ({token}) is malformed: write a step as primitive:reference, "
                f"e.g. {example}"
            )
        if primitive not in vocabulary.primitives:
            raise ValueError(
                f"step {i} ({token}) has unknown primitive {primitive!r}; use one of "
                f"{', '.join(vocabulary.primitives)}"
            )
        if reference not in vocabulary.references:
            raise ValueError(
                f"step {i} ({token}) has unknown reference point {reference!r}; use one of "
                f"{', '.join(vocabulary.references)}"
            )


def _example_step(vocabulary: Vocabulary) -> str:
    for token in vocabulary.example.replace(",", " ").split():
        primitive, _, reference = token.partition(":")
        if primitive in vocabulary.primitives and reference in vocabulary.references:
            return token
    return f"{next(iter(vocabulary.primitives))}:{next(iter(vocabulary.references))}"


class WebTeacher:
    """A person teaching through the browser (see the module docs).

    Args:
        view: The task's :class:`~ilrl.teaching.TeachingView`.
        env: The env it teaches in (where each episode's animation is drawn;
            ``None``: the env of the last question).
        host: Where the server listens (``127.0.0.1``: this machine only).
        port: Its port (``0``: a free one).
        token: The run's secret (default: a random one per run).
        output: Where the URL is printed (default ``sys.stdout``).
        history: The run's committed episodes (a resumed run's), for the counts.
        title: The page's title.
        step_through: Pause before each autonomous episode for Go or Stop
            (the page's toggle; default off: the robot runs on, as a
            scripted run does).
        address: A file where the console keeps its port and token (the run's
            ``console.json``). When it holds them, the console takes that token
            and, for ``port=0``, that port while it is free, so a page left open
            by the run before (a resumed run's) reconnects by itself; a taken
            port gets a new one, and the printed URL is the one to open.

    Attributes:
        timings: Seconds each episode's animation took (``"animation"``) and
            from each question to its answer (``"answer"``).
        paced_by_a_person: ``True``: the run goes at a person's pace, so its
            progress bar shows no rate or time left.
    """

    paced_by_a_person = True

    def __init__(
        self,
        view: TeachingView,
        env: Any = None,
        *,
        host: str = "127.0.0.1",
        port: int = 8000,
        token: str | None = None,
        output: IO[str] | None = None,
        history: Sequence[Any] = (),
        title: str = "ilrl teaching console",
        step_through: bool = False,
        address: str | os.PathLike[str] | None = None,
    ) -> None:
        from ilrl.web.server import ConsoleServer

        self.view = view
        self.output = output if output is not None else sys.stdout
        self.title = title
        self._lock = threading.Lock()
        self._jobs: queue.Queue[tuple[Callable[[], Any], concurrent.futures.Future]] = queue.Queue()
        # Whether the learner's thread is waiting for an answer and takes jobs; a
        # job submitted when it is not would wait for a question that may never
        # come (the run's last one is answered), so it is refused at once.
        self._serving = False
        self._closed = ""
        self._ids = itertools.count(1)
        self.version = 0
        self.status = "starting"
        self.working = "The robot is getting ready."
        self.question: dict[str, Any] | None = None
        self.answered: OrderedDict[str, str] = OrderedDict()
        self.last: dict[str, Any] | None = None
        self.vocabulary: dict[str, Any] | None = None
        self.episodes: list[Any] = list(history)
        self.images: OrderedDict[str, tuple[str, bytes]] = OrderedDict()
        self._why: Question | None = None
        self._env: Any = None
        self.env = env
        self.timings: dict[str, list[float]] = {"animation": [], "answer": []}
        self.step_through = bool(step_through)
        #: Episodes marked wrong that the learner has not taken yet, oldest first.
        self.marks: list[int] = []
        # Every episode marked wrong in this session, taken or not, and those a
        # stored correction already corrects (a resumed run's).
        self._marked: set[int] = {
            e.corrects for e in self.episodes if getattr(e, "corrects", None) is not None
        }
        kept = _read_address(address)
        if token is None and kept is not None:
            token = kept["token"]
        self.server = None
        if port == 0 and kept is not None:
            with contextlib.suppress(ValueError):  # taken since: a free port, printed below
                self.server = ConsoleServer(self, host=host, port=kept["port"], token=token)
        if self.server is None:
            self.server = ConsoleServer(self, host=host, port=port, token=token)
        self.server.start()
        if address is not None:
            _write_address(address, self.server.port, self.server.token)
        self._say(f"Teach in the browser: {self.server.url}")

    # ------------------------------------------------------------ output
    def _say(self, text: str) -> None:
        self.output.write(text + "\n")
        self.output.flush()

    @property
    def url(self) -> str:
        """The console's full URL, with its token."""
        return self.server.url

    # ------------------------------------------------------------- state
    def _publish(self, **changes: Any) -> None:
        with self._lock:
            for key, value in changes.items():
                setattr(self, key, value)
            self.version += 1

    def snapshot(self) -> dict[str, Any]:
        """The page's state as JSON-ready data (read by the server's thread)."""
        with self._lock:
            return {
                "version": self.version,
                "title": self.title,
                "status": self.status,
                "working": self.working,
                "question": self.question,
                "last": self.last,
                "vocabulary": self.vocabulary,
                "counts": self._counts(),
                "figure": f"figure-{len(self.episodes)}.png",
                "step_through": self.step_through,
                "marks": list(self.marks),
                "marked": sorted(self._marked),
            }

    def _counts(self) -> dict[str, Any]:
        eps = self.episodes
        rewards = [e.reward for e in eps]
        return {
            "episodes": len(eps),
            "asked": sum(e.asked_teacher for e in eps),
            "demonstrations": sum(e.demonstrated for e in eps),
            "accepted": sum(e.outcome == "proposal_accepted" for e in eps),
            "rejected": sum(e.outcome == "proposal_rejected" for e in eps),
            "autonomous": sum(e.outcome == "autonomous" for e in eps),
            "stopped": sum(e.outcome == "autonomous_stopped" for e in eps),
            "marked_wrong": sum(e.outcome == "marked_wrong" for e in eps),
            "failures": sum(not e.success for e in eps),
            "collisions": sum(e.collision for e in eps),
            "mean_reward": sum(rewards) / len(rewards) if rewards else None,
        }

    def episodes_copy(self) -> list[Any]:
        """The committed episodes so far (a copy, for the figure)."""
        with self._lock:
            return list(self.episodes)

    def image(self, name: str) -> tuple[str, bytes] | None:
        """A stored image or animation by name: its media type and bytes."""
        with self._lock:
            return self.images.get(name)

    def _keep(self, name: str, media: str, data: bytes) -> None:
        with self._lock:
            self.images[name] = (media, data)
            scenes = [k for k in self.images if k.startswith("scene-")]
            others = [k for k in self.images if not k.startswith("scene-")]
            for k in scenes[:-2] + others[:-_KEEP]:
                del self.images[k]

    # --------------------------------------------------- learner's hooks
    def on_question(self, question: Question) -> None:
        """Keep why the learner asks; shown with the next question."""
        self._why = question

    def on_outcome(self, outcome: Any) -> None:
        """Show what the robot did in the committed episode: its animation and outcome."""
        from ilrl.animation import animation_bytes, caption_frames

        ep = outcome.episode
        t0 = time.perf_counter()
        self._publish(
            status="working", question=None, working=f"Episode {ep.episode} done: drawing it."
        )
        text = self.view.outcome(outcome.info)
        animation = None
        env = self.env
        if env is not None:
            with contextlib.suppress(Exception):  # a picture is a courtesy, never a failure
                rendering = self.view.render_episode(env, ep.executed)
                images = caption_frames(rendering, ep.executed, text)
                name = f"episode-{ep.episode}.gif"
                self._keep(name, "image/gif", animation_bytes(images, rendering.fps))
                animation = name
        self.timings["animation"].append(time.perf_counter() - t0)
        with self._lock:
            self.episodes.append(ep)
            if ep.corrects is not None:
                # A mark this console never saw (a resumed run's kept answer) is marked too.
                self._marked.add(ep.corrects)
        self._publish(
            last={
                "episode": ep.episode,
                "decision": ep.outcome.replace("_", " "),
                "executed": str(ep.executed),
                "outcome": text,
                "success": bool(ep.success),
                "reward": float(ep.reward),
                "animation": animation,
                "markable": ep.outcome == "autonomous",
                "corrects": ep.corrects,
            },
            status="working",
            working=f"Episode {ep.episode} is committed. The robot goes on.",
        )

    # --------------------------------------------------------- protocol
    def judge(self, env: Any, sequence: ActionSequence) -> bool:
        """Ask the page to approve or reject ``sequence``; wait for the answer."""
        dry = self.view.dry_run(env, sequence)
        return self._ask(env, "propose", {"proposal": _dry(dry)})

    def demonstrate(self, env: Any) -> Any:
        """Ask the page for a demonstration; wait for a valid one."""
        return self._ask(env, "demonstrate", {})

    def permit(self, env: Any, sequence: ActionSequence) -> Permission:
        """Whether an autonomous sequence may run: asked only while the person steps through.

        Not stepping through, it runs unasked (``RUN``). Stepping through, the
        page shows the sequence with its dry run and waits for Go or Stop; a
        mark of an earlier episode given meanwhile ends the wait (``LATER``).
        """
        with self._lock:
            if not self.step_through:
                return Permission.RUN
            if self.marks:
                return Permission.LATER
        dry = self.view.dry_run(env, sequence)
        return self._ask(env, "act", {"proposal": _dry(dry)})

    def marked_wrong(self) -> int | None:
        """The oldest episode the person marked wrong and the learner has not taken, if any."""
        with self._lock:
            if not self.marks:
                return None
            number = self.marks.pop(0)
            self.version += 1
            return number

    def set_step_through(self, value: Any) -> dict[str, Any]:
        """The page's toggle: pause before each autonomous episode (``True``) or let it run.

        A sequence already waiting for Go or Stop still waits for its answer.
        """
        if not isinstance(value, bool):
            raise Refused("step_through is true (pause before each autonomous episode) or false")
        self._publish(step_through=value)
        return {"ok": True, "step_through": value}

    def mark_wrong(self, episode: Any) -> dict[str, Any]:
        """Mark an autonomous episode of this run "that was wrong" (see the module docs).

        Raises:
            ~ilrl.web.refusal.Refused: For an episode that is not an autonomous one of this run,
                one already marked, or a run that has ended.
        """
        if isinstance(episode, bool) or not isinstance(episode, int):
            raise Refused("name the episode to mark wrong by its number")
        with self._lock:
            if self.status in ("finished", "stopped"):
                raise Refused(
                    "the run has ended, so no demonstration can follow; continue it with "
                    "ilrl run ... --resume --episodes N to mark an episode it runs then",
                    409,
                )
            found = next((e for e in self.episodes if e.episode == episode), None)
            if found is None or found.outcome != "autonomous":
                what = (
                    "is not an episode of this run"
                    if found is None
                    else (f"was {found.outcome.replace('_', ' ')}, not autonomous")
                )
                raise Refused(
                    f"episode {episode} {what}; only an autonomous episode can be marked wrong",
                    409,
                )
            if episode in self._marked:
                raise Refused(
                    f"episode {episode} is already marked wrong; nothing was changed", 409
                )
            self._marked.add(episode)
            self.marks.append(episode)
            self.version += 1
            waiting = self.question is not None and self.question["kind"] == "act"
        if waiting:
            # The learner's thread ends the wait for Go or Stop to correct the mark first.
            self.submit(self._job_later())
        return {
            "ok": True,
            "summary": f"episode {episode} marked wrong: you will be asked to show how",
        }

    def _job_later(self) -> Callable[[], Any]:
        def job() -> Any:
            q = self.question
            if q is None or q["kind"] != "act" or not self.marks:
                return None  # answered meanwhile: the mark waits for the next episode
            return _Answer(
                Permission.LATER,
                {"ok": True, "summary": f"put off: episode {self.marks[0]} was marked wrong first"},
            )

        return job

    def _ask(self, env: Any, kind: str, extra: dict[str, Any]) -> Any:
        from ilrl.animation import animation_bytes  # noqa: F401  (fail early without imageio)

        self._env = env
        if self.env is None:
            self.env = env
        why = self._why
        qid = f"q{next(self._ids)}-{time.time_ns() % 10**9}"
        scene = self.view.scene(env)
        picture = None
        h = w = 0
        if scene.image is not None:
            picture = f"scene-{qid}.png"
            self._keep(picture, "image/png", _png(scene.image))
            h, w = scene.image.shape[:2]
        vocabulary = self.view.vocabulary(env)
        previews = getattr(self.view, "previews", None)
        question = {
            "id": qid,
            "episode": why.episode if why is not None else None,
            "kind": kind,
            "reason": why.reason if why is not None else "",
            "details": why.details if why is not None else "",
            "cause": why.cause if why is not None else "",
            "score": why.score if why is not None else None,
            "theta": why.theta if why is not None else None,
            "rejected": str(why.proposal)
            if why is not None and why.cause in ("rejected", "stopped", "marked_wrong")
            else None,
            "task": self.view.describe(env),
            "scene": {
                "url": picture,
                "alt": scene.alt,
                "width": w,
                "height": h,
                "points": [
                    {
                        "name": n,
                        "x": p[0],
                        "y": p[1],
                        "meaning": vocabulary.references.get(n, ""),
                        # Where the picture has this point's label drawn in, the page draws none.
                        "box": next((list(lb.box) for lb in scene.labels if lb.name == n), None),
                    }
                    for n, p in scene.points.items()
                ],
                "features": [{"name": n, "value": v} for n, v in scene.features.items()],
            },
            "preview": bool(previews(env)) if callable(previews) else True,
            "asked_at": time.time(),
            **extra,
        }
        voc = {
            "primitives": [{"name": k, "meaning": v} for k, v in vocabulary.primitives.items()],
            "references": [{"name": k, "meaning": v} for k, v in vocabulary.references.items()],
            "example": vocabulary.example,
        }
        with self._lock:
            self._serving = True
        self._publish(status="question", question=question, vocabulary=voc, working="")
        try:
            while True:
                try:
                    job, future = self._jobs.get(timeout=0.25)
                except queue.Empty:
                    if self.server.stopped:  # closed while asking: nobody can answer now
                        raise TeacherQuit("the teaching console was closed") from None
                    continue
                # A request that gave up waiting (its 503 said so) cancelled its job:
                # it is not run, and setting a cancelled future's result would raise
                # here, in the learner's thread, and end the run.
                if not future.set_running_or_notify_cancel():
                    continue
                try:
                    result = job()
                except Refused as refusal:
                    future.set_exception(refusal)
                    continue
                except Exception as error:  # a job's bug must not end the run
                    future.set_exception(Refused(f"{type(error).__name__}: {error}", 500))
                    continue
                if isinstance(result, _Answer):
                    self.answered[qid] = result.reply["summary"]
                    while len(self.answered) > 50:
                        self.answered.popitem(last=False)
                    self._stop_serving(_answered(result.reply["summary"]))
                    self._publish(
                        status="working",
                        question=None,
                        working=f"Answer taken ({result.reply['summary']}). The robot works.",
                    )
                    future.set_result(result.reply)
                    return result.value
                future.set_result(result)
        finally:
            self._stop_serving(Refused(_NOT_PENDING, 409))
            self._env = None

    def _stop_serving(self, refusal: Refused) -> None:
        """Take no more jobs, and refuse those queued: nobody would run them."""
        with self._lock:
            self._serving = False
        while True:
            try:
                _, future = self._jobs.get_nowait()
            except queue.Empty:
                return
            if not future.done():
                future.set_exception(refusal)

    # -------------------------------------------------- server's requests
    def submit(self, job: Callable[[], Any]) -> concurrent.futures.Future:
        """Queue ``job`` for the learner's thread; its future gets the result or a refusal."""
        future: concurrent.futures.Future = concurrent.futures.Future()
        with self._lock:
            if self._serving:
                self._jobs.put((job, future))
                return future
            closed = self._closed
        future.set_exception(Refused(closed or _NOT_PENDING, 409))
        return future

    def _pending(self, qid: Any, kinds: tuple[str, ...]) -> dict[str, Any]:
        """The pending question ``qid`` (of one of ``kinds``), or a refusal that says why not."""
        if not isinstance(qid, str):
            raise Refused("the request names no question; reload the page")
        done = self.answered.get(qid)
        if done is not None:
            raise _answered(done)
        q = self.question
        if q is None or q["id"] != qid:
            raise Refused(self._closed or _NOT_PENDING, 409)
        if q["kind"] not in kinds:
            raise Refused(f"this question asks for {q['kind']!r}, not this answer", 409)
        return q

    def job_judge(self, qid: Any, approve: Any) -> Callable[[], Any]:
        """A job: approve (``True``) or reject the pending proposal ``qid``.

        Raises:
            ~ilrl.web.refusal.Refused: At once, for an answer that is not JSON ``true`` or
                ``false``: ``"no"``, ``"False"``, ``0`` or ``2`` are no answer
                of a person, and ``bool()`` of them would approve all but ``0``.
        """
        if not isinstance(approve, bool):
            raise Refused(
                f"an answer to a proposal is approve (true) or reject (false), not "
                f"{_shown(approve)}; reload the page"
            )

        def job() -> Any:
            q = self._pending(qid, ("propose",))
            self.timings["answer"].append(time.time() - q["asked_at"])
            what = "approved" if approve else "rejected"
            return _Answer(approve, {"ok": True, "summary": f"{what} {q['proposal']['sequence']}"})

        return job

    def job_permit(self, qid: Any, go: Any) -> Callable[[], Any]:
        """A job: let the pending autonomous sequence ``qid`` run (``True``, Go) or stop it."""

        def job() -> Any:
            q = self._pending(qid, ("act",))
            if not isinstance(go, bool):
                raise Refused("an answer is go (true) or stop (false)")
            self.timings["answer"].append(time.time() - q["asked_at"])
            sequence = q["proposal"]["sequence"]
            if go:
                return _Answer(Permission.GO, {"ok": True, "summary": f"let run {sequence}"})
            return _Answer(Permission.STOP, {"ok": True, "summary": f"stopped {sequence}"})

        return job

    def _parse(self, text: Any) -> ActionSequence:
        if not isinstance(text, str):
            raise Refused("give the demonstration as text, e.g. " + self._example())
        try:
            check_steps(text, self.view.vocabulary(self._env))
            return self.view.parse(self._env, text)
        except ValueError as error:
            raise Refused(f"Not a valid sequence: {error}") from None

    def _example(self) -> str:
        return self.view.vocabulary(self._env).example

    def job_check(self, qid: Any, text: Any) -> Callable[[], Any]:
        """A job: the dry run of a typed sequence (nothing is committed)."""

        def job() -> Any:
            self._pending(qid, ("propose", "act", "demonstrate"))
            return {"dry_run": _dry(self.view.dry_run(self._env, self._parse(text)))}

        return job

    def job_preview(self, qid: Any, text: Any) -> Callable[[], Any]:
        """A job: simulate a sequence on a copy of the env; its frames and outcome."""
        from ilrl.animation import animation_bytes, caption_frames

        def job() -> Any:
            q = self._pending(qid, ("propose", "act", "demonstrate"))
            sequence = self._parse(text)
            try:
                rendering = self.view.render_episode(self._env, sequence)
            except ValueError as error:  # the task draws no episodes: the view says so
                raise Refused(str(error)) from None
            dry = self.view.dry_run(self._env, sequence)
            images = caption_frames(rendering, sequence, dry.outcome)
            name = f"preview-{q['id']}-{next(self._ids)}.gif"
            self._keep(name, "image/gif", animation_bytes(images, rendering.fps))
            return {"dry_run": _dry(dry), "animation": name, "frames": len(images)}

        return job

    def job_demonstrate(self, qid: Any, text: Any, confirm: Any) -> Callable[[], Any]:
        """A job: a typed or built sequence as the demonstration.

        It is dry-run first; if the dry run has warnings (it collides, fails
        or has steps that do nothing) it is executed only when ``confirm`` is
        the text of this very sequence, which the page sends once the person
        has seen the warnings and pressed Submit anyway. Anything else (no
        confirmation, ``True``, another sequence's text) gets the warnings
        back and executes nothing.
        """

        def job() -> Any:
            q = self._pending(qid, ("demonstrate",))
            sequence = self._parse(text)
            dry = self.view.dry_run(self._env, sequence)
            found = _dry(dry)
            if found["warnings"] and confirm != str(sequence):
                return {"needs_confirmation": True, "dry_run": found, "confirm": str(sequence)}
            demo = self.view.perform(self._env, sequence)
            self.timings["answer"].append(time.time() - q["asked_at"])
            return _Answer(demo, {"ok": True, "summary": f"demonstrated {sequence}"})

        return job

    def job_upload(
        self, qid: Any, name: Any, data: Any, said: Any, choice: Any, confirm: Any = None
    ) -> Callable[[], Any]:
        """A job: a recorded trajectory file as the demonstration (see the module docs).

        What it will execute (the segmentation, or what the teacher said it
        shows) is dry-run, and confirmed as a typed sequence is: with warnings,
        only a ``confirm`` naming this choice and sequence executes it.
        """
        from ilrl.demonstrations import Demonstration

        def job() -> Any:
            q = self._pending(qid, ("demonstrate",))
            label = name if isinstance(name, str) and name else "the file"
            if not isinstance(data, str) or not data:
                raise Refused(f"{label}: the file is empty or missing; choose a trajectory file")
            if len(data) > MAX_UPLOAD_BYTES * 4 // 3 + 4:
                raise Refused(
                    f"{label}: larger than {MAX_UPLOAD_BYTES // 2**20} MiB; not a "
                    f"trajectory of this task"
                )
            try:
                raw = base64.b64decode(data, validate=True)
            except (binascii.Error, ValueError):
                raise Refused(f"{label}: the upload is damaged; choose the file again") from None
            # Before numpy allocates anything: a small file may declare huge arrays.
            check_npz(raw, label)
            with tempfile.TemporaryDirectory(prefix="ilrl-upload-") as tmp:
                path = os.path.join(tmp, "upload.npz")
                with open(path, "wb") as handle:
                    handle.write(raw)
                try:
                    demo, segmented = self.view.read_file(self._env, path)
                except ValueError as error:
                    # A reader may name the file by its path or by its base name.
                    message = str(error).replace(path, label)
                    message = message.replace(os.path.basename(path), label)
                    raise Refused(f"{label} is no usable trajectory: {message}") from None
            stated = None
            if isinstance(said, str) and said.strip():
                stated = self._parse(said)
            elif demo.intended is not None:
                stated = demo.intended
            metadata = {**demo.metadata, "file": label}
            if stated is None or stated == segmented:
                result = Demonstration(demo.trajectory, stated, metadata)
                summary = f"trajectory {label}, read as {segmented}"
            elif choice == "segmented":
                result = Demonstration(demo.trajectory, stated, {**metadata, "chosen": "segmented"})
                summary = f"trajectory {label}: executed as read, {segmented}"
            elif choice == "said":
                result = Demonstration(
                    demo.trajectory, stated, {**metadata, "chosen": "said"}, exact=True
                )
                summary = f"trajectory {label}: executed as said, {stated}"
            else:
                return {"mismatch": True, "segmented": str(segmented), "said": str(stated)}
            executed = stated if result.exact else segmented
            found = _dry(self.view.dry_run(self._env, executed))
            key = f"{choice or 'read'} {executed}"
            if found["warnings"] and confirm != key:
                return {"needs_confirmation": True, "dry_run": found, "confirm": key}
            self.timings["answer"].append(time.time() - q["asked_at"])
            return _Answer(result, {"ok": True, "summary": summary})

        return job

    # ------------------------------------------------------------- end
    def close(self, status: str = "finished") -> None:
        """Tell the page the run has ended and stop the server (idempotent)."""
        if self.server.stopped:
            return
        with self._lock:
            left = list(self.marks)
        if left:
            self._say(
                f"Not kept: episode{'s' if len(left) > 1 else ''} {', '.join(map(str, left))} "
                f"marked wrong after the run's last episode (continue it with --resume and "
                f"mark again)"
            )
        closed = f"The run has {status}; nothing was changed."
        with self._lock:
            self._closed = closed
        self._stop_serving(Refused(closed, 409))
        self._publish(status=status, question=None, working="")
        # Let the waiting pages fetch the last state before the server goes.
        time.sleep(0.6)
        self.server.stop()


_NOT_PENDING = (
    "This question is no longer pending; nothing was changed. The page now shows the current state."
)


def _answered(summary: str) -> Refused:
    return Refused(
        f"This question was already answered (from another tab or window): {summary}. "
        f"Nothing was changed; the page now shows the current state.",
        409,
    )


def _shown(value: Any) -> str:
    """A request's value in a message: short, and of its JSON type."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _read_address(path: str | os.PathLike[str] | None) -> dict[str, Any] | None:
    """The port and token a console kept in ``path``; ``None`` if it kept none that is usable.

    A damaged or foreign file is no reason to stop a run: its console just
    gets a new address, which it prints.
    """
    import json

    if path is None:
        return None
    try:
        with open(path, encoding="utf-8") as handle:
            data = json.load(handle)
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict):
        return None
    port, token = data.get("port"), data.get("token")
    if isinstance(port, bool) or not isinstance(port, int) or not 0 < port <= 65535:
        return None
    if not isinstance(token, str) or re.fullmatch(r"[A-Za-z0-9_-]{16,128}", token) is None:
        return None
    return {"port": port, "token": token}


def _write_address(path: str | os.PathLike[str], port: int, token: str) -> None:
    """Keep the console's port and token, readable by this user only (the token is a password)."""
    import json

    from ilrl.files import atomic_write_text

    try:
        atomic_write_text(path, json.dumps({"port": port, "token": token}) + "\n")
        os.chmod(path, 0o600)
    except OSError:
        pass  # a resumed run then gets a new address, which it prints


def _png(image: Any) -> bytes:
    import imageio.v3 as iio

    return iio.imwrite("<bytes>", image, extension=".png")
