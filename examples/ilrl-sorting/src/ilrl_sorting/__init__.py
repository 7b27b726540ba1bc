"""An example ilrl task plugin: sort items from a conveyor belt into bins.

The package is a whole task plugin in three modules:

- :mod:`ilrl_sorting.env`: :class:`SortingEnv`, the station (pure NumPy), and
  its :class:`~ilrl.tasks.StateLayout` (Gymnasium id :data:`ENV_ID`);
- :mod:`ilrl_sorting.teaching`: the scripted :class:`SortingTeacher` and the
  :class:`SortingSegmenter`;
- here: the ``[env]`` table :class:`SortingTable` and :data:`TASK`, the
  :class:`~ilrl.tasks.base.Task` that the package's metadata announces in the
  ``ilrl.tasks`` entry-point group::

      [project.entry-points."ilrl.tasks"]
      sorting = "ilrl_sorting:TASK"

Example:
    >>> from ilrl.learner import InteractiveLearner
    >>> env = make_env(SortingTable())
    >>> learner = InteractiveLearner(env, SortingTeacher(), SortingSegmenter())
    >>> episodes = [outcome.episode for outcome in learner.run(5)]
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from pydantic import Field, model_validator

from ilrl.tables import Table
from ilrl.tasks.base import Experiment, Task, TeacherRequest
from ilrl_sorting.env import FEATURES, SortingEnv, SortingGeometry, state_layout
from ilrl_sorting.teaching import SortingSegmenter, SortingTeacher, lift_plan, slide_plan

__all__ = [
    "ENV_ID",
    "FEATURES",
    "TASK",
    "SortingEnv",
    "SortingGeometry",
    "SortingSegmenter",
    "SortingTable",
    "SortingTeacher",
    "lift_plan",
    "make_env",
    "make_segmenter",
    "make_teacher",
    "slide_plan",
    "state_layout",
]


class SortingTable(Table):
    """The sorting task's ``[env]`` table (see :class:`SortingGeometry`).

    Attributes:
        belt_length: Length of the belt (m).
        kinds: Kinds of item, one bin each.
        fragile_fraction: Probability that an item is fragile.
        tote_width: Width of the tote along the belt (m).
        work_scale: ``W`` (J) at which a success earns reward 0.5.
    """

    belt_length: float = Field(1.2, ge=0.5, le=2.0)
    kinds: int = Field(3, ge=1, le=6)
    fragile_fraction: float = Field(0.5, ge=0.0, le=1.0)
    tote_width: float = Field(0.10, gt=0.0, le=0.3)
    work_scale: float = Field(12.0, gt=0.0)

    @model_validator(mode="after")
    def _fits(self) -> SortingTable:
        self.geometry()  # raises ValueError for a station that cannot be built
        return self

    def geometry(self) -> SortingGeometry:
        """The station this table describes."""
        return SortingGeometry(**self.model_dump())


def make_env(table: SortingTable, max_length: int = 12, **kwargs: Any) -> SortingEnv:
    """The station of an ``[env]`` table.

    Args:
        table: The validated ``[env]`` table.
        max_length: The longest sequence the learner considers.
        kwargs: Further arguments of :class:`SortingEnv` (``render_mode``).
    """
    return SortingEnv(table.geometry(), max_length=max_length, **kwargs)


def make_teacher(request: TeacherRequest) -> SortingTeacher:
    """The teacher of a request; this task knows the ``scripted`` kind only.

    Raises:
        ValueError: For another kind.
    """
    if request.kind != "scripted":
        raise ValueError(f"the sorting task has a scripted teacher only, not {request.kind!r}")
    return SortingTeacher(seed=request.seed)


def make_segmenter() -> SortingSegmenter:
    """The segmenter of the station's trajectories."""
    return SortingSegmenter()


#: The Gymnasium id of the station with its default geometry.
ENV_ID = "ilrl_sorting/Sorting-v0"
if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="ilrl_sorting.env:SortingEnv")

#: The plugin: what ``ilrl`` finds through the ``ilrl.tasks`` entry point.
TASK = Task(
    name="sorting",
    description="sort items from a conveyor belt into bins, around a tote (pure NumPy)",
    experiments=(
        Experiment(
            "sorting",
            100,
            description="three kinds of item, half of them fragile: six task classes",
        ),
        Experiment(
            "sorting-sturdy",
            60,
            env={"fragile_fraction": 0.0},
            description="three kinds of item, none fragile: three task classes",
        ),
    ),
    env_table=SortingTable,
    make_env=make_env,
    make_teacher=make_teacher,
    make_segmenter=make_segmenter,
    teachers=("scripted",),
    longest_plan=lambda table: 3,
)
