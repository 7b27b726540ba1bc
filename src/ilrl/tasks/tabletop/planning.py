"""The tabletop's planner: a correct sequence for a task, from a symbolic model of it.

The scripted teacher plans with :func:`plan_sequence`, and the HMM library's
training demonstrations are generated from its plans.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ilrl.actions import ActionSequence, Step
from ilrl.tasks.tabletop.synthetic import Footprint

__all__ = ["plan_sequence"]


def _xy(value: Any) -> np.ndarray:
    return np.asarray(value, dtype=float).reshape(-1)[:2]


def _place_xy(task: Any, name: str) -> np.ndarray:
    """World (x, y) of the task's ``start`` or ``target``.

    Environments whose ``task.start`` is normalised give the world position
    as ``task.start_world``; it is preferred when present.
    """
    world = getattr(task, f"{name}_world", None)
    return _xy(world if world is not None else getattr(task, name))


def plan_sequence(
    task: Any,
    references: Mapping[str, np.ndarray],
    obstacle: Footprint | None,
    box_size: float = 0.05,
    margin: float = 0.01,
    prefer_lift: bool = False,
    store: str | None = None,
) -> ActionSequence:
    """A correct sequence for a stacked-boxes task, from a symbolic model of it.

    With ``k = n_boxes - box_index`` boxes to move: if ``k <= 2`` the whole
    substack goes in one go (``grasp:start_<box_index>``, then ``push`` to
    ``target_0`` if it stands on the table and the straight path keeps clear
    of the obstacle's footprint inflated by half a box and ``margin``, else
    ``displace``; then ``retract:rest``). A push must also clear the boxes
    put into storage, as the obstacle. If ``k == 3`` it is split (Fig. 4
    of the paper): the top two boxes to a storage place, the base to the
    target, the two back on top of it::

        grasp:start_1 displace:<store>_0 grasp:start_0 push|displace:target_0
        grasp:<store>_0 displace:target_1 retract:rest

    Args:
        task: ``start``, ``target`` (world x, y first; ``start_world`` and
            ``target_world`` are used instead when present), ``n_boxes``,
            ``box_index``.
        references: Reference-point positions (for the storage places).
        obstacle: The obstacle's footprint; ``None`` never pushes.
        box_size: Edge length of a box.
        margin: Extra clearance of a pushed box from the obstacle.
        prefer_lift: Lift where pushing would do (a less than optimal teacher).
        store: ``"store_a"`` or ``"store_b"``; ``None`` takes the one that
            makes the shorter detour and is not next to the start or target.

    Returns:
        The plan.
    """
    n, b = int(task.n_boxes), int(task.box_index)
    if not 1 <= n <= 3 or not 0 <= b < n:
        raise ValueError(f"cannot plan for n_boxes={n}, box_index={b}")
    start, target = _place_xy(task, "start"), _place_xy(task, "target")
    k = n - b

    def carry(base_on_table: bool, stored: str | None = None) -> str:
        clear = obstacle is not None and not obstacle.inflated(
            box_size / 2 + margin
        ).intersects_segment(start, target)
        if clear and stored is not None:
            # The boxes put into storage stand in the way of a push as the obstacle does.
            xy = _xy(references[f"{stored}_0"])
            half = (box_size / 2, box_size / 2)
            clear = (
                not Footprint(tuple(xy), half)
                .inflated(box_size / 2 + margin)
                .intersects_segment(start, target)
            )
        return "push" if base_on_table and clear and not prefer_lift else "displace"

    if k <= 2:
        steps = [f"grasp:start_{b}", f"{carry(b == 0)}:target_0", "retract:rest"]
    else:
        place = store if store is not None else _choose_store(start, target, references, box_size)
        if place not in ("store_a", "store_b"):
            raise ValueError(f"store must be 'store_a', 'store_b' or None, got {store!r}")
        steps = [
            "grasp:start_1",
            f"displace:{place}_0",
            "grasp:start_0",
            f"{carry(True, place)}:target_0",
            f"grasp:{place}_0",
            "displace:target_1",
            "retract:rest",
        ]
    return ActionSequence(Step.parse(s) for s in steps)


def _choose_store(
    start: np.ndarray, target: np.ndarray, references: Mapping[str, np.ndarray], box_size: float
) -> str:
    best, best_cost = "store_a", np.inf
    for place in ("store_a", "store_b"):
        key = f"{place}_0"
        if key not in references:
            continue
        xy = _xy(references[key])
        if min(np.linalg.norm(xy - start), np.linalg.norm(xy - target)) < 2 * box_size:
            continue  # a storage place next to the stack or the target is in the way
        cost = float(np.linalg.norm(xy - start) + np.linalg.norm(target - xy))
        if cost < best_cost:
            best, best_cost = place, cost
    return best
