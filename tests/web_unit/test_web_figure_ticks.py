"""The count axis of the console's figure has a few round ticks (:mod:`ilrl.web.figure`).

At most four intervals of whole counts (0, 2, 4 for four requests, not 0, 1.5,
3, 4.5 nor five ticks; 0, 15, 30, 45 for forty); the episode axis has one tick
per episode while they are few.
"""

from __future__ import annotations

import io

import pytest
from test_web_figure import RUN, episode

from ilrl.web.figure import decisions_figure


def ticks(fig, which: str) -> list[float]:
    fig.savefig(io.BytesIO(), format="png", dpi=100)
    ax = fig.axes[1]
    low, high = ax.get_ylim() if which == "y" else ax.get_xlim()
    values = ax.get_yticks() if which == "y" else ax.get_xticks()
    return [float(t) for t in values if low <= t <= high]


@pytest.mark.parametrize(
    ("episodes", "expected"),
    [
        (RUN, [0, 2, 4]),
        ([episode(n, "propose", True) for n in range(1, 41)], [0, 15, 30, 45]),
        ([episode(n, "propose", True) for n in range(1, 10)], [0, 3, 6, 9]),
    ],
)
def test_the_count_ticks(episodes, expected):
    assert ticks(decisions_figure(episodes), "y") == expected


def test_the_episode_ticks_of_a_few_episodes_are_each_episode():
    assert ticks(decisions_figure(RUN[:2]), "x") == [1, 2, 3, 4, 5]
