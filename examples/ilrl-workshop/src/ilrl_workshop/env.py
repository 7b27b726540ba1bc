"""The workshop: a robot puts a tool away, on its rack or into a job bin.

A mobile manipulator is docked at the front of a workbench. The bench top is
a rectangle, ``x`` along the bench from 0 to ``bench_length`` and ``y`` from
the front edge (0, where the robot stands) to the back edge (``bench_depth``,
where a pegboard hangs on the wall); the arm's shoulder stands in front of
the bench's middle, ``shoulder_y`` before its front edge. Every episode one
tool lies somewhere on the bench, a bench grinder stands somewhere else, and
the robot is told where the tool goes:

- its **rack** (its home): the screwdriver's hook ``hook_0`` and the
  hammer's hook ``hook_1`` on the pegboard, or, for the cordless drill, its
  charger on the bench (``charger``), where the drill only charges once it is
  pressed down into the cradle;
- the **bin**: a job bin hung on the bench's right end, its rim level with
  the bench top (``bin``), into which a tool can be dropped or slid over the
  edge.

Five primitives, each aimed at a reference point (``tool``, where the tool
lies at the start; ``front`` and ``back``, two marked spots on the bench;
``charger``; ``hook_0``, ``hook_1``; ``bin``; ``rest``, above the bench's
front edge; every reference point's ``(x, y)`` lies on the bench top or its
edge):

- ``grasp:R`` opens the gripper (setting down what it holds), flies to
  ``R`` and closes it, holding the tool if it lies there;
- ``lift:R`` carries the held tool through the air to ``R`` and lets go of it
  there: on its hook, into the bin, or onto the bench. The arm holds a mass
  ``m`` at a horizontal distance ``d`` from its shoulder only while
  ``m * d <= torque_limit`` and ``m <= payload``: a tool too heavy where it
  is (or where it goes) is not lifted, the gripper opens and the hand moves
  on to ``R`` empty. That failure is harmless: nothing is hit, the tool stays
  where it lay. The drill is always too heavy; the hammer is too heavy in the
  bench's back corners, far from the shoulder;
- ``slide:R`` lowers the hand onto the bench and drags it straight to ``R``
  (in the bench plane); a held tool slides with it and drops into the bin
  when dragged to ``bin``. The swept path (as wide as the held tool, or the
  hand) must clear the grinder and any tool lying on the bench: otherwise it
  is a *collision*. Sliding is cheaper than lifting, and it is the only way to
  move the drill;
- ``press:R`` opens the gripper (setting down what it holds), flies to ``R``
  and presses down there: a drill lying on its charger is seated;
- ``retract:R`` opens the gripper (setting down what it holds) and flies to
  ``R``.

Flights never collide. The outcome of a sequence follows from these rules
and the state alone. Success: the tool is where it goes (on its own hook, a
drill seated in its charger, or in the bin) and the hand is back at
``rest``, without a collision.

State (:data:`FEATURES`): the tool (0 screwdriver, 1 hammer, 2 drill) and
the target (0 rack, 1 bin) name the task class; the tool's and the grinder's
positions on the bench, ``(x, y)`` in m, are continuous. Reward (the paper's
eq. 7): -1 on a collision, 0 on a failure and ``work_scale / (work_scale +
W)`` on a success, where ``W`` is the work the robot did (J).

Example:
    >>> env = WorkshopEnv()
    >>> task = {"tool": 1, "target": 0, "tool_xy": (0.9, 0.3), "grinder_xy": (1.25, 0.33)}
    >>> obs, info = env.reset(seed=0, options=task)
    >>> env.simulate("grasp:tool lift:hook_1 retract:rest")["success"]
    True
    >>> env.simulate("grasp:tool slide:bin retract:rest")["collision"]  # the grinder is in the way
    True
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ilrl.actions import ActionSequence, ActionSpace, Step
from ilrl.motion import Trajectory
from ilrl.tasks import StateLayout
from ilrl.tasks.spaces import SequenceSpace

__all__ = [
    "FEATURES",
    "PRIMITIVES",
    "REFERENCES",
    "TARGETS",
    "TOOLS",
    "WorkshopEnv",
    "WorkshopGeometry",
    "candidate_plans",
    "state_layout",
]

#: The motion primitives.
PRIMITIVES = ("grasp", "lift", "slide", "press", "retract")

#: The reference points.
REFERENCES = ("tool", "front", "back", "charger", "hook_0", "hook_1", "bin", "rest")

#: The tools, by the value of feature ``tool``.
TOOLS = ("screwdriver", "hammer", "drill")

#: The targets, by the value of feature ``target``.
TARGETS = ("rack", "bin")

#: The state's features, in order.
FEATURES = ("tool", "target", "tool_x", "tool_y", "grinder_x", "grinder_y")

#: The bench points a tool may be slid or set down on on its way (teacher's plans).
WAYPOINTS = ("front", "back", "charger", "hook_0", "hook_1")

#: Heights (m) of the hand: on the bench, the middle of each kind of move, at rest.
BENCH_Z = 0.02
PRESS_Z, FLY_Z, LIFT_Z = 0.2, 0.35, 0.7
#: Heights (m) of the reference points off the bench top.
HOOK_Z, BIN_Z, REST_Z = 0.6, -0.1, 0.5

_G = 9.81
_MOVE = 0.3  # work (J) of lowering and raising the hand, per step
_FLY_PER_M = 1.0  # the hand's flight, per metre
_CARRY_PER_M = 1.0  # ... and extra per kg held
_DRAG_PER_M = 0.5  # the hand dragged along the bench, per metre
_FRICTION = 0.3  # friction coefficient of a tool sliding on the bench
_LIFT_Z = 0.3  # a tool is lifted this high over the bench (m) ...
_HANG_Z = 0.6  # ... and this high to hang it on a hook
_PRESS = 0.5  # pressing down
#: The reference points on the bench top (the others lie above its edge, or below: the bin).
_ON_BENCH = ("tool", "front", "back", "charger")


def state_layout(names: tuple[str, ...] = FEATURES) -> StateLayout:
    """The workshop state's layout: the tool and the target name the task class.

    Features 0 (tool) and 1 (target) are context features, 2-5 (the tool's
    and the grinder's ``x, y``) continuous ones. A slide is local: it drags
    along the bench, clear of the grinder from one position and into it from
    the next.
    """
    return StateLayout(continuous=(2, 3, 4, 5), context=(0, 1), names=names, local=("slide",))


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """The distance from point ``p`` to the segment ``a``-``b`` (2-D)."""
    ax, ay, px, py = float(a[0]), float(a[1]), float(p[0]), float(p[1])
    dx, dy = float(b[0]) - ax, float(b[1]) - ay
    n = dx * dx + dy * dy
    u = 0.0 if n == 0.0 else min(1.0, max(0.0, ((px - ax) * dx + (py - ay) * dy) / n))
    return math.hypot(px - ax - u * dx, py - ay - u * dy)


@dataclass(frozen=True)
class WorkshopGeometry:
    """The bench, the arm and the tools.

    Args:
        bench_length: Length of the bench along ``x`` (m).
        bench_depth: Depth of the bench along ``y`` (m).
        shoulder_y: How far in front of the bench's front edge the arm's
            shoulder stands (m); it stands at the bench's middle in ``x``.
        masses: Mass (kg) of the screwdriver, the hammer and the drill.
        widths: Width (m) of each tool, as it slides.
        hand_width: Width of the empty hand as it slides (m).
        grinder_radius: Radius of the grinder's footprint (m).
        payload: The most mass the arm lifts at all (kg).
        torque_limit: The most ``mass * distance`` from the shoulder the arm
            holds in the air (kg m).
        rack_fraction: Probability that the tool goes to its rack (else to
            the bin).
        clearance: Least distance (m) from the tool and the grinder to the
            marked spots, and between the tool and the grinder's edge.
        work_scale: ``W`` (J) at which a success earns reward 0.5.

    Raises:
        ValueError: If a value is out of range, or the bench cannot hold the
            marked spots.
    """

    bench_length: float = 1.6
    bench_depth: float = 0.7
    shoulder_y: float = 0.1
    masses: tuple[float, float, float] = (0.3, 1.0, 3.0)
    widths: tuple[float, float, float] = (0.04, 0.06, 0.12)
    hand_width: float = 0.05
    grinder_radius: float = 0.1
    payload: float = 2.0
    torque_limit: float = 0.85
    rack_fraction: float = 0.5
    clearance: float = 0.08
    work_scale: float = 10.0
    spots: dict[str, tuple[float, float, float]] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        problems = []
        for name in ("bench_length", "bench_depth", "hand_width", "grinder_radius", "payload"):
            if not getattr(self, name) > 0:
                problems.append(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("shoulder_y", "clearance"):
            if not getattr(self, name) >= 0:
                problems.append(f"{name} must be >= 0, got {getattr(self, name)!r}")
        for name in ("torque_limit", "work_scale"):
            if not getattr(self, name) > 0:
                problems.append(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("masses", "widths"):
            value = getattr(self, name)
            if len(value) != 3 or not all(v > 0 for v in value):
                problems.append(f"{name} must be three values > 0, got {value!r}")
        if not 0.0 <= self.rack_fraction <= 1.0:
            problems.append(f"rack_fraction must lie in [0, 1], got {self.rack_fraction!r}")
        if not problems and (self.bench_length < 1.0 or self.bench_depth < 0.5):
            problems.append("the bench must be at least 1.0 m long and 0.5 m deep")
        if problems:
            raise ValueError("invalid WorkshopGeometry: " + "; ".join(problems))
        L, D = self.bench_length, self.bench_depth
        spots = {
            "front": (0.5 * L, 0.2 * D, BENCH_Z),
            "back": (0.5 * L, 0.8 * D, BENCH_Z),
            "charger": (0.1 * L, 0.8 * D, BENCH_Z),
            "hook_0": (0.3 * L, D, HOOK_Z),
            "hook_1": (0.65 * L, D, HOOK_Z),
            "bin": (L, 0.2 * D, BIN_Z),
            "rest": (0.5 * L, 0.0, REST_Z),
        }
        object.__setattr__(self, "spots", spots)

    @property
    def shoulder(self) -> np.ndarray:
        """The arm's shoulder ``(x, y)`` (m)."""
        return np.array([0.5 * self.bench_length, -self.shoulder_y])

    def reach(self, tool: int) -> float:
        """How far from the shoulder (m) the arm can hold the tool in the air (0: not at all)."""
        m = self.masses[tool]
        return 0.0 if m > self.payload else self.torque_limit / m

    def liftable(self, tool: int, xy: np.ndarray) -> bool:
        """Whether the arm can hold the tool in the air at ``xy``."""
        dx, dy = float(xy[0]) - 0.5 * self.bench_length, float(xy[1]) + self.shoulder_y
        return math.hypot(dx, dy) <= self.reach(tool)

    def home(self, tool: int) -> str:
        """The reference point of the tool's rack."""
        return ("hook_0", "hook_1", "charger")[tool]

    def action_space(self, max_length: int = 12) -> ActionSpace:
        """The workshop's primitives and reference points."""
        return ActionSpace(PRIMITIVES, REFERENCES, max_length=max_length)


def candidate_plans(tool: int, target: int, geometry: WorkshopGeometry) -> list[ActionSequence]:
    """The sequences a person would consider to put the tool away, working or not.

    Grasp the tool, move it on the bench through up to two waypoints
    (:data:`WAYPOINTS`, each by a slide or a lift), move it to where it goes
    (slide or lift; the drill's charger then takes a ``press``), and go back
    to rest. The teacher picks the cheapest that succeeds; the env draws
    only states in which one does.
    """
    goal = "bin" if target == 1 else geometry.home(tool)
    ending = [Step("press", goal)] if goal == "charger" else []
    moves = [Step(p, w) for w in WAYPOINTS for p in ("slide", "lift")]
    plans = []
    for n in range(3):
        for via in itertools.product(moves, repeat=n):
            if n == 2 and via[0].reference == via[1].reference:
                continue
            for last in ("slide", "lift"):
                steps = [Step("grasp", "tool"), *via, Step(last, goal), *ending]
                plans.append(ActionSequence([*steps, Step("retract", "rest")]))
    return plans


@dataclass
class _World:
    """What executing a sequence changes: the hand, the gripper and the tool."""

    hand: np.ndarray
    hand_z: float
    closed: bool = False
    holding: bool = False
    place: str = "bench"  # the tool: "bench", "held", "hook_0", "hook_1", "bin", "floor"
    tool_xy: np.ndarray = field(default_factory=lambda: np.zeros(2))
    seated: bool = False
    at: str = "rest"  # the reference point the hand is at ("" when between)


class WorkshopEnv(gym.Env):
    """Put a tool away, on its rack or into the bin (see the module docs).

    One episode is one whole action sequence: ``reset`` draws a tool, a
    target and the positions, ``step`` executes a sequence and always
    terminates.

    Args:
        geometry: The workshop (default: :class:`WorkshopGeometry`'s defaults).
        max_length: The longest admissible sequence.
        render_mode: Only ``None``: the workshop draws nothing.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(
        self,
        geometry: WorkshopGeometry | None = None,
        *,
        max_length: int = 12,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None:
            raise ValueError(f"the workshop renders nothing; got render_mode={render_mode!r}")
        self.render_mode = render_mode
        self.geometry = geometry if geometry is not None else WorkshopGeometry()
        g = self.geometry
        self.action_sequence_space = g.action_space(max_length)
        self.action_space = SequenceSpace(self.action_sequence_space)
        L, D = g.bench_length, g.bench_depth
        # The continuous features' true bounds: the learner maps them to [0, 1].
        self.observation_space = spaces.Box(
            low=np.zeros(6), high=np.array([2.0, 1.0, L, D, L, D]), dtype=np.float64
        )
        self.state_layout = state_layout()
        self._state: np.ndarray | None = None
        self._stepped = False
        #: States drawn again by the last ``reset`` because no plan solved them.
        self.redrawn = 0

    # ------------------------------------------------------------- episodes
    @property
    def state(self) -> np.ndarray:
        """The current state (a copy): tool, target, tool x, y, grinder x, y."""
        if self._state is None:
            raise RuntimeError("call reset() first")
        return self._state.copy()

    @property
    def tool(self) -> int:
        """The current tool (0 screwdriver, 1 hammer, 2 drill)."""
        return int(self.state[0])

    @property
    def target(self) -> int:
        """The current target (0 rack, 1 bin)."""
        return int(self.state[1])

    @property
    def goal(self) -> str:
        """The reference point the tool goes to."""
        return "bin" if self.target == 1 else self.geometry.home(self.tool)

    def _valid_positions(self, tool_xy: np.ndarray, grinder_xy: np.ndarray) -> str | None:
        """Why the positions are not a valid layout (``None``: they are)."""
        g = self.geometry
        spots = [np.array(p[:2]) for p in g.spots.values()]
        if min(np.linalg.norm(tool_xy - s) for s in spots) < g.clearance:
            return "the tool lies on a marked spot"
        if min(np.linalg.norm(grinder_xy - s) for s in spots) < g.clearance + g.grinder_radius:
            return "the grinder stands on a marked spot"
        if np.linalg.norm(tool_xy - grinder_xy) < g.grinder_radius + g.clearance:
            return "the tool and the grinder overlap"
        return None

    def _bounds(self, margin: float) -> tuple[np.ndarray, np.ndarray]:
        g = self.geometry
        return (
            np.array([margin, margin]),
            np.array([g.bench_length - margin, g.bench_depth - margin]),
        )

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Draw a tool, a target and the positions from ``self.np_random``.

        Positions are drawn uniformly on the bench, away from its edges and
        the marked spots, and again (counted in :attr:`redrawn`) while the
        grinder leaves no plan of :func:`candidate_plans` that succeeds.

        Args:
            seed: Seeds ``self.np_random`` (Gymnasium's convention).
            options: May fix ``tool`` (int), ``target`` (int), ``tool_xy``
                and ``grinder_xy`` (pairs, m). Fixed positions are taken as
                given, solvable or not.

        Returns:
            The state and ``{"task": {...}}``, the state by name.

        Raises:
            ValueError: For an unknown option or a value out of range.
        """
        super().reset(seed=seed)
        g, rng = self.geometry, self.np_random
        options = dict(options or {})
        unknown = sorted(set(options) - {"tool", "target", "tool_xy", "grinder_xy"})
        if unknown:
            raise ValueError(
                f"unknown reset option(s) {unknown}; use tool, target, tool_xy, grinder_xy"
            )
        tool = options.get("tool", int(rng.integers(3)))
        target = options.get("target", int(rng.random() >= g.rack_fraction))
        for name, value, n in (("tool", tool, 3), ("target", target, 2)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise ValueError(f"{name} must be an int, got {value!r}")
            if not 0 <= value < n:
                raise ValueError(f"{name} must lie in 0..{n - 1}, got {value}")
        tool_low, tool_high = self._bounds(0.5 * max(g.widths))
        grinder_low, grinder_high = self._bounds(g.grinder_radius)
        fixed = {}
        for name, low, high in (
            ("tool_xy", tool_low, tool_high),
            ("grinder_xy", grinder_low, grinder_high),
        ):
            if name in options:
                xy = np.asarray(options[name], dtype=np.float64)
                if xy.shape != (2,) or not np.all(np.isfinite(xy)):
                    raise ValueError(f"{name} must be a pair of numbers, got {options[name]!r}")
                if np.any(xy < low - 1e-12) or np.any(xy > high + 1e-12):
                    raise ValueError(
                        f"{name} must lie in [{low[0]:g}, {high[0]:g}] x "
                        f"[{low[1]:g}, {high[1]:g}] m, got {tuple(xy.tolist())}"
                    )
                fixed[name] = xy
        if len(fixed) == 2:
            why = self._valid_positions(fixed["tool_xy"], fixed["grinder_xy"])
            if why is not None:
                raise ValueError(f"invalid positions: {why}")
        self.redrawn = 0
        while True:
            while True:
                tool_xy = fixed.get("tool_xy", rng.uniform(tool_low, tool_high))
                grinder_xy = fixed.get("grinder_xy", rng.uniform(grinder_low, grinder_high))
                if self._valid_positions(tool_xy, grinder_xy) is None:
                    break
                if len(fixed) == 2:  # pragma: no cover - checked above
                    raise AssertionError
            self._state = np.array(
                [float(tool), float(target), *tool_xy, *grinder_xy], dtype=np.float64
            )
            if fixed or self.solvable():
                break
            self.redrawn += 1
        self._stepped = False
        return self.state, {"task": dict(zip(FEATURES, self._state.tolist(), strict=True))}

    def solvable(self) -> bool:
        """Whether a plan of :func:`candidate_plans` succeeds in the current state."""
        return any(
            self.simulate(plan, trajectory=False)["success"]
            for plan in candidate_plans(self.tool, self.target, self.geometry)
        )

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
        s = self.state
        refs = {"tool": np.array([s[2], s[3], BENCH_Z])}
        refs.update({name: np.array(p) for name, p in self.geometry.spots.items()})
        return {name: refs[name] for name in REFERENCES}

    def slide_hits(self, start: np.ndarray, end: np.ndarray, width: float) -> bool:
        """Whether a slide ``width`` wide from ``start`` to ``end`` hits the grinder."""
        g = self.geometry
        grinder = self.state[4:6]
        return _segment_distance(grinder, start, end) <= g.grinder_radius + 0.5 * width

    def simulate(self, action: Any, *, trajectory: bool = True) -> dict[str, Any]:
        """Run a sequence on the current task without ending the episode.

        Args:
            action: As for :meth:`step`.
            trajectory: Whether to build ``info["trajectory"]`` (``None``
                otherwise: faster, for a teacher that only needs the outcome).

        Returns:
            The ``info`` of :meth:`step`: ``reward``, ``success``,
            ``collision``, ``work`` (J), ``reason``, ``place`` (where the tool
            ended: ``"bench"``, ``"held"``, ``"hook_0"``, ``"hook_1"``,
            ``"bin"`` or ``"floor"``), ``seated``, ``stalled`` (lifts the arm
            could not make), ``steps_run``, ``collision_step`` (``None``
            without one), ``trajectory`` (the hand's waypoints, an
            :class:`ilrl.motion.Trajectory`) and ``sequence``.
        """
        seq = self.to_sequence(action)
        g = self.geometry
        tool = int(self.state[0])
        mass, width = g.masses[tool], g.widths[tool]
        refs = self.reference_positions()
        w = _World(hand=refs["rest"][:2].copy(), hand_z=REST_Z, tool_xy=self.state[2:4].copy())
        work, collision_step, stalled = 0.0, None, 0
        points, grip = [refs["rest"]], [False]
        for i, step in enumerate(seq):
            ref, target = step.reference, refs[step.reference]
            xy = target[:2]
            dist = math.hypot(float(xy[0] - w.hand[0]), float(xy[1] - w.hand[1]))
            if step.primitive == "slide":
                held = w.holding
                points.append(np.array([*(0.5 * (w.hand + xy)), BENCH_Z]))
                grip.append(w.closed)
                work += _MOVE + dist * (_DRAG_PER_M + _FRICTION * mass * _G * held)
                hit = self.slide_hits(w.hand, xy, width if held else g.hand_width)
                if not held and w.place == "bench":
                    reach = 0.5 * (width + g.hand_width)
                    hit = hit or _segment_distance(w.tool_xy, w.hand, xy) < reach
                if hit:
                    collision_step = i
                    points.append(points[-1])
                    grip.append(w.closed)
                    break
                # On the bench at a bench spot or over the bin's rim; below a hook or rest.
                w.hand, w.hand_z = xy.copy(), BENCH_Z
                w.at = ref if ref in _ON_BENCH else ""
                if held:
                    w.tool_xy = xy.copy()
                    if ref == "bin":  # over the edge and in
                        w.place, w.holding, w.closed = "bin", False, False
                points.append(np.array([*xy, BENCH_Z]))
                grip.append(w.closed)
                continue
            if step.primitive == "lift":
                carried = w.holding and g.liftable(tool, w.hand) and g.liftable(tool, xy)
                if w.holding and not carried:  # too heavy here: set down, go on empty
                    stalled += 1
                    self._release(w)
                points.append(np.array([*(0.5 * (w.hand + xy)), LIFT_Z]))
                grip.append(w.closed)
                work += _MOVE + dist * (_FLY_PER_M + _CARRY_PER_M * mass * carried)
                work += mass * _G * (_HANG_Z if ref.startswith("hook") else _LIFT_Z) * carried
                w.hand, w.hand_z, w.at = xy.copy(), float(target[2]), ref
                if carried:
                    w.tool_xy = xy.copy()
                    self._release(w)
                w.closed = False
                points.append(target)
                grip.append(False)
                continue
            # grasp, press and retract open the gripper and fly.
            if w.holding:
                self._release(w)
            w.closed = False
            middle = PRESS_Z if step.primitive == "press" else FLY_Z
            points.append(np.array([*(0.5 * (w.hand + xy)), middle]))
            grip.append(False)
            work += _MOVE + dist * _FLY_PER_M + _PRESS * (step.primitive == "press")
            w.hand, w.hand_z, w.at = xy.copy(), float(target[2]), ref
            if step.primitive == "grasp":
                w.closed = True
                if self._tool_at(w, ref, refs):
                    w.holding, w.place, w.seated = True, "held", False
            elif step.primitive == "press":
                if ref == "charger" and w.place == "bench" and self._tool_at(w, ref, refs):
                    w.seated = w.seated or tool == 2
            points.append(target)
            grip.append(w.closed)
        collision = collision_step is not None
        goal = self.goal
        if goal == "charger":
            there = w.place == "bench" and self._tool_at(w, "charger", refs) and w.seated
        else:
            there = w.place == goal
        success = not collision and there and w.at == "rest"
        return {
            "reward": self.reward(success, collision, work),
            "success": success,
            "collision": collision,
            "work": work,
            "reason": self._reason(w, collision, success, goal, stalled, refs),
            "place": w.place,
            "seated": w.seated,
            "stalled": stalled,
            "steps_run": len(seq) if collision_step is None else collision_step + 1,
            "collision_step": collision_step,
            "trajectory": self._trajectory(points, grip, refs) if trajectory else None,
            "sequence": str(seq),
        }

    @staticmethod
    def _tool_at(w: _World, ref: str, refs: dict[str, np.ndarray]) -> bool:
        """Whether the tool (not held) is at reference point ``ref``."""
        if ref not in _ON_BENCH:
            return ref == w.place  # hung on that hook, or in the bin
        xy = refs[ref]
        return w.place == "bench" and bool(
            abs(w.tool_xy[0] - xy[0]) <= 1e-9 and abs(w.tool_xy[1] - xy[1]) <= 1e-9
        )

    @staticmethod
    def _release(w: _World) -> None:
        """Open the gripper where the hand is: the tool is hung, binned or set down."""
        if w.at in ("hook_0", "hook_1", "bin"):
            w.place = w.at
        elif w.at == "rest":
            w.place = "floor"
        else:
            w.place = "bench"
        w.tool_xy = w.hand.copy()
        w.holding, w.closed = False, False

    def _reason(
        self,
        w: _World,
        collision: bool,
        success: bool,
        goal: str,
        stalled: int,
        refs: dict[str, np.ndarray],
    ) -> str:
        if collision:
            return "the slide hit the grinder or the tool"
        if success:
            return "put away"
        too_heavy = f"; {stalled} lift(s) too heavy for the arm" if stalled else ""
        if goal == "charger" and w.place == "bench" and self._tool_at(w, "charger", refs):
            return "the drill lies on its charger but is not pressed in" + too_heavy
        if w.place != goal:
            where = {"held": "in the hand", "bench": "on the bench", "floor": "on the floor"}
            return f"the tool ended {where.get(w.place, 'on ' + w.place)}, not at {goal}" + (
                too_heavy
            )
        return "the hand did not return to rest" + too_heavy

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
