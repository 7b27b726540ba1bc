"""An example ilrl task plugin: a robot puts a tool away in a workshop.

The package is a whole task plugin in three modules:

- :mod:`ilrl_workshop.env`: :class:`WorkshopEnv`, the workbench (pure
  NumPy), and its :class:`~ilrl.tasks.StateLayout` (Gymnasium id
  :data:`ENV_ID`);
- :mod:`ilrl_workshop.teaching`: the scripted :class:`WorkshopTeacher` and
  the :class:`WorkshopSegmenter`;
- here: the ``[env]`` table :class:`WorkshopTable` and :data:`TASK`, the
  :class:`~ilrl.tasks.base.Task` that the package's metadata announces in the
  ``ilrl.tasks`` entry-point group::

      [project.entry-points."ilrl.tasks"]
      workshop = "ilrl_workshop:TASK"

Example:
    >>> from ilrl.learner import InteractiveLearner
    >>> env = make_env(WorkshopTable())
    >>> learner = InteractiveLearner(env, WorkshopTeacher(), WorkshopSegmenter())
    >>> episodes = [outcome.episode for outcome in learner.run(5)]
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from pydantic import Field, model_validator

from ilrl.tables import Table
from ilrl.tasks.base import Experiment, Task, TeacherRequest
from ilrl_workshop.env import (
    FEATURES,
    PRIMITIVES,
    REFERENCES,
    TARGETS,
    TOOLS,
    WorkshopEnv,
    WorkshopGeometry,
    candidate_plans,
    state_layout,
)
from ilrl_workshop.teaching import WorkshopSegmenter, WorkshopTeacher

__all__ = [
    "ENV_ID",
    "FEATURES",
    "PRIMITIVES",
    "REFERENCES",
    "TARGETS",
    "TASK",
    "TOOLS",
    "WorkshopEnv",
    "WorkshopGeometry",
    "WorkshopSegmenter",
    "WorkshopTable",
    "WorkshopTeacher",
    "candidate_plans",
    "make_env",
    "make_segmenter",
    "make_teacher",
    "state_layout",
]


class WorkshopTable(Table):
    """The workshop task's ``[env]`` table (see :class:`WorkshopGeometry`).

    Attributes:
        bench_length: Length of the bench (m).
        bench_depth: Depth of the bench (m).
        grinder_radius: Radius of the grinder's footprint (m).
        torque_limit: The most ``mass * distance`` from the shoulder the arm
            holds in the air (kg m); the hammer weighs 1 kg.
        rack_fraction: Probability that the tool goes to its rack (else to the bin).
        work_scale: ``W`` (J) at which a success earns reward 0.5.
    """

    bench_length: float = Field(1.6, ge=1.0, le=2.4)
    bench_depth: float = Field(0.7, ge=0.5, le=1.0)
    grinder_radius: float = Field(0.1, gt=0.0, le=0.2)
    torque_limit: float = Field(0.85, gt=0.0, le=5.0)
    rack_fraction: float = Field(0.5, ge=0.0, le=1.0)
    work_scale: float = Field(10.0, gt=0.0)

    @model_validator(mode="after")
    def _fits(self) -> WorkshopTable:
        self.geometry()  # raises ValueError for a workshop that cannot be built
        return self

    def geometry(self) -> WorkshopGeometry:
        """The workshop this table describes."""
        return WorkshopGeometry(**self.model_dump())


def make_env(table: WorkshopTable, max_length: int = 12, **kwargs: Any) -> WorkshopEnv:
    """The workshop of an ``[env]`` table.

    Args:
        table: The validated ``[env]`` table.
        max_length: The longest sequence the learner considers.
        kwargs: Further arguments of :class:`WorkshopEnv` (``render_mode``).
    """
    return WorkshopEnv(table.geometry(), max_length=max_length, **kwargs)


def make_teacher(request: TeacherRequest) -> WorkshopTeacher:
    """The teacher of a request; this task knows the ``scripted`` kind only.

    Raises:
        ValueError: For another kind.
    """
    if request.kind != "scripted":
        raise ValueError(f"the workshop task has a scripted teacher only, not {request.kind!r}")
    return WorkshopTeacher(seed=request.seed)


def make_segmenter() -> WorkshopSegmenter:
    """The segmenter of the workshop's trajectories."""
    return WorkshopSegmenter()


#: The Gymnasium id of the workshop with its default geometry.
ENV_ID = "ilrl_workshop/Workshop-v0"
if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="ilrl_workshop.env:WorkshopEnv")

#: The plugin: what ``ilrl`` finds through the ``ilrl.tasks`` entry point.
TASK = Task(
    name="workshop",
    description="put a tool away on its rack or into a bin, around a grinder (pure NumPy)",
    experiments=(
        Experiment(
            "workshop",
            150,
            description="three tools, each to its rack or to the bin: six task classes",
        ),
        Experiment(
            "workshop-rack",
            100,
            env={"rack_fraction": 1.0},
            description="three tools, each to its rack: three task classes",
        ),
    ),
    env_table=WorkshopTable,
    make_env=make_env,
    make_teacher=make_teacher,
    make_segmenter=make_segmenter,
    teachers=("scripted",),
    # grasp, two waypoints, the move to the goal, the charger's press, retract.
    longest_plan=lambda table: 6,
)
