"""Top-down drawings of the workspace, in the style of the paper's Figs. 2-4.

Drawn in normalised workspace coordinates: the obstacle (grey), the storage
locations (yellow), each episode's start (grey square) and target (green
square), and an arrow for every move of its sequence, red where a box is
lifted (``displace``) and blue where it is pushed (``push``). Needs the
``plot`` extra (``pip install ilrl[plot]``).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

import numpy as np

from ilrl.actions import ActionSequence
from ilrl.tasks.tabletop.task import TaskConfig, TaskParams

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes

__all__ = ["MOVE_COLORS", "draw_workspace", "move_segments"]

#: Arrow colour per moving primitive (paper Fig. 2: red lifted, blue pushed).
MOVE_COLORS = {"displace": "#d62728", "push": "#1f4e9c"}


def _pyplot() -> Any:
    try:
        import matplotlib.pyplot as plt
    except ImportError as error:  # pragma: no cover - depends on the installation
        raise ImportError(
            "drawing the workspace needs matplotlib; install it with `pip install ilrl[plot]`"
        ) from error
    return plt


def _place(reference: str, task: TaskParams, config: TaskConfig) -> np.ndarray:
    place = reference.rsplit("_", 1)[0]
    if place == "start":
        return np.asarray(task.start)
    if place == "target":
        return np.asarray(task.target)
    if place == "store_a":
        return np.asarray(config.storage[0], float)
    if place == "store_b":
        return np.asarray(config.storage[1], float)
    return np.asarray(config.rest, float)


def move_segments(
    task: TaskParams, sequence: ActionSequence | str, config: TaskConfig
) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """The moves of ``sequence``: ``(primitive, from, to)`` in normalised (x, y).

    A move is a ``displace`` or ``push`` step; it starts where the hand was
    sent last (normally the preceding ``grasp``'s reference).
    """
    if isinstance(sequence, str):
        sequence = ActionSequence.parse(sequence)
    here = np.asarray(config.rest, float)
    out = []
    for step in sequence:
        there = _place(step.reference, task, config)
        if step.primitive in MOVE_COLORS:
            out.append((step.primitive, here, there))
        here = there
    return out


def draw_workspace(
    config: TaskConfig | Any,
    episodes: Iterable[tuple[TaskParams, ActionSequence | str | None]] = (),
    ax: Axes | None = None,
    title: str | None = None,
    legend: bool = True,
) -> Axes:
    """Draw the workspace and, for each episode, its task and moves.

    Args:
        config: A :class:`TaskConfig`, or an environment (its ``config`` is used).
        episodes: ``(task, sequence)`` pairs; with ``sequence=None`` only the
            task is drawn, with a grey arrow from start to target.
        ax: Axes to draw into; a new figure's if ``None``.
        title: Title of the axes.
        legend: Draw a legend of the colours.

    Returns:
        The axes.
    """
    plt = _pyplot()
    from matplotlib.patches import Rectangle

    if not isinstance(config, TaskConfig):
        config = config.unwrapped.config if hasattr(config, "unwrapped") else config.config
    if ax is None:
        _, ax = plt.subplots(figsize=(4.5, 4.5))
    box = config.box_size / config.workspace_size  # box edge in normalised units
    ax.add_patch(Rectangle((0, 0), 1, 1, facecolor="#f4efe4", edgecolor="#999999", zorder=0))
    center = np.asarray(config.obstacle_center, float)
    size = np.asarray(config.obstacle_size, float)
    ax.add_patch(
        Rectangle(tuple(center - size / 2), *size, facecolor="#8c8c8c", zorder=1, label="obstacle")
    )
    for label, uv in zip("AB", config.storage, strict=True):
        ax.add_patch(
            Rectangle(
                (uv[0] - box / 2, uv[1] - box / 2),
                box,
                box,
                facecolor="#f2c80f",
                edgecolor="#a08000",
                zorder=2,
                label="storage" if label == "A" else None,
            )
        )
        ax.annotate(
            f"store_{label.lower()}",
            uv,
            xytext=(0, 7),
            textcoords="offset points",
            ha="center",
            fontsize=7,
        )
    ax.plot(*config.rest, marker="x", color="#555555", zorder=2, label="rest")
    seen: set[str] = set()
    for task, sequence in episodes:
        ax.add_patch(
            Rectangle(
                (task.start[0] - box / 2, task.start[1] - box / 2),
                box,
                box,
                facecolor="#b0b0b0",
                edgecolor="#404040",
                zorder=3,
                label=None if "start" in seen else "start",
            )
        )
        ax.add_patch(
            Rectangle(
                (task.target[0] - box / 2, task.target[1] - box / 2),
                box,
                box,
                facecolor="none",
                edgecolor="#2ca02c",
                linewidth=1.5,
                zorder=3,
                label=None if "target" in seen else "target",
            )
        )
        seen.update(("start", "target"))
        moves = (
            move_segments(task, sequence, config)
            if sequence is not None
            else [("task", task.start, task.target)]
        )
        for primitive, a, b in moves:
            color = MOVE_COLORS.get(primitive, "#777777")
            label = {"displace": "lifted", "push": "pushed"}.get(primitive, "task")
            if np.allclose(a, b):
                continue
            ax.annotate(
                "",
                xy=tuple(b),
                xytext=tuple(a),
                zorder=4,
                arrowprops={
                    "arrowstyle": "-|>",
                    "color": color,
                    "lw": 1.4,
                    "shrinkA": 2,
                    "shrinkB": 2,
                },
            )
            if label not in seen:
                ax.plot([], [], color=color, label=label)
                seen.add(label)
    ax.set_xlim(-0.02, 1.02)
    ax.set_ylim(-0.04, 1.02)
    ax.set_aspect("equal")
    ax.set_xlabel("x (normalised)")
    ax.set_ylabel("y (normalised)")
    if title:
        ax.set_title(title)
    if legend:
        ax.legend(
            loc="upper center", fontsize=7, ncol=3, framealpha=0.8, bbox_to_anchor=(0.5, -0.12)
        )
    return ax
