"""Figs. 5 and 6 by the data they plot, read back from the figure's artists.

The run is built by hand so that collisions, failures without a collision and
each decision fall on different episodes: a curve or marker drawn from the
wrong one of them plots other numbers. The references are plain loops.
"""

from __future__ import annotations

import pytest

pytest.importorskip("matplotlib", exc_type=ModuleNotFoundError)

from ilrl.actions import ActionSequence
from ilrl.experiments.figures import moving_average, plot_decisions, plot_rewards
from ilrl.plotting import DECISION_COLORS, DECISION_LABELS
from ilrl.records import Episode

SEQ = ActionSequence.parse("grasp:start_0 push:target_0 retract:rest")
OTHER = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")

# (outcome, reward, success, collision) of episodes 1, 2, ...
RUN = [
    ("demonstration", 0.8, True, False),
    ("proposal_rejected", -1.0, False, True),  # the demonstration collided
    ("proposal_accepted", 0.9, True, False),
    ("autonomous", 0.0, False, False),  # failed, no collision
    ("autonomous", -1.0, False, True),
    ("demonstration", -0.4, False, False),  # failed, no collision
    ("autonomous", 0.7, True, False),
    ("proposal_accepted", 0.6, True, False),
    ("autonomous", -0.2, False, False),  # failed, no collision
    ("autonomous", 0.5, True, False),
    ("proposal_rejected", -1.0, False, True),  # the last episode counts in every total
]


def episode(n: int, outcome: str, reward: float, success: bool, collision: bool) -> Episode:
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
        success=success,
        decision_score=None,
        time_s=0.1,
        metrics={"collision": collision},
    )


EPISODES = [episode(n, *row) for n, row in enumerate(RUN, start=1)]


def lines(ax) -> dict[str, tuple[list[float], list[float]]]:
    return {line.get_label(): (list(line.get_xdata()), list(line.get_ydata())) for line in ax.lines}


def hex_color(rgba) -> str:
    return "#{:02x}{:02x}{:02x}".format(*(round(255 * c) for c in rgba[:3]))


def running(flags: list[bool]) -> list[int]:
    out, total = [], 0
    for f in flags:
        total += f
        out.append(total)
    return out


def test_the_run_tells_collisions_failures_and_decisions_apart():
    collided = [c for _, _, _, c in RUN]
    failed = [not s for _, _, s, _ in RUN]
    assert running(collided) != running(failed)
    assert {o for o, *_ in RUN} == set(DECISION_COLORS)


def test_fig5_running_counts_are_those_of_the_episodes():
    _, bottom = plot_decisions(EPISODES).axes
    got = lines(bottom)
    episodes = list(range(1, len(RUN) + 1))
    asked = running([o != "autonomous" for o, *_ in RUN])
    demos = running([o in ("demonstration", "proposal_rejected") for o, *_ in RUN])
    collisions = running([c for *_, c in RUN])
    assert asked[-1] == 6 and demos[-1] == 4 and collisions[-1] == 3
    assert got == {
        "teacher requests (6)": (episodes, asked),
        "demonstrations (4)": (episodes, demos),
        "collisions (3)": (episodes, collisions),
    }
    # Steps held until the next episode: a count changes at its episode.
    assert {line.get_drawstyle() for line in bottom.lines} == {"steps-post"}


def test_fig5_marks_failures_and_collisions_apart_and_one_bar_per_decision():
    top, _ = plot_decisions(EPISODES).axes
    marks = lines(top)
    assert marks["failed"] == ([4, 6, 9], [-1, -1, -1])
    assert marks["collision"] == ([2, 5, 11], [-1, -1, -1])
    # Each bar in its decision's colour, at its episode, in the row labelled with it.
    row_label = {
        round(tick): label.get_text().replace("\n", " ")
        for tick, label in zip(top.get_yticks(), top.get_yticklabels(), strict=True)
    }
    rows = {
        "demonstration": "demonstration",
        "proposal_rejected": "rejected, demonstrated",
        "proposal_accepted": "proposal accepted",
        "autonomous": "autonomous",
    }
    bars: dict[str, list[float]] = {}
    for patch in top.patches:
        color = hex_color(patch.get_facecolor())
        bars.setdefault(color, []).append(patch.get_x() + patch.get_width() / 2)
        outcome = next(o for o, c in DECISION_COLORS.items() if c == color)
        assert row_label[round(patch.get_y() + patch.get_height() / 2)] == rows[outcome]
    for outcome, color in DECISION_COLORS.items():
        expected = [n for n, (o, *_) in enumerate(RUN, start=1) if o == outcome]
        assert sorted(bars[color]) == pytest.approx(expected), outcome


def test_fig5_without_failures_or_collisions_draws_no_marker():
    clean = [episode(n, "autonomous", 0.5, True, False) for n in (1, 2, 3)]
    top, bottom = plot_decisions(clean).axes
    assert not top.lines
    assert lines(bottom)["collisions (0)"] == ([1, 2, 3], [0, 0, 0])
    assert lines(bottom)["teacher requests (0)"] == ([1, 2, 3], [0, 0, 0])


def trailing_mean(values: list[float], window: int) -> list[float]:
    return [
        sum(values[max(0, i + 1 - window) : i + 1]) / (i + 1 - max(0, i + 1 - window))
        for i in range(len(values))
    ]


@pytest.mark.parametrize("window", [1, 3, 4, 50])
def test_moving_average_is_the_trailing_mean(window):
    values = [r for _, r, _, _ in RUN]
    # Sums of up to 10 rewards of magnitude <= 1, in two orders: ~10 eps apart.
    assert moving_average(values, window).tolist() == pytest.approx(
        trailing_mean(values, window), rel=0, abs=1e-14
    )


def test_fig6_plots_each_reward_by_decision_and_their_moving_average():
    (ax,) = plot_rewards(EPISODES, window=3).axes
    got = lines(ax)
    for outcome, label in DECISION_LABELS.items():
        points = [(n, r) for n, (o, r, _, _) in enumerate(RUN, start=1) if o == outcome]
        assert got[label][0] == [n for n, _ in points], outcome
        assert got[label][1] == [r for _, r in points], outcome
    x, y = got["moving average (3 episodes)"]
    assert x == list(range(1, len(RUN) + 1))
    assert y == pytest.approx(trailing_mean([r for _, r, _, _ in RUN], 3), rel=0, abs=1e-14)
