r"""The stacked-boxes task: geometry, sampling, success, work and reward.

Kept apart from the robot (the executor) in the panda-gym manner: this module
knows where things are and how an outcome is judged, but not how the hand
moves.

Coordinates. The workspace is a square on the table; a point in it has
*normalised* coordinates :math:`(u, v) \in [0, 1]^2` and world coordinates
``origin + size * (u, v)`` in metres. The state vector and the ``reset``
options speak normalised coordinates; the simulation speaks metres.

Reference points (:ref:`method-vocabulary`). ``start``, ``target``, ``store_a`` and
``store_b`` at stack levels 0, 1, 2 are the centres a box has when it stands
at that level of a stack there: ``(x, y, table + (level + 1/2) * box_size)``.
``rest`` is a fixed hand pose above the front edge of the workspace.

Reward (paper eqs. 6-7, scaled as in :ref:`method-work-scale`). The work
``W = sum_t |E(t) - E(t - dt)|``, with ``E = sum_k m v_k^2 / 2`` over the
task's boxes, accumulated every physics step. On success the reward is
``1 - W / (W + work_scale)``, i.e. ``work_scale / (work_scale + W)``: it is
``1 - W / work_scale`` to first order, lies in (0, 1) for every finite work,
and falls monotonically with ``W``. The default ``work_scale`` (2 J) is about
the work of the split strategy for a stack of three boxes, so that strategy
earns about 0.5 while one box pushed a short way earns above 0.9. Failure
earns 0 and a collision with the obstacle -1 (collision wins over success).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ilrl.tasks.tabletop.vocabulary import LEVELS as _LEVELS
from ilrl.tasks.tabletop.vocabulary import PLACES as _PLACES
from ilrl.tasks.tabletop.vocabulary import REFERENCES

__all__ = ["Outcome", "StackTask", "TaskConfig", "TaskParams"]


@dataclass(frozen=True)
class TaskConfig:
    """The fixed geometry and tolerances of the task.

    Lengths are in metres, positions of places in normalised workspace
    coordinates.

    Args:
        max_boxes: The largest stack (1 to 3).
        workspace_origin: World (x, y) of the normalised point (0, 0).
        workspace_size: Side length of the square workspace.
        table_height: Height of the table's top surface.
        box_size: Edge of the cubic boxes.
        box_mass: Mass of one box (kg).
        obstacle_center: Normalised centre of the obstacle's footprint.
        obstacle_size: Normalised (width, depth) of the obstacle's footprint.
        obstacle_height: Height of the obstacle above the table.
        storage: Normalised (x, y) of ``store_a`` and ``store_b``.
        rest: Normalised (x, y) of the hand's resting pose.
        rest_height: Height of the resting pose above the table.
        clearance_margin: Gap kept between a carried box and the obstacle's top.
        sample_margin: Normalised margin kept from the workspace's border.
        keep_out: Minimum gap (m) between a sampled box footprint and the
            obstacle, and between footprints of different places.
        min_distance: Minimum start-to-target distance of *sampled* tasks
            (normalised); options may set closer ones.
        tol_xy: Horizontal tolerance of the success test.
        tol_z: Vertical tolerance of the success test.
        tol_tilt_deg: Largest tilt of an upright box (degrees).
        work_scale: ``W`` (J) at which a success earns reward 0.5.
    """

    max_boxes: int = 3
    workspace_origin: tuple[float, float] = (-0.4, -0.4)
    workspace_size: float = 0.8
    table_height: float = 0.0
    box_size: float = 0.05
    box_mass: float = 0.1
    obstacle_center: tuple[float, float] = (0.5, 0.5)
    obstacle_size: tuple[float, float] = (0.2, 0.2)
    obstacle_height: float = 0.1
    storage: tuple[tuple[float, float], tuple[float, float]] = ((0.1, 0.9), (0.9, 0.9))
    rest: tuple[float, float] = (0.5, 0.0)
    rest_height: float = 0.25
    clearance_margin: float = 0.03
    sample_margin: float = 0.06
    keep_out: float = 0.03
    min_distance: float = 0.25
    tol_xy: float = 0.02
    tol_z: float = 0.01
    tol_tilt_deg: float = 15.0
    work_scale: float = 2.0

    def __post_init__(self) -> None:
        if isinstance(self.max_boxes, bool) or not isinstance(self.max_boxes, int):
            raise TypeError(f"max_boxes must be an int, got {self.max_boxes!r}")
        if not 1 <= self.max_boxes <= _LEVELS:
            raise ValueError(f"max_boxes must be 1..{_LEVELS}, got {self.max_boxes}")
        for name in ("workspace_size", "box_size", "box_mass", "obstacle_height", "work_scale"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        for name in ("obstacle_center", "obstacle_size", "rest", "workspace_origin"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (2,) or not np.isfinite(value).all():
                raise ValueError(f"{name} must be two finite numbers, got {getattr(self, name)!r}")
        storage = np.asarray(self.storage, dtype=float)
        if storage.shape != (2, 2) or not np.isfinite(storage).all():
            raise ValueError(f"storage must be two (x, y) pairs, got {self.storage!r}")
        if min(self.obstacle_size) <= 0:
            raise ValueError(f"obstacle_size must be positive, got {self.obstacle_size!r}")

    # --------------------------------------------------------- conversions
    def to_world(self, uv: Any) -> np.ndarray:
        """Normalised (x, y) (shape ``..., 2``) to world (x, y) in metres."""
        return np.asarray(self.workspace_origin) + self.workspace_size * np.asarray(uv, float)

    def to_normalised(self, xy: Any) -> np.ndarray:
        """World (x, y) in metres (shape ``..., 2``) to normalised (x, y)."""
        return (np.asarray(xy, float) - np.asarray(self.workspace_origin)) / self.workspace_size

    @property
    def obstacle_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """World (x, y) of the obstacle footprint's lower and upper corner."""
        center = self.to_world(self.obstacle_center)
        half = 0.5 * self.workspace_size * np.asarray(self.obstacle_size, float)
        return center - half, center + half

    @property
    def clearance_height(self) -> float:
        """Height a carried box's bottom must exceed to pass over the obstacle and
        over the boxes put into storage (a stack of up to ``max_boxes - 1``)."""
        stored = (self.max_boxes - 1) * self.box_size
        return self.table_height + max(self.obstacle_height, stored) + self.clearance_margin

    def level_height(self, level: int) -> float:
        """Height of the centre of a box standing at ``level`` of a stack."""
        return self.table_height + (level + 0.5) * self.box_size

    def obstacle_gap(self, xy: np.ndarray) -> float:
        """Gap (m) between a box footprint centred at world ``xy`` and the obstacle.

        Negative when they overlap.
        """
        lo, hi = self.obstacle_bounds
        half = 0.5 * self.box_size
        # Distance between the two axis-aligned rectangles (box and obstacle).
        d = np.maximum(np.maximum(lo - (xy + half), (xy - half) - hi), 0.0)
        overlap = np.all((xy + half) > lo) and np.all((xy - half) < hi)
        return -1.0 if overlap else float(np.hypot(*d))

    def path_gap(self, a: Any, b: Any, samples: int = 64) -> float:
        """Smallest gap (m) between the obstacle and a box footprint slid from ``a`` to ``b``.

        ``a`` and ``b`` are world (x, y); negative when the path crosses the
        obstacle. A teacher can use it to tell where pushing is possible.
        """
        a = np.asarray(a, float)
        b = np.asarray(b, float)
        s = np.linspace(0.0, 1.0, samples)[:, None]
        return min(self.obstacle_gap(p) for p in a + s * (b - a))


