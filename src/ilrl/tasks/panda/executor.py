"""The arm that runs primitives: IK paths, whole-arm contact checks, physics where things fall.

For every step of a sequence the :class:`Executor` lays out the tool's path
as Cartesian legs (rise to the travel height, travel, come down or in), and
turns every waypoint (about every :attr:`Executor.spacing` m) into joint
angles with the Panda's IK, seeded by the configuration before it. Then:

- a waypoint the IK cannot reach (the tool stays more than
  ``ik_tolerance`` away) is **out of reach**: the arm stops there and the
  rest of the sequence is not run;
- between waypoints the joints are interpolated finely (no joint moves
  more than :attr:`Executor.joint_step` rad between two checks), and at
  every configuration PyBullet's collision detection lists what the arm's
  links, its fingers and the held item touch: any link or the held item
  penetrating the table, the bin, the shelf or its wall (or the arm hitting
  the loose item) is a **collision**, and the arm stops there;
- a closing hand takes the item when the item's centre lies between the
  fingertips (within :attr:`Executor.grasp_reach` of the tool in every
  direction); the held item then moves rigidly with the tool;
- an opening hand releases it, and only then does physics run: the arm is
  held by its motors and the world is stepped at 240 Hz until the item
  rests, recording the speed at which it first hits anything (a fragile
  item breaks above the layout's ``break_speed``).

The work ``W`` is the arm's joint travel weighted by how much of the arm a
joint moves (:data:`JOINT_WEIGHTS`), plus the lift of the held item (its
weight times the height it gains). The executed tool trajectory is
recorded with the gripper state, with the scene's reference points.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import pybullet

from ilrl.actions import ActionSequence, Step
from ilrl.motion import Trajectory
from ilrl.tasks.panda.robot import FINGER_OPEN, Panda, tool_orientation
from ilrl.tasks.panda.sim import PandaSim
from ilrl.tasks.panda.task import ShelfLayout

__all__ = ["JOINT_WEIGHTS", "REACH_ABOVE", "TILT", "ExecutionResult", "Executor"]

#: How much of the arm each joint moves (its share of ``W`` per radian).
JOINT_WEIGHTS = np.array([4.0, 4.0, 3.0, 3.0, 1.5, 1.5, 0.5])
#: The lean of a ``reach`` (rad).
TILT = np.pi / 6
#: How far above its approach's start a ``reach`` travels (m).
REACH_ABOVE = 0.05


@dataclass
class ExecutionResult:
    """What happened while a sequence ran.

    Args:
        trajectory: The tool's executed trajectory, with the gripper.
        joints: The arm's configurations at the trajectory's samples, ``T x 7``.
        item_poses: The item's position and quaternion there, ``T x 7``.
        work: ``W`` (see the module docs).
        collision: Whether a link or the held item touched an obstacle.
        collision_step: The step during which it did, else ``None``.
        collision_link: What touched what (e.g. ``"panda_hand hit shelf_wall"``), else ``""``.
        collision_joints: The configuration (7 rad) in which it did, else ``None``.
        unreachable_step: The step whose path left the arm's reach, else ``None``.
        ik_error: The largest IK position error (m) over the executed waypoints.
        steps_run: How many steps were (at least partly) executed.
        step_ends: The trajectory's index of every completed step's last sample.
        held: Whether the item is in the hand at the end.
        broken: Whether the fragile item broke.
        impact_speed: The fastest first impact of the released item (m/s).
        at_rest: Whether the arm ended at ``rest`` with the hand empty.
        over_limit: Whether the run was stopped at its work limit.
        events: Human-readable notes.
    """

    trajectory: Trajectory
    joints: np.ndarray
    item_poses: np.ndarray
    work: float
    collision: bool
    collision_step: int | None
    collision_link: str
    collision_joints: np.ndarray | None
    unreachable_step: int | None
    ik_error: float
    steps_run: int
    step_ends: list[int]
    held: bool
    broken: bool
    impact_speed: float
    at_rest: bool
    over_limit: bool
    events: list[str] = field(default_factory=list)


class _Stop(Exception):
    """The arm stopped: a collision or an unreachable waypoint."""


class Executor:
    """Runs action sequences with a :class:`Panda` in a :class:`PandaSim`.

    Args:
        sim: The simulation.
        robot: The arm.
        layout: The task's geometry.
        obstacles: Body id by name of everything the arm must not touch.
        spacing: Distance (m) between IK waypoints.
        joint_step: Largest joint change (rad) between two contact checks.
        speed: Tool speed (m/s) that times the recorded trajectory.
        grasp_reach: Largest offset (m) of the item's centre from the tool at which it is caught.
        settle_time: Longest physics phase after a release (s).
    """

    def __init__(
        self,
        sim: PandaSim,
        robot: Panda,
        layout: ShelfLayout,
        obstacles: Mapping[str, int],
        spacing: float = 0.05,
        joint_step: float = 0.05,
        speed: float = 0.3,
        grasp_reach: float = 0.015,
        settle_time: float = 1.0,
    ) -> None:
        self.sim = sim
        self.robot = robot
        self.layout = layout
        self.obstacles = dict(obstacles)
        self._names = {uid: name for name, uid in self.obstacles.items()}
        self.spacing = float(spacing)
        self.joint_step = float(joint_step)
        self.speed = float(speed)
        self.grasp_reach = float(grasp_reach)
        self.settle_time = float(settle_time)

    # ------------------------------------------------------------ running
    def run(
        self,
        sequence: ActionSequence,
        references: Mapping[str, np.ndarray],
        item: int,
        fragile: bool,
        rest: np.ndarray,
        work_limit: float | None = None,
    ) -> ExecutionResult:
        """Execute ``sequence`` from the arm's current configuration (normally rest).

        Args:
            sequence: The steps.
            references: Reference-point positions of the episode.
            item: Body id of the item.
            fragile: Whether the item breaks on a hard impact.
            rest: The tool position at rest.
            work_limit: Stop once the work exceeds this (a planner's bound); ``None``: never.
        """
        self._item = item
        self._fragile = fragile
        self._held: tuple[np.ndarray, np.ndarray] | None = None
        self._closed = False
        self._tilt = 0.0
        self._work = 0.0
        self._events: list[str] = []
        self._t = 0.0
        self._ik_error = 0.0
        self._broken = False
        self._impact = 0.0
        self._limit = np.inf if work_limit is None else float(work_limit)
        self._over = False
        pos, orn = self.robot.tool()
        self._pos, self._orn = pos, orn
        self._rec_t = [0.0]
        self._rec_p = [pos]
        self._rec_g = [False]
        self._rec_q = [self.robot.q.copy()]
        self._rec_item = [self._item_pose()]
        collision_step = unreachable_step = None
        self._hit = ""
        self._hit_q: np.ndarray | None = None
        steps_run = 0
        step_ends: list[int] = []
        for index, step in enumerate(sequence):
            steps_run += 1
            try:
                self._step(step, references)
                step_ends.append(len(self._rec_t) - 1)
            except _Stop as stop:
                if str(stop) == "collision":
                    collision_step = index
                elif str(stop) == "unreachable":
                    unreachable_step = index
                break
        tool = self.robot.tool()[0]
        at_rest = self._held is None and float(np.linalg.norm(tool - rest)) < 0.02
        trajectory = Trajectory(
            np.asarray(self._rec_t),
            np.asarray(self._rec_p),
            np.asarray(self._rec_g, dtype=bool),
            references,
        )
        return ExecutionResult(
            trajectory=trajectory,
            joints=np.asarray(self._rec_q),
            item_poses=np.asarray(self._rec_item),
            work=float(self._work),
            collision=collision_step is not None,
            collision_step=collision_step,
            collision_link=self._hit,
            collision_joints=self._hit_q,
            unreachable_step=unreachable_step,
            ik_error=float(self._ik_error),
            steps_run=steps_run,
            step_ends=step_ends,
            held=self._held is not None,
            broken=self._broken,
            impact_speed=float(self._impact),
            at_rest=bool(at_rest),
            over_limit=self._over,
            events=self._events,
        )

    # ---------------------------------------------------------- primitives
    def _step(self, step: Step, references: Mapping[str, np.ndarray]) -> None:
        goal = np.asarray(references[step.reference], dtype=np.float64)
        g = self.layout
        travel = g.travel_height
        bearing = float(np.arctan2(goal[1], goal[0]))
        primitive = step.primitive
        if primitive == "retract" and self._held is not None:
            self._events.append(f"{step}: the hand opened with the item in it")
            self._release()
        elif primitive == "retract":
            self._closed = False
            self.robot.set(self.robot.q, FINGER_OPEN)
        if primitive in ("grasp", "retract"):
            tilt = 0.0
        elif primitive == "reach":
            tilt = TILT
        else:
            tilt = self._tilt  # the held item keeps its pose in the hand
        orn = self._orientation(bearing, tilt)
        self._tilt = tilt
        if primitive == "reach":
            axis = np.array(
                [np.cos(bearing) * np.sin(tilt), np.sin(bearing) * np.sin(tilt), -np.cos(tilt)]
            )
            pre = goal - 0.12 * axis
            # A leaning hand comes in low, as a person reaching forward does.
            low = pre[2] + REACH_ABOVE
            legs = [(np.array([pre[0], pre[1], low]), orn), (pre, orn), (goal, orn)]
            travel = min(travel, low)
        elif primitive == "drop":
            legs = [(np.array([goal[0], goal[1], travel]), orn)]
        elif primitive == "retract" and step.reference == "rest":
            legs = [(np.array([goal[0], goal[1], max(travel, goal[2])]), orn), (goal, orn)]
        else:
            target = goal + np.array([0.0, 0.0, 0.003 if primitive == "place" else 0.0])
            legs = [(np.array([goal[0], goal[1], travel]), orn), (target, orn)]
        if self._pos[2] < travel - 1e-6:
            self._move(np.array([self._pos[0], self._pos[1], travel]), self._orn)
        for k, (position, orientation) in enumerate(legs):
            # The travel at the travel height swings round the base, as an arm does.
            self._move(position, orientation, polar=k == 0)
        if primitive in ("grasp", "reach"):
            self._close(step)
        elif primitive in ("place", "drop"):
            if self._held is None:
                self._events.append(f"{step}: the hand was empty")
                self._closed = False
                self.robot.set(self.robot.q, FINGER_OPEN)
            else:
                self._release()

    def _orientation(self, bearing: float, tilt: float) -> np.ndarray:
        """The hand's quaternion at ``bearing``: of the two finger ways, the one turned least.

        Swinging round the base turns the hand with it; of the two ways the
        symmetric fingers can face, the one nearer the hand swung along
        keeps the wrist (joint 7) where it is.
        """
        here = float(np.arctan2(self._pos[1], self._pos[0]))
        half = 0.5 * float(np.angle(np.exp(1j * (bearing - here))))
        swing = np.array([0.0, 0.0, np.sin(half), np.cos(half)])
        swung = np.asarray(
            pybullet.multiplyTransforms([0, 0, 0], swing, [0, 0, 0], self._orn.tolist())[1]
        )
        best, best_dot = None, -1.0
        for flip in (False, True):
            q = tool_orientation(bearing, tilt, flip)
            dot = abs(float(np.dot(q, swung)))
            if dot > best_dot:
                best, best_dot = q, dot
        assert best is not None
        return best

    # ------------------------------------------------------------- motion
    def _move(self, position: np.ndarray, orientation: np.ndarray, polar: bool = False) -> None:
        """Move the tool to a pose, checking every configuration on the way.

        The path is a straight line, or with ``polar`` a line in (distance
        from the base axis, bearing, height), which swings round the base;
        the orientation is slerped.
        """
        start, start_orn = self._pos, self._orn
        r0, r1 = float(np.hypot(*start[:2])), float(np.hypot(*position[:2]))
        b0 = float(np.arctan2(start[1], start[0]))
        db = float(np.angle(np.exp(1j * (np.arctan2(position[1], position[0]) - b0))))
        polar = polar and min(r0, r1) > 0.05
        if polar:
            length = float(
                np.hypot(np.hypot(r1 - r0, 0.5 * (r0 + r1) * db), position[2] - start[2])
            )
        else:
            length = float(np.linalg.norm(position - start))
        angle = 2.0 * float(np.arccos(min(1.0, abs(float(np.dot(start_orn, orientation))))))
        n = max(int(np.ceil(length / self.spacing)), int(np.ceil(angle / 0.25)), 1)
        robot = self.robot
        for k in range(1, n + 1):
            s = k / n
            if polar:
                r, b = r0 + s * (r1 - r0), b0 + s * db
                z = start[2] + s * (position[2] - start[2])
                target = np.array([r * np.cos(b), r * np.sin(b), z])
            else:
                target = start + s * (position - start)
            if k == n:
                target = np.asarray(position, dtype=np.float64)
            orn = _slerp(start_orn, orientation, s)
            q_before = robot.q.copy()
            q, error = robot.solve(target, orn)
            self._ik_error = max(self._ik_error, error)
            if error > robot.ik_tolerance:
                robot.set(q_before)
                self._events.append(
                    f"out of reach: the tool stays {100 * error:.1f} cm from "
                    f"({target[0]:.3f}, {target[1]:.3f}, {target[2]:.3f})"
                )
                raise _Stop("unreachable")
            self._sweep(q_before, q)
            tool, tool_orn = robot.tool()
            step_length = float(np.linalg.norm(tool - self._pos))
            self._t += max(step_length / self.speed, 0.02)
            if self._held is not None:
                rise = tool[2] - self._pos[2]
                if rise > 0:
                    self._work += self.layout.item_mass * 9.81 * rise
            self._pos, self._orn = tool, tool_orn
            self._rec_t.append(self._t)
            self._rec_p.append(tool)
            self._rec_g.append(self._closed)
            self._rec_q.append(q.copy())
            self._rec_item.append(self._item_pose())
        self._pos, self._orn = robot.tool()

    def _sweep(self, q0: np.ndarray, q1: np.ndarray) -> None:
        """Check the joint path from ``q0`` to ``q1`` for contacts; add its work."""
        delta = q1 - q0
        self._work += float(JOINT_WEIGHTS @ np.abs(delta))
        if self._work > self._limit:
            self._over = True
            raise _Stop("over the work limit")
        m = max(int(np.ceil(float(np.abs(delta).max()) / self.joint_step)), 1)
        for k in range(1, m + 1):
            self.robot.set(q0 + (k / m) * delta)
            self._check()

    def _check(self) -> None:
        """Raise :class:`_Stop` if the arm or the held item touches something it must not."""
        cid = self.sim.id
        if self._held is not None:
            self._carry()
        pybullet.performCollisionDetection(physicsClientId=cid)
        robot = self.robot.uid
        table = self.obstacles.get("table")
        for c in pybullet.getContactPoints(bodyA=robot, physicsClientId=cid):
            if c[8] >= 0.0:
                continue
            body, link = c[2], c[3]
            if body == table and link < 0:
                continue  # the base stands on the table
            if body == self._item:
                if self._held is not None:
                    continue  # the fingers hold it
                what = "the item"
            elif body in self._names:
                what = self._names[body]
            else:
                continue
            self._hit = f"{self.robot.link_name(link)} hit {what}"
            self._hit_q = self.robot.q.copy()
            raise _Stop("collision")
        if self._held is not None:
            for c in pybullet.getContactPoints(bodyA=self._item, physicsClientId=cid):
                if c[8] < 0.0 and c[2] in self._names:
                    self._hit = f"the held item hit {self._names[c[2]]}"
                    self._hit_q = self.robot.q.copy()
                    raise _Stop("collision")

    def _carry(self) -> None:
        """Put the held item where the tool holds it."""
        assert self._held is not None
        cid = self.sim.id
        tool, orn = self.robot.tool()
        pos, q = pybullet.multiplyTransforms(
            tool.tolist(), orn.tolist(), *(v.tolist() for v in self._held), physicsClientId=cid
        )
        pybullet.resetBasePositionAndOrientation(self._item, pos, q, physicsClientId=cid)

    def _item_pose(self) -> np.ndarray:
        pos, orn = pybullet.getBasePositionAndOrientation(self._item, physicsClientId=self.sim.id)
        return np.array([*pos, *orn])

    # ---------------------------------------------------------- the hand
    def _close(self, step: Step) -> None:
        cid = self.sim.id
        self._closed = True
        if self._held is not None:
            self._events.append(f"{step}: the hand was full")
            return
        tool, orn = self.robot.tool()
        pos, q = pybullet.getBasePositionAndOrientation(self._item, physicsClientId=cid)
        inv_pos, inv_orn = pybullet.invertTransform(tool.tolist(), orn.tolist())
        rel_pos, rel_orn = pybullet.multiplyTransforms(inv_pos, inv_orn, pos, q)
        if np.abs(rel_pos).max() <= self.grasp_reach:
            self._held = (np.asarray(rel_pos), np.asarray(rel_orn))
            self.robot.set(self.robot.q, 0.5 * self.layout.item_size)
        else:
            self._events.append(f"{step}: the hand closed on nothing")
            self.robot.set(self.robot.q, 0.0)
        self._rec_t.append(self._t + 0.3)
        self._t += 0.3
        self._rec_p.append(tool)
        self._rec_g.append(True)
        self._rec_q.append(self.robot.q.copy())
        self._rec_item.append(self._item_pose())

    def _release(self) -> None:
        """Open the hand: the item is let go and physics runs until it rests."""
        self._held = None
        self._closed = False
        self.robot.set(self.robot.q, FINGER_OPEN)
        self._settle()
        self._t += 0.3
        self._rec_t.append(self._t)
        self._rec_p.append(self.robot.tool()[0])
        self._rec_g.append(False)
        self._rec_q.append(self.robot.q.copy())
        self._rec_item.append(self._item_pose())

    def _settle(self) -> None:
        """Step physics with the arm held until the item rests; note its first hit's speed."""
        cid = self.sim.id
        item = self._item
        self.robot.hold()
        pybullet.resetBaseVelocity(item, [0, 0, 0], [0, 0, 0], physicsClientId=cid)
        n = round(self.settle_time / self.sim.time_step)
        touching = False
        still = 0
        speed_before = 0.0
        for _ in range(n):
            pybullet.stepSimulation(physicsClientId=cid)
            lin, ang = pybullet.getBaseVelocity(item, physicsClientId=cid)
            speed = float(np.linalg.norm(lin))
            now = bool(pybullet.getContactPoints(bodyA=item, physicsClientId=cid))
            if now and not touching:
                self._impact = max(self._impact, speed_before)
            touching = now
            speed_before = speed
            still = still + 1 if speed < 0.005 and float(np.linalg.norm(ang)) < 0.05 else 0
            if still >= 12:
                break
        if self._fragile and self._impact > self.layout.break_speed:
            self._broken = True
            self._events.append(f"the fragile item hit at {self._impact:.2f} m/s and broke")
        # The arm is a kinematic thing again: exactly where it was commanded.
        self.robot.set(self.robot.q, self.robot.fingers)


def _slerp(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    """Spherical interpolation between unit quaternions ``a`` and ``b``."""
    dot = float(np.dot(a, b))
    if dot < 0.0:
        b, dot = -b, -dot
    if dot > 0.9995:
        out = a + s * (b - a)
        return out / np.linalg.norm(out)
    theta = np.arccos(dot)
    return (np.sin((1 - s) * theta) * a + np.sin(s * theta) * b) / np.sin(theta)
