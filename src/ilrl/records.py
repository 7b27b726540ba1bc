"""What a run records: :class:`Episode` and :class:`DemonstrationRecord`.

An episode holds what the learner decided (:class:`~ilrl.decision.Decision`),
whether the teacher approved a proposal, the sequence executed and what it
obtained: the reward, success, and the task's own per-episode metrics, taken
generically from the env's ``info`` (:func:`metrics_from_info`), so that no
task's vocabulary is a column. A demonstration record holds what the teacher
meant, what segmentation recovered, and the motion. Both validate their
fields and are what :class:`~ilrl.store.ExperienceStore` commits.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ilrl.actions import ActionSequence
from ilrl.decision import Decision
from ilrl.motion import Trajectory

__all__ = [
    "FIRST_EPISODE",
    "MAX_NESTING",
    "MAX_TEXT_METRIC",
    "DemonstrationRecord",
    "Episode",
    "metrics_from_info",
    "nesting_depth",
]

#: The number of a run's first episode.
FIRST_EPISODE = 1


#: The deepest nesting of lists and tables a stored or configured value may have:
#: ilrl writes at most a few levels, and deeper input would exhaust Python's stack
#: in the recursive code that reads it (a RecursionError instead of a refusal).
MAX_NESTING = 32


def nesting_depth(value: object, limit: int = MAX_NESTING) -> int:
    """How deeply lists and mappings nest in ``value`` (0 for a scalar), counted up to
    ``limit + 1``: iteratively, so that any depth is measured without recursion."""
    deepest = 0
    stack: list[tuple[object, int]] = [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, Mapping):
            children: Any = item.values()
        elif isinstance(item, (list, tuple)):
            children = item
        else:
            continue
        depth += 1
        deepest = max(deepest, depth)
        if deepest > limit:
            return deepest
        stack.extend((child, depth) for child in children)
    return deepest


def _finite(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__} {value!r}")
    out = float(value)
    if not math.isfinite(out):
        # SQLite stores NaN as NULL: refuse it here rather than lose it there.
        raise ValueError(f"{name} must be finite, got {out}")
    return out


def _flag(name: str, value: object) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be a bool, got {type(value).__name__} {value!r}")
    return bool(value)


def _sequence(name: str, value: object, *, optional: bool) -> ActionSequence | None:
    if value is None and optional:
        return None
    if isinstance(value, str):
        return ActionSequence.parse(value)
    if not isinstance(value, ActionSequence):
        kind = "an ActionSequence or None" if optional else "an ActionSequence"
        raise TypeError(f"{name} must be {kind}, got {type(value).__name__} {value!r}")
    return value


def _json_object(name: str, value: object) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise TypeError(f"{name} must be a mapping with str keys, got {type(value).__name__}")
    try:
        text = json.dumps(dict(value), sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"{name} must be JSON-serialisable (str keys; numbers, str, bool, None, lists, "
            f"dicts; no NaN or infinity): {exc}"
        ) from None
    # Normalise through JSON (tuples become lists, ...) so that an episode
    # equals the one read back from the store.
    return json.loads(text)


#: The most characters a text metric keeps (a reason, a label).
MAX_TEXT_METRIC = 500


def metrics_from_info(info: Mapping[str, Any]) -> dict[str, Any]:
    """A task's per-episode metrics: the scalar entries of the env's ``info``.

    Every entry of ``info`` that is a bool, an int, a finite float or a short
    string is kept, except ``reward`` and ``success``, which the episode holds
    itself; arrays, lists, objects and ``None`` are left out. By convention
    ``collision`` (a bool) marks an unsafe outcome, which ilrl counts.
    """
    out: dict[str, Any] = {}
    for key, value in info.items():
        if not isinstance(key, str) or key in ("reward", "success"):
            continue
        if isinstance(value, (bool, np.bool_)):
            out[key] = bool(value)
        elif isinstance(value, (int, np.integer)):
            out[key] = int(value)
        elif isinstance(value, (float, np.floating)) and math.isfinite(value):
            out[key] = float(value)
        elif isinstance(value, str):
            out[key] = value[:MAX_TEXT_METRIC]
    return out


@dataclass(frozen=True)
class Episode:
    """One committed episode of a run: what was decided, executed and obtained.

    Args:
        episode: The episode number, from :data:`FIRST_EPISODE` (1).
        state: The observation the decision was made in (its features are
            named by the env's :class:`~ilrl.tasks.layout.StateLayout`).
        decision: A :class:`~ilrl.decision.Decision` or its value: ``"act"``,
            ``"propose"`` or ``"demonstrate"``.
        approved: For ``"propose"``, whether the teacher approved the proposal
            (approved, it was executed; rejected, the teacher demonstrated and
            the learner also recorded ``(state, proposal, -1)``). For
            ``"act"``, ``None`` where the sequence ran without asking anyone
            (always, with a scripted teacher); ``True`` where a person who
            steps through the autonomous episodes pressed Go (it was
            executed); ``False`` where they pressed Stop, or where the
            episode corrects one they marked wrong (``corrects``): the
            learner recorded ``(state, proposal, -1)`` and the teacher
            demonstrated, as for a rejected proposal. ``None`` for
            ``"demonstrate"``.
        proposal: The sequence proposed, or for ``"act"`` with ``approved``
            set the autonomous sequence the person was shown (stopped, or
            marked wrong); else ``None``.
        executed: The sequence that was executed (for a demonstration, the
            one segmentation recovered).
        reward: The reward of the executed sequence (paper eq. 7).
        success: Whether the task was achieved.
        decision_score: The score of paper eq. (4) that decided, ``None`` when
            there was none (no positive example yet).
        time_s: Wall time the episode took, in seconds.
        metrics: The task's per-episode metrics (:func:`metrics_from_info`),
            e.g. the tabletop's ``collision``, ``collapsed``, ``work`` and
            ``reason``.
        corrects: The earlier autonomous episode that the person marked
            "that was wrong" and this episode corrects (``None``: none). Its
            state is that episode's (the env reset with that episode's seed),
            ``proposal`` that episode's executed sequence, ``approved`` is
            ``False`` and ``executed`` the demonstration.

    Raises:
        TypeError, ValueError: Naming the field that is wrong.
    """

    episode: int
    state: tuple[float, ...]
    decision: Decision
    approved: bool | None
    proposal: ActionSequence | None
    executed: ActionSequence
    reward: float
    success: bool
    decision_score: float | None
    time_s: float
    metrics: dict[str, Any] = field(default_factory=dict)
    corrects: int | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if isinstance(self.episode, bool) or not isinstance(self.episode, (int, np.integer)):
            raise TypeError(f"Episode.episode must be an int, got {self.episode!r}")
        if self.episode < FIRST_EPISODE:
            raise ValueError(
                f"Episode.episode must be >= {FIRST_EPISODE} (episodes are numbered from "
                f"{FIRST_EPISODE}), got {self.episode}"
            )
        set_(self, "episode", int(self.episode))
        if isinstance(self.state, (str, bytes)) or not isinstance(
            self.state, (Sequence, np.ndarray)
        ):
            raise TypeError(f"Episode.state must be a sequence of floats, got {self.state!r}")
        state = tuple(_finite(f"Episode.state[{i}]", v) for i, v in enumerate(self.state))
        if not state:
            raise ValueError("Episode.state must hold at least one feature, got none")
        set_(self, "state", state)
        try:
            set_(self, "decision", Decision(self.decision))
        except ValueError:
            raise ValueError(
                f"Episode.decision must be one of {[d.value for d in Decision]}, got "
                f"{self.decision!r}"
            ) from None
        set_(self, "proposal", _sequence("Episode.proposal", self.proposal, optional=True))
        set_(self, "executed", _sequence("Episode.executed", self.executed, optional=False))
        for name in ("reward", "time_s"):
            set_(self, name, _finite(f"Episode.{name}", getattr(self, name)))
        if self.time_s < 0:
            raise ValueError(f"Episode.time_s must be >= 0, got {self.time_s}")
        if self.decision_score is not None:
            set_(self, "decision_score", _finite("Episode.decision_score", self.decision_score))
        set_(self, "success", _flag("Episode.success", self.success))
        set_(self, "metrics", _json_object("Episode.metrics", self.metrics))
        collision = self.metrics.get("collision", False)
        if not isinstance(collision, bool):
            # ilrl counts collisions by this metric: a "yes" would silently count as none.
            raise TypeError(
                f"Episode.metrics['collision'] must be true or false, got "
                f"{type(collision).__name__} {str(collision)[:40]!r}"
            )
        proposed = self.decision is Decision.PROPOSE
        if proposed:
            set_(self, "approved", _flag("Episode.approved", self.approved))
            if self.proposal is None:
                raise ValueError(f"episode {self.episode}: a proposal episode needs its proposal")
            if self.approved and self.proposal != self.executed:
                raise ValueError(
                    f"episode {self.episode}: an approved proposal is what is executed, but "
                    f"proposal={_text(self.proposal)!r} and executed={str(self.executed)!r}"
                )
        elif self.decision is Decision.ACT and self.approved is not None:
            # A person who steps through the autonomous episodes was shown the sequence.
            set_(self, "approved", _flag("Episode.approved", self.approved))
            if self.proposal is None:
                raise ValueError(
                    f"episode {self.episode}: an 'act' episode that was let run or stopped "
                    f"needs the sequence shown as its proposal"
                )
            if self.approved and self.proposal != self.executed:
                raise ValueError(
                    f"episode {self.episode}: an autonomous sequence let run is what is "
                    f"executed, but proposal={_text(self.proposal)!r} and "
                    f"executed={str(self.executed)!r}"
                )
        else:
            if self.approved is not None:
                raise ValueError(
                    f"episode {self.episode}: only a proposal is approved or rejected; "
                    f"an {self.decision.value!r} episode has approved=None, got {self.approved!r}"
                )
            if self.proposal is not None:
                raise ValueError(
                    f"episode {self.episode}: only a proposal episode has a proposal, not "
                    f"an {self.decision.value!r} one; got proposal {str(self.proposal)!r}"
                )
        if self.corrects is not None:
            if isinstance(self.corrects, bool) or not isinstance(self.corrects, (int, np.integer)):
                raise TypeError(f"Episode.corrects must be an int or None, got {self.corrects!r}")
            set_(self, "corrects", int(self.corrects))
            if not FIRST_EPISODE <= self.corrects < self.episode:
                raise ValueError(
                    f"episode {self.episode}: corrects must name an earlier episode "
                    f"({FIRST_EPISODE}..{self.episode - 1}), got {self.corrects}"
                )
            if self.decision is not Decision.ACT or self.approved is not False:
                raise ValueError(
                    f"episode {self.episode}: a correction of episode {self.corrects} is an "
                    f"'act' episode with approved=False (its sequence marked wrong, then "
                    f"demonstrated)"
                )

    # Episodes hold a dict; equality is by value, hashing is not offered.
    __hash__ = None  # type: ignore[assignment]

    @property
    def asked_teacher(self) -> bool:
        """Whether the teacher was asked a question or to demonstrate.

        An autonomous sequence that a person let run (Go) is not counted:
        the learner did not ask; one they stopped or marked wrong is, since
        they then demonstrated.
        """
        return self.decision is not Decision.ACT or self.approved is False

    @property
    def demonstrated(self) -> bool:
        """Whether the teacher demonstrated: asked directly, or after a rejection."""
        return self.decision is Decision.DEMONSTRATE or self.approved is False

    @property
    def rejected_proposal(self) -> ActionSequence | None:
        """The sequence the teacher rejected in this episode, if any: its ``-1`` experience.

        A rejected proposal, an autonomous sequence stopped before it ran, or
        one marked wrong after it ran (``corrects``).
        """
        return self.proposal if self.approved is False else None

    @property
    def outcome(self) -> str:
        """``autonomous``, ``proposal_accepted``, ``proposal_rejected``, ``demonstration``,
        ``autonomous_stopped`` (Stop, then a demonstration) or ``marked_wrong`` (a
        correction of an earlier autonomous episode)."""
        if self.decision is Decision.ACT:
            if self.corrects is not None:
                return "marked_wrong"
            return "autonomous_stopped" if self.approved is False else "autonomous"
        if self.decision is Decision.PROPOSE:
            return "proposal_accepted" if self.approved else "proposal_rejected"
        return "demonstration"

    @property
    def collision(self) -> bool:
        """Whether the task reported an unsafe outcome (its ``collision`` metric)."""
        return self.metrics.get("collision") is True


def _text(seq: ActionSequence | None) -> str | None:
    return None if seq is None else str(seq)


@dataclass(frozen=True, eq=False)
class DemonstrationRecord:
    """A demonstration as stored: what the teacher meant, what was recovered, and the motion.

    Args:
        intended: The sequence the teacher meant to perform.
        segmented: The sequence segmentation recovered from the trajectory.
        trajectory: The demonstrated hand trajectory.
        boundaries: Optional sample indices where segmentation put the starts
            of the segments.
    """

    intended: ActionSequence
    segmented: ActionSequence
    trajectory: Trajectory
    boundaries: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "intended", _sequence("intended", self.intended, optional=False))
        object.__setattr__(
            self, "segmented", _sequence("segmented", self.segmented, optional=False)
        )
        if not isinstance(self.trajectory, Trajectory):
            raise TypeError(
                f"DemonstrationRecord.trajectory must be an ilrl.motion.Trajectory, got "
                f"{type(self.trajectory).__name__}"
            )
        if self.boundaries is not None:
            bounds = []
            for b in self.boundaries:
                if isinstance(b, bool) or not isinstance(b, (int, np.integer)):
                    raise TypeError(f"DemonstrationRecord.boundaries must be ints, got {b!r}")
                if not 0 <= b < len(self.trajectory):
                    raise ValueError(
                        f"DemonstrationRecord.boundaries: index {b} is outside the "
                        f"trajectory's {len(self.trajectory)} samples"
                    )
                bounds.append(int(b))
            object.__setattr__(self, "boundaries", tuple(bounds))

    @classmethod
    def from_demonstration(
        cls,
        demonstration: Any,
        segmented: ActionSequence,
        boundaries: Sequence[int] | None = None,
    ) -> DemonstrationRecord:
        """Build a record from a teacher's demonstration (anything with
        ``trajectory`` and ``intended`` attributes) and its segmentation."""
        return cls(
            intended=demonstration.intended,
            segmented=segmented,
            trajectory=demonstration.trajectory,
            boundaries=None if boundaries is None else tuple(boundaries),
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, DemonstrationRecord):
            return NotImplemented
        a, b = self.trajectory, other.trajectory
        return (
            self.intended == other.intended
            and self.segmented == other.segmented
            and self.boundaries == other.boundaries
            and np.array_equal(a.t, b.t)
            and np.array_equal(a.hand, b.hand)
            and np.array_equal(a.gripper, b.gripper)
            and a.references.keys() == b.references.keys()
            and all(np.array_equal(a.references[k], b.references[k]) for k in a.references)
        )

    __hash__ = None  # type: ignore[assignment]
