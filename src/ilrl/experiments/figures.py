r"""The figures every run gets, from its episodes (needs ``pip install ilrl[plot]``).

- **Fig. 5** (:func:`plot_decisions`): the decision of every episode
  (demonstration, proposal rejected and then demonstrated, proposal accepted,
  autonomous) and the running counts of
  teacher requests and demonstrations.
- **Fig. 6** (:func:`plot_rewards`): the reward of every episode and its
  moving average over the last 50 episodes.

:func:`write_run_figures` writes them into a run's directory (``ilrl run``
calls it), with the figures of the run's task plugin (for the tabletop,
Fig. 2: :mod:`ilrl.tasks.tabletop.figures`). Drawing and showing are
:mod:`ilrl.plotting`'s.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ilrl.plotting import DECISION_COLORS, DECISION_LABELS, figure_outcome, save_figure
from ilrl.plotting import new_figure as _figure
from ilrl.records import Episode

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ilrl.experiments.config import ExperimentConfig

__all__ = [
    "FIGURES",
    "POLICY_MAP",
    "POLICY_MAP_DATA",
    "moving_average",
    "plot_decisions",
    "plot_rewards",
    "write_run_figures",
]

#: The file names of the figures every run gets.
FIGURES = {
    "fig5": "fig5_decisions.png",
    "fig6": "fig6_rewards.png",
}
#: The file name of Fig. 3, written by ``ilrl policy-map``, and of its data.
POLICY_MAP = "fig3_policy_map.png"
POLICY_MAP_DATA = "policy_map.json"


# ------------------------------------------------------------------- Fig. 5
def plot_decisions(episodes: Sequence[Episode]) -> Figure:
    """Fig. 5: the decision per episode, failures and collisions, and the running counts."""
    eps = list(episodes)
    n = np.array([e.episode for e in eps])
    fig = _figure((10, 4.6))
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=[1.1, 2])
    rows = list(DECISION_COLORS)
    for i, kind in enumerate(rows):
        x = [e.episode for e in eps if figure_outcome(e) == kind]
        y = len(rows) - 1 - i
        top.bar(x, 0.8, width=0.9, bottom=y - 0.4, color=DECISION_COLORS[kind], linewidth=0)
    fail = [e.episode for e in eps if not e.success and not e.collision]
    coll = [e.episode for e in eps if e.collision]
    if fail:
        top.plot(fail, [-1] * len(fail), "x", color="#222222", ms=5, label="failed")
    if coll:
        top.plot(coll, [-1] * len(coll), "v", color="#000000", ms=6, label="collision")
    top.set_yticks([3, 2, 1, 0, -1])
    top.set_yticklabels(
        ["demonstration", "rejected,\ndemonstrated", "proposal\naccepted", "autonomous", "failed"]
    )
    top.tick_params(axis="y", labelsize=8)
    top.set_ylim(-1.6, 3.6)
    top.grid(axis="x", alpha=0.3)
    asked = np.cumsum([e.asked_teacher for e in eps])
    demos = np.cumsum([e.demonstrated for e in eps])
    colls = np.cumsum([e.collision for e in eps])
    bottom.step(
        n,
        asked,
        where="post",
        color=DECISION_COLORS["proposal_accepted"],
        lw=2,
        label=f"teacher requests ({int(asked[-1]) if len(eps) else 0})",
    )
    bottom.step(
        n,
        demos,
        where="post",
        color=DECISION_COLORS["demonstration"],
        lw=2,
        label=f"demonstrations ({int(demos[-1]) if len(eps) else 0})",
    )
    bottom.step(
        n,
        colls,
        where="post",
        color="#000000",
        lw=1.2,
        ls="--",
        label=f"collisions ({int(colls[-1]) if len(eps) else 0})",
    )
    bottom.set_xlabel("episode")
    bottom.set_ylabel("cumulative count")
    bottom.grid(alpha=0.3)
    bottom.legend(loc="upper left", fontsize=8)
    if len(eps):
        bottom.set_xlim(0.3, n[-1] + 0.7)
    top.set_title("Decision per episode", fontsize=10)
    return fig


# ------------------------------------------------------------------- Fig. 6
def moving_average(values: Sequence[float], window: int = 50) -> np.ndarray:
    """The trailing mean over the last ``window`` values (fewer at the start)."""
    v = np.asarray(values, dtype=float)
    c = np.concatenate([[0.0], np.cumsum(v)])
    i = np.arange(1, len(v) + 1)
    lo = np.maximum(i - window, 0)
    return (c[i] - c[lo]) / (i - lo)


def plot_rewards(episodes: Sequence[Episode], window: int = 50) -> Figure:
    """Fig. 6: reward per episode (coloured by decision) and its moving average."""
    eps = list(episodes)
    fig = _figure((10, 3.8))
    ax = fig.add_subplot()
    for kind, color in DECISION_COLORS.items():
        pts = [(e.episode, e.reward) for e in eps if figure_outcome(e) == kind]
        if pts:
            x, y = zip(*pts, strict=True)
            ax.plot(x, y, "o", ms=3.5, color=color, label=DECISION_LABELS[kind], alpha=0.85)
    if eps:
        ax.plot(
            [e.episode for e in eps],
            moving_average([e.reward for e in eps], window),
            color="#1f4e9c",
            lw=2,
            label=f"moving average ({window} episodes)",
        )
        ax.set_xlim(0.3, eps[-1].episode + 0.7)
    ax.axhline(0.0, color="#888888", lw=0.8)
    ax.set_ylim(-1.1, 1.05)
    ax.set_xlabel("episode")
    ax.set_ylabel("reward")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8, ncol=4)
    ax.set_title("Reward per episode", fontsize=10)
    return fig


# ------------------------------------------------------------------ writing
def write_run_figures(
    out: str | Path, episodes: Sequence[Episode], config: ExperimentConfig
) -> list[Path]:
    """Write Figs. 5 and 6 and the task's own figures into ``out``; returns the paths.

    Raises:
        ImportError: Without matplotlib, naming ``pip install ilrl[plot]``.
    """
    from ilrl.tasks.registry import installed_tasks

    out = Path(out)
    paths = [
        save_figure(plot_decisions(episodes), out / FIGURES["fig5"]),
        save_figure(plot_rewards(episodes), out / FIGURES["fig6"]),
    ]
    task = installed_tasks().get(config.task)
    own = task.figures() if task is not None and task.figures is not None else {}
    for name, draw in own.items():
        paths.append(save_figure(draw(episodes, config.env), out / name))
    return paths