@dataclass(frozen=True)
class TaskParams:
    """One episode's task: where the stack is, where it goes, which box.

    Args:
        start: Normalised (x, y) of the stack.
        target: Normalised (x, y) of the target.
        n_boxes: Number of boxes in the stack.
        box_index: Index (0 = bottom) of the highlighted box.
        start_world: World (x, y) of the stack (m).
        target_world: World (x, y) of the target (m).
    """

    start: np.ndarray
    target: np.ndarray
    n_boxes: int
    box_index: int
    start_world: np.ndarray = field(repr=False)
    target_world: np.ndarray = field(repr=False)

    def __post_init__(self) -> None:
        for name in ("start", "target", "start_world", "target_world"):
            a = np.array(getattr(self, name), dtype=np.float64)
            a.flags.writeable = False
            object.__setattr__(self, name, a)

    @property
    def n_moved(self) -> int:
        """How many boxes must end at the target: the highlighted one and those above it."""
        return self.n_boxes - self.box_index

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, TaskParams):
            return NotImplemented
        return (
            self.n_boxes == other.n_boxes
            and self.box_index == other.box_index
            and np.array_equal(self.start, other.start)
            and np.array_equal(self.target, other.target)
        )

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True)
class Outcome:
    """How an episode ended, as judged by :meth:`StackTask.evaluate`.

    Args:
        success: The highlighted box and those above it stand stacked at the target.
        collapsed: A box toppled (tilted past 45°), fell off the table, or
            ended more than a box width away from every place (start, target,
            storage): the stack fell apart.
        reason: Why the task failed, or ``"success"``.
    """

    success: bool
    collapsed: bool
    reason: str


