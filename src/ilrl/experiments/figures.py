r"""The paper's figures from a run's episodes (needs ``pip install ilrl[plot]``).

- **Fig. 2** (:func:`plot_demonstrations`): the workspace seen from above, with
  the obstacle and, for every episode with a demonstration, an arrow for each
  move of the demonstrated sequence, red where a box was lifted and blue where
  it was pushed, labelled with the episode number.
- **Fig. 3** (:func:`plot_policy_map`): for a fixed start and a grid of
  targets, the strategy the learner would choose after 10, 20, 30 and 60
  episodes (see :mod:`ilrl.experiments.policy_map`).
- **Fig. 5** (:func:`plot_decisions`): the decision of every episode
  (demonstration, proposal accepted, autonomous) and the running counts of
  teacher requests and demonstrations.
- **Fig. 6** (:func:`plot_rewards`): the reward of every episode and its
  moving average over the last 50 episodes.

:func:`write_run_figures` writes Figs. 2, 5 and 6 into a run's directory
(``ilrl run`` calls it); ``ilrl policy-map`` writes Fig. 3. Figures are drawn
on :class:`matplotlib.figure.Figure` objects, without pyplot's global state,
so drawing needs no display and works in any thread. :func:`show` hands such
figures to pyplot to display them (in a script, a notebook or the tutorials).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ilrl.files import atomic_output
from ilrl.store import Decision, Episode

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from ilrl.experiments.config import ExperimentConfig
    from ilrl.experiments.policy_map import PolicyMap
    from ilrl.tasks.tabletop.task import TaskConfig, TaskParams

__all__ = [
    "DECISION_COLORS",
    "FIGURES",
    "POLICY_MAP",
    "POLICY_MAP_DATA",
    "STRATEGY_COLORS",
    "episode_task",
    "moving_average",
    "plot_decisions",
    "plot_demonstrations",
    "plot_policy_map",
    "plot_rewards",
    "save_figure",
    "show",
    "task_config",
    "write_run_figures",
]

#: The file names :func:`write_run_figures` writes, by figure.
FIGURES = {
    "fig2": "fig2_demonstrations.png",
    "fig5": "fig5_decisions.png",
    "fig6": "fig6_rewards.png",
}
#: The file name of Fig. 3, written by ``ilrl policy-map``, and of its data.
POLICY_MAP = "fig3_policy_map.png"
POLICY_MAP_DATA = "policy_map.json"

#: Colour per decision (Figs. 5 and 6).
DECISION_COLORS = {
    Decision.DEMONSTRATION: "#c0392b",
    Decision.PROPOSAL_ACCEPTED: "#f0a30a",
    Decision.AUTONOMOUS: "#2e8b57",
}
_DECISION_LABELS = {
    Decision.DEMONSTRATION: "demonstration",
    Decision.PROPOSAL_ACCEPTED: "proposal accepted",
    Decision.AUTONOMOUS: "autonomous",
}
#: Arrow colour per moving primitive, as :data:`ilrl.tasks.tabletop.drawing.MOVE_COLORS`.
_MOVE_COLORS = {"displace": "#d62728", "push": "#1f4e9c"}
#: Colour per strategy of Fig. 3 (lift and push as in Fig. 2).
STRATEGY_COLORS = {
    "lift": _MOVE_COLORS["displace"],
    "push": _MOVE_COLORS["push"],
    "lift+push": "#8e44ad",
    "none": "#222222",
    "ask": "#ffffff",
}

_ASK_EDGE = {
    "lift": STRATEGY_COLORS["lift"],
    "push": STRATEGY_COLORS["push"],
    "lift+push": STRATEGY_COLORS["lift+push"],
}


def _figure(figsize: tuple[float, float]) -> Figure:
    try:
        from matplotlib.figure import Figure
    except ImportError as error:  # pragma: no cover - depends on the installation
        raise ImportError(
            "drawing figures needs matplotlib; install it with `pip install ilrl[plot]`"
        ) from error
    return Figure(figsize=figsize, layout="constrained")


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Save ``fig`` as a PNG at ``path`` (written beside it and moved into place)."""
    path = Path(path)
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png", dpi=150, bbox_inches="tight", pad_inches=0.08)
    return path


def show(*figures: Figure) -> None:
    """Display figures drawn without pyplot, through pyplot.

    Each figure is registered with pyplot, then :func:`matplotlib.pyplot.show`
    is called: a script opens a window per figure, a notebook shows them
    inline, and sphinx-gallery, which finds figures through pyplot, puts them
    on the page. The figures stay open in pyplot until closed.

    Args:
        figures: Figures built by this module's ``plot_*`` functions (or any
            :class:`~matplotlib.figure.Figure` built without pyplot).
    """
    import matplotlib.pyplot as plt

    for fig in figures:
        if fig.canvas.manager is None:
            _adopt(fig)
    plt.show()


