"""The robot: a floating hand that executes sequences of primitives.

For every step of a sequence the :class:`Executor` describes the scene to a
motion model (:class:`ilrl.motion.MotionModel`), receives a hand trajectory
and makes the hand follow it physically:

- The hand is a small dynamic cube held by a ``JOINT_FIXED`` constraint to
  the world whose pivot is moved every physics step (``changeConstraint``,
  with a maximum force), so the hand is stopped by what it hits. The hand's
  collision filter lets it touch only the obstacle (it never pushes boxes
  with its body: it holds them). It is drawn as a dark two-finger gripper
  round that cube, a picture only: its collision shape is the cube.
- The trajectory, sampled at whatever rate the model uses, is resampled at
  the physics rate by cubic Hermite (Catmull-Rom) interpolation, so the
  commanded velocity is continuous and a coarse model does not jolt the
  boxes.
- When the commanded gripper closes, the box whose centre is nearest the
  hand within ``grasp_reach`` is attached with a fixed constraint in its
  current relative pose; with no box in reach the grasp closes on nothing.
  When the gripper opens, the box is released. Boxes stacked on the grasped
  one are not attached: they ride on friction, and tip when the motion
  accelerates them too hard.
- Every physics step the work ``W`` (paper eq. 6) is accumulated from the
  boxes' simulated linear velocities, and the obstacle's contact points are
  read. The first contact of the hand or a box with the obstacle is a
  collision: the robot stops there (the rest of the sequence is not run) and
  the episode earns -1.
- After the last step the hand holds still for ``settle_time`` so that an
  unstable stack falls before the outcome is judged.

Senseless but well-formed sequences run as what they are: a displace with an
empty hand only moves the hand, a grasp with nothing in reach closes on air.
Every such event is recorded in the ``events`` of the :class:`ExecutionResult`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pybullet

from ilrl.actions import ActionSequence, Step
from ilrl.motion import MotionModel, Scene, Trajectory
from ilrl.tasks.tabletop.bullet import BulletSim
from ilrl.tasks.tabletop.task import TaskConfig

__all__ = ["COLLISION_GROUPS", "ExecutionResult", "Executor", "resample"]

#: Collision filter groups: the hand only touches the obstacle.
COLLISION_GROUPS = {"box": 1, "hand": 2, "obstacle": 4, "table": 8}
_MASKS = {
    "box": 1 | 4 | 8,
    "hand": 4,
    "obstacle": 1 | 2,
    "table": 1,
}


def resample(trajectory: Trajectory, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Hand targets and gripper commands of ``trajectory`` every ``dt`` seconds.

    Positions are interpolated with a cubic Hermite spline whose tangents are
    central differences (Catmull-Rom on a non-uniform grid), so velocity is
    continuous; the gripper holds the value of the latest sample.

    Returns:
        ``(points, gripper)``: ``n x 3`` targets at ``t0 + dt, t0 + 2 dt, ...``
        up to and including the trajectory's end, and ``n`` booleans.
    """
    t = trajectory.t - trajectory.t[0]
    p = trajectory.hand
    if len(t) == 1:
        return p.copy(), trajectory.gripper.copy()
    n = max(int(np.ceil(t[-1] / dt - 1e-9)), 1)
    tau = np.minimum(np.arange(1, n + 1) * dt, t[-1])
    tangents = np.empty_like(p)
    tangents[1:-1] = (p[2:] - p[:-2]) / (t[2:] - t[:-2])[:, None]
    tangents[0] = (p[1] - p[0]) / (t[1] - t[0])
    tangents[-1] = (p[-1] - p[-2]) / (t[-1] - t[-2])
    # A trajectory that rests at its ends (zero-length first/last intervals
    # are impossible, t is strictly increasing) should start and end at rest.
    if np.allclose(p[0], p[1]):
        tangents[0] = 0.0
    if np.allclose(p[-1], p[-2]):
        tangents[-1] = 0.0
    i = np.clip(np.searchsorted(t, tau, side="right") - 1, 0, len(t) - 2)
    h = (t[i + 1] - t[i])[:, None]
    s = ((tau - t[i])[:, None]) / h
    s2, s3 = s * s, s * s * s
    points = (
        (2 * s3 - 3 * s2 + 1) * p[i]
        + (s3 - 2 * s2 + s) * h * tangents[i]
        + (-2 * s3 + 3 * s2) * p[i + 1]
        + (s3 - s2) * h * tangents[i + 1]
    )
    g_index = np.clip(np.searchsorted(t, tau + 1e-9, side="right") - 1, 0, len(t) - 1)
    return points, trajectory.gripper[g_index]


