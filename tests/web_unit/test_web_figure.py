"""The console's decisions figure, read back from its artists (:mod:`ilrl.web.figure`).

The page shows the figure at about its own size next to the question, so
what it must show is checked where a person would see it: one bar per
episode in its outcome's colour, failures marked above the bars, the
cumulative counts with their totals in the legend, fonts no smaller than
:data:`~ilrl.web.figure.FONT`, the legends clear of the data, and axes
that start at 0 with room for a few episodes.
"""

from __future__ import annotations

import io

import numpy as np
import pytest
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle

from ilrl.actions import ActionSequence
from ilrl.plotting import DECISION_COLORS, DECISION_LABELS
from ilrl.records import Episode
from ilrl.web.figure import FONT, decisions_figure, decisions_png

SEQ = ActionSequence.parse("grasp:item place:bin_2 retract:rest")


def episode(n: int, decision: str, approved: bool | None = None, success: bool = True) -> Episode:
    proposal = SEQ if decision == "propose" or approved is False else None
    return Episode(n, (0.0,), decision, approved, proposal, SEQ, 1.0, success, None, 1.0, {})


#: One of each outcome: a demonstration, an accepted and a rejected proposal, an
#: autonomous episode (failed), one stopped, then two more autonomous ones.
RUN = [
    episode(1, "demonstrate"),
    episode(2, "propose", True),
    episode(3, "propose", False),
    episode(4, "act", None, success=False),
    episode(5, "act", False),
    episode(6, "act"),
    episode(7, "act", success=False),
]


def drawn(episodes: list[Episode]):
    fig = decisions_figure(episodes)
    fig.savefig(io.BytesIO(), format="png", dpi=100)  # lays it out, as the page gets it
    return fig


def bars_by_color(ax) -> dict[str, list[Rectangle]]:
    from matplotlib.colors import to_hex

    out: dict[str, list[Rectangle]] = {}
    for patch in ax.patches:
        out.setdefault(to_hex(patch.get_facecolor()), []).append(patch)
    return out


def test_the_png_is_a_png_of_500_by_340_pixels():
    import imageio.v3 as iio

    for eps in ([], RUN):
        data = decisions_png(eps)
        assert data.startswith(b"\x89PNG")
        assert iio.imread(data, extension=".png").shape[:2] == (340, 500)


def test_one_bar_per_episode_in_its_outcomes_colour():
    fig = drawn(RUN)
    assert tuple(fig.get_size_inches()) == (5.0, 3.4)
    top, bottom = fig.axes
    assert top.get_shared_x_axes().joined(top, bottom)
    bars = bars_by_color(top)
    expected = {
        "demonstration": [1],
        "proposal_accepted": [2],
        "proposal_rejected": [3, 5],  # a stopped autonomous episode is drawn as a rejection
        "autonomous": [4, 6, 7],
    }
    assert set(bars) == {DECISION_COLORS[k] for k in expected}
    for kind, episodes in expected.items():
        found = bars[DECISION_COLORS[kind]]
        assert sorted(p.get_x() + p.get_width() / 2 for p in found) == pytest.approx(episodes)
        for p in found:
            # Full height, 0.9 wide: neighbours do not touch; no outline blurs them together.
            assert p.get_y() == 0 and p.get_height() == 1.0
            assert p.get_width() == pytest.approx(0.9) and p.get_linewidth() == 0
    labels = [t.get_text() for t in top.get_legend().get_texts()]
    # Matplotlib lists the marks (a line) before the bars.
    assert labels == ["failed or collided"] + [DECISION_LABELS[k] for k in DECISION_COLORS]


def test_failures_are_marked_above_their_bars_inside_the_strip():
    top = drawn(RUN).axes[0]
    marks = [line for line in top.get_lines() if line.get_label() == "failed or collided"]
    assert len(marks) == 1
    mark = marks[0]
    assert list(mark.get_xdata()) == [4, 7] and list(mark.get_ydata()) == [1.15, 1.15]
    assert mark.get_marker() == "x" and mark.get_linestyle() == "None"
    assert mark.get_color() == "#222222" and mark.get_markersize() == 6
    assert top.get_ylim() == (0, 1.35) and list(top.get_yticks()) == []
    assert top.get_title() == "Decision per episode"
    assert top.title.get_fontsize() == FONT + 1


def test_a_run_without_failures_marks_none():
    top = drawn([episode(1, "demonstrate"), episode(2, "act")]).axes[0]
    assert len(top.get_lines()) == 0


def test_the_strips_legend_sits_below_it_in_two_columns_without_a_frame():
    top = drawn(RUN).axes[0]
    legend = top.get_legend()
    assert legend._loc == 9  # "upper center": anchored by its top edge under the strip
    corner = top.transAxes.inverted().transform(legend.get_bbox_to_anchor().get_points())
    assert corner[0] == pytest.approx([0.5, -0.08])
    assert legend._ncols == 2 and not legend.get_frame_on()
    assert legend.handlelength == 1.2 and legend.columnspacing == 1.0
    assert {t.get_fontsize() for t in legend.get_texts()} == {FONT}


