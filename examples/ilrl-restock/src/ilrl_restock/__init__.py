"""An example ilrl task plugin: restock a three-level shelf from a trolley.

The package is a whole task plugin in three modules:

- :mod:`ilrl_restock.env`: :class:`RestockEnv`, the station (pure NumPy), and
  its :class:`~ilrl.tasks.StateLayout` (Gymnasium id :data:`ENV_ID`);
- :mod:`ilrl_restock.teaching`: the scripted :class:`RestockTeacher` and the
  :class:`RestockSegmenter`;
- here: the ``[env]`` table :class:`RestockTable` and :data:`TASK`, the
  :class:`~ilrl.tasks.base.Task` that the package's metadata announces in the
  ``ilrl.tasks`` entry-point group::

      [project.entry-points."ilrl.tasks"]
      restock = "ilrl_restock:TASK"

Example:
    >>> from ilrl.learner import InteractiveLearner
    >>> env = make_env(RestockTable())
    >>> learner = InteractiveLearner(env, RestockTeacher(), RestockSegmenter())
    >>> episodes = [outcome.episode for outcome in learner.run(5)]
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from pydantic import Field, model_validator

from ilrl.tables import Table
from ilrl.tasks.base import Experiment, Task, TeacherRequest
from ilrl_restock.env import FEATURES, KINDS, RestockEnv, RestockGeometry, state_layout
from ilrl_restock.teaching import (
    RestockSegmenter,
    RestockTeacher,
    hoist_plan,
    lift_plan,
    make_room_plan,
    slide_plan,
)

__all__ = [
    "ENV_ID",
    "FEATURES",
    "KINDS",
    "TASK",
    "RestockEnv",
    "RestockGeometry",
    "RestockSegmenter",
    "RestockTable",
    "RestockTeacher",
    "hoist_plan",
    "lift_plan",
    "make_env",
    "make_room_plan",
    "make_segmenter",
    "make_teacher",
    "slide_plan",
    "state_layout",
]


class RestockTable(Table):
    """The restocking task's ``[env]`` table (see :class:`RestockGeometry`).

    Attributes:
        width: Length of the shelf's boards (m).
        parcel_fraction: Probability that the item is a parcel.
        crate_fraction: Probability that the item is a crate (the rest are books).
        lift_payload: The most (kg) ``lift`` carries at level 0.
        lift_payload_top: ... and at level 2.
        work_scale: ``W`` (J) at which a success earns reward 0.5.
    """

    width: float = Field(1.4, ge=1.2, le=2.0)
    parcel_fraction: float = Field(1.0 / 3.0, ge=0.0, le=1.0)
    crate_fraction: float = Field(1.0 / 3.0, ge=0.0, le=1.0)
    lift_payload: float = Field(10.0, gt=0.0, le=14.0)
    lift_payload_top: float = Field(4.0, gt=0.0, le=14.0)
    work_scale: float = Field(30.0, gt=0.0)

    @model_validator(mode="after")
    def _fits(self) -> RestockTable:
        self.geometry()  # raises ValueError for a station that cannot be built
        return self

    def geometry(self) -> RestockGeometry:
        """The station this table describes."""
        return RestockGeometry(**self.model_dump())


def make_env(table: RestockTable, max_length: int = 12, **kwargs: Any) -> RestockEnv:
    """The station of an ``[env]`` table.

    Args:
        table: The validated ``[env]`` table.
        max_length: The longest sequence the learner considers.
        kwargs: Further arguments of :class:`RestockEnv` (``render_mode``).
    """
    return RestockEnv(table.geometry(), max_length=max_length, **kwargs)


def make_teacher(request: TeacherRequest) -> RestockTeacher:
    """The teacher of a request; this task knows the ``scripted`` kind only.

    Raises:
        ValueError: For another kind.
    """
    if request.kind != "scripted":
        raise ValueError(f"the restock task has a scripted teacher only, not {request.kind!r}")
    return RestockTeacher(seed=request.seed)


def make_segmenter() -> RestockSegmenter:
    """The segmenter of the station's trajectories."""
    return RestockSegmenter()


#: The Gymnasium id of the station with its default geometry.
ENV_ID = "ilrl_restock/Restock-v0"
if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="ilrl_restock.env:RestockEnv")

#: The plugin: what ``ilrl`` finds through the ``ilrl.tasks`` entry point.
TASK = Task(
    name="restock",
    description="restock a three-level shelf from a trolley: lift, hoist or slide (pure NumPy)",
    experiments=(
        Experiment(
            "restock",
            150,
            description="books, parcels and crates to three levels: seven task classes",
        ),
        Experiment(
            "restock-crates",
            60,
            env={"parcel_fraction": 0.0, "crate_fraction": 1.0},
            description="crates only: slid along the bottom board, past the box or after moving it",
        ),
    ),
    env_table=RestockTable,
    make_env=make_env,
    make_teacher=make_teacher,
    make_segmenter=make_segmenter,
    teachers=("scripted",),
    longest_plan=lambda table: 5,
)