class StackTask:
    """Sampling, reference points, success test and reward of the stacked-boxes task.

    Args:
        config: The geometry; the defaults of :class:`TaskConfig` if ``None``.
    """

    OPTION_KEYS = ("start", "target", "n_boxes", "box_index")

    def __init__(self, config: TaskConfig | None = None) -> None:
        self.config = config if config is not None else TaskConfig()
        c = self.config
        self.storage_world = {
            name: c.to_world(uv) for name, uv in zip(("store_a", "store_b"), c.storage, strict=True)
        }
        self.rest_world = np.array([*c.to_world(c.rest), c.table_height + c.rest_height])

    # ------------------------------------------------------------- sampling
    def sample(
        self, rng: np.random.Generator, options: Mapping[str, Any] | None = None
    ) -> TaskParams:
        """Draw a task from ``rng``, with any of its parts fixed by ``options``.

        Args:
            rng: The environment's ``np_random``.
            options: Optional ``start``, ``target`` (normalised (x, y)),
                ``n_boxes`` and ``box_index``.

        Raises:
            ValueError: For unknown keys or invalid values, saying which and why.
        """
        c = self.config
        options = dict(options or {})
        unknown = sorted(set(options) - set(self.OPTION_KEYS))
        if unknown:
            raise ValueError(
                f"unknown reset option(s) {unknown}; valid options: {list(self.OPTION_KEYS)}"
            )
        n_boxes = options.get("n_boxes")
        box_index = options.get("box_index")
        if n_boxes is not None:
            n_boxes = self._check_int("n_boxes", n_boxes, 1, c.max_boxes)
        if box_index is not None:
            upper = (n_boxes if n_boxes is not None else c.max_boxes) - 1
            box_index = self._check_int("box_index", box_index, 0, upper)
        if n_boxes is None:
            low = 1 if box_index is None else box_index + 1
            n_boxes = int(rng.integers(low, c.max_boxes + 1))
        if box_index is None:
            box_index = int(rng.integers(0, n_boxes))

        start = options.get("start")
        target = options.get("target")
        if start is not None:
            start = self._check_place("start", start, None)
        if target is not None:
            target = self._check_place("target", target, start)
            if start is None:
                start = self._draw_place(rng, target)
        if start is None:
            start = self._draw_place(rng, None)
        if target is None:
            target = self._draw_place(rng, start)
        return TaskParams(
            start=start,
            target=target,
            n_boxes=n_boxes,
            box_index=box_index,
            start_world=c.to_world(start),
            target_world=c.to_world(target),
        )

    @staticmethod
    def _check_int(name: str, value: Any, low: int, high: int) -> int:
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ValueError(f"option {name!r} must be an int, got {value!r}")
        if not low <= int(value) <= high:
            raise ValueError(f"option {name!r} must lie in {low}..{high}, got {value!r}")
        return int(value)

    def inadmissible(self, uv: Any, start: Any = None) -> str | None:
        """Why a stack (or target) at normalised ``uv`` is not admissible, or ``None`` if it is.

        Admissible: the box footprint keeps ``keep_out`` from the obstacle and
        does not overlap a storage location or (if given) the ``start``. For
        choosing fixed tasks (e.g. a grid of targets) that ``reset`` accepts.
        """
        c = self.config
        uv = np.asarray(uv, dtype=np.float64)
        other = None if start is None else np.asarray(start, dtype=np.float64)
        xy = c.to_world(uv)
        if c.obstacle_gap(xy) < c.keep_out:
            return "it overlaps (or nearly touches) the obstacle"
        spacing = c.box_size + c.keep_out
        for name, store in self.storage_world.items():
            if np.max(np.abs(xy - store)) < spacing:
                return f"it overlaps the storage location {name}"
        if other is not None and np.max(np.abs(xy - c.to_world(other))) < spacing:
            return "it overlaps the start"
        return None

    def _check_place(self, name: str, value: Any, other: np.ndarray | None) -> np.ndarray:
        try:
            uv = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"option {name!r} must be (x, y) numbers, got {value!r}") from None
        if uv.shape != (2,) or not np.isfinite(uv).all():
            raise ValueError(f"option {name!r} must be two finite numbers (x, y), got {value!r}")
        if np.any(uv < 0) or np.any(uv > 1):
            raise ValueError(
                f"option {name!r} must lie in the normalised workspace [0, 1]^2, got {value!r}"
            )
        why = self.inadmissible(uv, other)
        if why is not None:
            raise ValueError(f"option {name!r}={uv.tolist()} is not admissible: {why}")
        return uv

    def _draw_place(self, rng: np.random.Generator, other: np.ndarray | None) -> np.ndarray:
        c = self.config
        lo, hi = c.sample_margin, 1.0 - c.sample_margin
        for _ in range(10_000):
            uv = rng.uniform(lo, hi, size=2)
            if self.inadmissible(uv, other) is not None:
                continue
            if other is not None and np.hypot(*(uv - other)) < c.min_distance:
                continue
            return uv
        raise RuntimeError(  # pragma: no cover - only for absurd geometries
            "could not sample an admissible place in 10000 tries; the obstacle and storage "
            "leave no room"
        )

    # ----------------------------------------------------- reference points
    def reference_positions(self, params: TaskParams) -> dict[str, np.ndarray]:
        """Every reference point's world position (shape ``3``), keyed by name."""
        c = self.config
        places = {
            "start": params.start_world,
            "target": params.target_world,
            **self.storage_world,
        }
        out: dict[str, np.ndarray] = {}
        for place in _PLACES:
            for level in range(_LEVELS):
                out[f"{place}_{level}"] = np.array([*places[place], c.level_height(level)])
        out["rest"] = self.rest_world.copy()
        assert tuple(out) == REFERENCES
        return out

    def path_clear(self, params: TaskParams, margin: float | None = None) -> bool:
        """Whether a box slid straight from start to target keeps ``margin`` (m) from the obstacle.

        ``margin`` defaults to ``config.keep_out``. What a teacher needs to
        know to decide between pushing and lifting; the simulation, not this
        test, decides what actually happens.
        """
        margin = self.config.keep_out if margin is None else margin
        return self.config.path_gap(params.start_world, params.target_world) > margin

    def initial_box_positions(self, params: TaskParams) -> np.ndarray:
        """World centres (``n_boxes x 3``) of the stack's boxes, bottom first."""
        c = self.config
        return np.array(
            [[*params.start_world, c.level_height(level)] for level in range(params.n_boxes)]
        )

    # ---------------------------------------------------------- observation
    def observation(self, params: TaskParams) -> np.ndarray:
        """The state vector (:ref:`method-vocabulary`), six floats in [0, 1].

        ``start x, start y, target x, target y`` (normalised workspace
        coordinates), ``(n_boxes - 1) / (max_boxes - 1)`` and
        ``box_index / (max_boxes - 1)`` (both 0 when ``max_boxes == 1``).
        """
        denominator = max(self.config.max_boxes - 1, 1)
        return np.array(
            [
                *params.start,
                *params.target,
                (params.n_boxes - 1) / denominator,
                params.box_index / denominator,
            ],
            dtype=np.float64,
        )

    # ------------------------------------------------------------ judgement
    @staticmethod
    def tilt_deg(quaternion: np.ndarray) -> float:
        """Angle (degrees) between a box's own z axis and the world's vertical."""
        x, y, _, _ = quaternion
        # z component of the rotated z axis: 1 - 2 (x^2 + y^2).
        cos = np.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0)
        return float(np.degrees(np.arccos(cos)))

    def evaluate(
        self,
        params: TaskParams,
        positions: np.ndarray,
        orientations: np.ndarray,
        held: set[int] | frozenset[int] = frozenset(),
    ) -> Outcome:
        """Judge the final box poses.

        Success: the boxes at the target are exactly the highlighted one and
        those above it, standing upright from the table in a stack (in any
        order), within the tolerances, and none of them is still held.

        Args:
            params: The episode's task.
            positions: Final box centres, ``n_boxes x 3``, bottom box first.
            orientations: Final box quaternions, ``n_boxes x 4``.
            held: Indices of boxes still attached to the hand.
        """
        c = self.config
        tilts = [self.tilt_deg(q) for q in orientations]
        off_table = [bool(p[2] < c.table_height) for p in positions]
        places = np.array([params.start_world, params.target_world, *self.storage_world.values()])
        scattered = [bool(np.min(np.hypot(*(places - p[:2]).T)) > c.box_size) for p in positions]
        collapsed = any(t > 45.0 for t in tilts) or any(off_table) or any(scattered)
        moved = range(params.box_index, params.n_boxes)
        at_target = [
            j
            for j in range(params.n_boxes)
            if np.hypot(*(positions[j, :2] - params.target_world)) < c.tol_xy
        ]
        reason = "success"
        missing = sorted(set(moved) - set(at_target))
        extra = sorted(set(at_target) - set(moved))
        if missing:
            reason = f"box(es) {missing} did not reach the target"
        elif extra:
            reason = f"box(es) {extra} below the highlighted box were moved to the target too"
        else:
            heights = sorted(positions[j, 2] for j in moved)
            levels = [c.level_height(level) for level in range(len(heights))]
            if any(abs(h - z) > c.tol_z for h, z in zip(heights, levels, strict=True)):
                reason = "the boxes at the target do not form a stack standing on the table"
            elif any(tilts[j] > c.tol_tilt_deg for j in moved):
                reason = "a box at the target is not upright"
            elif set(moved) & set(held):
                reason = "a box at the target is still held by the hand"
        return Outcome(success=reason == "success", collapsed=collapsed, reason=reason)

    def reward(self, success: bool, collision: bool, work: float) -> float:
        """Paper eq. (7): -1 on collision, 0 on failure, ``1 - W / (W + work_scale)`` on success."""
        if collision:
            return -1.0
        if not success:
            return 0.0
        return float(self.config.work_scale / (self.config.work_scale + max(work, 0.0)))
