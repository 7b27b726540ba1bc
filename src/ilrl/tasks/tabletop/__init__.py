"""The tabletop task family: stacked boxes, an obstacle, a floating hand (PyBullet).

The paper's task, and ilrl's first task plugin (:data:`TASK`, found through
the ``ilrl.tasks`` entry-point group). A stack of one to three boxes stands at
a random start, one box is highlighted, and it and every box above it must end
at a random target; a static obstacle stands in the middle of the table
(docs: the method, "The tabletop task").

Parts, each in its own module:

- :mod:`~ilrl.tasks.tabletop.vocabulary`: the 4 primitives, 13 reference points;
- :mod:`~ilrl.tasks.tabletop.task`: geometry, sampling, success and reward;
- :mod:`~ilrl.tasks.tabletop.bullet`: one private PyBullet client;
- :mod:`~ilrl.tasks.tabletop.executor`: the floating hand that runs primitives;
- :mod:`~ilrl.tasks.tabletop.env`: :class:`TabletopStackEnv`, the Gymnasium env;
- :mod:`~ilrl.tasks.tabletop.library`: the HMM primitive library (segmentation);
- :mod:`~ilrl.tasks.tabletop.synthetic`: human-like demonstrations;
- :mod:`~ilrl.tasks.tabletop.planning`: the planner behind the scripted teacher;
- :mod:`~ilrl.tasks.tabletop.teachers`: the scripted and terminal teachers;
- :mod:`~ilrl.tasks.tabletop.plugin`: the task plugin and its ``[env]`` schema.

Importing this package is cheap; a name is imported from its module when first
used, so the vocabulary needs neither PyBullet nor hmmlearn. Gymnasium ids
``ilrl/TabletopStack-v0`` and ``ilrl/TabletopSingleBox-v0`` are registered
when Gymnasium is installed. The env needs the ``sim`` extra
(``pip install ilrl[sim]``), the library the ``demos`` extra.

Example:
    >>> import gymnasium as gym
    >>> import ilrl.tasks.tabletop
    >>> env = gym.make("ilrl/TabletopStack-v0")
    >>> obs, info = env.reset(seed=0, options={"n_boxes": 1})
    >>> lift = "grasp:start_0 displace:target_0 retract:rest"
    >>> env.unwrapped.simulate(lift)["success"]  # try without changing the episode
    True
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = [
    "FEATURES",
    "PRIMITIVES",
    "RATE",
    "REFERENCES",
    "TASK",
    "BulletSim",
    "ExecutionResult",
    "Executor",
    "Footprint",
    "HumanMotion",
    "HumanStyle",
    "LibraryFileError",
    "Outcome",
    "PrimitiveLibrary",
    "PrimitiveModel",
    "ScriptedMotion",
    "ScriptedTeacher",
    "Segment",
    "Segmentation",
    "StackTask",
    "SymbolicTabletop",
    "TabletopGeometry",
    "TabletopStackEnv",
    "TaskConfig",
    "TaskParams",
    "TaskState",
    "TeachingEnv",
    "TerminalTeacher",
    "ViaPointMotion",
    "action_space",
    "cut_examples",
    "describe_task",
    "perform",
    "plan_sequence",
    "segment_features",
    "workspace_map",
]

_HOMES = {
    "vocabulary": ("PRIMITIVES", "REFERENCES", "action_space"),
    "bullet": ("BulletSim",),
    "executor": ("ExecutionResult", "Executor"),
    "motion_profiles": ("ScriptedMotion",),
    "env": ("TabletopStackEnv",),
    "task": ("Outcome", "StackTask", "TaskConfig", "TaskParams"),
    "library": (
        "FEATURES",
        "RATE",
        "LibraryFileError",
        "PrimitiveLibrary",
        "PrimitiveModel",
        "Segment",
        "Segmentation",
        "cut_examples",
        "segment_features",
    ),
    "synthetic": (
        "Footprint",
        "HumanMotion",
        "HumanStyle",
        "SymbolicTabletop",
        "TabletopGeometry",
        "TaskState",
        "ViaPointMotion",
        "perform",
    ),
    "teachers": (
        "ScriptedTeacher",
        "TeachingEnv",
        "TerminalTeacher",
        "describe_task",
        "workspace_map",
    ),
    "planning": ("plan_sequence",),
    "plugin": ("TASK",),
}
_MODULE_OF = {name: module for module, names in _HOMES.items() for name in names}


def __getattr__(name: str) -> Any:
    # PEP 562: import a part when it is first used, so that the vocabulary and
    # the plugin's description need neither PyBullet nor hmmlearn.
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


try:
    import gymnasium
except ImportError:  # pragma: no cover - without the sim extra there is no env to register
    pass
else:
    for _id, _kwargs in {
        "ilrl/TabletopStack-v0": {},
        "ilrl/TabletopSingleBox-v0": {"max_boxes": 1},
    }.items():
        if _id not in gymnasium.registry:
            gymnasium.register(
                id=_id, entry_point="ilrl.tasks.tabletop.env:TabletopStackEnv", kwargs=_kwargs
            )
