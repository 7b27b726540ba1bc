"""The tabletop stacked-boxes environment (PyBullet behind Gymnasium).

Importing this package registers ``ilrl/TabletopStack-v0`` (up to three
boxes) and ``ilrl/TabletopSingleBox-v0`` (one box) with Gymnasium. It needs
the ``sim`` extra: ``pip install ilrl[sim]``.

Example:
    >>> import gymnasium as gym
    >>> import ilrl.envs
    >>> env = gym.make("ilrl/TabletopStack-v0")
    >>> obs, info = env.reset(seed=0, options={"n_boxes": 1})
    >>> lift = "grasp:start_0 displace:target_0 retract:rest"
    >>> env.unwrapped.simulate(lift)["success"]  # try without changing the episode
    True
    >>> obs, reward, terminated, truncated, info = env.step(lift)
    >>> info["success"], terminated, 0.0 < reward < 1.0
    (True, True, True)

Parts: :class:`BulletSim` (one private PyBullet client), :class:`StackTask`
and :class:`TaskConfig` (geometry, sampling, success, reward),
:class:`Executor` (the floating hand), :class:`ScriptedMotion` (the default
minimum-jerk primitives) and :class:`TabletopStackEnv`; drawings in
:mod:`ilrl.envs.drawing`.
"""

from __future__ import annotations

try:
    import gymnasium

    # PyBullet through its wrapper, which imports it without the build banner.
    from ilrl.envs import bullet  # noqa: F401
except ImportError as error:  # pragma: no cover - depends on the installation
    raise ImportError(
        f"ilrl.envs needs gymnasium and pybullet ({error.name} is missing); install them "
        "with `pip install ilrl[sim]`"
    ) from error

from ilrl.envs.bullet import BulletSim
from ilrl.envs.executor import ExecutionResult, Executor
from ilrl.envs.motion_profiles import ScriptedMotion
from ilrl.envs.tabletop import SequenceSpace, TabletopStackEnv
from ilrl.envs.task import Outcome, StackTask, TaskConfig, TaskParams

__all__ = [
    "BulletSim",
    "ExecutionResult",
    "Executor",
    "Outcome",
    "ScriptedMotion",
    "SequenceSpace",
    "StackTask",
    "TabletopStackEnv",
    "TaskConfig",
    "TaskParams",
]

_ENVS = {
    "ilrl/TabletopStack-v0": {},
    "ilrl/TabletopSingleBox-v0": {"max_boxes": 1},
}
for _id, _kwargs in _ENVS.items():
    if _id not in gymnasium.registry:
        gymnasium.register(
            id=_id, entry_point="ilrl.envs.tabletop:TabletopStackEnv", kwargs=dict(_kwargs)
        )
