"""Synthetic tabletop geometry, a human-like motion model and a symbolic task model.

Three things the demonstrations package needs without a physics simulator:

- :class:`TabletopGeometry`: a scene geometry of realistic size (a 0.7 m x
  0.6 m workspace, 5 cm boxes, an obstacle in the centre, two storage places
  and a rest pose), the 13 reference points of a task in it, and task
  sampling. It is used to synthesise training examples for the
  :class:`~ilrl.tasks.tabletop.library.PrimitiveLibrary` and in tests.
- :class:`HumanMotion`: a :class:`~ilrl.motion.MotionModel` that moves like a
  person rather than a robot: curved via-point paths with rounded corners, an
  asymmetric and sometimes hesitating speed profile, physiological tremor and
  slow drift, end-point scatter, and pauses before and after each primitive.
  :func:`perform` chains it over an action sequence; the scripted teacher
  uses it to perform its plans and the default library is trained on it.
- :class:`SymbolicTabletop`: the task's rules (:ref:`method-task`) as a small
  symbolic simulator implementing the teacher-facing environment interface
  (``task``, ``reference_positions()``, ``simulate(seq)``,
  ``action_sequence_space``). It is a model of the task, not of its physics:
  teachers can be exercised and tested without PyBullet.

Conventions shared with the environment: the reference point ``<place>_<l>``
is the centre of a box standing at stack level ``l`` at that place, i.e. at
height ``table_height + box_size * (l + 0.5)``; grasping at a level holds that
box and every box above it.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import gaussian_filter1d

from ilrl.actions import ActionSequence, Step
from ilrl.motion import Scene, Trajectory
from ilrl.tasks.tabletop.vocabulary import action_space

__all__ = [
    "Footprint",
    "HumanMotion",
    "HumanStyle",
    "SymbolicTabletop",
    "TabletopGeometry",
    "TaskState",
    "ViaPointMotion",
    "perform",
]


# ------------------------------------------------------------------ geometry
@dataclass(frozen=True)
class Footprint:
    """An axis-aligned rectangle on the table, in world x, y (m).

    Args:
        center: Centre, shape ``2``.
        half_extents: Half the side lengths, shape ``2``.
    """

    center: tuple[float, float]
    half_extents: tuple[float, float]

    def inflated(self, margin: float) -> Footprint:
        """The rectangle grown by ``margin`` on every side."""
        hx, hy = self.half_extents
        return Footprint(self.center, (hx + margin, hy + margin))

    def contains(self, xy: np.ndarray) -> bool:
        """Whether the point ``xy`` (shape ``2``) lies inside (boundary included)."""
        d = np.abs(np.asarray(xy, dtype=float)[:2] - np.asarray(self.center))
        return bool((d <= np.asarray(self.half_extents)).all())

    def intersects_segment(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether the straight segment from ``a`` to ``b`` (x, y) meets the rectangle.

        Slab clipping (Liang-Barsky): exact for axis-aligned rectangles.
        """
        a = np.asarray(a, dtype=float)[:2]
        b = np.asarray(b, dtype=float)[:2]
        lo = np.asarray(self.center) - np.asarray(self.half_extents)
        hi = np.asarray(self.center) + np.asarray(self.half_extents)
        d = b - a
        t0, t1 = 0.0, 1.0
        for axis in range(2):
            if abs(d[axis]) < 1e-12:
                if a[axis] < lo[axis] or a[axis] > hi[axis]:
                    return False
                continue
            ta = (lo[axis] - a[axis]) / d[axis]
            tb = (hi[axis] - a[axis]) / d[axis]
            t0 = max(t0, min(ta, tb))
            t1 = min(t1, max(ta, tb))
            if t0 > t1:
                return False
        return True


@dataclass(frozen=True)
class TaskState:
    """A stacked-boxes task (:ref:`method-task`): where the stack is and where it must go.

    Args:
        start: The stack's position on the table, ``(x, y)`` in m.
        target: The target position, ``(x, y)`` in m.
        n_boxes: Boxes in the stack, 1-3.
        box_index: The highlighted box, 0-based from the bottom; it and every
            box above it must end at the target.
    """

    start: tuple[float, float]
    target: tuple[float, float]
    n_boxes: int
    box_index: int

    def __post_init__(self) -> None:
        if not 1 <= self.n_boxes <= 3 or not 0 <= self.box_index < self.n_boxes:
            raise ValueError(
                f"need 1 <= n_boxes <= 3 and 0 <= box_index < n_boxes, got "
                f"n_boxes={self.n_boxes}, box_index={self.box_index}"
            )

    def as_dict(self) -> dict[str, object]:
        """A JSON-serialisable form (what a demonstration's metadata records)."""
        return {
            "start": [float(v) for v in self.start[:2]],
            "target": [float(v) for v in self.target[:2]],
            "n_boxes": int(self.n_boxes),
            "box_index": int(self.box_index),
        }


