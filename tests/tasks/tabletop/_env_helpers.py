"""Sequences and task pickers shared by the environment tests."""

from __future__ import annotations

LIFT = "grasp:start_0 displace:target_0 retract:rest"
PUSH = "grasp:start_0 push:target_0 retract:rest"
SPLIT = (
    "grasp:start_1 displace:store_a_0 grasp:start_0 displace:target_0 "
    "grasp:store_a_0 displace:target_1 retract:rest"
)


def tasks(env, n, n_boxes, box_index=0, where=None, first_seed=0):
    """Reset ``env`` into ``n`` random tasks (optionally those ``where(task)`` accepts)."""
    seed = first_seed
    found = 0
    while found < n:
        env.reset(seed=seed, options={"n_boxes": n_boxes, "box_index": box_index})
        seed += 1
        if where is None or where(env.unwrapped.task):
            found += 1
            yield env.unwrapped.task
