"""The sorting station: an item on a conveyor belt goes into the bin of its kind.

A belt runs along ``x`` from 0 to ``belt_length`` (m). Beside it stand one bin
per kind of item, evenly spaced; the robot's rest pose is above the belt's
middle. Every episode an item of a random kind stands on the belt at a random
position, and so does a tote, which must not be touched. Some items are
fragile.

The robot has four primitives, each aimed at a reference point (``item``, the
item's position on the belt at the start; ``bin_0`` ... ; ``rest``):

- ``grasp:R`` flies the hand to ``R`` and closes the gripper, holding the item
  if it lies there (on the belt at ``item``, or in bin ``R``);
- ``place:R`` flies the hand to ``R`` (lifting the item if it holds it) and
  opens the gripper there: into a bin, back on the belt, or, at ``rest``,
  onto the floor;
- ``slide:R`` lowers the hand onto the belt and drags it along to ``R``; a held
  item slides with it and is tipped into a bin at the end. Anything on the
  belt in the way, the tote or an item not held, is hit: a *collision*. A
  fragile item tipped into a bin breaks;
- ``retract:R`` opens the gripper where the hand is and flies to ``R``.

Flights never collide; a slide costs less work than lifting the item, but only
where the tote is not in its way. So ``grasp:item slide:bin_k retract:rest``
sorts a sturdy item of kind ``k`` cheaply where the belt is clear between the
item and its bin and collides elsewhere, while ``grasp:item place:bin_k
retract:rest`` works everywhere at a higher cost. The outcome of a sequence
follows from these rules and the state alone.

State (:data:`FEATURES`): the item's kind (a task class), the item's and the
tote's positions (continuous, in m) and whether the item is fragile (a task
class). Reward (the paper's eq. 7): -1 on a collision, 0 on a failure and
``work_scale / (work_scale + W)`` on a success, where ``W`` is the work the
robot did (J): success means the item lies unbroken in its kind's bin and the
hand is back at rest.

Example:
    >>> env = SortingEnv()
    >>> task = {"kind": 1, "item": 0.3, "tote": 0.9, "fragile": False}
    >>> obs, info = env.reset(seed=0, options=task)
    >>> env.simulate("grasp:item slide:bin_1 retract:rest")["success"]
    True
    >>> env.simulate("grasp:item slide:bin_2 retract:rest")["collision"]  # the tote is in the way
    True
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ilrl.actions import ActionSequence, ActionSpace
from ilrl.motion import Trajectory
from ilrl.tasks import StateLayout
from ilrl.tasks.spaces import SequenceSpace

__all__ = [
    "FEATURES",
    "PRIMITIVES",
    "SortingEnv",
    "SortingGeometry",
    "state_layout",
]

#: The motion primitives.
PRIMITIVES = ("grasp", "place", "slide", "retract")

#: The state's features, in order.
FEATURES = ("kind", "item_x", "tote_x", "fragile")

#: Heights (m) of the hand's poses: sliding on the belt, flying, at rest.
BELT_Z, BIN_Z, AIR_Z, REST_Z = 0.02, 0.1, 0.4, 0.5
#: Lateral offsets (m) of the bins and of the rest pose from the belt's axis.
BIN_Y, REST_Y = -0.3, 0.3

# Work (J) of the primitives: per metre along the belt, and per move.
_FLY_PER_M = 2.0  # the hand's flight
_CARRY_PER_M = 1.0  # ... and extra while holding the item
_LOWER_RAISE = 0.5  # lowering the hand and raising it again
_LIFT = 2.0 * 9.81 * 0.4  # lifting the 2 kg item 0.4 m over the belt's edge
_DRAG_PER_M = 1.0  # the hand dragged along the belt
_FRICTION_PER_M = 0.3 * 2.0 * 9.81  # ... and the item sliding with it


def state_layout(names: tuple[str, ...] = FEATURES) -> StateLayout:
    """The sorting state's layout: kind and fragility name the task class.

    Features 0 (kind) and 3 (fragile) are context features, 1 and 2 (the
    item's and the tote's positions) continuous ones. A slide is local: it
    drags the item along the belt, clear of the tote from one position and
    into it from the next.
    """
    return StateLayout(continuous=(1, 2), context=(0, 3), names=names, local=("slide",))


@dataclass(frozen=True)
class SortingGeometry:
    """The station's layout and the item's properties.

    Args:
        belt_length: Length of the belt (m); positions lie in ``[0, belt_length]``.
        kinds: Kinds of item, one bin each (bin ``k`` at ``(k + 0.5) / kinds``
            of the belt).
        fragile_fraction: Probability that an item is fragile.
        item_width: Width of the item along the belt (m).
        tote_width: Width of the tote along the belt (m).
        hand_width: Width of the hand along the belt (m).
        gap: Least clearance between the item and the tote at the start (m).
        work_scale: ``W`` (J) at which a success earns reward 0.5.

    Raises:
        ValueError: If a value is out of range, or the item and the tote
            cannot both fit on the belt.
    """

    belt_length: float = 1.2
    kinds: int = 3
    fragile_fraction: float = 0.5
    item_width: float = 0.06
    tote_width: float = 0.10
    hand_width: float = 0.04
    gap: float = 0.02
    work_scale: float = 12.0
    bins: tuple[float, ...] = field(init=False)

    def __post_init__(self) -> None:
        problems = []
        for name in ("belt_length", "item_width", "tote_width", "hand_width", "work_scale"):
            if not getattr(self, name) > 0:
                problems.append(f"{name} must be > 0, got {getattr(self, name)!r}")
        if not self.gap >= 0:
            problems.append(f"gap must be >= 0, got {self.gap!r}")
        if isinstance(self.kinds, bool) or not isinstance(self.kinds, int) or self.kinds < 1:
            problems.append(f"kinds must be an integer >= 1, got {self.kinds!r}")
        if not 0.0 <= self.fragile_fraction <= 1.0:
            problems.append(f"fragile_fraction must lie in [0, 1], got {self.fragile_fraction!r}")
        if not problems and 2 * (self.item_width + self.tote_width + self.gap) > self.belt_length:
            problems.append("the item and the tote do not fit on the belt together")
        if problems:
            raise ValueError("invalid SortingGeometry: " + "; ".join(problems))
        bins = tuple(self.belt_length * (k + 0.5) / self.kinds for k in range(self.kinds))
        object.__setattr__(self, "bins", bins)

    @property
    def rest_x(self) -> float:
        """Where along the belt the rest pose is: its middle."""
        return 0.5 * self.belt_length

    @property
    def references(self) -> tuple[str, ...]:
        """The reference points' names: ``item``, the bins, ``rest``."""
        return ("item", *(f"bin_{k}" for k in range(self.kinds)), "rest")

    def action_space(self, max_length: int = 12) -> ActionSpace:
        """The station's primitives and reference points."""
        return ActionSpace(PRIMITIVES, self.references, max_length=max_length)

    def blocked(self, start: float, end: float, width: float, obstacle: float, size: float) -> bool:
        """Whether a slide of something ``width`` wide from ``start`` to ``end`` hits an obstacle.

        The obstacle is ``size`` wide and centred at ``obstacle``; touching
        counts as hitting.
        """
        low, high = min(start, end) - 0.5 * width, max(start, end) + 0.5 * width
        return bool(low <= obstacle + 0.5 * size and obstacle - 0.5 * size <= high)