@dataclass(frozen=True)
class TabletopGeometry:
    """A tabletop scene geometry of realistic size (all lengths in m).

    The defaults: a workspace of 0.70 m x 0.60 m centred on the origin, the
    table top at ``table_height``, 5 cm boxes, a 12 cm x 12 cm x 15 cm
    obstacle in the centre, storage places left and right at the back, and
    the hand's rest pose 30 cm above the front edge.

    Args:
        table_height: Height of the table top.
        box_size: Edge length of the (cubic) boxes.
        workspace_half_extents: Half the workspace's x and y extents.
        obstacle: The obstacle's footprint.
        obstacle_height: Height of the obstacle above the table.
        store_a: Storage place a, ``(x, y)``.
        store_b: Storage place b, ``(x, y)``.
        rest: The hand's rest pose relative to the table top, ``(x, y, dz)``.
        margin: Extra clearance above the obstacle for a carried object.
    """

    table_height: float = 0.0
    box_size: float = 0.05
    workspace_half_extents: tuple[float, float] = (0.35, 0.30)
    obstacle: Footprint = field(default_factory=lambda: Footprint((0.0, 0.0), (0.06, 0.06)))
    obstacle_height: float = 0.15
    store_a: tuple[float, float] = (-0.26, 0.21)
    store_b: tuple[float, float] = (0.26, 0.21)
    rest: tuple[float, float, float] = (0.0, -0.32, 0.30)
    margin: float = 0.02

    @property
    def clearance_height(self) -> float:
        """The height a carried object's bottom must exceed to pass over the obstacle."""
        return self.table_height + self.obstacle_height + self.margin

    def level_height(self, level: int) -> float:
        """The height of the centre of a box standing at stack ``level``."""
        return self.table_height + self.box_size * (level + 0.5)

    def references(self, start: Sequence[float], target: Sequence[float]) -> dict[str, np.ndarray]:
        """The 13 reference points of a task with the stack at ``start``, target ``target``."""
        places = {
            "start": start,
            "target": target,
            "store_a": self.store_a,
            "store_b": self.store_b,
        }
        out = {}
        for place, xy in places.items():
            for level in range(3):
                out[f"{place}_{level}"] = np.array(
                    [float(xy[0]), float(xy[1]), self.level_height(level)]
                )
        out["rest"] = np.array([self.rest[0], self.rest[1], self.table_height + self.rest[2]])
        return out

    def scene(self, task: TaskState, hand: np.ndarray | None = None, holding: int = 0) -> Scene:
        """The :class:`~ilrl.motion.Scene` of ``task``, the hand at rest unless given."""
        refs = self.references(task.start, task.target)
        return Scene(
            hand=refs["rest"] if hand is None else hand,
            references=refs,
            table_height=self.table_height,
            clearance_height=self.clearance_height,
            holding=holding,
        )

    def sample_task(
        self,
        rng: np.random.Generator,
        n_boxes: int | None = None,
        box_index: int | None = None,
    ) -> TaskState:
        """A random task: start and target off the obstacle, the stores and each other.

        Args:
            rng: The random generator.
            n_boxes: Fix the number of boxes (else uniform in 1-3).
            box_index: Fix the highlighted box (else uniform in the stack).
        """
        n = int(rng.integers(1, 4)) if n_boxes is None else n_boxes
        b = int(rng.integers(0, n)) if box_index is None else box_index
        keep_out = self.obstacle.inflated(self.box_size + 0.02)
        half = np.asarray(self.workspace_half_extents) - self.box_size
        stores = [np.asarray(self.store_a), np.asarray(self.store_b)]
        points: list[np.ndarray] = []
        while len(points) < 2:
            p = rng.uniform(-half, half)
            if keep_out.contains(p):
                continue
            if any(np.linalg.norm(p - s) < 3 * self.box_size for s in stores):
                continue
            if points and np.linalg.norm(p - points[0]) < 0.15:
                continue
            points.append(p)
        return TaskState(
            (float(points[0][0]), float(points[0][1])),
            (float(points[1][0]), float(points[1][1])),
            n,
            b,
        )