def test_the_counts_are_cumulative_steps_with_their_totals():
    bottom = drawn(RUN).axes[1]
    lines = {line.get_label(): line for line in bottom.get_lines()}
    # Asked: every episode but the autonomous ones that ran (4, 6, 7); demonstrated:
    # the demonstration and the two rejections (3, 5).
    asked, demos = lines["teacher requests (4)"], lines["demonstrations (3)"]
    assert list(asked.get_xdata()) == [1, 2, 3, 4, 5, 6, 7]
    assert list(asked.get_ydata()) == [1, 2, 3, 3, 4, 4, 4]
    assert list(demos.get_ydata()) == [1, 1, 2, 2, 3, 3, 3]
    assert asked.get_color() == DECISION_COLORS["proposal_accepted"]
    assert demos.get_color() == DECISION_COLORS["demonstration"]
    for line in (asked, demos):
        assert line.get_drawstyle() == "steps-post" and line.get_linewidth() == 2
        # A dot on the last value only: where the total in the legend is read.
        assert line.get_marker() == "o" and line.get_markersize() == 4
        assert line.get_markevery() == [-1]
    legend = bottom.get_legend()
    assert [t.get_text() for t in legend.get_texts()] == list(lines)
    assert legend._loc == 3 and legend._ncols == 2 and not legend.get_frame_on()
    corner = bottom.transAxes.inverted().transform(legend.get_bbox_to_anchor().get_points())
    assert corner[0] == pytest.approx([0, 1])  # above the counts, under the strip
    assert {t.get_fontsize() for t in legend.get_texts()} == {FONT}


def test_the_count_axes_start_at_0_with_room_above_and_labelled_integers():
    fig = drawn(RUN)
    bottom = fig.axes[1]
    assert bottom.get_ylim() == pytest.approx((0, 4 * 1.15))
    assert bottom.get_xlim() == pytest.approx((0.4, 7.6))
    assert bottom.get_xlabel() == "episode" and bottom.get_ylabel() == "count"
    assert bottom.xaxis.label.get_fontsize() == FONT and bottom.yaxis.label.get_fontsize() == FONT
    for axis in (bottom.xaxis, bottom.yaxis):
        ticks = [t for t in axis.get_major_ticks() if t.label1.get_text()]
        assert ticks and {t.label1.get_fontsize() for t in ticks} == {FONT}
        grid = axis.get_gridlines()
        assert grid and all(g.get_visible() and g.get_alpha() == 0.3 for g in grid)
    low, high = bottom.get_ylim()
    yticks = [t for t in bottom.get_yticks() if low <= t <= high]
    assert all(float(t).is_integer() for t in yticks) and len(yticks) <= 5


def test_few_episodes_still_get_an_axis_of_five_and_a_count_of_three():
    bottom = drawn([episode(1, "act")]).axes[1]
    assert bottom.get_ylim() == pytest.approx((0, 3 * 1.15))
    assert bottom.get_xlim() == pytest.approx((0.4, 5.6))
    low, high = bottom.get_xlim()
    assert [t for t in bottom.get_xticks() if low <= t <= high] == [1, 2, 3, 4, 5]
    assert [t for t in bottom.get_yticks() if 0 <= t <= 3.45] == [0, 1, 2, 3]


def test_many_episodes_get_an_axis_to_the_last_with_at_most_five_count_ticks():
    run = [episode(n, "propose", n % 2 == 0) for n in range(1, 41)]
    bottom = drawn(run).axes[1]
    assert bottom.get_ylim() == pytest.approx((0, 40 * 1.15))
    assert bottom.get_xlim() == pytest.approx((0.4, 40.6))
    low, high = bottom.get_ylim()
    yticks = [t for t in bottom.get_yticks() if low <= t <= high]
    assert len(yticks) <= 5 and all(float(t).is_integer() for t in yticks)
    low, high = bottom.get_xlim()
    assert all(float(t).is_integer() for t in bottom.get_xticks() if low <= t <= high)


def test_no_episode_yet_says_so_in_the_middle_and_draws_no_legend():
    fig = drawn([])
    top, bottom = fig.axes
    assert top.get_legend() is None and bottom.get_legend() is None
    assert len(top.patches) == 0 and len(bottom.get_lines()) == 0
    (text,) = bottom.texts
    assert text.get_text() == "no episode yet"
    assert text.get_position() == (0.5, 0.5) and text.get_transform() == bottom.transAxes
    assert text.get_ha() == "center" and text.get_va() == "center"
    assert text.get_fontsize() == FONT
    assert bottom.get_ylim() == pytest.approx((0, 3 * 1.15))
    assert bottom.get_xlim() == pytest.approx((0.4, 5.6))


def test_the_strip_is_shorter_than_the_counts():
    top, bottom = drawn(RUN).axes
    ratio = bottom.get_position().height / top.get_position().height
    assert ratio == pytest.approx(1.7, rel=0.02)


def test_drawing_marks_only_lines_and_bars():
    top = drawn(RUN).axes[0]
    assert all(isinstance(a, Line2D) for a in top.get_lines())
    assert np.all([isinstance(p, Rectangle) for p in top.patches])