@dataclass
class ExecutionResult:
    """What happened while a sequence ran.

    Args:
        trajectory: The executed hand trajectory (actual hand positions and
            the commanded gripper state), with the scene's reference points.
        work: ``W`` of paper eq. (6) in joules.
        collision: Whether the hand or a box touched the obstacle.
        collision_step: Index of the step during which it happened, else ``None``.
        steps_run: How many steps were (at least partly) executed.
        held: Indices of the boxes attached to the hand at the end.
        events: Human-readable notes (failed grasps, empty-hand moves, ...).
    """

    trajectory: Trajectory
    work: float
    collision: bool
    collision_step: int | None
    steps_run: int
    held: set[int] = field(default_factory=set)
    events: list[str] = field(default_factory=list)


class Executor:
    """A floating hand in a :class:`BulletSim` that executes action sequences.

    Args:
        sim: The simulation; the hand is added to it as body ``"hand"``.
        config: The task geometry (box size and mass, heights, workspace).
        hand_force: Maximum force (N) of the constraint that moves the hand.
        grasp_force: Maximum force (N) of the constraint holding a grasped box.
        grasp_reach: Largest (horizontal, vertical) offset (m) between the
            hand and a box centre at which a closing gripper catches the box.
        settle_time: Seconds the hand holds still after the last step.
        max_step_time: Longest trajectory (s) run for one step; longer ones
            are cut (and the cut is noted in the events) so nothing hangs.
        record_every: Record the hand every this many physics steps.
    """

    def __init__(
        self,
        sim: BulletSim,
        config: TaskConfig,
        hand_force: float = 200.0,
        grasp_force: float = 100.0,
        grasp_reach: tuple[float, float] | None = None,
        settle_time: float = 0.3,
        max_step_time: float = 20.0,
        record_every: int = 4,
    ) -> None:
        self.sim = sim
        self.config = config
        self.hand_force = float(hand_force)
        self.grasp_force = float(grasp_force)
        half = 0.5 * config.box_size
        self.grasp_reach = grasp_reach if grasp_reach is not None else (0.8 * half, 0.8 * half)
        self.settle_time = float(settle_time)
        self.max_step_time = float(max_step_time)
        self.record_every = max(int(record_every), 1)
        self.hand_half_size = 0.015
        self.erp = 0.9
        self._pivot = [0.0, 0.0, 1.0]
        self.build()

    def build(self) -> None:
        """Add the hand to the simulation (again after ``BulletSim.reset``)."""
        self._grasp_cid: int | None = None
        self._grasped: int | None = None
        self._closed = False
        self.hand = self.sim.add_box(
            "hand",
            half_extents=(self.hand_half_size,) * 3,
            position=(0.0, 0.0, 1.0),
            mass=0.5,
            visual_shape=self._gripper_shape(),
        )
        set_filter(self.sim, self.hand, "hand")
        self._hand_cid: int | None = None
        self.reset_hand((0.0, 0.0, 1.0))

    def _gripper_shape(self) -> int:
        """A dark two-finger gripper around the hand's point, to show in place of its cube.

        Only the picture changes: the hand's collision shape and mass stay
        the small cube's. The fingers straddle a box whose centre is at the
        hand's point (where a grasp holds it), the palm and the wrist sit above.
        """
        half = 0.5 * self.config.box_size
        finger = (0.004, 0.007, 0.9 * half)
        palm = (half + 2 * finger[0] + 0.003, 0.009, 0.005)
        wrist = (0.007, 0.007, 0.04)
        top = half + palm[2]
        dark, grey = [0.12, 0.13, 0.16, 1.0], [0.38, 0.4, 0.45, 1.0]
        return self.sim.client.createVisualShapeArray(
            shapeTypes=[pybullet.GEOM_BOX] * 4,
            halfExtents=[finger, finger, palm, wrist],
            visualFramePositions=[
                [-(half + finger[0] + 0.002), 0.0, -0.1 * half],
                [half + finger[0] + 0.002, 0.0, -0.1 * half],
                [0.0, 0.0, top],
                [0.0, 0.0, top + palm[2] + wrist[2]],
            ],
            rgbaColors=[grey, grey, dark, dark],
        )

    # ----------------------------------------------------------- the hand
    def hand_position(self) -> np.ndarray:
        """The hand's current position."""
        pos, _ = self.sim.client.getBasePositionAndOrientation(self.hand)
        return np.array(pos)

    def reset_hand(self, position: Sequence[float]) -> None:
        """Release any box and teleport the hand to ``position``, holding it there.

        The constraint that moves the hand is created anew, so no solver state
        (warm-starting impulses) carries over from before.
        """
        self.release()
        self._closed = False
        position = [float(x) for x in position]
        p = self.sim.client
        if self._hand_cid is not None:
            p.removeConstraint(self._hand_cid)
        self.sim.set_pose("hand", position)
        self._hand_cid = p.createConstraint(
            self.hand, -1, -1, -1, pybullet.JOINT_FIXED, [0, 0, 0], [0, 0, 0], position
        )
        p.changeConstraint(self._hand_cid, maxForce=self.hand_force, erp=self.erp)
        self._pivot = position

    def release(self) -> None:
        """Open the gripper: detach the grasped box, if any."""
        if self._grasp_cid is not None:
            self.sim.client.removeConstraint(self._grasp_cid)
        self._grasp_cid = None
        self._grasped = None

    def snapshot(self) -> dict[str, Any]:
        """The hand's bookkeeping (pivot, gripper, grasp), for :meth:`restore`."""
        grasp = None
        if self._grasp_cid is not None:
            info = self.sim.client.getConstraintInfo(self._grasp_cid)
            # (parent frame position, parent frame orientation) of the fixed joint.
            grasp = (self._grasped, info[6], info[8])
        return {"pivot": [float(x) for x in self._pivot], "closed": self._closed, "grasp": grasp}

    def restore(self, snapshot: dict[str, Any], boxes: Sequence[int]) -> None:
        """Re-create the hand's constraints as :meth:`snapshot` saw them.

        Call it right after the bodies were put back where they were when the
        snapshot was taken.
        """
        hand_pos = self.hand_position()
        self.reset_hand(hand_pos)
        p = self.sim.client
        p.changeConstraint(
            self._hand_cid, jointChildPivot=snapshot["pivot"], maxForce=self.hand_force
        )
        self._pivot = list(snapshot["pivot"])
        self._closed = snapshot["closed"]
        if snapshot["grasp"] is not None:
            index, rel_pos, rel_orn = snapshot["grasp"]
            self._attach(boxes, index, rel_pos, rel_orn)

    def _try_grasp(self, boxes: Sequence[int]) -> int | None:
        """Attach the box nearest the hand within reach; returns its index or ``None``."""
        p = self.sim.client
        hand = self.hand_position()
        best, best_d = None, np.inf
        for index, uid in enumerate(boxes):
            pos, _ = p.getBasePositionAndOrientation(uid)
            d = np.asarray(pos) - hand
            if np.hypot(d[0], d[1]) <= self.grasp_reach[0] and abs(d[2]) <= self.grasp_reach[1]:
                dist = float(np.linalg.norm(d))
                if dist < best_d:
                    best, best_d = index, dist
        if best is None:
            return None
        uid = boxes[best]
        hand_pos, hand_orn = p.getBasePositionAndOrientation(self.hand)
        box_pos, box_orn = p.getBasePositionAndOrientation(uid)
        inv_pos, inv_orn = p.invertTransform(hand_pos, hand_orn)
        rel_pos, rel_orn = p.multiplyTransforms(inv_pos, inv_orn, box_pos, box_orn)
        self._attach(boxes, best, rel_pos, rel_orn)
        return best

    def _attach(
        self, boxes: Sequence[int], index: int, rel_pos: Sequence[float], rel_orn: Sequence[float]
    ) -> None:
        p = self.sim.client
        uid = boxes[index]
        self._grasp_cid = p.createConstraint(
            self.hand,
            -1,
            uid,
            -1,
            pybullet.JOINT_FIXED,
            [0, 0, 0],
            rel_pos,
            [0, 0, 0],
            parentFrameOrientation=rel_orn,
        )
        p.changeConstraint(self._grasp_cid, maxForce=self.grasp_force)
        self._grasped = index

    def holding(self, boxes: Sequence[int]) -> int:
        """Boxes moving with the hand: the grasped one and those stacked on it."""
        if self._grasped is None:
            return 0
        p = self.sim.client
        positions = np.array([p.getBasePositionAndOrientation(uid)[0] for uid in boxes])
        w = self.config.box_size
        base = positions[self._grasped]
        on_top = (np.hypot(*(positions[:, :2] - base[:2]).T) < 0.5 * w) & (
            positions[:, 2] > base[2] + 0.5 * w
        )
        return 1 + int(on_top.sum())

    # ------------------------------------------------------------ running
    def run(
        self,
        sequence: ActionSequence,
        motion_model: MotionModel,
        references: dict[str, np.ndarray],
        boxes: Sequence[int],
        obstacle: int,
        rng: np.random.Generator,
        on_step: Callable[[int, Step], None] | None = None,
        on_tick: Callable[[int, float], None] | None = None,
    ) -> ExecutionResult:
        """Execute ``sequence`` from the current world state.

        Args:
            sequence: The steps to run.
            motion_model: Turns each step into a hand trajectory.
            references: Reference-point positions of the episode.
            boxes: Body ids of the task's boxes, bottom of the stack first.
            obstacle: Body id of the obstacle.
            rng: Passed to the motion model.
            on_step: Called before each step with its index and the step.
            on_tick: Called after every physics step with the index of the
                step it belongs to (``len(sequence)`` while the hand settles)
                and the simulated time in s; it must not change the world
                (rendering a frame is what it is for).

        Returns:
            The :class:`ExecutionResult`.
        """
        sim = self.sim
        cid = sim.id
        dt = sim.time_step
        c = self.config
        change = pybullet.changeConstraint
        step_sim = pybullet.stepSimulation
        velocity = pybullet.getBaseVelocity
        contacts = pybullet.getContactPoints
        hand_pose = pybullet.getBasePositionAndOrientation
        half_mass = 0.5 * c.box_mass
        lo = np.array([*(np.asarray(c.workspace_origin) - 0.5), c.table_height - 0.05])
        hi = np.array([*(np.asarray(c.workspace_origin) + c.workspace_size + 0.5), 1.5])

        energy = 0.0
        for uid in boxes:
            v = velocity(uid, physicsClientId=cid)[0]
            energy += half_mass * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        work = 0.0
        events: list[str] = []
        rec_t: list[float] = []
        rec_p: list[tuple[float, float, float]] = []
        rec_g: list[bool] = []
        clock = 0
        collision_step: int | None = None
        steps_run = 0
        last_target = self.hand_position()

        def record() -> None:
            rec_t.append(clock * dt)
            rec_p.append(hand_pose(self.hand, physicsClientId=cid)[0])
            rec_g.append(self._closed)

        record()
        plan: list[tuple[int, Step | None]] = [(i, s) for i, s in enumerate(sequence)]
        plan.append((len(sequence), None))  # the settling phase
        for index, step in plan:
            if step is not None:
                if on_step is not None:
                    on_step(index, step)
                steps_run += 1
                scene = Scene(
                    hand=self.hand_position(),
                    references=references,
                    table_height=c.table_height,
                    clearance_height=c.clearance_height,
                    holding=self.holding(boxes),
                )
                if step.primitive in ("displace", "push") and scene.holding == 0:
                    events.append(f"step {index} ({step}): the hand holds nothing; it only moves")
                trajectory = motion_model.generate(step, scene, rng)
                offset = float(np.linalg.norm(trajectory.hand[0] - scene.hand))
                if offset > 0.01:
                    # Followed as given: the hand jumps towards the first sample.
                    events.append(
                        f"step {index} ({step}): the trajectory starts {100 * offset:.1f} cm "
                        f"away from the hand"
                    )
                if trajectory.duration > self.max_step_time:
                    events.append(
                        f"step {index} ({step}): trajectory of {trajectory.duration:.1f} s cut "
                        f"to {self.max_step_time:.1f} s"
                    )
                    keep = trajectory.t - trajectory.t[0] <= self.max_step_time
                    trajectory = Trajectory(
                        trajectory.t[keep], trajectory.hand[keep], trajectory.gripper[keep]
                    )
                targets, gripper = resample(trajectory, dt)
                targets = np.clip(targets, lo, hi)
            else:
                n_settle = max(round(self.settle_time / dt), 1)
                targets = np.repeat(last_target[None, :], n_settle, axis=0)
                gripper = np.full(n_settle, self._closed)
            for k in range(len(targets)):
                closed = bool(gripper[k])
                if closed != self._closed:
                    self._closed = closed
                    if closed:
                        if self._try_grasp(boxes) is None and step is not None:
                            events.append(f"step {index} ({step}): the gripper closed on nothing")
                    else:
                        self.release()
                target = targets[k]
                self._pivot = target
                change(
                    self._hand_cid,
                    jointChildPivot=target.tolist(),
                    maxForce=self.hand_force,
                    physicsClientId=cid,
                )
                step_sim(physicsClientId=cid)
                clock += 1
                if on_tick is not None:
                    on_tick(index, clock * dt)
                e = 0.0
                for uid in boxes:
                    v = velocity(uid, physicsClientId=cid)[0]
                    e += v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
                e *= half_mass
                work += abs(e - energy)
                energy = e
                if clock % self.record_every == 0:
                    record()
                if contacts(bodyA=obstacle, physicsClientId=cid):
                    collision_step = index if step is not None else len(sequence) - 1
                    break
            last_target = targets[-1] if len(targets) else last_target
            if collision_step is not None:
                what = f"step {collision_step} ({sequence[collision_step]})"
                events.append(f"{what}: collision with the obstacle; the robot stopped")
                break
        if clock % self.record_every != 0:
            record()
        trajectory = Trajectory(
            np.asarray(rec_t), np.asarray(rec_p), np.asarray(rec_g, dtype=bool), references
        )
        held = {self._grasped} if self._grasped is not None else set()
        return ExecutionResult(
            trajectory=trajectory,
            work=float(work),
            collision=collision_step is not None,
            collision_step=collision_step,
            steps_run=steps_run,
            held=held,
            events=events,
        )


def set_filter(sim: BulletSim, uid: int, kind: str) -> None:
    """Put body ``uid`` into collision group ``kind`` (see :data:`COLLISION_GROUPS`)."""
    sim.client.setCollisionFilterGroupMask(uid, -1, COLLISION_GROUPS[kind], _MASKS[kind])