# ------------------------------------------------------------- human motion
@dataclass(frozen=True)
class HumanStyle:
    """How one person moves (all lengths in m, times in s).

    Args:
        rate: Sampling rate of the recording in Hz.
        mean_speed: Average hand speed while moving.
        speed_jitter: Per-primitive log-normal spread of the speed.
        asymmetry: Exponent of the phase warp (< 1: quick start, long homing in).
        hesitation: Probability that a motion slows down half way.
        tremor: Standard deviation of the fast tremor.
        drift: Standard deviation of the slow drift.
        end_error: Standard deviation of the end-point scatter per axis.
        approach: Range of the height above an object from which a hand descends.
        lift_margin: Range of the extra height above the clearance when carrying.
        pause: Range of a pause before or after a gripper change.
        corner: Standard deviation (m of path) of the corner rounding.
    """

    rate: float = 60.0
    mean_speed: float = 0.25
    speed_jitter: float = 0.15
    asymmetry: float = 0.85
    hesitation: float = 0.1
    tremor: float = 0.0008
    drift: float = 0.0015
    end_error: float = 0.002
    approach: tuple[float, float] = (0.04, 0.10)
    lift_margin: tuple[float, float] = (0.03, 0.08)
    pause: tuple[float, float] = (0.15, 0.6)
    corner: float = 0.015

    @classmethod
    def sample(cls, rng: np.random.Generator) -> HumanStyle:
        """A random person: the spread of the styles a scripted teacher shows."""
        return cls(
            rate=float(rng.choice([30.0, 50.0, 60.0, 100.0, 120.0])),
            mean_speed=float(rng.uniform(0.15, 0.40)),
            speed_jitter=float(rng.uniform(0.05, 0.25)),
            asymmetry=float(rng.uniform(0.7, 1.0)),
            hesitation=float(rng.uniform(0.0, 0.25)),
            tremor=float(rng.uniform(0.0003, 0.0015)),
            drift=float(rng.uniform(0.0005, 0.003)),
            end_error=float(rng.uniform(0.001, 0.003)),
            approach=(0.03, float(rng.uniform(0.06, 0.12))),
            lift_margin=(0.02, float(rng.uniform(0.05, 0.10))),
            pause=(0.1, float(rng.uniform(0.3, 0.9))),
            corner=float(rng.uniform(0.008, 0.025)),
        )


