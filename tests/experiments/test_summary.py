"""``summarize`` on hand-built runs whose every count is known, at its boundaries.

Each run puts an event just before, at and just after a boundary (episode 50,
the last ``window`` episodes), with a different event on each side, so that
moving a boundary by one changes the numbers.
"""

from __future__ import annotations

import pytest

from ilrl.actions import ActionSequence
from ilrl.experiments.summary import AFTER, WINDOW, summarize
from ilrl.records import Episode

SEQ = ActionSequence.parse("grasp:start_0 push:target_0 retract:rest")
OTHER = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")


def episode(n: int, outcome: str = "autonomous", reward: float = 0.5, **kw) -> Episode:
    decision, approved, proposal = {
        "autonomous": ("act", None, None),
        "proposal_accepted": ("propose", True, SEQ),
        "proposal_rejected": ("propose", False, OTHER),
        "demonstration": ("demonstrate", None, None),
    }[outcome]
    return Episode(
        episode=n,
        state=(0.2, 0.3, 0.8, 0.7, 0.0, 0.0),
        decision=decision,
        approved=approved,
        proposal=proposal,
        executed=SEQ,
        reward=reward,
        success=kw.pop("success", reward > 0),
        decision_score=None,
        time_s=kw.pop("time_s", 0.25),
        metrics={"collision": kw.pop("collision", False)},
    )


def run(n: int, events: dict[int, dict]) -> list[Episode]:
    """``n`` successful autonomous episodes, those of ``events`` replaced."""
    return [episode(i, **events.get(i, {})) for i in range(1, n + 1)]


def test_the_paper_reports_after_episode_50():
    assert AFTER == 50 and WINDOW == 50


def test_teacher_requests_of_the_first_50_count_episode_50_not_51():
    # Two requests up to episode 50, three after.
    events = {n: {"outcome": "proposal_accepted"} for n in (49, 50, 51, 52, 53)}
    s = summarize(run(60, events))
    assert s["teacher_requests"] == 5
    assert s["teacher_requests_first_50"] == 2
    assert s["teacher_episodes"] == [49, 50, 51, 52, 53]
    assert s["last_teacher_episode"] == 53


def test_the_after_50_counts_start_at_episode_51():
    # Episode 50 collides, 51 fails without a collision at reward 0, 52 collides;
    # 53 fails with a negative reward and no collision. 54..60 succeed.
    events = {
        50: {"reward": -1.0, "collision": True},
        51: {"reward": 0.0},
        52: {"reward": -1.0, "collision": True},
        53: {"reward": -0.5},
    }
    s = summarize(run(60, events))
    late = 10  # episodes 51..60
    assert s["success_rate_after_50"] == pytest.approx(7 / late)
    assert s["collisions_after_50"] == 1
    assert s["nonpositive_rewards_after_50"] == 3
    assert s["collisions"] == 2 and s["autonomous_collisions"] == 2
    assert s["failures"] == 4
    # Up to episode 50 only: nothing after, so no rate and no counts.
    up_to_50 = summarize(run(50, events))
    assert up_to_50["success_rate_after_50"] is None
    assert up_to_50["collisions_after_50"] == up_to_50["nonpositive_rewards_after_50"] == 0


def test_after_and_window_are_the_given_numbers():
    events = {3: {"reward": 0.0}, 4: {"reward": -1.0, "collision": True}}
    eps = run(6, events)
    s = summarize(eps, after=3, window=3)
    # After episode 3: 4 (collision, -1), 5 and 6 (0.5 each).
    assert s["success_rate_after_50"] == pytest.approx(2 / 3)
    assert s["collisions_after_50"] == 1 and s["nonpositive_rewards_after_50"] == 1
    # The rewards are 0.5, 0.5, 0, -1, 0.5, 0.5: the last 3 average 0, the last 5 0.1.
    assert s["mean_reward_last_50"] == pytest.approx(0.0, abs=1e-15)
    assert summarize(eps, window=2)["mean_reward_last_50"] == pytest.approx(0.5)
    assert summarize(eps, window=5)["mean_reward_last_50"] == pytest.approx(0.1)


def test_mean_reward_of_the_last_50_is_of_the_last_50_exactly():
    # Episode 10 (the 51st from the end of 60) is the only one at -1: outside the window.
    # Episode 11 (the 50th from the end) is the only one at 0: inside.
    eps = run(60, {10: {"reward": -1.0}, 11: {"reward": 0.0}})
    s = summarize(eps)
    assert s["mean_reward_last_50"] == pytest.approx((49 * 0.5 + 0.0) / 50)
    assert s["mean_reward"] == pytest.approx((58 * 0.5 - 1.0) / 60)
    # Fewer than 50 episodes: all of them.
    assert summarize(eps[:4])["mean_reward_last_50"] == pytest.approx(0.5)


def test_decisions_demonstrations_and_collisions_by_whom():
    events = {
        1: {"outcome": "demonstration", "reward": 0.8},
        2: {"outcome": "proposal_rejected", "reward": 0.7},
        3: {"outcome": "proposal_accepted", "reward": -1.0, "collision": True},
        4: {"outcome": "demonstration", "reward": -1.0, "collision": True},
        5: {"reward": -1.0, "collision": True},
        6: {"reward": 0.0},
        7: {"outcome": "proposal_accepted", "reward": 0.9},
    }
    s = summarize(run(9, events))
    assert s["episodes"] == 9
    assert s["teacher_requests"] == 5 and s["teacher_episodes"] == [1, 2, 3, 4, 7]
    assert s["demonstrations"] == 3 and s["demonstration_episodes"] == [1, 2, 4]
    assert s["rejected_proposals"] == 1 and s["accepted_proposals"] == 2
    assert s["autonomous"] == 4
    # A collision of a demonstration or an approved proposal is the teacher's.
    assert s["collisions"] == 3 and s["autonomous_collisions"] == 1
    assert s["failures"] == 4
    assert s["last_teacher_episode"] == 7 and s["last_demonstration_episode"] == 4
    assert s["success_rate"] == pytest.approx(5 / 9)
    assert s["episode_time_s"] == pytest.approx(9 * 0.25)


def test_a_run_without_teacher_or_episodes():
    s = summarize(run(3, {}))
    assert s["teacher_requests"] == s["demonstrations"] == 0
    assert s["last_teacher_episode"] is None and s["last_demonstration_episode"] is None
    assert s["teacher_episodes"] == [] and s["demonstration_episodes"] == []
    empty = summarize([])
    assert empty["episodes"] == 0 and empty["episode_time_s"] == 0
    assert empty["mean_reward"] is None and empty["success_rate"] is None
    assert empty["mean_reward_last_50"] is None and empty["success_rate_after_50"] is None
