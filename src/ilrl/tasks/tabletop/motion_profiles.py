r"""The default motion model: scripted minimum-jerk primitives.

:class:`ScriptedMotion` implements :class:`ilrl.motion.MotionModel` by
chaining straight minimum-jerk segments between waypoints. Every segment's
duration follows from its length ``D`` so that its peak acceleration is the
model's ``peak_acceleration`` ``a``: a minimum-jerk segment of duration ``T``
peaks at ``(10 / sqrt 3) D / T^2``, hence ``T = sqrt((10 / sqrt 3) D / a)``.
The default ``a = 0.9 g`` lies between the tipping thresholds of the task
(about ``g / 2`` for two boxes riding on the grasped one, ``g`` for one), so
the physics, not a rule, makes three-box moves collapse. Measured in the
default scene (20 to 100 random tasks per point): three-box stacks carried
or pushed in one go survive more and more often below about 0.65 g and
always at 0.45 g; two-box stacks arrive intact up to 1.0 g and tip or slide
off from about 1.1 g.

The primitives (``z_travel`` is the scene's clearance height plus half a
box, so that a carried box's bottom clears the obstacle):

- ``grasp``: rise to ``z_travel`` (if below), move above the reference,
  descend onto it, close the gripper and dwell.
- ``displace``: lift to ``z_travel``, carry horizontally above the reference,
  lower onto it, open and dwell. Lift, carry and lowering make a rectangular
  arc over the obstacle.
- ``push``: slide straight from the hand to the reference (no lifting), open
  and dwell.
- ``retract``: open, rise to ``z_travel`` (if below) and move to the
  reference (normally ``rest``), descending onto it if it lies lower.

``displace`` and ``push`` keep the gripper closed only if the scene says the
hand holds something; with an empty hand they are plain moves.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from ilrl.actions import Step
from ilrl.motion import Scene, Trajectory

__all__ = ["MIN_JERK_PEAK", "ScriptedMotion", "min_jerk"]

#: Peak acceleration of a unit minimum-jerk segment of unit duration: 10 / sqrt(3).
MIN_JERK_PEAK = 10.0 / np.sqrt(3.0)

GRAVITY = 9.81


def min_jerk(tau: np.ndarray) -> np.ndarray:
    """The minimum-jerk profile ``10 tau^3 - 15 tau^4 + 6 tau^5`` on [0, 1]."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10.0 + tau * (-15.0 + 6.0 * tau))


@dataclass(frozen=True)
class ScriptedMotion:
    """Minimum-jerk primitives with a fixed peak acceleration.

    Args:
        peak_acceleration: Peak acceleration of every segment (m/s²).
        sample_rate: Samples per second of the generated trajectories.
        dwell: Seconds the hand holds still while the gripper closes or opens.
        travel_margin: Extra height (m) above ``clearance_height + box/2``.
    """

    peak_acceleration: float = 0.9 * GRAVITY
    sample_rate: float = 60.0
    dwell: float = 0.1
    travel_margin: float = 0.0

    def __post_init__(self) -> None:
        for name in ("peak_acceleration", "sample_rate"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if self.dwell < 0:
            raise ValueError(f"dwell must be >= 0, got {self.dwell!r}")

    def duration(self, distance: float) -> float:
        """Duration (s) of a minimum-jerk segment of ``distance`` m at the peak acceleration."""
        return float(np.sqrt(MIN_JERK_PEAK * max(distance, 0.0) / self.peak_acceleration))

    # ------------------------------------------------------------- public
    def generate(self, step: Step, scene: Scene, rng: np.random.Generator) -> Trajectory:
        """The trajectory of ``step`` in ``scene`` (``rng`` is unused: the profile is exact)."""
        goal = scene.position(step.reference)
        hand = scene.hand
        z_travel = self._travel_height(scene)
        holding = scene.holding > 0
        p = step.primitive
        if p == "grasp":
            points = self._over(hand, goal, z_travel)
            return self._build(points, closed_during=False, closed_after=True, scene=scene)
        if p == "displace":
            lift = max(z_travel, hand[2], goal[2])
            points = [hand, [hand[0], hand[1], lift], [goal[0], goal[1], lift], goal]
            return self._build(points, closed_during=holding, closed_after=False, scene=scene)
        if p == "push":
            return self._build([hand, goal], closed_during=holding, closed_after=False, scene=scene)
        if p == "retract":
            points = self._over(hand, goal, z_travel)
            return self._build(points, closed_during=False, closed_after=False, scene=scene)
        raise ValueError(
            f"ScriptedMotion knows the primitives grasp, displace, push and retract, not {p!r}"
        )

    # ------------------------------------------------------------ helpers
    def _travel_height(self, scene: Scene) -> float:
        # Half a box from the scene itself: level 0 of a place is half a box
        # above the table, so the model needs no separate box size.
        refs = scene.references
        half = float(refs["start_0"][2] - scene.table_height) if "start_0" in refs else 0.0
        return scene.clearance_height + half + self.travel_margin

    @staticmethod
    def _over(hand: np.ndarray, goal: np.ndarray, z_travel: float) -> list[np.ndarray]:
        """Rise to ``z_travel`` (if below), move above ``goal``, descend onto it."""
        high = max(z_travel, goal[2])
        points = [hand]
        if hand[2] < high:
            points.append(np.array([hand[0], hand[1], high]))
            points.append(np.array([goal[0], goal[1], high]))
        else:
            # Already above the travel height: a straight line stays above it.
            points.append(np.array([goal[0], goal[1], high]))
        points.append(goal)
        return points

    def _build(
        self,
        points: list[np.ndarray],
        closed_during: bool,
        closed_after: bool,
        scene: Scene,
    ) -> Trajectory:
        dt = 1.0 / self.sample_rate
        pieces = [np.asarray(points[0], dtype=np.float64)[None, :]]
        for a, b in itertools.pairwise(points):
            a = np.asarray(a, dtype=np.float64)
            b = np.asarray(b, dtype=np.float64)
            distance = float(np.linalg.norm(b - a))
            if distance < 1e-6:
                continue
            n = max(int(np.ceil(self.duration(distance) / dt)), 1)
            s = min_jerk(np.arange(1, n + 1) / n)
            pieces.append(a + s[:, None] * (b - a))
        hand = np.concatenate(pieces)
        gripper = np.full(len(hand), closed_during, dtype=bool)
        n_dwell = max(round(self.dwell / dt), 1)
        hand = np.concatenate([hand, np.repeat(hand[-1:], n_dwell, axis=0)])
        gripper = np.concatenate([gripper, np.full(n_dwell, closed_after, dtype=bool)])
        t = np.arange(len(hand)) * dt
        return Trajectory(t, hand, gripper, scene.references)