def _resample_polyline(points: np.ndarray, spacing: float) -> np.ndarray:
    """Points every ``spacing`` m along the polyline (ends kept), shape ``N x 3``."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(int(np.ceil(s[-1] / spacing)) + 1, 2)
    q = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(q, s, points[:, k]) for k in range(3)], axis=1)


def _smooth_path(points: np.ndarray, corner: float, spacing: float = 0.002) -> np.ndarray:
    """A dense path through the via points with corners rounded, ends exact."""
    dense = _resample_polyline(points, spacing)
    sigma = corner / spacing
    if sigma > 0.5 and len(dense) > 3:
        smooth = gaussian_filter1d(dense, sigma, axis=0, mode="nearest")
        # Pin both ends: blend the smoothing out over the first and last stretch.
        n = len(dense)
        w = np.clip(np.minimum(np.arange(n), np.arange(n)[::-1]) / (3 * sigma), 0, 1)[:, None]
        dense = w * smooth + (1 - w) * dense
    return dense


def _phase(n: int, asymmetry: float, dip: tuple[float, float, float] | None) -> np.ndarray:
    """A phase ``0 -> 1`` over ``n`` samples: a warped minimum-jerk profile.

    Args:
        n: Number of samples.
        asymmetry: Exponent of the time warp ``tau ** asymmetry``.
        dip: ``(centre, width, depth)`` of a hesitation, or ``None``.
    """
    tau = np.linspace(0.0, 1.0, n)
    warped = tau**asymmetry
    speed = np.gradient(10 * warped**3 - 15 * warped**4 + 6 * warped**5, tau)
    if dip is not None:
        centre, width, depth = dip
        speed = speed * (1 - depth * np.exp(-0.5 * ((tau - centre) / width) ** 2))
    phase = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(tau))])
    return phase / phase[-1]


def _colored_noise(
    rng: np.random.Generator, n: int, sigma_samples: float, std: float
) -> np.ndarray:
    """Band-limited Gaussian noise, shape ``n x 3``, with the given std per axis."""
    if std <= 0 or n < 2:
        return np.zeros((n, 3))
    white = rng.standard_normal((n + 8 * int(sigma_samples + 1), 3))
    smooth = gaussian_filter1d(white, max(sigma_samples, 0.5), axis=0, mode="wrap")
    smooth = smooth[:n]
    smooth = smooth / (smooth.std(axis=0, keepdims=True) + 1e-12)
    return std * smooth


class HumanMotion:
    """A person's way of moving, as a :class:`~ilrl.motion.MotionModel`.

    Every primitive is: a pause at the start, a motion along a curved
    via-point path with a human speed profile, a pause at the goal, and, for
    ``grasp``, ``displace`` and ``push``, the gripper switching at the very
    last sample (the instant a segmentation puts the boundary at). Noise is
    drawn from the ``rng`` passed to :meth:`generate`, so the same generator
    state gives the same motion.

    Args:
        style: The person's style; ``None`` for the default.
    """

    def __init__(self, style: HumanStyle | None = None) -> None:
        self.style = style if style is not None else HumanStyle()

    # The via points of a primitive, from the hand ``p`` to the goal ``g``.
    def _via_points(
        self, primitive: str, p: np.ndarray, g: np.ndarray, scene: Scene, rng: np.random.Generator
    ) -> np.ndarray:
        st = self.style
        horizontal = float(np.linalg.norm(g[:2] - p[:2]))
        # Going far, a person's empty hand passes over the obstacle too.
        cruise = scene.clearance_height + rng.uniform(0.0, 0.04)
        far = horizontal > 0.1
        if primitive == "grasp":
            above = g + _up(rng.uniform(*st.approach))
            pts = [p]
            if far and cruise > max(p[2], above[2]):
                pts += [np.array([p[0], p[1], rng.uniform(0.6, 1.0) * cruise]), _at(g, cruise)]
            elif p[2] < above[2] and horizontal > 0.03:
                # Rise clear of whatever the hand just let go of first.
                pts.append(p + _up(rng.uniform(0.5, 1.0) * (above[2] - p[2])))
            pts += [above, g]
        elif primitive == "displace":
            box_half = _box_half(scene)
            cruise = max(
                scene.clearance_height + box_half + rng.uniform(*st.lift_margin),
                p[2] + 0.05,
                g[2] + 0.05,
            )
            up = np.array([p[0], p[1], cruise])
            down = np.array([g[0], g[1], cruise])
            # A person's arc: the carry bends a little sideways and peaks in the middle.
            middle = 0.5 * (up + down) + _up(rng.uniform(0.0, 0.04))
            pts = [p, up, middle, down, g]
        elif primitive == "push":
            pts = [p, g]
        elif primitive == "retract":
            lift = rng.uniform(0.05, 0.12)
            top = max(p[2] + lift, cruise) if far else p[2] + lift
            pts = [p, np.array([p[0], p[1], top]), g]
        else:
            raise ValueError(
                f"HumanMotion has no primitive {primitive!r}; it knows grasp, displace, push, "
                f"retract"
            )
        return np.asarray(pts, dtype=float)

    def generate(self, step: Step, scene: Scene, rng: np.random.Generator) -> Trajectory:
        """A human-like trajectory of ``step`` from ``scene.hand`` (see the class docs).

        Args:
            step: The primitive and its reference point.
            scene: The scene; ``scene.hand`` is where the motion starts.
            rng: Source of all randomness.

        Returns:
            The trajectory, sampled at ``style.rate``, with ``scene.references``.
        """
        st = self.style
        p = np.array(scene.hand, dtype=float)
        goal = np.array(scene.position(step.reference), dtype=float)
        g = goal + np.clip(
            rng.normal(0.0, st.end_error, 3), -2.5 * st.end_error, 2.5 * st.end_error
        )
        if step.primitive == "push":
            g[2] = p[2]  # a pushed box slides on the table: no change of height
        path = _smooth_path(self._via_points(step.primitive, p, g, scene, rng), st.corner)
        length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
        speed = st.mean_speed * float(np.exp(rng.normal(0.0, st.speed_jitter)))
        duration = 0.35 + length / speed
        n_move = max(round(duration * st.rate), 8)
        dip = None
        if rng.uniform() < st.hesitation:
            dip = (rng.uniform(0.35, 0.65), rng.uniform(0.05, 0.12), rng.uniform(0.4, 0.85))
        phase = _phase(n_move, st.asymmetry, dip)
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        moving = np.stack([np.interp(phase * arc[-1], arc, path[:, k]) for k in range(3)], axis=1)
        n_before = max(round(rng.uniform(*st.pause) * st.rate), 1)
        n_after = max(round(rng.uniform(*st.pause) * st.rate), 1)
        hand = np.concatenate(
            [np.repeat(p[None], n_before, 0), moving, np.repeat(g[None], n_after, 0)]
        )
        n = len(hand)
        # Tremor and drift, faded in so the first sample is exactly scene.hand;
        # the drift fades out over the final pause, where the hand rests on
        # the object it sets down or picks up (end-point scatter stays).
        k = np.arange(n)
        ramp = np.clip(k / max(n_before, 1), 0.0, 1.0)[:, None]
        settle = np.clip((n - 1 - k) / max(n_after, 1), 0.2, 1.0)[:, None]
        noise = _colored_noise(rng, n, 0.012 * st.rate, st.tremor) * ramp
        noise += _colored_noise(rng, n, 0.25 * st.rate, st.drift) * ramp * settle
        if step.primitive == "push":
            noise[:, 2] *= 0.3  # the table holds the pushed box down
        hand = hand + noise
        hand[0] = p
        holding_before = step.primitive in ("displace", "push")
        gripper = np.full(n, holding_before)
        if step.primitive in ("grasp", "displace", "push"):
            gripper[-1] = not holding_before
        t = np.arange(n) / st.rate
        return Trajectory(t, hand, gripper, scene.references)


class ViaPointMotion:
    """A scripted robot's way of moving, as a :class:`~ilrl.motion.MotionModel`.

    Straight minimum-jerk legs between via points, stopping at each: ``grasp``
    rises (if low), moves above the goal and descends; ``displace`` lifts to
    the clearance, moves over and lowers; ``push`` slides; ``retract`` rises
    and goes. This is how a hand-written controller such as the
    environment's default executor moves. The default library is trained on
    it too, so that such executions segment as well as human demonstrations.

    Args:
        rate: Sample rate in Hz.
        speed: Mean speed of a leg in m/s.
        approach: Height above the goal a ``grasp`` descends from, m.
        lift: Height above the clearance a carried box's bottom passes at, m.
        dwell: Still time at the end, before the gripper switches, s.
        travel_high: Empty-hand moves (``grasp``, ``retract``) also travel at
            the carrying height, as the environment's scripted motion does;
            else ``grasp`` travels ``approach`` above the goal and ``retract``
            rises by ``approach`` first.
    """

    def __init__(
        self,
        rate: float = 100.0,
        speed: float = 0.25,
        approach: float = 0.08,
        lift: float = 0.03,
        dwell: float = 0.2,
        travel_high: bool = True,
    ) -> None:
        self.rate, self.speed, self.approach, self.lift, self.dwell = (
            rate,
            speed,
            approach,
            lift,
            dwell,
        )
        self.travel_high = travel_high

    def generate(self, step: Step, scene: Scene, rng: np.random.Generator) -> Trajectory:
        """The via-point trajectory of ``step`` (``rng`` is not used: a robot is repeatable)."""
        p = np.array(scene.hand, dtype=float)
        g = np.array(scene.position(step.reference), dtype=float)

        def at(xy: np.ndarray, z: float) -> np.ndarray:
            return np.array([xy[0], xy[1], z])

        travel = scene.clearance_height + _box_half(scene) + self.lift
        if step.primitive == "grasp":
            high = max(p[2], g[2] + self.approach, travel if self.travel_high else -np.inf)
            pts = [p, at(p, high), at(g, high), g]
        elif step.primitive == "displace":
            high = max(travel, p[2], g[2])
            pts = [p, at(p, high), at(g, high), g]
        elif step.primitive == "push":
            pts = [p, at(g, p[2])]
        elif step.primitive == "retract":
            high = max(p[2] + self.approach, travel if self.travel_high else -np.inf)
            pts = [p, at(p, high), g]
        else:
            raise ValueError(f"ViaPointMotion has no primitive {step.primitive!r}")
        legs = []
        for a, b in itertools.pairwise(pts):
            d = float(np.linalg.norm(b - a))
            if d < 1e-6:
                continue
            n = max(round(max(0.4, 1.875 * d / self.speed) * self.rate), 4)
            u = np.linspace(0.0, 1.0, n + 1)[1:]
            legs.append(a + (10 * u**3 - 15 * u**4 + 6 * u**5)[:, None] * (b - a))
        still = np.repeat(pts[-1][None], max(round(self.dwell * self.rate), 1), 0)
        hand = np.concatenate([p[None], *legs, still])
        holding_before = step.primitive in ("displace", "push")
        gripper = np.full(len(hand), holding_before)
        if step.primitive in ("grasp", "displace", "push"):
            gripper[-1] = not holding_before
        return Trajectory(np.arange(len(hand)) / self.rate, hand, gripper, scene.references)


def _at(xy: np.ndarray, z: float) -> np.ndarray:
    return np.array([xy[0], xy[1], float(z)])


def _up(dz: float) -> np.ndarray:
    return np.array([0.0, 0.0, float(dz)])


def _box_half(scene: Scene) -> float:
    """Half a box's height, read off the spacing of the stack levels (default 2.5 cm)."""
    refs = scene.references
    if "start_0" in refs and "start_1" in refs:
        return 0.5 * float(abs(refs["start_1"][2] - refs["start_0"][2]))
    return 0.025


