r"""A run's numbers, computed from its episodes (``summary.json``).

:func:`summarize` counts what the paper reports (:ref:`method-experiments`) from a run's
stored :class:`~ilrl.store.Episode`\ s, so the numbers are the same whether the
run went through in one go or was killed and resumed. Keys:

``episodes``
    How many episodes are stored.
``teacher_requests``
    Episodes in which the teacher was involved: a proposal (accepted or
    rejected) or a demonstration. ``teacher_requests_first_50`` counts those
    among episodes 1-50.
``demonstrations``
    Episodes with a demonstration (asked directly, or after a rejected
    proposal, a stopped autonomous sequence or an episode marked wrong);
    ``rejected_proposals`` counts the rejected proposals.
``autonomous_stopped``, ``marked_wrong``
    Autonomous sequences a person stopped before they ran, and episodes
    that corrected an autonomous episode a person marked wrong (both 0
    without a person stepping through; see the browser console).
``accepted_proposals``
    Episodes whose proposal the teacher approved.
``autonomous``
    Episodes the learner chose alone.
``collisions``
    Episodes in which anything hit the obstacle (reward -1).
``autonomous_collisions``
    Of those, the episodes the learner chose alone (decision ``act``): its
    own collisions, as against a demonstration or an approved proposal
    that collided (a teacher's mistake).
``failures``
    Episodes that did not achieve the task, collisions included
    (``failures - collisions`` failed without touching the obstacle).
``last_teacher_episode``, ``last_demonstration_episode``
    The number of the last episode with a teacher request (a demonstration),
    ``null`` if there was none.
``teacher_episodes``, ``demonstration_episodes``
    The numbers of those episodes (the paper: "demonstrations asked in
    episodes 1, 3 and 7").
``mean_reward``, ``success_rate``
    Over all episodes.
``mean_reward_last_50``
    Mean reward of the last 50 episodes (of all, if there are fewer).
``success_rate_after_50``, ``collisions_after_50``, ``nonpositive_rewards_after_50``
    Over the episodes after episode 50; ``null`` (the rate) or 0 if there are none.
``episode_time_s``
    The sum of the episodes' own wall times.

Example:
    >>> summarize([])["episodes"]
    0
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from ilrl.records import Episode

__all__ = ["AFTER", "WINDOW", "summarize"]

#: The episode after which the paper reports "only positive rewards" (:ref:`method-experiments`).
AFTER = 50
#: The window of ``mean_reward_last_50`` and of Fig. 6's moving average.
WINDOW = 50


def _mean(values: list[float]) -> float | None:
    return sum(values) / len(values) if values else None


def summarize(episodes: Iterable[Episode], *, after: int = AFTER, window: int = WINDOW) -> dict:
    """The counts and rates of a run's episodes; see the module docstring for the keys.

    Args:
        episodes: The run's episodes, in order.
        after: The episode number that ``*_after_50`` counts after.
        window: The number of last episodes ``mean_reward_last_50`` averages.
    """
    eps = list(episodes)
    teacher = [e.episode for e in eps if e.asked_teacher]
    demos = [e.episode for e in eps if e.demonstrated]
    late = [e for e in eps if e.episode > after]
    out: dict[str, Any] = {
        "episodes": len(eps),
        "teacher_requests": len(teacher),
        "teacher_requests_first_50": sum(1 for n in teacher if n <= after),
        "demonstrations": len(demos),
        "accepted_proposals": sum(1 for e in eps if e.outcome == "proposal_accepted"),
        "rejected_proposals": sum(1 for e in eps if e.outcome == "proposal_rejected"),
        "autonomous_stopped": sum(1 for e in eps if e.outcome == "autonomous_stopped"),
        "marked_wrong": sum(1 for e in eps if e.outcome == "marked_wrong"),
        "autonomous": sum(1 for e in eps if e.outcome == "autonomous"),
        "collisions": sum(1 for e in eps if e.collision),
        "autonomous_collisions": sum(1 for e in eps if e.collision and not e.asked_teacher),
        "failures": sum(1 for e in eps if not e.success),
        "last_teacher_episode": max(teacher, default=None),
        "last_demonstration_episode": max(demos, default=None),
        "teacher_episodes": teacher,
        "demonstration_episodes": demos,
        "mean_reward": _mean([e.reward for e in eps]),
        "success_rate": _mean([float(e.success) for e in eps]),
        "mean_reward_last_50": _mean([e.reward for e in eps[-window:]]),
        "success_rate_after_50": _mean([float(e.success) for e in late]),
        "collisions_after_50": sum(1 for e in late if e.collision),
        "nonpositive_rewards_after_50": sum(1 for e in late if e.reward <= 0),
        "episode_time_s": sum(e.time_s for e in eps),
    }
    return out
