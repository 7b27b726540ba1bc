"""The Panda shelf task family: a Franka Panda sorts items into a bin or onto a shelf (PyBullet).

ilrl's second task plugin (:data:`TASK`, found through the ``ilrl.tasks``
entry-point group). A 5 cm cube lies in front of the arm, sturdy or fragile;
a sturdy one goes into the bin, a fragile one onto the shelf behind a low
wall, unbroken (docs: the tutorial "The Panda arm").

Parts, each in its own module (robot, task and env kept apart):

- :mod:`~ilrl.tasks.panda.vocabulary`: the 5 primitives, the 5 reference points;
- :mod:`~ilrl.tasks.panda.sim`: one private PyBullet client with the Panda;
- :mod:`~ilrl.tasks.panda.robot`: the arm: joints, limits, IK, contacts;
- :mod:`~ilrl.tasks.panda.task`: geometry, sampling, state, success and reward;
- :mod:`~ilrl.tasks.panda.executor`: primitives as IK paths with whole-arm checks;
- :mod:`~ilrl.tasks.panda.env`: :class:`PandaShelfEnv`, the Gymnasium env;
- :mod:`~ilrl.tasks.panda.teachers`: the scripted teacher and its performances;
- :mod:`~ilrl.tasks.panda.library`: the HMM primitive library (segmentation);
- :mod:`~ilrl.tasks.panda.figures`: where the items lay and what the learner did;
- :mod:`~ilrl.tasks.panda.plugin`: the task plugin and its ``[env]`` schema.

Importing this package is cheap; a name is imported from its module when
first used. The Gymnasium id ``ilrl/PandaShelf-v0`` is registered when
Gymnasium is installed.

Example:
    >>> import gymnasium as gym
    >>> import ilrl.tasks.panda
    >>> env = gym.make("ilrl/PandaShelf-v0")
    >>> obs, info = env.reset(seed=0, options={"fragile": False, "distance": 0.5, "bearing": 0.0})
    >>> env.unwrapped.simulate("grasp:item drop:bin retract:rest")["success"]
    True
    >>> env.unwrapped.simulate("reach:item drop:bin retract:rest")["reason"][:12]  # too close
    'out of reach'
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = [
    "FEATURES",
    "PRIMITIVES",
    "REFERENCES",
    "STATE_LAYOUT",
    "TASK",
    "ExecutionResult",
    "Executor",
    "Panda",
    "PandaLibrary",
    "PandaShelfEnv",
    "PandaSim",
    "PersonStyle",
    "ScriptedTeacher",
    "ShelfLayout",
    "ShelfParams",
    "ShelfTask",
    "action_space",
    "candidate_plans",
    "perform",
]

_HOMES = {
    "vocabulary": ("PRIMITIVES", "REFERENCES", "action_space"),
    "sim": ("PandaSim",),
    "robot": ("Panda",),
    "task": ("FEATURES", "STATE_LAYOUT", "ShelfLayout", "ShelfTask", "ShelfParams"),
    "executor": ("ExecutionResult", "Executor"),
    "env": ("PandaShelfEnv",),
    "teachers": ("PersonStyle", "ScriptedTeacher", "candidate_plans", "perform"),
    "library": ("PandaLibrary",),
    "plugin": ("TASK",),
}
_MODULE_OF = {name: module for module, names in _HOMES.items() for name in names}


def __getattr__(name: str) -> Any:
    # PEP 562: import a part when it is first used.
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
    if "ilrl/PandaShelf-v0" not in gymnasium.registry:
        gymnasium.register(
            id="ilrl/PandaShelf-v0", entry_point="ilrl.tasks.panda.env:PandaShelfEnv"
        )