def perform(
    sequence: ActionSequence,
    scene: Scene,
    motion: object,
    rng: np.random.Generator,
) -> tuple[Trajectory, list[int]]:
    """Chain a motion model over a sequence: one trajectory and its true boundaries.

    Args:
        sequence: The steps to perform.
        scene: The scene at the start; ``scene.hand`` is the first position.
        motion: Any :class:`~ilrl.motion.MotionModel`.
        rng: Passed on to every ``motion.generate`` call, in order.

    Returns:
        ``(trajectory, ends)``: the whole trajectory, and for every step the
        index of its last sample in it (the last entry is ``len - 1``).
    """
    hand = np.array(scene.hand, dtype=float)
    holding = scene.holding
    whole: Trajectory | None = None
    ends: list[int] = []
    for step in sequence:
        current = Scene(hand, scene.references, scene.table_height, scene.clearance_height, holding)
        piece = motion.generate(step, current, rng)  # type: ignore[attr-defined]
        whole = piece if whole is None else whole.concatenate(piece)
        ends.append(len(whole) - 1)
        hand = piece.hand[-1]
        holding = 1 if step.primitive == "grasp" else 0 if step.primitive != "retract" else holding
    assert whole is not None
    return whole, ends


# ------------------------------------------------------------ symbolic task
@dataclass
class _SimResult:
    success: bool
    collision: bool
    collapsed: bool
    work: float
    reason: str


