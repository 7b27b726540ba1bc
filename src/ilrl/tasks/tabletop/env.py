"""``TabletopStackEnv``: the stacked-boxes task of the paper behind Gymnasium.

One episode is one task-level action (:ref:`method-vocabulary`): ``reset`` draws a
task, ``step`` executes a whole action sequence and always terminates.

Observation: six floats in [0, 1] (see :meth:`StackTask.observation`):
start (x, y) and target (x, y) in normalised workspace coordinates,
``(n_boxes - 1) / (max_boxes - 1)`` and ``box_index / (max_boxes - 1)``.

Action: the :class:`~ilrl.actions.ActionSpace` encoding shifted by one so
that it is a :class:`gymnasium.spaces.MultiDiscrete` array: ``max_length``
primitive ids + 1, then ``max_length`` reference ids + 1, with 0 as padding
after the last step (where the ilrl encoding has -1). :class:`SequenceSpace`
converts both ways and samples only valid sequences. ``step`` also takes an
:class:`~ilrl.actions.ActionSequence` (or its text form) directly.

Reward: paper eq. (7), see :mod:`ilrl.tasks.tabletop.task`.

Frames: :meth:`TabletopStackEnv.render_episode` simulates a sequence on the
current task (as :meth:`~TabletopStackEnv.simulate` does) and returns its
perspective frames; ``env.on_frame``, a callable, is given every frame of
every ``step`` and ``simulate`` while it is set (``frame_rate`` per simulated
second, of ``frame_size``). Taking frames changes nothing in the simulation:
an episode run with frames is bit for bit the one without.
:meth:`~TabletopStackEnv.render_scene` is one such frame of the task's
initial scene with the image positions of the reference points, and
:meth:`~TabletopStackEnv.render_scene_layers` the same with the box to move
outlined, a wire cube on its target and the masks that labels must keep
clear of (:mod:`ilrl.scene_labels`). The camera looks from the front right
and above, so that heights read as heights.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any, ClassVar, SupportsFloat

import numpy as np

try:
    import gymnasium as gym
    from gymnasium import spaces
except ImportError as error:  # pragma: no cover - depends on the installation
    raise ImportError(
        "the tabletop task needs gymnasium, which is missing; install it with "
        "`pip install ilrl[sim]`"
    ) from error

from ilrl.actions import ActionSequence
from ilrl.motion import MotionModel, Scene
from ilrl.scene_labels import SceneLayers, check_size, draw_outline
from ilrl.tasks.layout import StateLayout
from ilrl.tasks.spaces import SequenceSpace
from ilrl.tasks.tabletop.bullet import BulletSim, project
from ilrl.tasks.tabletop.executor import Executor, set_filter
from ilrl.tasks.tabletop.motion_profiles import ScriptedMotion
from ilrl.tasks.tabletop.task import StackTask, TaskConfig, TaskParams
from ilrl.tasks.tabletop.vocabulary import action_space
from ilrl.teaching import EpisodeFrames, Frame

__all__ = ["STATE_LAYOUT", "TabletopStackEnv"]

#: The tabletop's state: the start and target positions are continuous; the box
#: count and the highlighted box name the task class. A push slides its box
#: along a straight path on the table, which is clear of the obstacle from some
#: positions and not from others next to them: it is local.
STATE_LAYOUT = StateLayout(
    continuous=(0, 1, 2, 3),
    context=(4, 5),
    names=("start_x", "start_y", "target_x", "target_y", "n_boxes", "box"),
    local=("push",),
)

_BOX_COLOR = (0.2, 0.4, 0.85, 1.0)
_HIGHLIGHT_COLOR = (0.9, 0.15, 0.1, 1.0)
# Drawn over the picture: the ring round the box to move and the target's wire cube.
_OUTLINE_COLOR = (255, 255, 255)
_TARGET_WIRE = (10, 160, 50)


def _hull(points: np.ndarray) -> list[int]:
    """Indices of the convex hull of 2-D ``points``, in order (Andrew's monotone chain)."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))

    def cross(o: int, a: int, b: int) -> float:
        (ox, oy), (ax, ay), (bx, by) = points[o], points[a], points[b]
        return float((ax - ox) * (by - oy) - (ay - oy) * (bx - ox))

    lower: list[int] = []
    upper: list[int] = []
    for i in order:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], i) <= 0:
            lower.pop()
        lower.append(i)
    for i in reversed(order):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], i) <= 0:
            upper.pop()
        upper.append(i)
    return lower[:-1] + upper[:-1]


