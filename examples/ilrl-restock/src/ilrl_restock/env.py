"""The restocking station: an item goes from a trolley into its slot on a three-level shelf.

A shelf stands along ``x`` from 0 to ``width`` (m), with boards at three
heights (level 0, 1 and 2: :data:`LEVEL_Z`). A trolley is docked at the
shelf's left end, its deck flush with level 0, so that something standing on
the deck can be slid straight onto the bottom board. Every episode one item
waits on the trolley: a **book** (light), a **parcel** (1 to 9 kg) or a
**crate** (15 to 25 kg, always for level 0). It must go into a marked slot on
its level at ``slot_x``. A **box** (1 kg) already stands on that level at
``box_x``, clear of the slot.

Five primitives, each aimed at a reference point (``item``, the item's place
on the trolley; ``slot_0`` .. ``slot_2``, the slot's ``x`` on each level;
``box``, where the box stands; ``end``, the far end of the item's level;
``rest``, the robot's rest pose in front of the shelf):

- ``grasp:R`` opens the gripper (what it held stays where it stands), flies
  to ``R`` and closes it, holding whatever stands there;
- ``lift:R`` lifts the held object, carries it through the air and sets it
  down at ``R``, then opens the gripper. The arm carries less the higher it
  reaches (``lift_payload`` kg at level 0, down to ``lift_payload_top`` at
  level 2): a heavier object **slips** out of the gripper and drops to the
  floor in front of the shelf (a failure, not a collision);
- ``hoist:R`` does the same with both arms under the object: it carries up to
  ``hoist_payload`` kg at any height, but is slow and costs more work;
- ``slide:R`` keeps the object standing on its board and drags it along to
  ``R``'s ``x`` (from the trolley onto level 0, or along a level). Whatever
  stands in the swept stretch is hit: a **collision**. Towards ``rest``, in
  front of the shelf, it drags the object over the board's front edge, where
  it drops;
- ``retract:R`` opens the gripper and flies to ``R``.

Setting an object down where another one stands is a collision too; flights
in front of the shelf never collide. So a book or a parcel is lifted into its
slot (``grasp:item lift:slot_k retract:rest``) wherever the box stands, and a
heavy parcel for a high level must be hoisted instead. A crate cannot be
carried at all: it is slid off the trolley along the bottom board, which
works where the box stands beyond the slot and hits the box where it stands
between the trolley and the slot; there the box is first moved out of the way
(``grasp:box lift:end grasp:item slide:slot_0 retract:rest``). The outcome of
a sequence follows from these rules and the state alone.

State (:data:`FEATURES`): the item's kind and its level (task classes), the
slot's and the box's positions (m) and the item's mass (kg) (continuous).
Reward (the paper's eq. 7): -1 on a collision, 0 on a failure and
``work_scale / (work_scale + W)`` on a success, where ``W`` is the work the
robot did (J): success means the item stands in its slot, nothing lies on the
floor and the hand is back at rest with the gripper open.

Example:
    >>> env = RestockEnv()
    >>> task = {"kind": 2, "level": 0, "slot": 0.5, "box": 1.0, "mass": 20.0}
    >>> obs, info = env.reset(seed=0, options=task)
    >>> env.simulate("grasp:item slide:slot_0 retract:rest")["success"]
    True
    >>> obs, info = env.reset(seed=0, options={**task, "slot": 0.9, "box": 0.4})
    >>> env.simulate("grasp:item slide:slot_0 retract:rest")["collision"]  # the box is in the way
    True
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ilrl.actions import ActionSequence, ActionSpace
from ilrl.motion import Trajectory
from ilrl.tasks import StateLayout
from ilrl.tasks.spaces import SequenceSpace

__all__ = [
    "FEATURES",
    "KINDS",
    "LEVEL_Z",
    "PRIMITIVES",
    "RestockEnv",
    "RestockGeometry",
    "state_layout",
]

#: The motion primitives.
PRIMITIVES = ("grasp", "lift", "hoist", "slide", "retract")

#: The kinds of item, by their index in the state.
KINDS = ("book", "parcel", "crate")

#: The state's features, in order.
FEATURES = ("kind", "level", "slot_x", "box_x", "mass")

#: Heights (m) of the three boards; the trolley's deck is flush with level 0.
LEVEL_Z = (0.3, 0.8, 1.3)
#: Where the item waits on the trolley (m, left of the shelf).
TROLLEY_X = -0.25
#: The trolley's deck along ``x`` (m): from here to the shelf's left end.
TROLLEY_LEFT = -0.5
#: The rest pose (x, y, z) (m): in front of the shelf's middle, above level 1.
REST_Y, REST_Z = -0.6, 1.0
#: Depth (y, m) of the hand's path in the middle of each primitive: in the
#: shelf for a slide, in front of it for the flights (the segmenter reads these).
PATH_Y = {"slide": 0.0, "lift": -0.25, "grasp": -0.45, "retract": -0.45, "hoist": -0.7}

# Widths (m) along the shelf, and masses (kg).
_WIDTH = {"book": 0.05, "parcel": 0.30, "crate": 0.40, "box": 0.15}
_HAND_WIDTH = 0.04
_MASS = {"book": (0.3, 1.5), "parcel": (1.0, 9.0), "crate": (15.0, 25.0)}
_BOX_MASS = 1.0
_G = 9.81

# Work (J) of the primitives.
_FLY_MOVE, _FLY_PER_M = 0.5, 2.0  # any move of the hand, and per metre of flight
_LIFT_CLEAR = 0.05  # an object is raised this much (m) over its board to carry it
_CARRY_PER_KG_M = 0.5  # carrying, per kg and metre
_HOIST_MOVE, _HOIST_TOOL = 3.0, 3.0  # the hoist's set-up (J), and its arms' extra load (kg)
_SLIDE_MOVE, _SLIDE_PER_M = 1.5, 1.0  # lowering and aligning the hand; dragging it, per metre
_FRONT_DEPTH = 0.3  # from where objects stand on a board to its front edge (m)


def state_layout(names: tuple[str, ...] = FEATURES) -> StateLayout:
    """The restocking state's layout: the item's kind and level name the task class.

    Features 0 (kind) and 1 (level) are context features; 2 and 3 (the slot's
    and the box's positions) and 4 (the item's mass) continuous ones. A slide
    is local: it drags an object along a board, past the box from one
    position and into it from the next.
    """
    return StateLayout(continuous=(2, 3, 4), context=(0, 1), names=names, local=("slide",))


@dataclass(frozen=True)
class RestockGeometry:
    """The shelf, the arm's payloads and the mix of items.

    Args:
        width: Length of the shelf's boards (m).
        parcel_fraction: Probability that the item is a parcel.
        crate_fraction: Probability that it is a crate (the rest are books).
        lift_payload: The most (kg) ``lift`` carries at level 0.
        lift_payload_top: ... and at level 2 (linear in the height between).
        hoist_payload: The most (kg) ``hoist`` carries, at any height.
        friction: Friction coefficient of an object slid along a board.
        work_scale: ``W`` (J) at which a success earns reward 0.5.

    Raises:
        ValueError: If a value is out of range.
    """

    width: float = 1.4
    parcel_fraction: float = 1.0 / 3.0
    crate_fraction: float = 1.0 / 3.0
    lift_payload: float = 10.0
    lift_payload_top: float = 4.0
    hoist_payload: float = 12.0
    friction: float = 0.3
    work_scale: float = 30.0
    #: Least clearance (m) between the slot's free space and the box.
    gap: float = field(default=0.03, init=False)

    def __post_init__(self) -> None:
        problems = []
        for name in ("width", "lift_payload", "lift_payload_top", "hoist_payload", "work_scale"):
            if not getattr(self, name) > 0:
                problems.append(f"{name} must be > 0, got {getattr(self, name)!r}")
        if not self.friction >= 0:
            problems.append(f"friction must be >= 0, got {self.friction!r}")
        for name in ("parcel_fraction", "crate_fraction"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                problems.append(f"{name} must lie in [0, 1], got {getattr(self, name)!r}")
        if self.parcel_fraction + self.crate_fraction > 1.0 + 1e-12:
            problems.append("parcel_fraction + crate_fraction must be at most 1")
        if self.lift_payload_top > self.lift_payload:
            problems.append("lift_payload_top must not exceed lift_payload")
        if not 1.2 <= self.width <= 2.0:
            problems.append(f"width must lie in [1.2, 2] m, got {self.width!r}")
        if self.hoist_payload >= _MASS["crate"][0]:
            problems.append(f"hoist_payload must be below a crate's {_MASS['crate'][0]:g} kg")
        if problems:
            raise ValueError("invalid RestockGeometry: " + "; ".join(problems))

    @property
    def slot_range(self) -> tuple[float, float]:
        """Where the slot's centre lies along the shelf (m)."""
        return 0.35, round(self.width - 0.4, 9)

    @property
    def box_range(self) -> tuple[float, float]:
        """Where the box's centre lies along the shelf (m)."""
        return 0.1, round(self.width - 0.25, 9)

    @property
    def end_x(self) -> float:
        """The far end of a level: where ``end`` points."""
        return round(self.width - 0.1, 9)

    @property
    def rest_x(self) -> float:
        """Where along the shelf the rest pose is: its middle."""
        return 0.5 * self.width

    @property
    def apart(self) -> float:
        """The least distance (m) between the slot's and the box's centres."""
        return 0.5 * (_WIDTH["crate"] + _WIDTH["box"]) + self.gap

    @property
    def references(self) -> tuple[str, ...]:
        """The reference points' names."""
        return ("item", "slot_0", "slot_1", "slot_2", "box", "end", "rest")

    def action_space(self, max_length: int = 12) -> ActionSpace:
        """The station's primitives and reference points."""
        return ActionSpace(PRIMITIVES, self.references, max_length=max_length)

    def lift_limit(self, z: float) -> float:
        """The most (kg) ``lift`` carries to height ``z`` (m)."""
        frac = (z - LEVEL_Z[0]) / (LEVEL_Z[-1] - LEVEL_Z[0])
        frac = min(max(frac, 0.0), 1.0)
        return self.lift_payload + frac * (self.lift_payload_top - self.lift_payload)

    def span(self, surface: int) -> tuple[float, float]:
        """The stretch of ``x`` a surface holds: level 0 with the trolley's deck, or a board."""
        return (TROLLEY_LEFT if surface == 0 else 0.0), self.width