@dataclass
class _World:
    """What executing a sequence changes: the hand, the gripper and the item."""

    hand_x: float
    at_rest: bool = True
    on_belt: bool = False  # the hand: lowered onto the belt (after a slide)
    at_bin: int | None = None
    closed: bool = False
    holding: bool = False
    item: str = "belt"  # "belt", "held", "bin", "floor"
    item_x: float = 0.0
    item_bin: int | None = None
    broken: bool = False


class SortingEnv(gym.Env):
    """Sort an item from the belt into the bin of its kind (see the module docs).

    One episode is one whole action sequence: ``reset`` draws an item and a
    tote, ``step`` executes a sequence and always terminates.

    Args:
        geometry: The station (default: :class:`SortingGeometry`'s defaults).
        max_length: The longest admissible sequence.
        render_mode: Only ``None``: the station draws nothing.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(
        self,
        geometry: SortingGeometry | None = None,
        *,
        max_length: int = 12,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None:
            raise ValueError(
                f"the sorting station renders nothing; got render_mode={render_mode!r}"
            )
        self.render_mode = render_mode
        self.geometry = geometry if geometry is not None else SortingGeometry()
        g = self.geometry
        self.action_sequence_space = g.action_space(max_length)
        self.action_space = SequenceSpace(self.action_sequence_space)
        # The continuous features' true bounds: the learner maps them to [0, 1].
        self.observation_space = spaces.Box(
            low=np.zeros(4),
            high=np.array([g.kinds - 1, g.belt_length, g.belt_length, 1.0]),
            dtype=np.float64,
        )
        self.state_layout = state_layout()
        self._state: np.ndarray | None = None
        self._stepped = False

    # ------------------------------------------------------------- episodes
    @property
    def state(self) -> np.ndarray:
        """The current state (a copy): kind, item x, tote x, fragile."""
        if self._state is None:
            raise RuntimeError("call reset() first")
        return self._state.copy()

    @property
    def kind(self) -> int:
        """The current item's kind."""
        return int(self.state[0])

    @property
    def fragile(self) -> bool:
        """Whether the current item is fragile."""
        return bool(self.state[3])

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Draw an item and a tote from ``self.np_random``.

        Args:
            seed: Seeds ``self.np_random`` (Gymnasium's convention).
            options: May fix ``kind`` (int), ``item`` and ``tote`` (positions
                in m) and ``fragile`` (bool).

        Returns:
            The state and ``{"task": {...}}``, the state by name.

        Raises:
            ValueError: For an unknown option or a value out of range.
        """
        super().reset(seed=seed)
        g, rng = self.geometry, self.np_random
        options = dict(options or {})
        unknown = sorted(set(options) - {"kind", "item", "tote", "fragile"})
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; use kind, item, tote, fragile")
        kind = options.get("kind", int(rng.integers(g.kinds)))
        fragile = options.get("fragile", bool(rng.random() < g.fragile_fraction))
        if isinstance(kind, bool) or not isinstance(kind, (int, np.integer)):
            raise ValueError(f"kind must be an int, got {kind!r}")
        if not 0 <= kind < g.kinds:
            raise ValueError(f"kind must lie in 0..{g.kinds - 1}, got {kind}")
        margin = 0.5 * max(g.item_width, g.tote_width)
        low, high = margin, g.belt_length - margin
        apart = 0.5 * (g.item_width + g.tote_width) + g.gap
        item, tote = options.get("item"), options.get("tote")
        for name, value in (("item", item), ("tote", tote)):
            if value is not None and not (np.isfinite(value) and low <= value <= high):
                raise ValueError(f"{name} must lie in [{low:g}, {high:g}] m, got {value!r}")
        if item is not None and tote is not None and abs(item - tote) < apart:
            raise ValueError(f"the item and the tote must be {apart:g} m apart or more")
        while True:
            x = float(item) if item is not None else float(rng.uniform(low, high))
            t = float(tote) if tote is not None else float(rng.uniform(low, high))
            if abs(x - t) >= apart:
                break
            if item is not None and tote is not None:  # pragma: no cover - checked above
                raise AssertionError
        self._state = np.array([float(kind), x, t, float(bool(fragile))], dtype=np.float64)
        self._stepped = False
        return self.state, {"task": dict(zip(FEATURES, self._state.tolist(), strict=True))}

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Execute a whole action sequence: one episode.

        Args:
            action: An :class:`~ilrl.actions.ActionSequence`, its text, or a
                :class:`SequenceSpace` array.

        Returns:
            ``(state, reward, terminated=True, truncated=False, info)``; see
            :meth:`simulate` for ``info``.
        """
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if self._stepped:
            raise RuntimeError("the episode is over (one step runs a whole sequence); call reset()")
        info = self.simulate(action)
        self._stepped = True
        return self.state, info["reward"], True, False, info

    # --------------------------------------------------------------- physics
    def to_sequence(self, action: Any) -> ActionSequence:
        """An action as a validated :class:`~ilrl.actions.ActionSequence`."""
        return self.action_space.to_sequence(action)

    def reference_positions(self) -> dict[str, np.ndarray]:
        """Each reference point's position ``(x, y, z)`` (m) in the current task."""
        g = self.geometry
        refs = {"item": np.array([self.state[1], 0.0, BELT_Z])}
        for k, b in enumerate(g.bins):
            refs[f"bin_{k}"] = np.array([b, BIN_Y, BIN_Z])
        refs["rest"] = np.array([g.rest_x, REST_Y, REST_Z])
        return refs

    def simulate(self, action: Any) -> dict[str, Any]:
        """Run a sequence on the current task without ending the episode.

        Returns:
            The ``info`` of :meth:`step`: ``reward``, ``success``,
            ``collision``, ``work`` (J), ``reason``, ``item`` (where it ended:
            ``"bin_k"``, ``"belt"``, ``"held"`` or ``"floor"``), ``broken``,
            ``steps_run``, ``collision_step`` (``None`` without one),
            ``trajectory`` (the hand's waypoints, an
            :class:`ilrl.motion.Trajectory`) and ``sequence``.
        """
        seq = self.to_sequence(action)
        g = self.geometry
        kind, item_x, tote_x, fragile = self.state
        refs = self.reference_positions()
        w = _World(hand_x=g.rest_x, item_x=float(item_x))
        work, collision_step = 0.0, None
        points = [refs["rest"]]
        grip = [False]
        for i, step in enumerate(seq):
            ref, target = step.reference, refs[step.reference]
            x1 = float(target[0])
            dx = abs(x1 - w.hand_x)
            if step.primitive == "slide":
                width = g.item_width if w.holding else g.hand_width
                hit = g.blocked(w.hand_x, x1, width, float(tote_x), g.tote_width)
                if w.item == "belt":
                    hit = hit or g.blocked(w.hand_x, x1, width, w.item_x, g.item_width)
                points.append(np.array([0.5 * (w.hand_x + x1), 0.0, BELT_Z]))
                grip.append(w.closed)
                work += _LOWER_RAISE + dx * (_DRAG_PER_M + _FRICTION_PER_M * w.holding)
                if hit:
                    collision_step = i
                    points.append(points[-1])
                    grip.append(w.closed)
                    break
                w.hand_x, w.at_rest, w.on_belt, w.at_bin = x1, False, True, None
                if ref.startswith("bin_"):
                    if w.holding:  # tip the item into the bin
                        w.item, w.item_bin, w.holding, w.closed = "bin", int(ref[4:]), False, False
                        w.broken = w.broken or bool(fragile)
                    w.on_belt, w.at_bin = False, int(ref[4:])
                elif w.holding:
                    w.item_x = x1
                points.append(target if w.at_bin is not None else np.array([x1, 0.0, BELT_Z]))
                grip.append(w.closed)
                continue
            # The other primitives fly.
            if step.primitive == "retract" and w.holding:
                self._release(w)
            points.append(np.array([0.5 * (w.hand_x + x1), 0.0, AIR_Z]))
            grip.append(w.closed)
            # A held item is lifted over the belt's edge and carried.
            work += _LOWER_RAISE + dx * (_FLY_PER_M + _CARRY_PER_M * w.holding)
            work += _LIFT * w.holding
            w.hand_x, w.at_rest, w.on_belt = x1, ref == "rest", False
            w.at_bin = int(ref[4:]) if ref.startswith("bin_") else None
            if step.primitive == "grasp":
                w.closed = True
                if not w.holding and (
                    (ref == "item" and w.item == "belt" and w.item_x == float(item_x))
                    or (ref.startswith("bin_") and w.item == "bin" and w.item_bin == w.at_bin)
                ):
                    w.holding, w.item = True, "held"
            elif step.primitive == "place":
                if w.holding:
                    if ref == "rest":
                        w.holding, w.item, w.closed = False, "floor", False
                    else:
                        self._release(w)
                w.closed = False
            points.append(target)
            grip.append(w.closed)
        collision = collision_step is not None
        success = (
            not collision
            and w.item == "bin"
            and w.item_bin == int(kind)
            and not w.broken
            and w.at_rest
        )
        reason = self._reason(w, collision, success, int(kind))
        return {
            "reward": self.reward(success, collision, work),
            "success": success,
            "collision": collision,
            "work": work,
            "reason": reason,
            "item": f"bin_{w.item_bin}" if w.item == "bin" else w.item,
            "broken": w.broken,
            "steps_run": len(seq) if collision_step is None else collision_step + 1,
            "collision_step": collision_step,
            "trajectory": self._trajectory(points, grip, refs),
            "sequence": str(seq),
        }

    @staticmethod
    def _release(w: _World) -> None:
        """Open the gripper where the hand is: the item lands in a bin or on the belt."""
        if w.at_bin is not None:
            w.item, w.item_bin = "bin", w.at_bin
        else:
            w.item, w.item_x = "belt", w.hand_x
        w.holding, w.closed = False, False

    def _reason(self, w: _World, collision: bool, success: bool, kind: int) -> str:
        if collision:
            return "hit something on the belt"
        if success:
            return "sorted"
        if w.broken:
            return "the fragile item broke"
        if w.item != "bin":
            return f"the item ended {'on the ' + w.item if w.item != 'held' else 'in the hand'}"
        if w.item_bin != kind:
            return f"the item went into bin_{w.item_bin}, not bin_{kind}"
        return "the hand did not return to rest"

    def reward(self, success: bool, collision: bool, work: float) -> float:
        """The paper's eq. (7): -1, 0, or ``work_scale / (work_scale + W)`` on success."""
        if collision:
            return -1.0
        if not success:
            return 0.0
        scale = self.geometry.work_scale
        return float(scale / (scale + max(work, 0.0)))

    @staticmethod
    def _trajectory(
        points: list[np.ndarray], grip: list[bool], refs: dict[str, np.ndarray]
    ) -> Trajectory:
        """The hand's waypoints: the start, then a middle and an end point per step."""
        hand = np.stack([np.asarray(p, dtype=np.float64) for p in points])
        t = np.arange(len(points), dtype=np.float64)
        return Trajectory(t, hand, np.asarray(grip, dtype=bool), refs)
