"""The shelf task's figure: where the items lay, and what the learner did there.

:func:`plot_episodes` draws the table from above with the bin, the shelf
and its wall, the pad and the arm's base, and a marker for every episode's
item at its start (circles sturdy, squares fragile), coloured by the
episode's outcome (as in Figs. 5 and 6); the episodes with a demonstration
are numbered. The two arcs are where a vertical hand stops reaching
(about 0.76 m) and where a leaning one starts (about 0.44 m), as measured by
the arm along its paths (see the tutorial "The Panda arm"). ``ilrl run``
writes it for the task's experiments (:data:`FIGURES`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ilrl.plotting import DECISION_COLORS, DECISION_LABELS, new_figure
from ilrl.records import Episode

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["FIGURES", "plot_episodes"]

#: The reach limits drawn (m): a vertical hand's farthest, a leaning hand's nearest.
REACH_ARCS = {"vertical hand's limit": 0.76, "leaning hand's limit": 0.44}


def plot_episodes(episodes: Sequence[Episode], env_table: Any = None) -> Figure:
    """The table from above, every episode's item coloured by the episode's outcome.

    Args:
        episodes: The run's episodes; their state is ``(fragile, distance, bearing)``.
        env_table: The run's ``[env]`` table (unused: the layout's furniture is fixed).
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Rectangle

    from ilrl.tasks.panda.task import ShelfLayout

    g = ShelfLayout()
    fig = new_figure((6.4, 6.0))
    ax = fig.add_subplot(1, 1, 1)
    (bx, by), (ix, iy) = g.bin_center, g.bin_inner
    ax.add_patch(Rectangle((bx - ix, by - iy), 2 * ix, 2 * iy, fc="#cfe8d4", ec="#2e7d32", lw=2))
    ax.text(bx, by, "bin", ha="center", va="center")
    (sx, sy), (hx, hy) = g.shelf_center, g.shelf_half
    ax.add_patch(Rectangle((sx - hx, sy - hy), 2 * hx, 2 * hy, fc="#e6d5c3", ec="#6d4c41", lw=1))
    ax.plot([sx - hx, sx + hx], [g.wall_y, g.wall_y], color="#4e342e", lw=4)
    ax.text(sx, sy + 0.04, "shelf", ha="center", va="center")
    ax.add_patch(Rectangle((g.pad[0] - 0.045, g.pad[1] - 0.045), 0.09, 0.09, fc="#f5d76e"))
    ax.text(g.pad[0], g.pad[1] - 0.075, "pad", ha="center", va="center")
    ax.plot([0], [0], marker="o", ms=14, color="#999999")
    ax.text(0.0, -0.07, "base", ha="center")
    angles = np.linspace(g.bearing[0] - 0.1, g.bearing[1] + 0.1, 50)
    for (label, radius), style in zip(REACH_ARCS.items(), ("--", ":"), strict=True):
        ax.plot(radius * np.cos(angles), radius * np.sin(angles), style, color="#555", label=label)
    seen: list[str] = []
    for ep in episodes:
        fragile, distance, bearing = ep.state[:3]
        x, y = distance * np.cos(bearing), distance * np.sin(bearing)
        outcome = ep.outcome
        if outcome not in seen:
            seen.append(outcome)
        ax.scatter(
            [x],
            [y],
            marker="s" if fragile else "o",
            s=36,
            color=DECISION_COLORS[outcome],
            edgecolors="black" if ep.collision else "none",
            zorder=3,
        )
        if ep.demonstrated:
            ax.annotate(
                str(ep.episode), (x, y), xytext=(3, 3), textcoords="offset points", fontsize=7
            )
    ax.set_aspect("equal")
    ax.set_xlim(-0.15, 0.95)
    ax.set_ylim(-0.8, 0.85)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("items by episode: circles sturdy, squares fragile")
    handles = ax.get_legend_handles_labels()[0]
    handles += [
        Line2D([], [], ls="", marker="o", color=DECISION_COLORS[o], label=DECISION_LABELS[o])
        for o in DECISION_COLORS
        if o in seen
    ]
    ax.legend(handles=handles, loc="lower right", fontsize=7)
    return fig


#: The task's figures by file name.
FIGURES = {"panda_episodes.png": plot_episodes}
