"""The console's decisions figure: what happened in every episode so far, and the running counts.

A compact Fig. 5 (:func:`ilrl.experiments.figures.plot_decisions` draws the
run's full one): one coloured bar per episode by its outcome (the colours of
:data:`ilrl.plotting.DECISION_COLORS`), failures and collisions marked, and
the cumulative teacher requests and demonstrations.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from ilrl.plotting import DECISION_COLORS, DECISION_LABELS, figure_outcome, new_figure
from ilrl.records import Episode

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["decisions_figure", "decisions_png"]


#: The smallest font of the figure, in points: it is shown at about its own size on the page.
FONT = 9.5


def decisions_figure(episodes: Sequence[Episode]) -> Figure:
    """The decisions of ``episodes`` (a strip) over their cumulative counts."""
    from matplotlib.ticker import MaxNLocator

    eps = list(episodes)
    fig = new_figure((5.0, 3.4))
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=[1, 1.7])
    n = np.array([e.episode for e in eps], dtype=float)
    for kind, color in DECISION_COLORS.items():
        x = [e.episode for e in eps if figure_outcome(e) == kind]
        if x:
            top.bar(x, 1.0, width=0.9, color=color, linewidth=0, label=DECISION_LABELS[kind])
    bad = [e.episode for e in eps if not e.success]
    if bad:
        top.plot(bad, [1.15] * len(bad), "x", color="#222222", ms=6, label="failed or collided")
    top.set_ylim(0, 1.35)
    top.set_yticks([])
    top.set_title("Decision per episode", fontsize=FONT + 1)
    if eps:  # a legend of nothing would only be matplotlib's warning
        top.legend(
            fontsize=FONT,
            ncol=2,
            loc="upper center",
            bbox_to_anchor=(0.5, -0.08),
            frameon=False,
            handlelength=1.2,
            columnspacing=1.0,
        )
    asked = np.cumsum([e.asked_teacher for e in eps])
    demos = np.cumsum([e.demonstrated for e in eps])
    if len(eps):
        bottom.step(
            n,
            asked,
            where="post",
            color=DECISION_COLORS["proposal_accepted"],
            lw=2,
            marker="o",
            ms=4,
            markevery=[-1],
            label=f"teacher requests ({int(asked[-1])})",
        )
        bottom.step(
            n,
            demos,
            where="post",
            color=DECISION_COLORS["demonstration"],
            lw=2,
            marker="o",
            ms=4,
            markevery=[-1],
            label=f"demonstrations ({int(demos[-1])})",
        )
        bottom.legend(fontsize=FONT, loc="lower left", bbox_to_anchor=(0, 1), ncol=2, frameon=False)
    else:
        bottom.text(
            0.5,
            0.5,
            "no episode yet",
            ha="center",
            va="center",
            fontsize=FONT,
            transform=bottom.transAxes,
        )
    # Counts from 0, with room above: one episode's count of 1 is not zoomed into 0.96-1.04.
    top_count = max(int(asked[-1]) if len(eps) else 0, 3)
    bottom.set_ylim(0, top_count * 1.15)
    bottom.set_xlim(0.4, max(n[-1] if len(eps) else 0, 5) + 0.6)
    bottom.yaxis.set_major_locator(MaxNLocator(integer=True, nbins=4))
    bottom.xaxis.set_major_locator(MaxNLocator(integer=True))
    bottom.set_xlabel("episode", fontsize=FONT)
    bottom.set_ylabel("count", fontsize=FONT)
    bottom.tick_params(labelsize=FONT)
    bottom.grid(alpha=0.3)
    return fig


def decisions_png(episodes: Sequence[Episode]) -> bytes:
    """:func:`decisions_figure` as PNG bytes."""
    buffer = io.BytesIO()
    decisions_figure(episodes).savefig(buffer, format="png", dpi=100)
    return buffer.getvalue()
