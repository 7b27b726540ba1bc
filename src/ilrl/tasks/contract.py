r"""What the learner reads of an env, and the one-line refusals where it is not there.

The whole contract, in words, is on the documentation's task contract page;
this module holds the parts the learner enforces at run time:

- :func:`env_attribute`: an attribute the env declares (``action_sequence_space``,
  ``state_layout``), read through Gymnasium's ``get_wrapper_attr``, so that a
  wrapper may declare or override it and a wrapper that does not passes the
  inner env's through;
- :func:`action_space_of`: the env's :class:`~ilrl.actions.ActionSpace`, or a
  :class:`TypeError` that says how to declare it;
- :func:`step_problem`: what is wrong with a step's ``info`` (a required
  key missing, a value of the wrong type: :func:`info_problem`) or its
  reward (not finite, or not agreeing with ``success``:
  :func:`reward_problem`), in one line, or ``None``; the learner raises it
  as a :class:`ContractError`.

Example:
    >>> step_problem({"success": True, "collision": False}, 0.7)  # None: all is well
    >>> step_problem({"collision": False}, 0.7)  # doctest: +ELLIPSIS
    "info has no 'success': add it as a bool, ..."
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ilrl.actions import ActionSpace

__all__ = [
    "OPTIONAL_INFO",
    "REQUIRED_INFO",
    "ContractError",
    "action_space_of",
    "demonstration_problem",
    "env_attribute",
    "env_name",
    "info_problem",
    "reset_problem",
    "reward_problem",
    "step_problem",
]

#: The keys every step's ``info`` holds, with what each means; each is a bool.
REQUIRED_INFO: Mapping[str, str] = {
    "success": "whether the sequence did the task",
    "collision": "whether it was unsafe (ilrl counts these; false where the task cannot collide)",
}

#: Keys the learner and its tools use where an env gives them.
OPTIONAL_INFO: Mapping[str, str] = {
    "reason": "a string: why the sequence succeeded or failed, shown to a teacher",
    "*": "any other bool, int, finite float or short string: a metric of the episode, "
    "stored and written to episodes.csv",
}

_CONTRACT = "(docs: the task contract)"


class ContractError(ValueError):
    """An env's step broke the task contract; the message says what to fix, in one line."""


def env_name(env: Any) -> str:
    """The name of the env's class, its innermost one for a wrapped env."""
    return type(getattr(env, "unwrapped", env)).__name__


def env_attribute(env: Any, name: str) -> Any:
    """The attribute ``name`` of an env as its outermost wrapper sees it (``None`` if absent).

    A Gymnasium env is asked through ``get_wrapper_attr``, which starts at the
    outermost wrapper and goes inwards; anything else through ``getattr``.
    """
    getter = getattr(env, "get_wrapper_attr", None)
    try:
        return getter(name) if callable(getter) else getattr(env, name)
    except AttributeError:
        return None


def action_space_of(env: Any) -> ActionSpace:
    """The :class:`~ilrl.actions.ActionSpace` an env declares as ``action_sequence_space``.

    Raises:
        TypeError: If the env declares none, or something else; the message
            says how to declare one.
    """
    space = env_attribute(env, "action_sequence_space")
    how = (
        "declare it in the env's __init__, e.g. `self.action_sequence_space = "
        "ActionSpace(primitives, references, max_length=max_length)` (from ilrl.actions "
        f"import ActionSpace) {_CONTRACT}"
    )
    if space is None:
        raise TypeError(f"{env_name(env)} declares no action_sequence_space; {how}")
    if not isinstance(space, ActionSpace):
        raise TypeError(
            f"{env_name(env)}.action_sequence_space must be an ilrl ActionSpace, got "
            f"{type(space).__name__}; {how}"
        )
    return space


def _is_bool(value: Any) -> bool:
    return isinstance(value, (bool, np.bool_))


def info_problem(info: Any) -> str | None:
    """What is wrong with one step's ``info``, in one line (``None``: nothing).

    The contract: ``info`` is a mapping that holds ``success`` and ``collision``
    as bools (:data:`REQUIRED_INFO`); a collision is no success.
    """
    if not isinstance(info, Mapping):
        return f"step must return info as a dict, got {type(info).__name__} {_CONTRACT}"
    for key, meaning in REQUIRED_INFO.items():
        if key not in info:
            return f"info has no {key!r}: add it as a bool, {meaning} {_CONTRACT}"
        if not _is_bool(info[key]):
            value = info[key]
            return (
                f"info[{key!r}] must be a bool ({meaning}), got {value!r} "
                f"({type(value).__name__}); write bool(...) {_CONTRACT}"
            )
    if info["success"] and info["collision"]:
        return f"info says both success and collision: a collision is no success {_CONTRACT}"
    return None


def reward_problem(info: Mapping[str, Any], reward: Any) -> str | None:
    """What is wrong with one step's reward, given its valid ``info`` (``None``: nothing).

    The reward is a finite number, positive exactly when ``info["success"]``
    is true: the value model counts a positive reward as a success.
    """
    if isinstance(reward, (bool, np.bool_)) or not isinstance(
        reward, (int, float, np.integer, np.floating)
    ):
        return f"the reward must be a number, got {reward!r} ({type(reward).__name__}) {_CONTRACT}"
    r = float(reward)
    if not math.isfinite(r):
        return f"the reward must be finite, got {r} {_CONTRACT}"
    success = bool(info["success"])
    if success != (r > 0):
        said = "success" if success else "no success"
        return (
            f"the reward {r:g} disagrees with info['success'] ({said}): the learner counts a "
            f"positive reward as a success, so make reward > 0 exactly when success is true "
            f"{_CONTRACT}"
        )
    return None


def _got(value: Any) -> str:
    text = repr(value)
    return f"{type(value).__name__} {text if len(text) <= 60 else text[:57] + '...'}"


def demonstration_problem(demonstration: Any) -> str | None:
    """What is wrong with what a teacher's ``demonstrate(env)`` returned (``None``: nothing).

    The learner segments its ``trajectory`` (an :class:`ilrl.motion.Trajectory`),
    or, with ``exact``, executes its ``intended`` sequence as given.
    """
    from ilrl.actions import ActionSequence
    from ilrl.motion import Trajectory

    exact = getattr(demonstration, "exact", False) is True
    if exact and isinstance(getattr(demonstration, "intended", None), ActionSequence):
        return None
    if not isinstance(getattr(demonstration, "trajectory", None), Trajectory):
        return (
            f"demonstrate(env) must return a demonstration with a trajectory (an "
            f"ilrl.motion.Trajectory), e.g. ilrl.demonstrations.Demonstration(trajectory, "
            f"intended), got {_got(demonstration)} {_CONTRACT}"
        )
    return None


def reset_problem(result: Any) -> str | None:
    """What is wrong with what an env's ``reset(seed=...)`` returned (``None``: nothing)."""
    if not (isinstance(result, tuple) and len(result) == 2):
        return f"reset(seed=...) must return (observation, info), got {_got(result)} {_CONTRACT}"
    try:
        state = np.asarray(result[0], dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        state = None
    if state is None or not state.size or not np.isfinite(state).all():
        return (
            f"reset(seed=...) must return an observation of finite numbers first, got "
            f"{_got(result[0])} {_CONTRACT}"
        )
    return None


def step_problem(info: Any, reward: Any) -> str | None:
    """:func:`info_problem`, then :func:`reward_problem`: the first that finds one."""
    return info_problem(info) or reward_problem(info, reward)
