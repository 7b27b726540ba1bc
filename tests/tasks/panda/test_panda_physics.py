"""The arm's physical facts, produced by IK, contact queries and physics (nothing forces them).

- How far a vertical and a leaning hand reach is what PyBullet's IK achieves
  (checked against the IK error of the same pose solved on its own);
- a link of the arm that touches the shelf's wall is a collision, with the
  contact's penetration there to see in the configuration it happened in;
- a released item falls as a body does: its impact speed is the free fall's
  ``sqrt(2 g h)``, and a fragile one breaks above the break speed.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)

from ilrl.tasks.panda import PandaShelfEnv
from ilrl.tasks.panda.executor import REACH_ABOVE, TILT
from ilrl.tasks.panda.robot import REST_JOINTS, tool_orientation


def at(env: PandaShelfEnv, distance: float, bearing: float = 0.0, fragile: bool = False) -> None:
    env.reset(seed=0, options={"fragile": fragile, "distance": distance, "bearing": bearing})


@pytest.fixture
def wide():
    """The task with items down to 0.38 m from the base, nearer than the task samples."""
    e = PandaShelfEnv(distance=(0.38, 0.84))
    yield e
    e.close()


def ik_error(env: PandaShelfEnv, distance: float, tilt: float) -> float:
    """The IK error of a hand's key poses on their own, each solved from rest in a few rounds.

    A vertical hand must get to the item's centre and above it at the travel
    height; a leaning one to the centre and to where its approach starts, 12 cm
    back along its axis, and REACH_ABOVE above that.
    """
    robot = env.robot
    goal = np.array([distance, 0.0, 0.5 * env.layout.item_size])
    axis = np.array([np.sin(tilt), 0.0, -np.cos(tilt)])
    if tilt:
        pre = goal - 0.12 * axis
        poses = [goal, pre, pre + np.array([0.0, 0.0, REACH_ABOVE])]
    else:
        poses = [goal, np.array([distance, 0.0, env.layout.travel_height])]
    orientation = tool_orientation(0.0, tilt)
    worst = 0.0
    for target in poses:
        robot.set(REST_JOINTS)
        best = np.inf
        for _ in range(4):
            _, error = robot.solve(target, orientation)
            best = min(best, error)
        worst = max(worst, best)
    robot.set(REST_JOINTS)
    return worst


@pytest.mark.parametrize(
    ("distance", "vertical", "leaning"),
    [(0.40, True, False), (0.7, True, True), (0.84, False, True)],
)
def test_how_far_each_hand_reaches_is_what_ik_achieves(wide, distance, vertical, leaning):
    env = wide
    tol = env.robot.ik_tolerance
    # Clear cases only: within a third of the tolerance, or twice beyond it.
    for tilt, reachable in ((0.0, vertical), (TILT, leaning)):
        error = ik_error(env, distance, tilt)
        assert error < tol / 3 if reachable else error > 2 * tol
    at(env, distance)
    for primitive, reachable in (("grasp", vertical), ("reach", leaning)):
        info = env.simulate(f"{primitive}:item drop:bin retract:rest")
        assert not info["collision"], info["reason"]
        assert info["success"] is reachable, info["reason"]
        assert info["unreachable"] is (not reachable)
        if not reachable:
            assert info["reason"].startswith("out of reach in step 0")
            assert info["ik_error"] > tol


def test_the_same_sequence_works_near_and_fails_far_out_of_reach(env):
    outcomes = []
    for distance in np.linspace(0.46, 0.84, 9):
        at(env, float(distance), bearing=0.1)
        info = env.simulate("grasp:item drop:bin retract:rest")
        outcomes.append((float(distance), info["success"], info["unreachable"]))
        assert not info["collision"]
    # A boundary, not a mix: success up to some distance, out of reach beyond it.
    flags = [s for _, s, _ in outcomes]
    assert flags[0] and not flags[-1]
    assert flags == sorted(flags, reverse=True), outcomes
    assert all(u for _, s, u in outcomes if not s)


def test_a_link_of_the_arm_hits_the_shelf_wall(env):
    at(env, 0.8, bearing=0.0, fragile=True)
    info = env.simulate("reach:item place:shelf retract:rest")
    assert info["collision"] and info["reward"] == -1.0
    assert info["collision_step"] == 1
    link, _, what = info["collision_link"].partition(" hit ")
    assert what == "shelf_wall" and link.startswith("panda_")  # the arm, not the held item
    # The contact is there in the configuration the arm stopped in.
    robot = env.robot
    robot.set(info["collision_joints"])
    env.sim.client.performCollisionDetection()
    wall = env.obstacles["shelf_wall"]
    depths = [c[8] for c in env.sim.client.getContactPoints(robot.uid, wall)]
    assert depths and min(depths) < 0.0
    # The vertical hand puts the same item on the same shelf from nearer.
    at(env, 0.6, bearing=0.0, fragile=True)
    info = env.simulate("grasp:item place:shelf retract:rest")
    assert info["success"] and not info["collision"], info["reason"]


def test_the_leaning_hand_hits_the_wall_wherever_the_item_was(env):
    for distance, bearing in ((0.5, -0.4), (0.65, 0.0), (0.84, 0.4)):
        at(env, distance, bearing, fragile=True)
        info = env.simulate("reach:item place:shelf retract:rest")
        assert info["collision"] and info["collision_link"].endswith("hit shelf_wall")
    # A lower wall lets the same hand over.
    low = PandaShelfEnv(shelf_wall=0.06)
    at(low, 0.65, 0.0, fragile=True)
    assert low.simulate("reach:item place:shelf retract:rest")["success"]
    low.close()


def test_a_far_fragile_item_reaches_the_shelf_by_way_of_the_pad(env):
    at(env, 0.82, bearing=0.2, fragile=True)
    info = env.simulate("reach:item place:pad grasp:pad place:shelf retract:rest")
    assert info["success"], info["reason"]
    g = env.layout
    _, y, z = info["item_position"]
    assert abs(z - (g.shelf_height + 0.5 * g.item_size)) < 0.005
    assert g.wall_y < y


def test_a_dropped_item_falls_freely_and_a_fragile_one_breaks(env):
    g = env.layout
    at(env, 0.55, fragile=True)
    dropped = env.simulate("grasp:item drop:shelf retract:rest")
    # Released with the tool (the item's centre) at the travel height: it falls
    # until its bottom meets the shelf.
    h = g.travel_height - (g.shelf_height + 0.5 * g.item_size)
    assert dropped["impact_speed"] == pytest.approx(np.sqrt(2 * 9.81 * h), rel=0.08)
    assert dropped["broken"] and not dropped["success"]
    assert dropped["reason"] == "the fragile item broke"
    placed = env.simulate("grasp:item place:shelf retract:rest")
    # A place lets go 3 mm above the shelf: a 3 mm fall.
    assert placed["impact_speed"] == pytest.approx(np.sqrt(2 * 9.81 * 0.003), rel=0.15)
    assert placed["impact_speed"] < g.break_speed
    assert not placed["broken"] and placed["success"]
    # A sturdy item survives the same drop into the bin.
    at(env, 0.55, fragile=False)
    sturdy = env.simulate("grasp:item drop:bin retract:rest")
    assert sturdy["impact_speed"] > g.break_speed and sturdy["success"]


def test_the_held_item_is_carried_and_released_where_the_hand_opens(env):
    at(env, 0.5, bearing=0.3)
    info = env.simulate("grasp:item place:pad retract:rest")
    x, y, z = info["item_position"]
    assert np.hypot(x - env.layout.pad[0], y - env.layout.pad[1]) < 0.01
    assert z == pytest.approx(0.5 * env.layout.item_size, abs=0.003)
    assert not info["success"] and info["reason"] == "the item ended elsewhere, not in the bin"
    # Opening the hand at rest height drops the item on the table under it.
    at(env, 0.5, bearing=0.3)
    info = env.simulate("grasp:item retract:rest")
    assert info["events"][0] == "retract:rest: the hand opened with the item in it"
    assert info["item_position"][2] == pytest.approx(0.5 * env.layout.item_size, abs=0.01)


def test_a_grasp_where_nothing_lies_closes_on_air(env):
    at(env, 0.5, bearing=0.3)
    info = env.simulate("grasp:pad drop:bin retract:rest")
    assert "grasp:pad: the hand closed on nothing" in info["events"]
    assert "drop:bin: the hand was empty" in info["events"]
    assert not info["success"] and not info["collision"]


def test_work_grows_with_the_path_and_the_reward_follows_eq_7(env):
    at(env, 0.7, bearing=0.0)
    direct = env.simulate("grasp:item drop:bin retract:rest")
    detour = env.simulate("reach:item place:pad grasp:pad drop:bin retract:rest")
    assert direct["success"] and detour["success"]
    assert detour["work"] > direct["work"] > 0
    s = env.layout.work_scale
    assert direct["reward"] == pytest.approx(s / (s + direct["work"]))
    assert detour["reward"] < direct["reward"]