class TabletopStackEnv(gym.Env):
    """A tabletop with an obstacle and a stack of boxes to relocate.

    Args:
        render_mode: ``None`` or ``"rgb_array"`` (a top-down image).
        max_boxes: The largest stack (1 to 3).
        obstacle_center: Normalised centre of the obstacle's footprint.
        obstacle_size: Normalised (width, depth) of the footprint.
        obstacle_height: Height of the obstacle (m).
        storage: Normalised (x, y) of the two storage locations.
        motion_model: Turns steps into hand trajectories; :class:`ScriptedMotion`
            by default.
        max_length: The longest admissible sequence.
        time_step: Physics time step (s).
        solver_iterations: Constraint-solver iterations per physics step.
        box_friction: Lateral friction of a box (PyBullet multiplies the two
            coefficients of a contact: box on box is ``box_friction**2``).
        table_friction: Lateral friction of the table (box on table is
            ``box_friction * table_friction``).
        render_size: (width, height) of rendered images.
        gui: Open PyBullet's GUI (for watching; slow).
        frame_rate: Frames per simulated second that ``on_frame`` and
            :meth:`render_episode` get.
        frame_size: (width, height) of those frames and of :meth:`render_scene`.
        config: A full :class:`TaskConfig`; the geometry arguments above
            override its fields when given.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        render_mode: str | None = None,
        max_boxes: int | None = None,
        obstacle_center: Sequence[float] | None = None,
        obstacle_size: Sequence[float] | None = None,
        obstacle_height: float | None = None,
        storage: Sequence[Sequence[float]] | None = None,
        motion_model: MotionModel | None = None,
        max_length: int = 12,
        time_step: float = 1.0 / 240.0,
        solver_iterations: int = 10,
        box_friction: float = 1.0,
        table_friction: float = 0.5,
        render_size: tuple[int, int] = (256, 256),
        gui: bool = False,
        config: TaskConfig | None = None,
        frame_rate: float = 6.0,
        frame_size: tuple[int, int] = (320, 240),
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        self.render_mode = render_mode
        if not (isinstance(time_step, (int, float)) and 1e-5 <= time_step <= 0.1):
            raise ValueError(
                f"time_step must be a number of seconds in [1e-5, 0.1], got {time_step!r}"
            )
        if not (
            isinstance(frame_rate, (int, float))
            and not isinstance(frame_rate, bool)
            and 0.5 <= frame_rate <= 60
        ):
            raise ValueError(f"frame_rate must be a number in [0.5, 60], got {frame_rate!r}")
        frame = tuple(frame_size)
        if len(frame) != 2 or not all(
            isinstance(v, int) and not isinstance(v, bool) and 16 <= v <= 2048 for v in frame
        ):
            raise ValueError(
                f"frame_size must be (width, height), two integers in 16..2048, got {frame_size!r}"
            )
        self.frame_rate = float(frame_rate)
        self.frame_size = (int(frame[0]), int(frame[1]))
        #: Given every :class:`~ilrl.teaching.Frame` of ``step`` and ``simulate`` (or ``None``).
        self.on_frame: Callable[[Frame], None] | None = None
        size = tuple(render_size)
        if len(size) != 2 or not all(
            isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 4096 for v in size
        ):
            raise ValueError(
                f"render_size must be (width, height), two integers in 1..4096, got {render_size!r}"
            )
        overrides: dict[str, Any] = {}
        if max_boxes is not None:
            overrides["max_boxes"] = max_boxes
        if obstacle_center is not None:
            overrides["obstacle_center"] = tuple(float(x) for x in obstacle_center)
        if obstacle_size is not None:
            overrides["obstacle_size"] = tuple(float(x) for x in obstacle_size)
        if obstacle_height is not None:
            overrides["obstacle_height"] = float(obstacle_height)
        if storage is not None:
            overrides["storage"] = tuple(tuple(float(x) for x in s) for s in storage)
        base = config if config is not None else TaskConfig()
        self.config = dataclasses.replace(base, **overrides)
        self.task_model = StackTask(self.config)
        if motion_model is None:
            motion_model = ScriptedMotion()
        if not isinstance(motion_model, MotionModel):
            raise TypeError(
                f"motion_model must implement ilrl.motion.MotionModel (a generate(step, scene, "
                f"rng) method), got {type(motion_model).__name__}"
            )
        self.motion_model = motion_model
        self.action_sequence_space = action_space(max_length=max_length)
        self.action_space = SequenceSpace(self.action_sequence_space)
        self.observation_space = spaces.Box(0.0, 1.0, shape=(6,), dtype=np.float64)
        self.state_layout = STATE_LAYOUT
        self.render_size = (int(render_size[0]), int(render_size[1]))
        self.box_friction = float(box_friction)
        self.table_friction = float(table_friction)

        self.sim = BulletSim(gui=gui, time_step=time_step, solver_iterations=solver_iterations)
        self._build_world()
        self.executor = Executor(self.sim, self.config)
        self.executor.reset_hand(self.task_model.rest_world)
        self._world = "empty"  # "initial", "ran", "stepped" or "dirty"
        self._task: TaskParams | None = None
        self._references: dict[str, np.ndarray] = {}
        self._motion_seed = 0
        self._stepped = False

    # ------------------------------------------------------------ the world
    def _build_world(self) -> None:
        c = self.config
        sim = self.sim
        center = c.to_world((0.5, 0.5))
        # A wide table: boxes not in the task are parked on it, out of view.
        table = sim.add_box(
            "table",
            half_extents=(3.0, 3.0, 0.025),
            position=(center[0], center[1], c.table_height - 0.025),
            rgba=(0.85, 0.75, 0.6, 1.0),
            friction=self.table_friction,
            restitution=0.0,
        )
        set_filter(sim, table, "table")
        workspace = sim.add_box(
            "workspace",
            half_extents=(0.5 * c.workspace_size, 0.5 * c.workspace_size, 0.0005),
            position=(center[0], center[1], c.table_height + 0.0005),
            rgba=(0.93, 0.9, 0.82, 1.0),
            collision=False,
        )
        del workspace
        lo, hi = c.obstacle_bounds
        obstacle = sim.add_box(
            "obstacle",
            half_extents=(*(0.5 * (hi - lo)), 0.5 * c.obstacle_height),
            position=(*(0.5 * (lo + hi)), c.table_height + 0.5 * c.obstacle_height),
            rgba=(0.5, 0.5, 0.5, 1.0),
            friction=0.5,
            restitution=0.0,
        )
        set_filter(sim, obstacle, "obstacle")
        half = 0.5 * c.box_size
        marker = (0.6 * c.box_size, 0.6 * c.box_size, 0.001)
        for name, xy in self.task_model.storage_world.items():
            sim.add_box(
                f"marker_{name}",
                half_extents=marker,
                position=(*xy, c.table_height + 0.0015),
                rgba=(0.95, 0.8, 0.1, 1.0),
                collision=False,
            )
        sim.add_box(
            "marker_start",
            half_extents=marker,
            position=(*center, c.table_height + 0.0012),
            rgba=(0.55, 0.55, 0.6, 1.0),
            collision=False,
        )
        sim.add_box(
            "marker_target",
            half_extents=marker,
            position=(*center, c.table_height + 0.0015),
            rgba=(0.1, 0.75, 0.2, 1.0),
            collision=False,
        )
        for i in range(c.max_boxes):
            uid = sim.add_box(
                f"box_{i}",
                half_extents=(half, half, half),
                position=self._parking(i),
                mass=c.box_mass,
                rgba=_BOX_COLOR,
                friction=self.box_friction,
                restitution=0.0,
            )
            set_filter(sim, uid, "box")
        self.boxes = [sim.body(f"box_{i}") for i in range(c.max_boxes)]
        self.obstacle = sim.body("obstacle")

    def _parking(self, i: int) -> tuple[float, float, float]:
        c = self.config
        x0, y0 = c.to_world((0.5, 0.5))
        return (x0 + 2.0 + 0.2 * i, y0 + 2.0, c.level_height(0))

    # ------------------------------------------------------------- episodes
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Draw a task from ``self.np_random`` and set the scene up.

        Args:
            seed: Seeds ``self.np_random`` (Gymnasium convention).
            options: May fix ``start`` and ``target`` (normalised (x, y)),
                ``n_boxes`` and ``box_index``.

        Returns:
            The observation and ``{"task": TaskParams}``.
        """
        super().reset(seed=seed)
        self._require_open()
        task = self.task_model.sample(self.np_random, options)
        self._motion_seed = int(self.np_random.integers(2**63 - 1))
        self._task = task
        self._setup_scene()
        self._references = self.task_model.reference_positions(task)
        self._stepped = False
        return self.state, {"task": task}

    def _setup_scene(self) -> None:
        """Build the world afresh and set the current task's initial scene up.

        Replays start from here rather than from ``restoreState``: a restored
        state keeps the broadphase and contact caches of whatever ran since it
        was saved, so its replays differ in the last digits. A rebuilt world
        has none, and costs about 2.5 ms of CPU.
        """
        assert self._task is not None
        task = self._task
        sim = self.sim
        sim.reset()
        self._build_world()
        self.executor.build()
        positions = self.task_model.initial_box_positions(task)
        for i in range(self.config.max_boxes):
            if i < task.n_boxes:
                sim.set_pose(f"box_{i}", positions[i])
                sim.set_color(f"box_{i}", _HIGHLIGHT_COLOR if i == task.box_index else _BOX_COLOR)
        sim.set_pose("marker_start", (*task.start_world, self.config.table_height + 0.0012))
        sim.set_pose("marker_target", (*task.target_world, self.config.table_height + 0.0015))
        self.executor.reset_hand(self.task_model.rest_world)
        self._world = "initial"

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Execute a whole action sequence: one episode.

        Args:
            action: A :class:`SequenceSpace` array, an ``ActionSequence`` or its text.

        Returns:
            ``(observation, reward, terminated=True, truncated=False, info)``;
            see :meth:`simulate` for ``info``.
        """
        self._require_open()
        if self._task is None:
            raise RuntimeError("call reset() before step()")
        if self._stepped:
            raise RuntimeError(
                "the episode is over (one step executes a whole sequence); call reset(), or "
                "use simulate() to try further sequences in the same task"
            )
        sequence = self.to_sequence(action)
        info = self._execute(sequence)
        self._stepped = True
        self._world = "stepped"
        return self.state, info["reward"], True, False, info

    def simulate(
        self, sequence: Any, on_frame: Callable[[Frame], None] | None = None
    ) -> dict[str, Any]:
        """Run ``sequence`` on the current task without changing the episode.

        The sequence runs from the task's initial scene (as ``step`` would
        right after ``reset``); afterwards the world, the hand and the
        random state are exactly as before, so ``simulate(a)`` then
        ``step(a)`` gives the same outcome twice. For a teacher that judges
        proposals by trying them.

        Args:
            sequence: An ``ActionSequence``, its text, or a :class:`SequenceSpace` array.
            on_frame: Given this run's frames (default: ``self.on_frame``).

        Returns:
            The ``info`` dict ``step`` would return: ``reward``, ``success``,
            ``collision``, ``collapsed``, ``work`` (J), ``reason``, ``events``,
            ``box_positions`` (``n_boxes x 3``), ``box_orientations``
            (``n_boxes x 4``, quaternions x, y, z, w), ``held``, ``trajectory``
            (:class:`ilrl.motion.Trajectory`), ``sequence``, ``steps_run``,
            ``collision_step``, ``step_box_positions`` and ``step_hand_positions``
            (where the boxes, ``n_boxes x 3``, and the hand, ``3``, were as
            each step began, and at the end) and ``task``.
        """
        self._require_open()
        if self._task is None:
            raise RuntimeError("call reset() before simulate()")
        sequence = self.to_sequence(sequence)
        after_step = self._world == "stepped"
        snapshot = self._snapshot() if after_step else None
        try:
            return self._execute(sequence, on_frame)
        finally:
            if snapshot is not None:
                self._setup_scene()
                self._restore(snapshot)
                self._world = "stepped"
            else:
                self._world = "dirty"  # rebuilt lazily by the next step or render

    def _snapshot(self) -> dict[str, Any]:
        client = self.sim.client
        bodies = [*self._active_boxes(), self.executor.hand]
        return {
            "poses": [client.getBasePositionAndOrientation(uid) for uid in bodies],
            "velocities": [client.getBaseVelocity(uid) for uid in bodies],
            "hand": self.executor.snapshot(),
        }

    def _restore(self, snapshot: dict[str, Any]) -> None:
        client = self.sim.client
        bodies = [*self._active_boxes(), self.executor.hand]
        for uid, (pos, orn), (lin, ang) in zip(
            bodies, snapshot["poses"], snapshot["velocities"], strict=True
        ):
            client.resetBasePositionAndOrientation(uid, pos, orn)
            client.resetBaseVelocity(uid, lin, ang)
        self.executor.restore(snapshot["hand"], self._active_boxes())

    def _active_boxes(self) -> list[int]:
        assert self._task is not None
        return self.boxes[: self._task.n_boxes]

    def _execute(
        self, sequence: ActionSequence, on_frame: Callable[[Frame], None] | None = None
    ) -> dict[str, Any]:
        assert self._task is not None
        task = self._task
        if self._world != "initial":
            self._setup_scene()
        self._world = "ran"
        boxes = self._active_boxes()
        on_frame = on_frame if on_frame is not None else self.on_frame
        client = self.sim.client
        starts: list[np.ndarray] = []
        hands: list[np.ndarray] = []

        def at_step(index: int, step: Any) -> None:
            # Where the boxes and the hand are as each step begins: what each step
            # did, for dry runs.
            starts.append(np.array([client.getBasePositionAndOrientation(uid)[0] for uid in boxes]))
            hands.append(self.executor.hand_position())

        on_tick = None
        if on_frame is not None:
            period = 1.0 / self.frame_rate
            next_time = [period]

            def on_tick(index: int, t: float) -> None:
                if t + 1e-9 >= next_time[0]:
                    next_time[0] += period
                    on_frame(Frame(self._camera_image()[0], t, index))

            on_frame(Frame(self._camera_image()[0], 0.0, 0))
        result = self.executor.run(
            sequence,
            self.motion_model,
            self._references,
            boxes,
            self.obstacle,
            np.random.default_rng(self._motion_seed),
            on_step=at_step,
            on_tick=on_tick,
        )
        if on_frame is not None:
            t = (len(result.trajectory.t) and float(result.trajectory.t[-1])) or 0.0
            on_frame(Frame(self._camera_image()[0], t, len(sequence)))
        poses = [client.getBasePositionAndOrientation(uid) for uid in boxes]
        positions = np.array([p for p, _ in poses], dtype=np.float64)
        orientations = np.array([q for _, q in poses], dtype=np.float64)
        outcome = self.task_model.evaluate(task, positions, orientations, result.held)
        success = outcome.success and not result.collision
        reason = outcome.reason
        if result.collision:
            reason = "collision with the obstacle"
        reward = self.task_model.reward(success, result.collision, result.work)
        return {
            "reward": reward,
            "success": bool(success),
            "collision": bool(result.collision),
            "collapsed": bool(outcome.collapsed),
            "work": float(result.work),
            "reason": reason,
            "events": list(result.events),
            "box_positions": positions,
            "box_orientations": orientations,
            "held": sorted(result.held),
            "trajectory": result.trajectory,
            "sequence": sequence,
            "steps_run": int(result.steps_run),
            "collision_step": result.collision_step,
            "step_box_positions": [*starts, positions],
            "step_hand_positions": [*hands, self.executor.hand_position()],
            "task": task,
        }

    # --------------------------------------------------------------- access
    def to_sequence(self, action: Any) -> ActionSequence:
        """Any accepted action form as a validated ``ActionSequence``."""
        return self.action_space.to_sequence(action)

    @property
    def state(self) -> np.ndarray:
        """The current observation (a fresh array)."""
        if self._task is None:
            raise RuntimeError("call reset() first: there is no task yet")
        return self.task_model.observation(self._task)

    @property
    def task(self) -> TaskParams:
        """The current task: start/target (normalised and world), n_boxes, box_index."""
        if self._task is None:
            raise RuntimeError("call reset() first: there is no task yet")
        return self._task

    def reference_positions(self) -> dict[str, np.ndarray]:
        """World position (shape ``3``) of every reference point of the current task."""
        if self._task is None:
            raise RuntimeError("call reset() first: there is no task yet")
        return {name: p.copy() for name, p in self._references.items()}

    def scene(self, hand: Any = None, holding: int = 0) -> Scene:
        """The :class:`~ilrl.motion.Scene` a motion model sees in the current task.

        Args:
            hand: The hand's position; the ``rest`` pose by default (where
                every episode starts).
            holding: The number of boxes held.
        """
        refs = self.reference_positions()
        return Scene(
            hand=refs["rest"] if hand is None else np.asarray(hand, dtype=np.float64),
            references=refs,
            table_height=self.config.table_height,
            clearance_height=self.config.clearance_height,
            holding=holding,
        )

    # ------------------------------------------------------------ rendering
    def camera(self, size: tuple[int, int] | None = None) -> dict[str, Any]:
        """The scene's camera: ``eye``, ``target`` (m), ``fov`` (degrees), ``width`` and ``height``.

        From the front right and above, about 50 degrees down: the table
        recedes along a diagonal, so a lifted box rises across the picture,
        where from straight in front a rise reads as a move to the back.
        """
        c = self.config
        center = np.asarray(c.to_world((0.5, 0.5)), dtype=np.float64)
        s = c.workspace_size
        width, height = self.frame_size if size is None else size
        return {
            "eye": (center[0] + 0.5 * s, center[1] - 1.0 * s, c.table_height + 1.3 * s),
            "target": (center[0] + 0.03 * s, center[1] - 0.05 * s, c.table_height),
            "fov": 40.0,
            "width": int(width),
            "height": int(height),
        }

    def _camera_image(
        self, size: tuple[int, int] | None = None, segmentation: bool = False
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
        """A perspective image of the world as it is, its camera matrix, segmentation and depth.

        Without shadows: they cost about 60 % more per image, and what they
        would tell is told otherwise: in the scene every box stands on the
        table and a dashed line drops from the hand to it; in a preview the
        motion shows the heights.
        """
        cam = self.camera(size)
        return self.sim.render_look_at(
            cam["eye"],
            cam["target"],
            cam["width"],
            cam["height"],
            fov=cam["fov"],
            segmentation=segmentation,
            shadow=False,
        )

    def render_scene(
        self, size: tuple[int, int] | None = None
    ) -> tuple[np.ndarray, dict[str, tuple[float, float]]]:
        """A perspective image of the task's initial scene and where its reference points are.

        Args:
            size: (width, height) in pixels (default ``frame_size``).

        Returns:
            A ``height x width x 3`` ``uint8`` image (nothing drawn over it:
            :meth:`render_scene_layers` adds the outline and the wire cube)
            and, per reference point, its (column, row) in the image in pixels.
        """
        image, camera, _, _ = self._initial_image(size)
        return image, self._pixels(camera, image.shape[1], image.shape[0])

    def _pixels(
        self, camera: np.ndarray, width: int, height: int
    ) -> dict[str, tuple[float, float]]:
        names = list(self._references)
        pixels = project(camera, np.array([self._references[n] for n in names]), width, height)
        return {n: (float(p[0]), float(p[1])) for n, p in zip(names, pixels, strict=True)}

    def _initial_image(
        self, size: tuple[int, int] | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The task's initial scene rendered with its buffers; the world is as it was after."""
        check_size(size)
        self._require_open()
        if self._task is None:
            raise RuntimeError("call reset() first: there is no task yet")
        if self._world != "initial":
            snapshot = self._snapshot() if self._world == "stepped" else None
            self._setup_scene()
            image, camera, seg, depth = self._camera_image(size, segmentation=True)
            if snapshot is not None:
                self._setup_scene()
                self._restore(snapshot)
                self._world = "stepped"
        else:
            image, camera, seg, depth = self._camera_image(size, segmentation=True)
        assert seg is not None and depth is not None
        return image, camera, seg, depth

    def render_scene_layers(self, size: tuple[int, int] | None = None) -> SceneLayers:
        """The task's initial scene for labelling: picture, points and what labels must not hide.

        The box to move is outlined and the place it goes is drawn as a green
        wire cube over the picture (dotted where hidden). Labels must keep
        clear of the box to move and its outline, of the target's marker and
        wire cube, of the other boxes of the stack and of the hand; each of
        those masks comes from the renderer's segmentation (or from what was
        drawn). Drawing needs Pillow (the ``web`` or ``plot`` extra).

        Args:
            size: (width, height) in pixels (default ``frame_size``).

        Returns:
            :class:`~ilrl.scene_labels.SceneLayers` whose ``keep_clear`` has
            ``"box to move"``, ``"target"``, ``"stack"`` and ``"hand"``.
        """
        image, camera, seg, depth = self._initial_image(size)
        task = self.task
        moved = seg == self.boxes[task.box_index]
        image, ring = draw_outline(image, moved, _OUTLINE_COLOR, width=2)
        image, wire = self._draw_target(image, camera, depth)
        image = self._draw_drop(image, camera, self._references["rest"])
        stack = np.isin(seg, self._active_boxes()) & ~moved
        return SceneLayers(
            image,
            self._pixels(camera, image.shape[1], image.shape[0]),
            {
                "box to move": moved | ring,
                "target": (seg == self.sim.body("marker_target")) | wire,
                "stack": stack,
                "hand": seg == self.executor.hand,
            },
        )

    def _draw_drop(self, image: np.ndarray, camera: np.ndarray, point: np.ndarray) -> np.ndarray:
        """A dashed line from ``point`` down to the table: how high the hand waits."""
        from PIL import Image, ImageDraw

        foot = np.array([point[0], point[1], self.config.table_height])
        (x0, y0), (x1, y1) = project(
            camera, np.array([point, foot]), image.shape[1], image.shape[0]
        )[:, :2]
        canvas = Image.fromarray(image)
        draw = ImageDraw.Draw(canvas)
        n = max(int(np.hypot(x1 - x0, y1 - y0) / 4), 1)
        for k in range(0, n, 2):
            a, b = k / n, min((k + 1) / n, 1.0)
            draw.line(
                [
                    (x0 + a * (x1 - x0), y0 + a * (y1 - y0)),
                    (x0 + b * (x1 - x0), y0 + b * (y1 - y0)),
                ],
                fill=(60, 60, 66),
                width=1,
            )
        return np.asarray(canvas)

    def _draw_target(
        self, image: np.ndarray, camera: np.ndarray, depth: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """A green wire cube where the box to move goes, over ``image``, and the pixels it spans.

        Its edges are solid where they are in view and dotted where something
        stands in front of them (``depth`` is the picture's depth buffer), so
        a target behind the obstacle reads as behind it. The pixels spanned
        are the cube's whole outline, filled: what a label must not cover.
        """
        from PIL import Image, ImageDraw

        c, task = self.config, self.task
        height, width = depth.shape
        half = 0.5 * c.box_size
        x, y = task.target_world
        corners = np.array(
            [
                (x + sx * half, y + sy * half, c.table_height + z * c.box_size)
                for z in (0, 1)
                for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))
            ]
        )
        edges = [(i, (i + 1) % 4) for i in range(4)]
        edges += [(4 + i, 4 + (i + 1) % 4) for i in range(4)] + [(i, i + 4) for i in range(4)]
        out = image.copy()
        colour = np.asarray(_TARGET_WIRE, dtype=np.uint8)
        for a, b in edges:
            n = int(
                np.linalg.norm(np.subtract(*project(camera, corners[[a, b]], width, height)[:, :2]))
            )
            t = np.linspace(0.0, 1.0, max(n, 2))[:, None]
            samples = project(camera, corners[a] + t * (corners[b] - corners[a]), width, height)
            clip = np.c_[corners[a] + t * (corners[b] - corners[a]), np.ones(len(t))] @ camera.T
            z = 0.5 * clip[:, 2] / clip[:, 3] + 0.5
            cols = np.clip(np.round(samples[:, 0]).astype(int), 0, width - 1)
            rows = np.clip(np.round(samples[:, 1]).astype(int), 0, height - 1)
            # In view where nothing in the depth buffer is nearer (the marker itself is 2 mm up).
            seen = z <= depth[rows, cols] + 2e-4
            dotted = (np.arange(len(t)) // 3) % 2 == 0
            keep = seen | dotted
            for dr, dc in ((0, 0), (0, 1), (1, 0), (1, 1)):
                rr = np.clip(rows[keep] + dr, 0, height - 1)
                cc = np.clip(cols[keep] + dc, 0, width - 1)
                thick = seen[keep] | ((dr, dc) == (0, 0))
                out[rr[thick], cc[thick]] = colour
        uv = project(camera, corners, width, height)[:, :2]
        mask = Image.new("1", (width, height), 0)
        ImageDraw.Draw(mask).polygon([tuple(p) for p in uv[_hull(uv)]], fill=1, outline=1, width=2)
        return out, np.asarray(mask, dtype=bool)

    def render_episode(self, sequence: Any) -> EpisodeFrames:
        """Simulate ``sequence`` on the current task and keep its frames (see :meth:`simulate`).

        Args:
            sequence: An ``ActionSequence``, its text, or a :class:`SequenceSpace` array.

        Returns:
            The :class:`~ilrl.teaching.EpisodeFrames`: the frames at
            ``frame_rate`` per simulated second, from the initial scene to the
            settled end, and the run's ``info``.
        """
        frames: list[Frame] = []
        info = self.simulate(sequence, on_frame=frames.append)
        return EpisodeFrames(tuple(frames), info, self.frame_rate)

    def render(self) -> np.ndarray | None:
        """A top-down RGB image of the scene (``render_mode="rgb_array"``), else ``None``."""
        if self.render_mode != "rgb_array":
            return None
        self._require_open()
        if self._world == "dirty":
            self._setup_scene()
        c = self.config
        center = (*c.to_world((0.5, 0.5)), c.table_height)
        width, height = self.render_size
        return self.sim.render_top_down(center, 1.05 * c.workspace_size, width, height)

    def _require_open(self) -> None:
        if self.sim.closed:
            raise RuntimeError("this environment has been closed")

    def close(self) -> None:
        """Disconnect the simulation; safe to call more than once."""
        sim = getattr(self, "sim", None)
        if sim is not None:
            sim.close()