class SymbolicTabletop:
    """The stacked-boxes task as a symbolic model, with the teacher-facing interface.

    It tracks which box stands where and applies the task's rules
    (:ref:`method-task`): grasping at a level holds that box and all above; carrying
    or pushing more than two boxes collapses the stack; a push needs the
    held boxes to stand on the table and a straight path that keeps clear of
    the obstacle (its footprint inflated by half a box and a margin), else it
    hits the obstacle; a displace over the obstacle never hits it; a box can
    only be set onto the table or the top of a stack. ``work`` is the sum of
    carried or pushed distance times boxes moved (a stand-in for the kinetic
    energy of paper eq. 6, larger when lifting, which costs ``lift_cost``).

    Args:
        geometry: The scene geometry.
        task: The current task; :meth:`reset` draws a new one.
        seed: Seed of the task sampling.
        lift_cost: Work multiplier of a displace relative to a push.
        max_length: The action space's maximum sequence length.
    """

    def __init__(
        self,
        geometry: TabletopGeometry | None = None,
        task: TaskState | None = None,
        seed: int | None = None,
        lift_cost: float = 3.0,
        max_length: int = 12,
    ) -> None:
        self.geometry = geometry if geometry is not None else TabletopGeometry()
        self._rng = np.random.default_rng(seed)
        self.task = task if task is not None else self.geometry.sample_task(self._rng)
        self.lift_cost = lift_cost
        self.action_sequence_space = action_space(max_length)

    @property
    def unwrapped(self) -> SymbolicTabletop:
        """The environment itself (the gymnasium convention)."""
        return self

    @property
    def obstacle(self) -> Footprint:
        """The obstacle's footprint."""
        return self.geometry.obstacle

    @property
    def table_height(self) -> float:
        """Height of the table top."""
        return self.geometry.table_height

    @property
    def clearance_height(self) -> float:
        """The height a carried object's bottom must exceed."""
        return self.geometry.clearance_height

    def reset(
        self,
        seed: int | None = None,
        n_boxes: int | None = None,
        box_index: int | None = None,
    ) -> TaskState:
        """Draw a new task (optionally of a given kind) and make it current."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.task = self.geometry.sample_task(self._rng, n_boxes, box_index)
        return self.task

    def reference_positions(self) -> dict[str, np.ndarray]:
        """Reference-point name to world position, shape ``3`` each."""
        return self.geometry.references(self.task.start, self.task.target)

    def simulate(self, sequence: ActionSequence) -> dict[str, object]:
        """Run ``sequence`` symbolically from the current task; the task is unchanged.

        Returns:
            ``{"success", "collision", "collapsed", "work", "reason"}``.
        """
        r = self._run(self.action_sequence_space.validate(sequence))
        return {
            "success": r.success,
            "collision": r.collision,
            "collapsed": r.collapsed,
            "work": r.work,
            "reason": r.reason,
        }

    def _run(self, sequence: ActionSequence) -> _SimResult:
        geo, task = self.geometry, self.task
        places = {
            "start": np.asarray(task.start, dtype=float),
            "target": np.asarray(task.target, dtype=float),
            "store_a": np.asarray(geo.store_a, dtype=float),
            "store_b": np.asarray(geo.store_b, dtype=float),
        }
        # Stacks: place -> box ids from the bottom. Box i is the i-th of the start stack.
        stacks: dict[str, list[int]] = {p: [] for p in places}
        stacks["start"] = list(range(task.n_boxes))
        held: list[int] = []
        held_from: str | None = None
        work = 0.0
        keep_out = geo.obstacle.inflated(geo.box_size / 2 + 0.01)

        def fail(reason: str, collision: bool = False, collapsed: bool = False) -> _SimResult:
            return _SimResult(False, collision, collapsed, work, reason)

        for step in sequence:
            if step.reference == "rest":
                place, level = None, None
            else:
                place, _, lvl = step.reference.rpartition("_")
                level = int(lvl)
            if step.primitive == "grasp":
                if held:
                    return fail(f"{step}: the hand already holds a box")
                if place is None or level is None or level >= len(stacks[place]):
                    return fail(f"{step}: there is no box to grasp there")
                held = stacks[place][level:]
                stacks[place] = stacks[place][:level]
                held_from = place
            elif step.primitive in ("displace", "push"):
                if not held or held_from is None:
                    return fail(f"{step}: the hand holds nothing")
                if place is None or level is None:
                    return fail(f"{step}: boxes cannot be set down at rest")
                if len(held) > 2:
                    return fail(
                        f"{step}: {len(held)} stacked boxes collapse when moved", collapsed=True
                    )
                if level != len(stacks[place]):
                    return fail(f"{step}: level {level} is not the top of the stack at {place}")
                a, b = places[held_from], places[place]
                if step.primitive == "push":
                    if self._level_of(held_from, stacks) != 0:
                        return fail(f"{step}: only boxes standing on the table can be pushed")
                    if level != 0:
                        return fail(f"{step}: a push cannot put a box on top of another")
                    if keep_out.intersects_segment(a, b):
                        return fail(f"{step}: the pushed box hits the obstacle", collision=True)
                    work += float(np.linalg.norm(b - a)) * len(held)
                else:
                    work += self.lift_cost * float(np.linalg.norm(b - a)) * len(held)
                stacks[place] = stacks[place] + held
                held, held_from = [], None
            elif step.primitive == "retract":
                if held:
                    return fail(
                        f"{step}: the hand lets go mid-air and the boxes fall", collapsed=True
                    )
            else:
                return fail(f"{step}: unknown primitive")
        if held:
            return fail("the sequence ends with boxes in the hand")
        wanted = list(range(task.box_index, task.n_boxes))
        if stacks["target"] != wanted:
            return fail(f"the target holds boxes {stacks['target']}, not {wanted}")
        return _SimResult(True, False, False, work, "")

    @staticmethod
    def _level_of(place: str, stacks: Mapping[str, list[int]]) -> int:
        # Level the held boxes stood at = height of what is left below them.
        return len(stacks[place])
