"""The Panda shelf task as a task plugin: its experiments, its ``[env]`` table and its parts.

``ilrl run panda-shelf`` and ``ilrl run panda-sturdy`` come from here,
announced in ilrl's own ``ilrl.tasks`` entry point like the tabletop.
Importing this module needs neither PyBullet nor hmmlearn.

The ``[env]`` table::

    [env]
    fragile_fraction = 0.5   # probability that an item is fragile (goes onto the shelf)
    shelf_wall = 0.12        # m, height of the low wall in front of the shelf, in [0.02, 0.14]
    slot_depth = 0.11        # m, how far behind the wall the shelf slot lies, in [0.05, 0.25]
    break_speed = 0.8        # m/s, a fragile item hitting anything faster breaks
"""

from __future__ import annotations

from typing import Any

from pydantic import Field

from ilrl.tables import Table
from ilrl.tasks.base import Experiment, Task, TeacherRequest

__all__ = ["TASK", "EnvTable"]


class EnvTable(Table):
    """The Panda shelf task's ``[env]`` table (see the module docs)."""

    fragile_fraction: float = Field(0.5, ge=0.0, le=1.0, description="share of fragile items")
    # At most 0.14 m: the item carried at the travel height (0.40 m) clears it.
    shelf_wall: float = Field(0.12, ge=0.02, le=0.14, description="m, the shelf's low wall")
    # At most 0.25 m: the slot stays on the 0.30 m deep shelf with room for the item.
    slot_depth: float = Field(0.11, ge=0.05, le=0.25, description="m, the slot behind the wall")
    break_speed: float = Field(0.8, gt=0.0, le=10.0, description="m/s, a fragile item breaks above")


def make_env(table: EnvTable, *, max_length: int = 8, **kwargs: Any) -> Any:
    """The :class:`~ilrl.tasks.panda.env.PandaShelfEnv` of an ``[env]`` table."""
    from ilrl.tasks.panda.env import PandaShelfEnv

    return PandaShelfEnv(
        max_length=max_length,
        fragile_fraction=table.fragile_fraction,
        shelf_wall=table.shelf_wall,
        slot_depth=table.slot_depth,
        break_speed=table.break_speed,
        **kwargs,
    )


def make_teacher(request: TeacherRequest) -> Any:
    """The ``scripted`` teacher (the only kind this task has)."""
    from ilrl.tasks.panda.teachers import ScriptedTeacher

    if request.kind != "scripted":
        raise ValueError(f"the Panda shelf task has a scripted teacher only, not {request.kind!r}")
    return ScriptedTeacher(seed=request.seed)


def make_segmenter() -> Any:
    """The default HMM :class:`~ilrl.tasks.panda.library.PandaLibrary`."""
    from ilrl.tasks.panda.library import PandaLibrary

    return PandaLibrary.default()


def figures() -> dict[str, Any]:
    """The task's figure by file name (imported when a run draws its figures)."""
    from ilrl.tasks.panda.figures import FIGURES

    return dict(FIGURES)


def longest_plan(table: EnvTable) -> int:
    """The scripted teacher's longest plan: taking the item by way of the pad, 5 steps."""
    return 5


#: The Panda shelf task plugin.
TASK = Task(
    name="panda",
    description="a Franka Panda sorts items into a bin or onto a shelf behind a wall (PyBullet)",
    experiments=(
        Experiment(
            "panda-shelf",
            150,
            description="sturdy items into the bin, fragile ones onto the shelf: 150 random items",
        ),
        Experiment(
            "panda-sturdy",
            60,
            {"fragile_fraction": 0.0},
            "sturdy items only, into the bin, near and far",
        ),
    ),
    env_table=EnvTable,
    make_env=make_env,
    make_teacher=make_teacher,
    make_segmenter=make_segmenter,
    teachers=("scripted",),
    figures=figures,
    longest_plan=longest_plan,
)
