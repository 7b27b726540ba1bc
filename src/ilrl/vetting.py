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
  others) and the demonstrated sequence's own steps are **exonerated** (they
  worked where the others did not).

A sequence **reaches** across its context when it was vetted at least
``required`` times there, is not tainted there, has no blamed step and at
least one exonerated step. The learner then judges it with a second value
model whose state kernel is much wider in the positions
(:attr:`~ilrl.learner.LearnerSettings.reach_scale`); every other sequence
needs the local evidence of the ordinary model.

Everything is derived from the episodes in order, so replaying stored
episodes (``--resume``) rebuilds the same record.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence

from torch import Tensor

from ilrl.actions import ActionSequence
from ilrl.store import Decision, Episode

__all__ = ["Vetting"]

_TEACHER_DECISIONS = (Decision.DEMONSTRATION, Decision.PROPOSAL_ACCEPTED)


class Vetting:
    """The teacher's evidence on which sequences work across a task class.

    Args:
        context: Indices of the state features that name a task class (features
            that take a few discrete values, such as the number of boxes).
        required: How many vetted successes in a context a sequence needs.

    Example:
        >>> vetting = Vetting(context=(4, 5), required=3)
        >>> for episode in store.episodes():
        ...     vetting.observe(episode, learner.features(episode.state))
        >>> vetting.reaches(state, sequence)
    """

    def __init__(self, context: Sequence[int], required: int) -> None:
        if isinstance(required, bool) or not isinstance(required, int) or required < 1:
            raise ValueError(f"required must be an integer >= 1, got {required!r}")
        context = tuple(context)
        if any(isinstance(i, bool) or not isinstance(i, int) or i < 0 for i in context):
            raise ValueError(f"context must hold feature indices (integers >= 0), got {context}")
        self.context = context
        self.required = required
        self.vetted: Counter[tuple[tuple[float, ...], str]] = Counter()
        self.successes: Counter[tuple[tuple[float, ...], str]] = Counter()
        self.tainted: set[tuple[tuple[float, ...], str]] = set()
        self.blamed: set[str] = set()
        self.exonerated: set[str] = set()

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
        if rejected is not None:
            key = self._key(state, rejected)
            if episode.success and self.successes[key] > 0:
                # It worked elsewhere in this class and not here: its own steps
                # depend on the state; the steps that replaced them did not.
                failed = {str(step) for step in rejected}
                shown = {str(step) for step in episode.executed}
                self.blamed |= failed - shown
                self.exonerated |= shown - failed
            self.tainted.add(key)
        if not episode.success:
            self.tainted.add(executed)
            return
        self.successes[executed] += 1
        if episode.decision in _TEACHER_DECISIONS:
            self.vetted[executed] += 1

    def reaches(self, state: Tensor, sequence: ActionSequence) -> bool:
        """Whether ``sequence``'s successes may speak for every state of ``state``'s class."""
        key = self._key(state, sequence)
        if key in self.tainted or self.vetted[key] < self.required:
            return False
        steps = {str(step) for step in sequence}
        return not steps & self.blamed and bool(steps & self.exonerated)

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
