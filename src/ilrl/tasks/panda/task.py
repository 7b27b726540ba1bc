"""The shelf task's geometry, its tasks, its state and how an outcome is judged.

The Panda stands at the origin of a table (top at ``z = 0``). Every episode
one 5 cm cube lies on the table in front of it, at a random distance and
bearing, its faces turned to the base; it is *sturdy* or *fragile*. A sturdy
item goes into the **bin** (a tray with low walls, right of the arm); a
fragile one onto the **shelf** (a platform left of the arm, behind a low
wall), unbroken. A fragile item breaks when it hits something faster than
:attr:`ShelfLayout.break_speed` (a drop from the travel height does). The arm
must end at rest with the hand empty.

Nothing here says which sequence works where: that is up to the arm's
kinematics (how far a vertical or a leaning hand reaches, measured by IK),
its links and the held item (what they touch on the way) and the physics of
a released item (where it falls and how fast it lands).

State (:data:`FEATURES`): ``fragile`` (a context feature: 0 or 1), then the
item's ``distance`` from the base (m) and its ``bearing`` (rad), both
continuous, with the observation space's bounds their ranges.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ilrl.tasks.layout import StateLayout

__all__ = ["FEATURES", "STATE_LAYOUT", "Outcome", "ShelfLayout", "ShelfParams", "ShelfTask"]

#: The state's features, in order.
FEATURES: tuple[str, ...] = ("fragile", "distance", "bearing")

#: Fragility names the task class; the item's distance and bearing are continuous.
STATE_LAYOUT = StateLayout(continuous=(1, 2), context=(0,), names=FEATURES)


@dataclass(frozen=True)
class ShelfLayout:
    """Where everything stands (m, rad) and what the task demands.

    Args:
        item_size: Edge of the cube.
        item_mass: Its mass (kg).
        distance: Range of the item's distance from the base.
        bearing: Range of its bearing (0 is straight ahead, ``+x``).
        bin_center: Centre (x, y) of the bin's floor.
        bin_inner: Inner half-widths (x, y) of the bin.
        bin_wall: Height of the bin's walls.
        shelf_center: Centre (x, y) of the shelf's top.
        shelf_half: Half-extents (x, y) of the shelf's top.
        shelf_height: Height of the shelf's top.
        shelf_wall: Height of the low wall along the shelf's front edge, above its top.
        slot_depth: How far behind the wall the shelf slot (the ``shelf``
            reference point) lies.
        pad: Centre (x, y) of the hand-over pad.
        travel_height: Height of the tool when the arm moves between places.
        break_speed: A fragile item breaks on hitting anything faster (m/s).
        work_scale: ``W`` (the arm's joint work, see the executor) at which a
            success earns reward 0.5.
        fragile_fraction: Probability that an item is fragile.
    """

    item_size: float = 0.05
    item_mass: float = 0.2
    distance: tuple[float, float] = (0.46, 0.84)
    bearing: tuple[float, float] = (-0.45, 0.45)
    bin_center: tuple[float, float] = (0.20, -0.58)
    bin_inner: tuple[float, float] = (0.12, 0.12)
    bin_wall: float = 0.08
    shelf_center: tuple[float, float] = (0.22, 0.62)
    shelf_half: tuple[float, float] = (0.16, 0.15)
    shelf_height: float = 0.20
    shelf_wall: float = 0.12
    slot_depth: float = 0.11
    pad: tuple[float, float] = (0.55, -0.42)
    travel_height: float = 0.40
    break_speed: float = 0.8
    work_scale: float = 120.0
    fragile_fraction: float = 0.5

    def __post_init__(self) -> None:
        problems = []
        for name in ("distance", "bearing"):
            lo, hi = getattr(self, name)
            if not lo < hi:
                problems.append(f"{name} must be a range (low < high), got {(lo, hi)}")
        if self.distance[0] <= 0.2:
            problems.append(f"distance must start beyond the base (> 0.2 m), got {self.distance}")
        if not self.travel_height > self.shelf_height + self.shelf_wall + self.item_size:
            problems.append(
                f"travel_height ({self.travel_height}) must clear the shelf's wall with the "
                f"item ({self.shelf_height + self.shelf_wall + self.item_size:.3g})"
            )
        if problems:
            raise ValueError("invalid ShelfLayout: " + "; ".join(problems))

    @property
    def wall_y(self) -> float:
        """The ``y`` of the shelf's front edge, where its low wall stands."""
        return self.shelf_center[1] - self.shelf_half[1]

    def references(self, item: np.ndarray, rest: np.ndarray) -> dict[str, np.ndarray]:
        """The reference points: item centres at the item, pad, bin and shelf slot; rest."""
        h = 0.5 * self.item_size
        slot = (self.shelf_center[0], self.wall_y + self.slot_depth)
        return {
            "item": np.array([item[0], item[1], h]),
            "pad": np.array([*self.pad, h]),
            "bin": np.array([*self.bin_center, h]),
            "shelf": np.array([*slot, self.shelf_height + h]),
            "rest": np.asarray(rest, dtype=np.float64).copy(),
        }


@dataclass(frozen=True)
class ShelfParams:
    """One episode's task.

    Args:
        fragile: Whether the item is fragile (it goes onto the shelf).
        distance: The item's distance from the base (m).
        bearing: Its bearing (rad).
    """

    fragile: bool
    distance: float
    bearing: float
    xy: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        xy = np.array([self.distance * np.cos(self.bearing), self.distance * np.sin(self.bearing)])
        xy.flags.writeable = False
        object.__setattr__(self, "xy", xy)

    @property
    def goal(self) -> str:
        """The reference point the item must end at: ``"shelf"`` or ``"bin"``."""
        return "shelf" if self.fragile else "bin"

    def as_dict(self) -> dict[str, Any]:
        """A JSON-serialisable form (what a demonstration's metadata records)."""
        return {
            "fragile": bool(self.fragile),
            "distance": float(self.distance),
            "bearing": float(self.bearing),
        }


@dataclass(frozen=True)
class Outcome:
    """How an episode ended: ``success``, and ``reason`` (``"success"`` or why not)."""

    success: bool
    reason: str


class ShelfTask:
    """Sampling, state, success test and reward of the shelf task.

    Args:
        layout: The geometry (:class:`ShelfLayout` defaults if ``None``).
    """

    OPTION_KEYS = ("fragile", "distance", "bearing")

    def __init__(self, layout: ShelfLayout | None = None) -> None:
        self.layout = layout if layout is not None else ShelfLayout()

    def sample(
        self, rng: np.random.Generator, options: Mapping[str, Any] | None = None
    ) -> ShelfParams:
        """Draw a task from ``rng``, any of its parts fixed by ``options``.

        Raises:
            ValueError: For an unknown option or a value out of range, saying which.
        """
        g = self.layout
        options = dict(options or {})
        unknown = sorted(set(options) - set(self.OPTION_KEYS))
        if unknown:
            raise ValueError(
                f"unknown reset option(s) {unknown}; valid options: {list(self.OPTION_KEYS)}"
            )
        fragile = options.get("fragile")
        if fragile is not None and not isinstance(fragile, (bool, np.bool_)):
            raise ValueError(f"option 'fragile' must be a bool, got {fragile!r}")
        for name in ("distance", "bearing"):
            value = options.get(name)
            if value is None:
                continue
            lo, hi = getattr(g, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
                raise ValueError(f"option {name!r} must be a number, got {value!r}")
            if not (np.isfinite(value) and lo <= value <= hi):
                raise ValueError(f"option {name!r} must lie in [{lo:g}, {hi:g}], got {value!r}")
        d = float(options.get("distance", rng.uniform(*g.distance)))
        b = float(options.get("bearing", rng.uniform(*g.bearing)))
        drawn = bool(rng.random() < g.fragile_fraction)
        return ShelfParams(bool(fragile) if fragile is not None else drawn, d, b)

    def observation(self, task: ShelfParams) -> np.ndarray:
        """The state: ``fragile`` (0/1), ``distance`` (m), ``bearing`` (rad)."""
        return np.array([float(task.fragile), task.distance, task.bearing], dtype=np.float64)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The state's bounds, low and high."""
        g = self.layout
        return (
            np.array([0.0, g.distance[0], g.bearing[0]]),
            np.array([1.0, g.distance[1], g.bearing[1]]),
        )

    def evaluate(
        self,
        task: ShelfParams,
        position: np.ndarray,
        orientation: np.ndarray,
        held: bool,
        broken: bool,
        at_rest: bool,
    ) -> Outcome:
        """Judge the end of an episode from the item's final pose and the arm."""
        g = self.layout
        h = 0.5 * g.item_size
        x, y, z = (float(v) for v in position)
        qx, qy, _, _ = orientation
        tilt = float(np.degrees(np.arccos(np.clip(1.0 - 2.0 * (qx * qx + qy * qy), -1.0, 1.0))))
        in_bin = (
            abs(x - g.bin_center[0]) < g.bin_inner[0]
            and abs(y - g.bin_center[1]) < g.bin_inner[1]
            and z < g.bin_wall
        )
        on_shelf = (
            abs(x - g.shelf_center[0]) < g.shelf_half[0]
            and g.wall_y < y < g.shelf_center[1] + g.shelf_half[1]
            and abs(z - (g.shelf_height + h)) < 0.01
            and tilt < 20.0
        )
        where = "in the bin" if in_bin else "on the shelf" if on_shelf else "elsewhere"
        if held:
            return Outcome(False, "the item is still in the hand")
        if broken:
            return Outcome(False, "the fragile item broke")
        wanted = "on the shelf" if task.fragile else "in the bin"
        if where != wanted:
            return Outcome(False, f"the item ended {where}, not {wanted}")
        if not at_rest:
            return Outcome(False, "the arm did not return to rest")
        return Outcome(True, "success")

    def reward(self, success: bool, collision: bool, work: float) -> float:
        """The paper's eq. (7): -1 on a collision, 0 on a failure, ``s / (s + W)`` on success."""
        if collision:
            return -1.0
        if not success:
            return 0.0
        s = self.layout.work_scale
        return float(s / (s + max(work, 0.0)))
