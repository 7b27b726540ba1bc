"""The Franka Panda: its joints, their limits, inverse kinematics and its contacts.

:class:`Panda` wraps the arm of ``pybullet_data`` in a :class:`~ilrl.tasks.panda.sim.PandaSim`.
Joint positions are *set* (``resetJointState``), not driven: a primitive's
path is a sequence of joint configurations from PyBullet's
``calculateInverseKinematics`` (with the joint limits as its null-space
bounds), and every configuration along it is checked for contacts. Physics
runs only where something must fall or settle (:mod:`~ilrl.tasks.panda.executor`),
with the arm held by its position motors.

The tool frame is ``panda_grasptarget`` (link 11), between the fingertips:
its ``z`` axis is the approach direction and its ``y`` axis the fingers'
closing axis.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pybullet

from ilrl.tasks.panda.sim import PandaSim

__all__ = ["ARM_JOINTS", "FINGER_JOINTS", "REST_JOINTS", "TOOL_LINK", "Panda", "tool_orientation"]

#: The seven arm joints, and the two finger joints.
ARM_JOINTS: tuple[int, ...] = (0, 1, 2, 3, 4, 5, 6)
FINGER_JOINTS: tuple[int, ...] = (9, 10)
#: The tool frame's link, between the fingertips.
TOOL_LINK = 11
#: The arm's resting configuration (rad): the hand above the table, pointing down.
REST_JOINTS: tuple[float, ...] = (0.0, -1.0, 0.0, -2.55, 0.0, 1.55, 0.785)
#: The fingers' travel (m per finger).
FINGER_OPEN = 0.04


def tool_orientation(bearing: float, tilt: float, flip: bool = False) -> np.ndarray:
    """The tool's quaternion (x, y, z, w) for a hand that leans ``tilt`` rad away from the base.

    Args:
        bearing: Direction (rad, about ``z`` from ``+x``) the hand faces.
        tilt: 0 for a vertical hand; positive leans the approach axis away
            from the base, along ``bearing``.
        flip: Turn the hand half a turn about its approach axis (the fingers
            are symmetric, so both ways grip the same).
    """
    u = np.array([np.cos(bearing), np.sin(bearing), 0.0])
    t = np.array([-np.sin(bearing), np.cos(bearing), 0.0])
    z = np.cos(tilt) * np.array([0.0, 0.0, -1.0]) + np.sin(tilt) * u
    y = -t if flip else t
    x = np.cross(y, z)
    R = np.column_stack([x, y, z])
    return _quaternion(R)


def _quaternion(R: np.ndarray) -> np.ndarray:
    """The unit quaternion (x, y, z, w) of a rotation matrix."""
    trace = float(np.trace(R))
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = [0.0, 0.0, 0.0, 0.0]
        q[i] = 0.25 * s
        q[j] = (R[j, i] + R[i, j]) / s
        q[k] = (R[k, i] + R[i, k]) / s
        q[3] = (R[k, j] - R[j, k]) / s
    out = np.asarray(q, dtype=np.float64)
    return out / np.linalg.norm(out)


class Panda:
    """The arm in a :class:`PandaSim`: set joints, solve IK, read the tool, list contacts.

    Args:
        sim: The simulation; the arm is loaded into it.
        ik_iterations: Iterations of one ``calculateInverseKinematics`` call.
        ik_tolerance: Largest tool position error (m) of a reachable target.
    """

    def __init__(self, sim: PandaSim, ik_iterations: int = 40, ik_tolerance: float = 0.01) -> None:
        self.sim = sim
        self.uid = sim.load_panda()
        p = sim.client
        info = [p.getJointInfo(self.uid, j) for j in ARM_JOINTS]
        self.lower = np.array([i[8] for i in info])
        self.upper = np.array([i[9] for i in info])
        self.ik_iterations = int(ik_iterations)
        self.ik_tolerance = float(ik_tolerance)
        # The null-space IK works on every movable joint, fingers included.
        self._ik_lower = [*self.lower, 0.0, 0.0]
        self._ik_upper = [*self.upper, FINGER_OPEN, FINGER_OPEN]
        self._ik_range = [h - lo for lo, h in zip(self._ik_lower, self._ik_upper, strict=True)]
        self._ik_rest = [*REST_JOINTS, FINGER_OPEN, FINGER_OPEN]
        for j in range(p.getNumJoints(self.uid)):
            p.changeDynamics(self.uid, j, lateralFriction=1.0)
        self.q = np.array(REST_JOINTS, dtype=np.float64)
        self.fingers = FINGER_OPEN
        self.set(self.q, self.fingers)

    # ---------------------------------------------------------------- state
    def set(self, q: Sequence[float], fingers: float | None = None) -> None:
        """Put the arm in configuration ``q`` (7 rad), the fingers at ``fingers`` (m each)."""
        cid, uid = self.sim.id, self.uid
        reset = pybullet.resetJointState
        for j, v in zip(ARM_JOINTS, q, strict=True):
            reset(uid, j, float(v), physicsClientId=cid)
        if fingers is not None:
            self.fingers = float(fingers)
            for j in FINGER_JOINTS:
                reset(uid, j, self.fingers, physicsClientId=cid)
        self.q = np.asarray(q, dtype=np.float64).copy()

    def tool(self) -> tuple[np.ndarray, np.ndarray]:
        """The tool frame's position ``(3,)`` and quaternion ``(4,)`` where the arm is now."""
        state = pybullet.getLinkState(
            self.uid, TOOL_LINK, computeForwardKinematics=True, physicsClientId=self.sim.id
        )
        return np.array(state[4]), np.array(state[5])

    def rest_tool(self) -> np.ndarray:
        """Where the tool is in :data:`REST_JOINTS` (the ``rest`` reference point)."""
        q, f = self.q.copy(), self.fingers
        self.set(REST_JOINTS)
        position, _ = self.tool()
        self.set(q, f)
        return position

    # ------------------------------------------------------------------- IK
    def solve(
        self, position: Sequence[float], orientation: Sequence[float]
    ) -> tuple[np.ndarray, float]:
        """Joint angles that put the tool at a pose, from the current configuration.

        PyBullet's damped least-squares IK with the joint limits as
        null-space bounds; the result is clipped to the limits and checked by
        forward kinematics. The arm is left in the solution.

        Returns:
            ``(q, error)``: the 7 joint angles and the distance (m) between
            the tool and ``position`` there (above :attr:`ik_tolerance`: out
            of reach).
        """
        target = np.asarray(position, dtype=np.float64)
        q = pybullet.calculateInverseKinematics(
            self.uid,
            TOOL_LINK,
            target.tolist(),
            list(orientation),
            lowerLimits=self._ik_lower,
            upperLimits=self._ik_upper,
            jointRanges=self._ik_range,
            restPoses=[*self.q, self.fingers, self.fingers],
            maxNumIterations=self.ik_iterations,
            residualThreshold=1e-5,
            physicsClientId=self.sim.id,
        )
        q = np.clip(np.asarray(q[:7]), self.lower, self.upper)
        self.set(q)
        error = float(np.linalg.norm(self.tool()[0] - target))
        if error > 0.3 * self.ik_tolerance:
            # One more round from where the first ended: IK converges in steps.
            q2 = pybullet.calculateInverseKinematics(
                self.uid,
                TOOL_LINK,
                target.tolist(),
                list(orientation),
                lowerLimits=self._ik_lower,
                upperLimits=self._ik_upper,
                jointRanges=self._ik_range,
                restPoses=[*q, self.fingers, self.fingers],
                maxNumIterations=4 * self.ik_iterations,
                residualThreshold=1e-5,
                physicsClientId=self.sim.id,
            )
            q2 = np.clip(np.asarray(q2[:7]), self.lower, self.upper)
            self.set(q2)
            error2 = float(np.linalg.norm(self.tool()[0] - target))
            if error2 < error:
                q, error = q2, error2
            else:
                self.set(q)
        if error > self.ik_tolerance:
            # Stuck in a poor branch: a few rounds from the resting configuration.
            here = self.q.copy()
            self.set(REST_JOINTS)
            q3, error3 = self._rounds(target, orientation, 3)
            if error3 < error:
                q, error = q3, error3
                self.set(q)
            else:
                self.set(here)
        return q, error

    def _rounds(
        self, target: np.ndarray, orientation: Sequence[float], rounds: int
    ) -> tuple[np.ndarray, float]:
        """IK in up to ``rounds`` rounds from the current configuration, toward rest."""
        best_q, best = self.q.copy(), np.inf
        for _ in range(rounds):
            q = pybullet.calculateInverseKinematics(
                self.uid,
                TOOL_LINK,
                target.tolist(),
                list(orientation),
                lowerLimits=self._ik_lower,
                upperLimits=self._ik_upper,
                jointRanges=self._ik_range,
                restPoses=self._ik_rest,
                maxNumIterations=4 * self.ik_iterations,
                residualThreshold=1e-5,
                physicsClientId=self.sim.id,
            )
            q = np.clip(np.asarray(q[:7]), self.lower, self.upper)
            self.set(q)
            error = float(np.linalg.norm(self.tool()[0] - target))
            if error < best:
                best_q, best = q, error
            if best <= 0.3 * self.ik_tolerance:
                break
        return best_q, best

    # ------------------------------------------------------------- contacts
    def contacts(self, others: Sequence[int]) -> list[tuple[int, int]]:
        """``(link, body)`` of every arm link that touches (penetrates) one of ``others``.

        Call :meth:`PandaSim` ``performCollisionDetection`` first (the
        executor does, once per configuration).
        """
        out = []
        cid = self.sim.id
        for body in others:
            for c in pybullet.getContactPoints(self.uid, body, physicsClientId=cid):
                if c[8] < 0.0:
                    out.append((int(c[3]), int(body)))
        return out

    def hold(self) -> None:
        """Hold the arm and the fingers where they are with the position motors (for physics)."""
        joints = [*ARM_JOINTS, *FINGER_JOINTS]
        targets = [*self.q, self.fingers, self.fingers]
        pybullet.setJointMotorControlArray(
            self.uid,
            joints,
            pybullet.POSITION_CONTROL,
            targetPositions=targets,
            targetVelocities=[0.0] * len(joints),
            forces=[500.0] * 7 + [40.0, 40.0],
            physicsClientId=self.sim.id,
        )

    def link_name(self, link: int) -> str:
        """The URDF name of a link (``-1``: the base)."""
        if link < 0:
            return "panda_link0"
        return pybullet.getJointInfo(self.uid, link, physicsClientId=self.sim.id)[12].decode()
