"""The tabletop's figures: Fig. 2 (demonstrations) and Fig. 3 (the policy map).

- **Fig. 2** (:func:`plot_demonstrations`): the workspace seen from above, with
  the obstacle and, for every episode with a demonstration, an arrow for each
  move of the demonstrated sequence, red where a box was lifted and blue where
  it was pushed, labelled with the episode number. ``ilrl run`` writes it for
  the tabletop's experiments (:data:`FIGURES`).
- **Fig. 3** (:func:`plot_policy_map`): for a fixed start and a grid of
  targets, the strategy the learner would choose after 10, 20, 30 and 60
  episodes (``ilrl policy-map``, :mod:`ilrl.tasks.tabletop.policy_map`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ilrl.actions import ActionSequence
from ilrl.plotting import new_figure as _figure
from ilrl.records import Episode

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ilrl.tasks.tabletop.task import TaskConfig, TaskParams

__all__ = [
    "FIGURES",
    "STRATEGY_COLORS",
    "PolicyMap",
    "classify",
    "episode_task",
    "plot_demonstrations",
    "plot_policy_map",
    "task_config",
]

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


def classify(sequence: ActionSequence | str | None) -> str:
    """``lift``, ``push``, ``lift+push`` or ``none``: how ``sequence`` moves boxes."""
    if sequence is None:
        return "none"
    if isinstance(sequence, str):
        sequence = ActionSequence.parse(sequence)
    prims = {step.primitive for step in sequence}
    lift, push = "displace" in prims, "push" in prims
    if lift and push:
        return "lift+push"
    return "lift" if lift else "push" if push else "none"


@dataclass
class PolicyMap:
    """What :func:`~ilrl.tasks.tabletop.policy_map.grid_policy_map` found.

    Attributes:
        start: The fixed start (normalised x, y).
        n_boxes: The stack's size in every grid task (box index 0).
        targets: The admissible grid targets, ``m x 2``.
        after: The stages (numbers of replayed episodes).
        strategies: Per stage, one strategy per target (``lift``, ``push``,
            ``lift+push``, ``none`` or ``ask``).
        sequences: Per stage, per target, the sequence it would execute alone
            (``None`` where it would ask).
        proposals: Per stage, per target, what it would propose when asking
            (``None`` when acting, or asking for a demonstration directly).
        demonstrations: Per stage, the demonstrations among the replayed episodes.
        skipped: Grid targets left out, with why.
        episodes: The number of episodes the run holds.
    """

    start: tuple[float, float]
    n_boxes: int
    targets: np.ndarray
    after: list[int]
    strategies: dict[int, list[str]]
    sequences: dict[int, list[str | None]]
    proposals: dict[int, list[str | None]]
    demonstrations: dict[int, int]
    skipped: list[tuple[tuple[float, float], str]]
    episodes: int = 0

    def figure(self, table: Any) -> Figure:
        """Fig. 3 of this map, in the workspace of an ``[env]`` table (:func:`plot_policy_map`)."""
        return plot_policy_map(self, task_config(table))

    def to_dict(self) -> dict[str, Any]:
        """A JSON-compatible form (``policy_map.json``)."""
        return {
            "start": list(self.start),
            "n_boxes": self.n_boxes,
            "targets": self.targets.tolist(),
            "after": self.after,
            "strategies": {str(k): v for k, v in self.strategies.items()},
            "sequences": {str(k): v for k, v in self.sequences.items()},
            "proposals": {str(k): v for k, v in self.proposals.items()},
            "demonstrations": {str(k): v for k, v in self.demonstrations.items()},
            "skipped": [[list(p), why] for p, why in self.skipped],
            "episodes": self.episodes,
        }


def task_config(env: Any) -> TaskConfig:
    """The geometry of an ``[env]`` table (:class:`~ilrl.tasks.tabletop.plugin.EnvTable`)."""
    from ilrl.tasks.tabletop.task import TaskConfig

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

    demos = [e for e in episodes if e.demonstrated]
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


# ------------------------------------------------------------------- Fig. 3
def plot_policy_map(pmap: PolicyMap, config: TaskConfig) -> Figure:
    """Fig. 3: the strategy chosen for each target of the grid, one panel per stage."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Rectangle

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


def _fig2(episodes: Sequence[Episode], env: Any) -> Figure:
    return plot_demonstrations(episodes, task_config(env))


#: The figures ``ilrl run`` writes for the tabletop's experiments, by file name.
FIGURES = {"fig2_demonstrations.png": _fig2}