@dataclass
class _Object:
    """Something that stands on a surface (a level; ``None``: on the floor)."""

    name: str
    surface: int | None
    x: float
    mass: float
    width: float


@dataclass
class _Hand:
    pos: np.ndarray
    surface: int | None = None  # the level the hand is at (``None``: in the air, at rest)
    holding: _Object | None = None
    closed: bool = False


class RestockEnv(gym.Env):
    """Put the item from the trolley into its slot on the shelf (see the module docs).

    One episode is one whole action sequence: ``reset`` draws an item, its
    level, its slot and the box; ``step`` executes a sequence and always
    terminates.

    Args:
        geometry: The station (default: :class:`RestockGeometry`'s defaults).
        max_length: The longest admissible sequence.
        render_mode: Only ``None``: the station draws nothing.
    """

    metadata = {"render_modes": []}  # noqa: RUF012 - Gymnasium's convention

    def __init__(
        self,
        geometry: RestockGeometry | None = None,
        *,
        max_length: int = 12,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None:
            raise ValueError(f"the restock station draws nothing; got render_mode={render_mode!r}")
        self.render_mode = render_mode
        self.geometry = geometry if geometry is not None else RestockGeometry()
        g = self.geometry
        self.action_sequence_space = g.action_space(max_length)
        self.action_space = SequenceSpace(self.action_sequence_space)
        # The continuous features' true bounds: the learner maps them to [0, 1].
        self.observation_space = spaces.Box(
            low=np.array([0.0, 0.0, g.slot_range[0], g.box_range[0], _MASS["book"][0]]),
            high=np.array([2.0, 2.0, g.slot_range[1], g.box_range[1], _MASS["crate"][1]]),
            dtype=np.float64,
        )
        self.state_layout = state_layout()
        self._state: np.ndarray | None = None
        self._stepped = False

    # ------------------------------------------------------------- episodes
    @property
    def state(self) -> np.ndarray:
        """The current state (a copy): kind, level, slot x, box x, mass."""
        if self._state is None:
            raise RuntimeError("call reset() first")
        return self._state.copy()

    @property
    def kind(self) -> str:
        """The current item's kind: ``"book"``, ``"parcel"`` or ``"crate"``."""
        return KINDS[int(self.state[0])]

    @property
    def level(self) -> int:
        """The level the current item goes to."""
        return int(self.state[1])

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Draw an item, its level, its slot and the box from ``self.np_random``.

        Args:
            seed: Seeds ``self.np_random`` (Gymnasium's convention).
            options: May fix ``kind`` (0 book, 1 parcel, 2 crate), ``level``
                (0..2; a crate's is 0), ``slot`` and ``box`` (positions in
                m) and ``mass`` (kg, within the kind's range).

        Returns:
            The state and ``{"task": {...}}``, the state by name.

        Raises:
            ValueError: For an unknown option or a value out of range.
        """
        super().reset(seed=seed)
        g, rng = self.geometry, self.np_random
        options = dict(options or {})
        unknown = sorted(set(options) - {"kind", "level", "slot", "box", "mass"})
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; use kind, level, slot, box, mass")
        p = (1.0 - g.parcel_fraction - g.crate_fraction, g.parcel_fraction, g.crate_fraction)
        kind = options.get("kind", int(rng.choice(3, p=np.clip(p, 0.0, 1.0) / sum(p))))
        _check_int("kind", kind, 3)
        crate = KINDS[kind] == "crate"
        level = options.get("level", 0 if crate else int(rng.integers(3)))
        _check_int("level", level, 3)
        if crate and level != 0:
            raise ValueError("a crate goes to level 0")
        low, high = _MASS[KINDS[kind]]
        mass = options.get("mass", float(rng.uniform(low, high)))
        if not (np.isfinite(mass) and low <= mass <= high):
            raise ValueError(f"a {KINDS[kind]}'s mass must lie in [{low:g}, {high:g}] kg")
        slot, box = options.get("slot"), options.get("box")
        for name, value, (a, b) in (("slot", slot, g.slot_range), ("box", box, g.box_range)):
            if value is not None and not (np.isfinite(value) and a <= value <= b):
                raise ValueError(f"{name} must lie in [{a:g}, {b:g}] m, got {value!r}")
        if slot is not None and box is not None and abs(slot - box) < g.apart:
            raise ValueError(f"the slot and the box must be {g.apart:g} m apart or more")
        while True:
            s = float(slot) if slot is not None else float(rng.uniform(*g.slot_range))
            b = float(box) if box is not None else float(rng.uniform(*g.box_range))
            if abs(s - b) >= g.apart:
                break
        self._state = np.array([float(kind), float(level), s, b, float(mass)], dtype=np.float64)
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
        _, level, slot_x, box_x, _ = self.state
        z = LEVEL_Z[int(level)]
        refs = {"item": np.array([TROLLEY_X, 0.0, LEVEL_Z[0]])}
        for j, zj in enumerate(LEVEL_Z):
            refs[f"slot_{j}"] = np.array([slot_x, 0.0, zj])
        refs["box"] = np.array([box_x, 0.0, z])
        refs["end"] = np.array([g.end_x, 0.0, z])
        refs["rest"] = np.array([g.rest_x, REST_Y, REST_Z])
        return refs

    def _surface_of(self, ref: str) -> int | None:
        """The level a reference point lies on (``None`` for the rest pose)."""
        if ref == "rest":
            return None
        if ref == "item":
            return 0
        if ref.startswith("slot_"):
            return int(ref[5:])
        return self.level

    def simulate(self, action: Any) -> dict[str, Any]:
        """Run a sequence on the current task without ending the episode.

        Returns:
            The ``info`` of :meth:`step`: ``reward``, ``success``,
            ``collision``, ``work`` (J), ``reason``, ``slipped`` (whether a
            carried object slipped out of the gripper), ``item`` (where the
            item ended: ``"slot"``, ``"level_k"``, ``"floor"``), ``steps_run``,
            ``collision_step`` (``None`` without one), ``trajectory`` (the
            hand's waypoints, an :class:`ilrl.motion.Trajectory`) and
            ``sequence``.
        """
        seq = self.to_sequence(action)
        kind, level, slot_x, box_x, mass = self.state
        name = KINDS[int(kind)]
        refs = self.reference_positions()
        item = _Object("item", 0, TROLLEY_X, float(mass), _WIDTH[name])
        box = _Object("box", int(level), float(box_x), _BOX_MASS, _WIDTH["box"])
        objects = (item, box)
        hand = _Hand(refs["rest"].copy())
        work, collision_step, slipped = 0.0, None, False
        points, grip = [refs["rest"]], [False]
        for i, step in enumerate(seq):
            prim, ref, target = step.primitive, step.reference, refs[step.reference]
            surface = self._surface_of(ref)
            start, closed = hand.pos, hand.closed
            if prim == "slide":
                hit, w = self._slide(hand, target, surface is None, objects)
                work += w
                end = hand.pos
            else:
                if prim in ("grasp", "retract"):
                    hand.holding, hand.closed = None, False
                    hit, w = False, _flight(start, target)
                else:
                    hit, w, slip = self._carry(hand, prim, ref, target, surface, objects)
                    slipped = slipped or slip
                work += w
                hand.pos, hand.surface = target.copy(), surface
                if prim == "grasp":
                    hand.closed = True
                    hand.holding = next(
                        (
                            o
                            for o in objects
                            if surface is not None
                            and o.surface == surface
                            and abs(o.x - float(target[0])) < 1e-6
                        ),
                        None,
                    )
                end = target
            middle = 0.5 * (start + end)
            middle[1] = PATH_Y[prim]
            if prim != "slide":
                middle[2] = max(start[2], end[2]) + 0.1
            points.append(middle)
            grip.append(closed if prim in ("slide", "lift", "hoist") else False)
            if hit:
                collision_step = i
                points.append(middle.copy())
                grip.append(grip[-1])
                break
            points.append(np.array(end, dtype=np.float64))
            grip.append(hand.closed)
        collision = collision_step is not None
        back = bool((hand.pos == refs["rest"]).all())
        at_rest = hand.surface is None and not hand.closed and back
        in_slot = item.surface == int(level) and abs(item.x - float(slot_x)) < 1e-6
        on_floor = item.surface is None or box.surface is None
        success = not collision and in_slot and not on_floor and at_rest
        reason = self._reason(collision, success, slipped, item, box, in_slot, at_rest)
        return {
            "reward": self.reward(success, collision, work),
            "success": success,
            "collision": collision,
            "work": work,
            "reason": reason,
            "slipped": slipped,
            "item": "slot" if in_slot else _where(item),
            "steps_run": len(seq) if collision_step is None else collision_step + 1,
            "collision_step": collision_step,
            "trajectory": _trajectory(points, grip, refs),
            "sequence": str(seq),
        }

    def _carry(
        self,
        hand: _Hand,
        prim: str,
        ref: str,
        target: np.ndarray,
        surface: int | None,
        objects: tuple[_Object, ...],
    ) -> tuple[bool, float, bool]:
        """``lift`` or ``hoist`` to ``target``: (collision, work, slipped); opens the gripper."""
        g = self.geometry
        work = _flight(hand.pos, target)
        obj, hand.holding, hand.closed = hand.holding, None, False
        hoist = prim == "hoist"
        if hoist:
            work += _HOIST_MOVE
        if obj is None:
            return False, work, False
        z0 = LEVEL_Z[obj.surface] if obj.surface is not None else 0.0
        z1 = float(target[2])
        load = obj.mass + (_HOIST_TOOL if hoist else 0.0)
        limit = g.hoist_payload if hoist else g.lift_limit(max(z0, z1))
        if obj.mass > limit:  # it slips as soon as it leaves the board
            obj.surface = None
            return False, work + obj.mass * _G * _LIFT_CLEAR, True
        dist = math.hypot(target[0] - hand.pos[0], target[2] - hand.pos[2])
        work += load * _G * (max(z1 - z0, 0.0) + _LIFT_CLEAR) + _CARRY_PER_KG_M * load * dist
        x = float(target[0])
        if surface is None:  # let go in the air
            obj.surface = None
            return False, work, False
        hit = any(
            o is not obj and o.surface == surface and _overlap(x, obj.width, o.x, o.width)
            for o in objects
        )
        if not hit:
            obj.surface, obj.x = surface, x
        return hit, work, False

    def _slide(
        self, hand: _Hand, target: np.ndarray, off_front: bool, objects: tuple[_Object, ...]
    ) -> tuple[bool, float]:
        """Drag the hand (and what it holds) along its surface to ``target``'s ``x``.

        Towards the rest pose (``off_front``), which lies in front of the
        shelf, the hand drags what it holds over the board's front edge,
        where it drops to the floor, and carries on to rest. Returns
        ``(collision, work)``.
        """
        g = self.geometry
        x0, x1 = float(hand.pos[0]), float(target[0])
        dx = abs(x1 - x0)
        obj = hand.holding
        if hand.surface is None:  # in the air: the hand sweeps along, touching nothing
            hand.pos = np.array([x1, hand.pos[1], hand.pos[2]])
            return False, _FLY_MOVE + _FLY_PER_M * dx
        s = hand.surface
        width = obj.width if obj is not None else _HAND_WIDTH
        mass = obj.mass if obj is not None else 0.0
        if off_front:
            work = _SLIDE_MOVE + _FRONT_DEPTH * (_SLIDE_PER_M + g.friction * mass * _G)
            if obj is not None:
                obj.surface, hand.holding, hand.closed = None, None, False
            work += _flight(np.array([x0, 0.0, LEVEL_Z[s]]), target)
            hand.pos, hand.surface = target.copy(), None
            return False, work
        work = _SLIDE_MOVE + dx * (_SLIDE_PER_M + g.friction * mass * _G)
        low, high = min(x0, x1) - 0.5 * width, max(x0, x1) + 0.5 * width
        for o in objects:
            if o is not obj and o.surface == s and low <= o.x + 0.5 * o.width:
                if o.x - 0.5 * o.width <= high:
                    return True, work
        hand.pos = np.array([x1, 0.0, LEVEL_Z[s]])
        if obj is not None:
            a, b = g.span(s)
            if a <= x1 <= b:
                obj.x = x1
            else:  # pushed off the end of its board
                obj.surface, hand.holding = None, None
        return False, work

    @staticmethod
    def _reason(
        collision: bool,
        success: bool,
        slipped: bool,
        item: _Object,
        box: _Object,
        in_slot: bool,
        at_rest: bool,
    ) -> str:
        if collision:
            return "hit something on the shelf"
        if success:
            return "stocked"
        if slipped:
            return "too heavy for that primitive at that height: it slipped and dropped"
        if item.surface is None or box.surface is None:
            return f"the {'item' if item.surface is None else 'box'} ended on the floor"
        if not in_slot:
            return "the item is not in its slot"
        return "the hand did not return to rest" if not at_rest else "failed"

    def reward(self, success: bool, collision: bool, work: float) -> float:
        """The paper's eq. (7): -1, 0, or ``work_scale / (work_scale + W)`` on success."""
        if collision:
            return -1.0
        if not success:
            return 0.0
        scale = self.geometry.work_scale
        return float(scale / (scale + max(work, 0.0)))


def _check_int(name: str, value: Any, n: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an int, got {value!r}")
    if not 0 <= value < n:
        raise ValueError(f"{name} must lie in 0..{n - 1}, got {value}")


def _flight(a: np.ndarray, b: np.ndarray) -> float:
    """Work (J) of the hand's flight from ``a`` to ``b``."""
    return _FLY_MOVE + _FLY_PER_M * math.hypot(b[0] - a[0], b[2] - a[2])


def _overlap(x: float, w: float, y: float, v: float) -> bool:
    """Whether footprints ``[x - w/2, x + w/2]`` and ``[y - v/2, y + v/2]`` touch."""
    return bool(abs(x - y) <= 0.5 * (w + v))


def _where(obj: _Object) -> str:
    return "floor" if obj.surface is None else f"level_{obj.surface}"


def _trajectory(
    points: list[np.ndarray], grip: list[bool], refs: dict[str, np.ndarray]
) -> Trajectory:
    """The hand's waypoints: the start, then a middle and an end point per step."""
    hand = np.stack([np.asarray(p, dtype=np.float64) for p in points])
    t = np.arange(len(points), dtype=np.float64)
    return Trajectory(t, hand, np.asarray(grip, dtype=bool), refs)
