r"""What the teacher's answers say about how far a sequence's success carries (ours).

The value model's state kernel lets a success speak for the states near it,
with one width for every sequence. Most sequences of the stacked-boxes task
(a lift over the obstacle) work wherever their task class allows them; a few
(a push along the table) work in some states of the class and collide in
others. Before such a sequence first fails, nothing in its successes tells the
two kinds apart, so the learner must not extend a success far on its own
evidence. :class:`Vetting` keeps the evidence that does tell them apart, from
the episodes alone:

- a sequence is **vetted** in a context (the task class: the state features
  named by ``context``, e.g. the box count and the highlighted box) each time
  the teacher demonstrated it or approved it there and it succeeded;
- it is **tainted** in a context once it failed or was rejected there;
- when the teacher rejects a proposal that had succeeded before in the same
  context and demonstrates a sequence that succeeds instead, the rejected
  sequence's own steps are **blamed** (they work in some states, not in
  others), the demonstrated sequence's own steps are **exonerated** (they
  worked where the others did not), and all of the demonstrated sequence's
  steps are **cleared** (they worked in the state where a blamed step did
  not);
- a rejection answered by a *shorter* demonstration says the proposal was
  roundabout there, not that it fails: it blames and taints nothing;
- a primitive is **proven** once it took part in ``proven`` successes that the
  teacher showed or approved, in any class and state, and the teacher never
  replaced it by another primitive (its blamed steps are not matched by an
  exonerated step of the same primitive). A primitive the task declares
  *local* (:attr:`~ilrl.tasks.layout.StateLayout.local`: its outcome depends
  on the positions, as a push's straight path does) is never proven by
  count: near an obstacle's corner, 10 clear pushes in a row are the usual
  case, and the 11th collides. Nor does a cleared step of it reach: it
  worked in the one state the teacher showed it in;
- when a sequence that had worked in a context fails there (a collision, say),
  one of its steps depends on the state: a step of it that is already blamed
  explains the failure, or else its least proven steps are the guess (those
  with the fewest shown or approved successes, then the fewest of their
  primitive, and all of its steps when nothing tells them apart). A guess
  gives way once the teacher replaces a step of the failed sequence (a
  rejection, above): that step explains both. The failures' steps are
  suspect from then on, so one collision stops a primitive from being proven
  anywhere;
- a blamed step is **harmless** once it took part in a failure without a
  collision and never in a collision: its failures are known to be safe.

A sequence **reaches** across its context when it was vetted at least
``required`` times there, is not tainted there, has no blamed step, and each
of its steps is of a primitive that is not local, and is cleared or proven
(so a sequence with a local step never reaches). The learner then judges it
with a second value model whose state kernel is much wider in the continuous
features (:attr:`~ilrl.extensions.broad_reach.BroadReachSettings.scale`);
every other sequence needs the local evidence of the ordinary model.

Everything is derived from the episodes in order, so replaying stored
episodes (``--resume``) rebuilds the same record.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence

from torch import Tensor

from ilrl.actions import ActionSequence
from ilrl.records import Episode

__all__ = ["Vetting"]


class Vetting:
    """The teacher's evidence on which sequences work across a task class.

    Args:
        context: Indices of the state features that name a task class (features
            that take a few discrete values, such as the number of boxes).
        required: How many vetted successes in a context a sequence needs.
        proven: How many shown or approved successes make a primitive proven.
        local: Primitives that never reach across a class, by count or by a
            cleared step (the task's :attr:`~ilrl.tasks.layout.StateLayout.local`).

    Example:
        >>> vetting = Vetting(context=(4, 5), required=3)
        >>> for episode in store.episodes():
        ...     vetting.observe(episode, learner.features(episode.state))
        >>> vetting.reaches(state, sequence)
    """

    def __init__(
        self,
        context: Sequence[int],
        required: int,
        proven: int = 10,
        local: Sequence[str] = (),
    ) -> None:
        if isinstance(required, bool) or not isinstance(required, int) or required < 1:
            raise ValueError(f"required must be an integer >= 1, got {required!r}")
        if isinstance(proven, bool) or not isinstance(proven, int) or proven < 1:
            raise ValueError(f"proven must be an integer >= 1, got {proven!r}")
        context = tuple(context)
        if any(isinstance(i, bool) or not isinstance(i, int) or i < 0 for i in context):
            raise ValueError(f"context must hold feature indices (integers >= 0), got {context}")
        if isinstance(local, str) or not isinstance(local, Sequence | frozenset | set):
            raise TypeError(f"local must be a sequence of primitive names, got {local!r}")
        if not all(isinstance(p, str) for p in local):
            raise TypeError(f"local must hold primitive names, got {local!r}")
        self.context = context
        self.required = required
        self.proven = proven
        self.local = frozenset(local)
        self.step_successes: Counter[str] = Counter()
        self.primitive_successes: Counter[str] = Counter()
        self.vetted: Counter[tuple[tuple[float, ...], str]] = Counter()
        self.successes: Counter[tuple[tuple[float, ...], str]] = Counter()
        self.tainted: set[tuple[tuple[float, ...], str]] = set()
        self.replaced: set[str] = set()
        self.failed_safely: set[str] = set()
        self.collided: set[str] = set()
        self.blamed: set[str] = set()
        self._failures: list[tuple[frozenset[str], frozenset[str]]] = []
        self.exonerated: set[str] = set()
        self.cleared: set[str] = set()
        self.failed_steps: set[str] = set()

    def _key(self, state: Tensor, sequence: ActionSequence) -> tuple[tuple[float, ...], str]:
        return self._context(state), str(sequence)

    def _context(self, state: Tensor) -> tuple[float, ...]:
        if not isinstance(state, Tensor):
            raise TypeError(f"state must be a tensor of features, got {type(state).__name__}")
        if state.dim() != 1:
            raise ValueError(f"state must be a 1-d tensor of features, got {tuple(state.shape)}")
        if self.context and max(self.context) >= state.shape[0]:
            raise ValueError(
                f"context feature {max(self.context)} is out of range for a state of "
                f"{state.shape[0]} features"
            )
        return tuple(round(float(state[i]), 9) for i in self.context)

    def observe(self, episode: Episode, state: Tensor) -> None:
        """Take in one finished episode; ``state`` is its model features."""
        executed = self._key(state, episode.executed)
        rejected = episode.rejected_proposal
        # A rejection answered with a shorter demonstration says the proposal
        # was roundabout, not that it fails here.
        roundabout = rejected is not None and len(episode.executed) < len(rejected)
        if rejected is not None and not roundabout:
            key = self._key(state, rejected)
            if episode.success and self.successes[key] > 0:
                # It worked elsewhere in this class and not here: its own steps
                # depend on the state; the steps that replaced them did not.
                failed = {str(step) for step in rejected}
                shown = {str(step) for step in episode.executed}
                self.replaced |= failed - shown
                self.exonerated |= shown - failed
                self.cleared |= shown
                self._resolve()
            self.tainted.add(key)
        if not episode.success:
            steps_run = {str(step) for step in episode.executed}
            if episode.collision:
                self.collided |= steps_run
            else:
                self.failed_safely |= steps_run
            if self.successes[executed] > 0:
                # It worked elsewhere in this class and failed here, and no
                # alternative was shown: one of its steps depends on the state.
                steps = frozenset(str(step) for step in episode.executed) - self.exonerated
                if steps:
                    known = steps & self.blamed
                    if known:  # a step already known to depend on the state explains it
                        guess = known
                    else:  # else its least proven steps
                        fewest = min(self._proof(step) for step in steps)
                        guess = frozenset(s for s in steps if self._proof(s) == fewest)
                    self._failures.append((steps, guess))
                    self._resolve()
            self.tainted.add(executed)
            return
        self.successes[executed] += 1
        if episode.asked_teacher:  # shown or approved
            self.vetted[executed] += 1
            self.step_successes.update({str(step) for step in episode.executed})
            self.primitive_successes.update(set(episode.executed.primitives))

    def _resolve(self) -> None:
        """Blame each failure's steps that the teacher replaced, or else its guess."""
        failed: set[str] = set()
        for steps, guess in self._failures:
            failed |= (steps & self.replaced) or guess
        self.failed_steps = failed
        self.blamed = self.replaced | failed

    @property
    def harmless(self) -> set[str]:
        """The blamed steps whose failures are known to be safe: each took part in
        a failure without a collision, and never in a collision."""
        return (self.blamed & self.failed_safely) - self.collided

    def _proof(self, step: str) -> tuple[int, int]:
        """How proven a step is: its shown or approved successes, then its primitive's."""
        return self.step_successes[step], self.primitive_successes[step.split(":", 1)[0]]

    def reaches(self, state: Tensor, sequence: ActionSequence) -> bool:
        """Whether ``sequence``'s successes may speak for every state of ``state``'s class."""
        if self.vetted[self._key(state, sequence)] < self.required:
            return False
        return self.would_reach(state, sequence)

    def would_reach(self, state: Tensor, sequence: ActionSequence) -> bool:
        """Whether ``sequence`` reaches across ``state``'s class once vetted enough there:
        it is not tainted there, and each of its steps is unblamed, of a primitive
        that is not local, and cleared or proven."""
        if self._key(state, sequence) in self.tainted:
            return False
        if {str(step) for step in sequence} & self.blamed:
            return False
        return all(
            step.primitive not in self.local
            and (str(step) in self.cleared or self.is_proven(step.primitive))
            for step in sequence
        )

    @property
    def suspect(self) -> set[str]:
        """The primitives that may not be proven: those the teacher replaced by
        others (of blamed steps that no exonerated step shares), and those of
        steps blamed for a failure."""
        blamed = {step.split(":", 1)[0] for step in self.blamed - self.failed_steps}
        replaced = blamed - {step.split(":", 1)[0] for step in self.exonerated}
        return replaced | {step.split(":", 1)[0] for step in self.failed_steps}

    def is_proven(self, primitive: str) -> bool:
        """Whether ``primitive`` took part in enough shown or approved successes,
        was never replaced by another, and is not local."""
        return (
            primitive not in self.local
            and self.primitive_successes[primitive] >= self.proven
            and primitive not in self.suspect
        )

    def reaching(self, state: Tensor) -> list[ActionSequence]:
        """The sequences that reach across ``state``'s class, in the order first vetted."""
        context = self._context(state)
        candidates = [ActionSequence.parse(text) for ctx, text in self.vetted if ctx == context]
        return [seq for seq in candidates if self.reaches(state, seq)]

    def tainted_in(self, state: Tensor) -> list[ActionSequence]:
        """The sequences that failed or were rejected in ``state``'s class."""
        context = self._context(state)
        return [ActionSequence.parse(text) for ctx, text in sorted(self.tainted) if ctx == context]

    def is_tainted(self, state: Tensor, sequence: ActionSequence) -> bool:
        """Whether ``sequence`` failed or was rejected in ``state``'s class."""
        return self._key(state, sequence) in self.tainted
