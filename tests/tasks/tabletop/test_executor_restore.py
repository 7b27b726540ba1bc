"""A dry run after an episode puts the episode's end back: bodies, hand, gripper and grasp.

``simulate`` after ``step`` runs on a rebuilt world and then restores the
stepped one from a snapshot. The episode below ends holding the bottom box
of a two-box stack (a grasp alone), with the bodies still moving a little:
everything the snapshot saw comes back, the grasp's relative pose (not the
identity here) included.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)


def _state(env):
    ex, client = env.executor, env.sim.client
    boxes = env._active_boxes()
    return {
        "snapshot": ex.snapshot(),
        "poses": [client.getBasePositionAndOrientation(uid) for uid in boxes],
        "velocities": [client.getBaseVelocity(uid) for uid in boxes],
        "hand_constraint": client.getConstraintInfo(ex._hand_cid),
        "grasp_constraint": client.getConstraintInfo(ex._grasp_cid),
        "holding": ex.holding(boxes),
    }


def test_a_dry_run_after_an_episode_restores_its_end(env):
    env.reset(seed=0, options={"n_boxes": 2, "box_index": 0})
    env.step("grasp:start_0")
    before = _state(env)
    snapshot = before["snapshot"]
    assert snapshot["closed"] is True and before["holding"] == 2
    index, rel_pos, rel_orn = snapshot["grasp"]
    assert index == 0
    assert np.linalg.norm(rel_pos) > 1e-4 and abs(rel_orn[3]) < 1 - 1e-9  # not the identity
    for lin, ang in before["velocities"]:
        assert np.linalg.norm(lin) > 1e-6 and np.linalg.norm(ang) > 1e-4  # still settling
    env.simulate("grasp:start_0 displace:target_0 retract:rest")
    after = _state(env)
    assert after["snapshot"] == snapshot
    assert after["holding"] == 2
    # The hand's constraint drives it to the snapshot's pivot with the hand's force;
    # the grasp's holds the box where it was held.
    assert after["hand_constraint"][7] == tuple(snapshot["pivot"])
    assert after["hand_constraint"][10] == env.executor.hand_force
    assert after["grasp_constraint"][6] == rel_pos and after["grasp_constraint"][8] == rel_orn
    assert after["grasp_constraint"][10] == env.executor.grasp_force
    assert after["velocities"] == before["velocities"]
    for (p, q), (p0, q0) in zip(after["poses"], before["poses"], strict=True):
        assert p == p0
        np.testing.assert_allclose(q, q0, rtol=0, atol=1e-15)  # renormalised by PyBullet


def test_a_second_dry_run_finds_the_same_end(env):
    env.reset(seed=0, options={"n_boxes": 2, "box_index": 0})
    env.step("grasp:start_0")
    before = _state(env)
    first = env.simulate("grasp:start_0 displace:target_0 retract:rest")
    second = env.simulate("grasp:start_0 displace:target_0 retract:rest")
    assert first["success"] == second["success"]
    np.testing.assert_array_equal(first["box_positions"], second["box_positions"])
    assert _state(env)["snapshot"] == before["snapshot"]