def _adopt(fig: Figure) -> None:
    """Make pyplot track ``fig``, as ``pyplot.figure(fig)`` does from matplotlib 3.11."""
    import matplotlib.pyplot as plt

    try:
        plt.figure(fig)
        return
    except ValueError:  # before 3.11: "The passed figure is not managed by pyplot"
        pass
    # Older versions: what 3.11's pyplot.figure(fig) does. These private names
    # exist from 3.7 (the oldest matplotlib ilrl[plot] accepts) to 3.11.
    from matplotlib import _pylab_helpers

    number = max(plt.get_fignums(), default=0) + 1
    manager = plt._get_backend_mod().new_figure_manager_given_figure(number, fig)
    _pylab_helpers.Gcf._set_new_active_manager(manager)


def task_config(config: ExperimentConfig) -> TaskConfig:
    """The environment geometry of an experiment's ``[env]`` settings."""
    from ilrl.tasks.tabletop.task import TaskConfig

    env = config.env
    return dataclasses.replace(
        TaskConfig(),
        max_boxes=env.max_boxes,
        obstacle_center=tuple(env.obstacle_center),
        obstacle_size=tuple(env.obstacle_size),
        obstacle_height=env.obstacle_height,
        storage=(tuple(env.store_a), tuple(env.store_b)),
    )


def episode_task(episode: Episode, config: TaskConfig) -> TaskParams:
    """The task an episode was run in, rebuilt from its state (:ref:`method-vocabulary`)."""
    from ilrl.tasks.tabletop.task import TaskParams

    s = np.asarray(episode.state, dtype=float)
    span = max(config.max_boxes - 1, 1)
    start, target = s[0:2], s[2:4]
    return TaskParams(
        start=start,
        target=target,
        n_boxes=round(s[4] * span) + 1,
        box_index=round(s[5] * span),
        start_world=config.to_world(start),
        target_world=config.to_world(target),
    )


# ------------------------------------------------------------------- Fig. 2
def plot_demonstrations(episodes: Iterable[Episode], config: TaskConfig) -> Figure:
    """Fig. 2: where demonstrations were asked, and whether the box was lifted or pushed."""
    from ilrl.tasks.tabletop.drawing import MOVE_COLORS, draw_workspace, move_segments

    demos = [e for e in episodes if e.decision is Decision.DEMONSTRATION]
    fig = _figure((5.2, 5.9))
    ax = fig.add_subplot()
    tasks = [(episode_task(e, config), e.executed) for e in demos]
    draw_workspace(config, tasks, ax=ax)
    for e, (task, seq) in zip(demos, tasks, strict=True):
        moves = move_segments(task, seq, config)
        colors = {MOVE_COLORS.get(p, "#555555") for p, _, _ in moves}
        color = colors.pop() if len(colors) == 1 else "#333333"
        ax.annotate(
            str(e.episode),
            tuple(task.start),
            xytext=(-7, 7),
            textcoords="offset points",
            fontsize=7,
            color=color,
            fontweight="bold",
            ha="right",
            va="bottom",
            zorder=6,
            bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8},
        )
    lifted = sum(any(p == "displace" for p, _, _ in move_segments(t, s, config)) for t, s in tasks)
    pushed = sum(any(p == "push" for p, _, _ in move_segments(t, s, config)) for t, s in tasks)
    ax.set_title(
        f"Demonstrations: {len(demos)} (lifted in {lifted}, pushed in {pushed})\n"
        "labels: episode numbers",
        fontsize=10,
    )
    return fig


