"""Facts a teacher reads off a tabletop env: the task in words, the scene, the geometry.

Shared by the teachers (:mod:`ilrl.tasks.tabletop.teachers`) and the teaching
console's view (:mod:`ilrl.tasks.tabletop.console`); see
:class:`~ilrl.tasks.tabletop.teachers.TeachingEnv` for what an env offers.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ilrl.actions import ActionSpace
from ilrl.motion import Scene
from ilrl.tasks.tabletop.planning import _place_xy, _xy
from ilrl.tasks.tabletop.synthetic import Footprint
from ilrl.tasks.tabletop.vocabulary import action_space

__all__ = ["describe_task"]


def _unwrapped(env: Any) -> Any:
    return getattr(env, "unwrapped", env)


def _task_dict(task: Any) -> dict[str, Any]:
    return {
        "start": [float(v) for v in _place_xy(task, "start")],
        "target": [float(v) for v in _place_xy(task, "target")],
        "n_boxes": int(task.n_boxes),
        "box_index": int(task.box_index),
    }


def _option(env: Any, name: str) -> Any:
    """``env.<name>``, else ``env.config.<name>``, else ``None``."""
    value = getattr(env, name, None)
    if value is None:
        value = getattr(getattr(env, "config", None), name, None)
    return value


def _box_size(env: Any, references: Mapping[str, np.ndarray]) -> float:
    size = _option(env, "box_size")
    if isinstance(size, (int, float)) and size > 0:
        return float(size)
    if "start_0" in references and "start_1" in references:
        return float(abs(references["start_1"][2] - references["start_0"][2]))
    return 0.05


def _footprint(env: Any) -> Footprint | None:
    """The obstacle's footprint: ``env.obstacle`` if it is one, else from ``obstacle_bounds``."""
    obstacle = getattr(env, "obstacle", None)
    if isinstance(obstacle, Footprint):
        return obstacle
    if obstacle is not None and hasattr(obstacle, "center") and hasattr(obstacle, "half_extents"):
        c, h = _xy(obstacle.center), _xy(obstacle.half_extents)
        return Footprint((float(c[0]), float(c[1])), (float(h[0]), float(h[1])))
    bounds = getattr(getattr(env, "config", None), "obstacle_bounds", None)
    if bounds is not None:
        lo, hi = (_xy(b) for b in bounds)
        c, h = (lo + hi) / 2, (hi - lo) / 2
        return Footprint((float(c[0]), float(c[1])), (float(h[0]), float(h[1])))
    return None


def _scene(env: Any, references: Mapping[str, np.ndarray]) -> Scene:
    """The scene at the start of an episode: the hand at ``rest``."""
    size = _box_size(env, references)
    table = _option(env, "table_height")
    if table is None:
        table = min(p[2] for p in references.values()) - size / 2
    clearance = _option(env, "clearance_height")
    if clearance is None:
        clearance = float(table) + 0.17
    return Scene(references["rest"], references, float(table), float(clearance), 0)


def _space(env: Any) -> ActionSpace:
    space = getattr(env, "action_sequence_space", None)
    return space if isinstance(space, ActionSpace) else action_space()


def describe_task(env: Any) -> str:
    """A one-line description of the env's current task, for people."""
    task = _unwrapped(env).task
    s, t = _place_xy(task, "start"), _place_xy(task, "target")
    n, b = int(task.n_boxes), int(task.box_index)
    which = "the box" if n == 1 else f"box {b} (0 = bottom) of a stack of {n}"
    above = " and every box above it" if b < n - 1 else ""
    return (
        f"move {which}{above} from ({s[0]:+.3f}, {s[1]:+.3f}) m to the target at "
        f"({t[0]:+.3f}, {t[1]:+.3f}) m"
    )