# ------------------------------------------------------------------- Fig. 5
def plot_decisions(episodes: Sequence[Episode]) -> Figure:
    """Fig. 5: the decision per episode, failures and collisions, and the running counts."""
    eps = list(episodes)
    n = np.array([e.episode for e in eps])
    fig = _figure((10, 4.6))
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=[1.1, 2])
    rows = [Decision.DEMONSTRATION, Decision.PROPOSAL_ACCEPTED, Decision.AUTONOMOUS]
    for i, kind in enumerate(rows):
        x = [e.episode for e in eps if e.decision is kind]
        y = len(rows) - 1 - i
        top.bar(x, 0.8, width=0.9, bottom=y - 0.4, color=DECISION_COLORS[kind], linewidth=0)
    fail = [e.episode for e in eps if not e.success and not e.collision]
    coll = [e.episode for e in eps if e.collision]
    if fail:
        top.plot(fail, [-1] * len(fail), "x", color="#222222", ms=5, label="failed")
    if coll:
        top.plot(coll, [-1] * len(coll), "v", color="#000000", ms=6, label="collision")
    top.set_yticks([2, 1, 0, -1])
    top.set_yticklabels(["demonstration", "proposal\naccepted", "autonomous", "failed"])
    top.tick_params(axis="y", labelsize=8)
    top.set_ylim(-1.6, 2.6)
    top.grid(axis="x", alpha=0.3)
    asked = np.cumsum([e.decision is not Decision.AUTONOMOUS for e in eps])
    demos = np.cumsum([e.decision is Decision.DEMONSTRATION for e in eps])
    colls = np.cumsum([e.collision for e in eps])
    bottom.step(
        n,
        asked,
        where="post",
        color=DECISION_COLORS[Decision.PROPOSAL_ACCEPTED],
        lw=2,
        label=f"teacher requests ({int(asked[-1]) if len(eps) else 0})",
    )
    bottom.step(
        n,
        demos,
        where="post",
        color=DECISION_COLORS[Decision.DEMONSTRATION],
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
        pts = [(e.episode, e.reward) for e in eps if e.decision is kind]
        if pts:
            x, y = zip(*pts, strict=True)
            ax.plot(x, y, "o", ms=3.5, color=color, label=_DECISION_LABELS[kind], alpha=0.85)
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


# ------------------------------------------------------------------- Fig. 3
def plot_policy_map(pmap: PolicyMap, config: TaskConfig) -> Figure:
    """Fig. 3: the strategy chosen for each target of the grid, one panel per stage."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Rectangle

    from ilrl.experiments.policy_map import classify
    from ilrl.tasks.tabletop.drawing import draw_workspace

    k = len(pmap.after)
    cols = min(k, 4)
    rows = -(-k // cols)
    fig = _figure((3.4 * cols, 3.6 * rows + 0.5))
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    box = config.box_size / config.workspace_size
    for ax, after in zip(axes, pmap.after, strict=False):
        draw_workspace(config, [], ax=ax, legend=False)
        strategies = pmap.strategies[after]
        proposals = pmap.proposals[after]
        for (x, y), strategy, proposal in zip(pmap.targets, strategies, proposals, strict=True):
            color = STRATEGY_COLORS.get(strategy, "#222222")
            if strategy == "ask":
                # Hollow, in the colour of what it would propose (grey: nothing).
                edge = _ASK_EDGE.get(classify(proposal) if proposal else "", "#888888")
                ax.plot(x, y, "o", ms=5, mfc="white", mec=edge, mew=1.2, zorder=4)
            elif strategy == "none":
                ax.plot(x, y, "x", ms=5, color=color, zorder=4)
            else:
                ax.plot(x, y, "s", ms=5.5, color=color, zorder=4)
        sx, sy = pmap.start
        ax.add_patch(
            Rectangle(
                (sx - box / 2, sy - box / 2),
                box,
                box,
                facecolor="#b0b0b0",
                edgecolor="#000000",
                lw=1.5,
                zorder=5,
            )
        )
        ax.annotate(
            "start",
            (sx, sy),
            xytext=(0, -12),
            textcoords="offset points",
            ha="center",
            fontsize=7,
            zorder=5,
        )
        counts = {s: strategies.count(s) for s in ("lift", "push", "ask")}
        ax.set_title(
            f"after {after} episodes ({pmap.demonstrations[after]} demonstration"
            f"{'' if pmap.demonstrations[after] == 1 else 's'})\n"
            f"lift {counts['lift']}, push {counts['push']}, ask {counts['ask']}",
            fontsize=9,
        )
        ax.set_xlabel("x", fontsize=8)
        ax.set_ylabel("y", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in axes[k:]:
        ax.set_visible(False)
    handles = [
        Line2D([], [], ls="", marker="s", color=STRATEGY_COLORS["lift"], label="lift"),
        Line2D([], [], ls="", marker="s", color=STRATEGY_COLORS["push"], label="push"),
        Line2D(
            [], [], ls="", marker="s", color=STRATEGY_COLORS["lift+push"], label="lift and push"
        ),
        Line2D(
            [],
            [],
            ls="",
            marker="o",
            mfc="white",
            mec=_ASK_EDGE["lift"],
            label="ask, proposing to lift",
        ),
        Line2D(
            [],
            [],
            ls="",
            marker="o",
            mfc="white",
            mec=_ASK_EDGE["push"],
            label="ask, proposing to push",
        ),
        Line2D(
            [], [], ls="", marker="o", mfc="white", mec="#888888", label="ask for a demonstration"
        ),
        Line2D([], [], ls="", marker="x", color=STRATEGY_COLORS["none"], label="no move"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=7, fontsize=8)
    fig.suptitle(
        f"Strategy per target, start at ({pmap.start[0]:g}, {pmap.start[1]:g}), "
        f"{pmap.n_boxes} box{'es' if pmap.n_boxes > 1 else ''}",
        fontsize=10,
    )
    return fig


# ------------------------------------------------------------------ writing
def write_run_figures(
    out: str | Path, episodes: Sequence[Episode], config: ExperimentConfig
) -> list[Path]:
    """Write Figs. 2, 5 and 6 of a run into ``out``; returns the paths.

    Raises:
        ImportError: Without matplotlib, naming ``pip install ilrl[plot]``.
    """
    out = Path(out)
    tc = task_config(config)
    return [
        save_figure(plot_demonstrations(episodes, tc), out / FIGURES["fig2"]),
        save_figure(plot_decisions(episodes), out / FIGURES["fig5"]),
        save_figure(plot_rewards(episodes), out / FIGURES["fig6"]),
    ]
