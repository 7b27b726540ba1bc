"""``PandaShelfEnv``: the Franka Panda sorts an item into a bin or onto a shelf, behind Gymnasium.

One episode is one task-level action: ``reset`` draws a task (a sturdy or
fragile cube somewhere in front of the arm), ``step`` executes a whole action
sequence with the arm and always terminates.

The env keeps three things apart, in the manner of panda-gym: the **robot**
(:class:`~ilrl.tasks.panda.robot.Panda`, the arm, its IK and contacts), the
**task** (:class:`~ilrl.tasks.panda.task.ShelfTask`: sampling, state,
success and reward) and the **executor** that runs primitives with the one
in the world of the other (:class:`~ilrl.tasks.panda.executor.Executor`).

Observation: ``fragile`` (0/1), the item's ``distance`` (m) and ``bearing``
(rad) from the base, within the observation space's bounds. Action: a
:class:`~ilrl.tasks.spaces.SequenceSpace` array, an
:class:`~ilrl.actions.ActionSequence` or its text. Reward: the paper's eq.
(7) with ``W`` the arm's weighted joint work.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar, SupportsFloat

import numpy as np

try:
    import gymnasium as gym
    from gymnasium import spaces
except ImportError as error:  # pragma: no cover - depends on the installation
    raise ImportError(
        "the Panda task needs gymnasium, which is missing; install it with `pip install ilrl[sim]`"
    ) from error

from ilrl.actions import ActionSequence
from ilrl.scene_labels import SceneLayers, check_size, draw_outline
from ilrl.tasks.panda.executor import ExecutionResult, Executor
from ilrl.tasks.panda.robot import FINGER_OPEN, REST_JOINTS, Panda
from ilrl.tasks.panda.sim import PandaSim
from ilrl.tasks.panda.task import STATE_LAYOUT, ShelfLayout, ShelfParams, ShelfTask
from ilrl.tasks.panda.vocabulary import action_space
from ilrl.tasks.spaces import SequenceSpace
from ilrl.tasks.tabletop.bullet import project
from ilrl.teaching import EpisodeFrames, Frame

__all__ = ["PandaShelfEnv"]

_STURDY = (0.2, 0.45, 0.85, 1.0)
_FRAGILE = (0.9, 0.3, 0.55, 1.0)
_FURNITURE = (0.55, 0.45, 0.35, 1.0)
_BIN_WALLS = ("bin_north", "bin_south", "bin_east", "bin_west")
# The camera: from the front right and above the table, looking at the arm's workspace.
_CAMERA = ((1.45, -1.05, 1.05), (0.3, 0.0, 0.12))
_FOV = 45.0


class PandaShelfEnv(gym.Env):
    """The Panda, a bin and a shelf behind a low wall (see the module docs).

    Args:
        render_mode: ``None`` or ``"rgb_array"`` (a perspective view of the arm and the scene).
        layout: The geometry (:class:`ShelfLayout`'s defaults if ``None``).
        max_length: The longest admissible sequence.
        render_size: (width, height) of rendered images.
        layout_overrides: Fields of ``layout`` to change (the ``[env]`` table's).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        render_mode: str | None = None,
        layout: ShelfLayout | None = None,
        max_length: int = 8,
        render_size: tuple[int, int] = (320, 240),
        **layout_overrides: Any,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        size = tuple(render_size)
        if len(size) != 2 or not all(
            isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 4096 for v in size
        ):
            raise ValueError(
                f"render_size must be (width, height), two integers in 1..4096, got {render_size!r}"
            )
        self.render_mode = render_mode
        self.render_size = (int(size[0]), int(size[1]))
        base = layout if layout is not None else ShelfLayout()
        self.layout = dataclasses.replace(base, **layout_overrides) if layout_overrides else base
        self.task_model = ShelfTask(self.layout)
        self.action_sequence_space = action_space(max_length)
        self.action_space = SequenceSpace(self.action_sequence_space)
        low, high = self.task_model.bounds()
        self.observation_space = spaces.Box(low, high, dtype=np.float64)
        self.state_layout = STATE_LAYOUT
        self.sim = PandaSim()
        self.robot = Panda(self.sim)
        self.rest = self.robot.rest_tool()
        self.obstacles = self._build_world()
        self.executor = Executor(self.sim, self.robot, self.layout, self.obstacles)
        self._item: int | None = None
        self._task: ShelfParams | None = None
        self._references: dict[str, np.ndarray] = {}
        self._stepped = False
        self._last: ExecutionResult | None = None
        self._world = "empty"  # "initial", "ran" or "dirty"

    # ------------------------------------------------------------ the world
    def _build_world(self) -> dict[str, int]:
        g, sim = self.layout, self.sim
        out = {}
        out["table"] = sim.add_box(
            "table", (0.9, 1.0, 0.02), (0.35, 0.0, -0.02), rgba=(0.85, 0.8, 0.7, 1.0)
        )
        (bx, by), (ix, iy), t, hb = g.bin_center, g.bin_inner, 0.008, 0.5 * g.bin_wall
        for name, center, half in (
            ("bin_north", (bx, by + iy + t, hb), (ix + 2 * t, t, hb)),
            ("bin_south", (bx, by - iy - t, hb), (ix + 2 * t, t, hb)),
            ("bin_east", (bx + ix + t, by, hb), (t, iy, hb)),
            ("bin_west", (bx - ix - t, by, hb), (t, iy, hb)),
        ):
            out[name] = sim.add_box(name, half, center, rgba=(0.3, 0.55, 0.35, 1.0))
        (sx, sy), (hx, hy) = g.shelf_center, g.shelf_half
        out["shelf"] = sim.add_box(
            "shelf", (hx, hy, 0.5 * g.shelf_height), (sx, sy, 0.5 * g.shelf_height), rgba=_FURNITURE
        )
        out["shelf_wall"] = sim.add_box(
            "shelf_wall",
            (hx, 0.01, 0.5 * g.shelf_wall),
            (sx, g.wall_y + 0.01, g.shelf_height + 0.5 * g.shelf_wall),
            rgba=(0.45, 0.35, 0.25, 1.0),
        )
        sim.add_box(
            "pad",
            (0.045, 0.045, 0.001),
            (*g.pad, 0.001),
            rgba=(0.95, 0.8, 0.1, 1.0),
            collision=False,
        )
        return out

    def _setup_scene(self) -> None:
        """The task's initial scene: a fresh item at its start, the arm at rest."""
        assert self._task is not None
        task, g, sim = self._task, self.layout, self.sim
        if "item" in sim.bodies:
            sim.remove("item")
        # A new body each time: no contact cache of an earlier run carries over.
        half = 0.5 * g.item_size
        yaw = task.bearing
        self._item = sim.add_box(
            "item",
            (half, half, half),
            (*task.xy, half),
            mass=g.item_mass,
            rgba=_FRAGILE if task.fragile else _STURDY,
            orientation=sim.client.getQuaternionFromEuler([0.0, 0.0, yaw]),
            friction=0.8,
        )
        self.robot.set(REST_JOINTS, FINGER_OPEN)
        self._world = "initial"

    # ------------------------------------------------------------- episodes
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Draw a task from ``self.np_random`` and set the scene up.

        Args:
            seed: Seeds ``self.np_random`` (Gymnasium's convention).
            options: May fix ``fragile`` (bool), ``distance`` (m) and ``bearing`` (rad).

        Returns:
            The observation and ``{"task": ShelfParams}``.
        """
        super().reset(seed=seed)
        self._require_open()
        self._task = self.task_model.sample(self.np_random, options)
        self._references = self.layout.references(self._task.xy, self.rest)
        self._setup_scene()
        self._stepped = False
        self._last = None
        return self.state, {"task": self._task}

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Execute a whole action sequence: one episode.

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
        info = self._execute(self.to_sequence(action))
        self._stepped = True
        return self.state, info["reward"], True, False, info

    def simulate(self, sequence: Any, work_limit: float | None = None) -> dict[str, Any]:
        """Run ``sequence`` on the current task from its initial scene; the episode is unchanged.

        Every run starts from the same initial scene, so ``simulate(a)`` then
        ``step(a)`` gives the same outcome twice (a teacher judges proposals
        so). With ``work_limit`` the arm stops once its work exceeds it
        (``info["over_limit"]``; not a success): a planner that knows a
        better plan need not see a costlier one to its end.

        Returns:
            The ``info`` of ``step``: ``reward``, ``success``, ``collision``,
            ``reason``, ``work``, ``unreachable`` (the arm could not reach a
            waypoint), ``ik_error`` (m), ``broken``, ``impact_speed`` (m/s),
            ``collision_link`` (what touched what), ``collision_joints`` (the
            configuration in which it did, else ``None``), ``steps_run``, ``step_ends``
            (the trajectory's last sample of every completed step),
            ``collision_step``, ``events``, ``item_position`` (3),
            ``trajectory`` (the tool's, an :class:`ilrl.motion.Trajectory`),
            ``joints`` (``T x 7``), ``item_poses`` (``T x 7``), ``sequence`` and ``task``.
        """
        self._require_open()
        if self._task is None:
            raise RuntimeError("call reset() before simulate()")
        info = self._execute(self.to_sequence(sequence), keep=False, work_limit=work_limit)
        self._world = "dirty"
        return info

    def _execute(
        self, sequence: ActionSequence, keep: bool = True, work_limit: float | None = None
    ) -> dict[str, Any]:
        assert (self._task is not None and self._item is not None) or self._task is not None
        if self._world != "initial":
            self._setup_scene()
        task = self._task
        assert self._item is not None
        self._world = "ran"
        result = self.executor.run(
            sequence, self._references, self._item, task.fragile, self.rest, work_limit
        )
        if keep:
            self._last = result
        client = self.sim.client
        pos, orn = client.getBasePositionAndOrientation(self._item)
        position, orientation = np.array(pos), np.array(orn)
        outcome = self.task_model.evaluate(
            task, position, orientation, result.held, result.broken, result.at_rest
        )
        success = outcome.success and not result.collision and not result.over_limit
        reason = outcome.reason
        if result.over_limit:
            reason = f"stopped at the work limit {work_limit:g}"
        if result.collision:
            reason = f"collision: {result.collision_link}"
        elif result.unreachable_step is not None:
            reason = f"out of reach in step {result.unreachable_step}: {result.events[-1]}"
        return {
            "reward": self.task_model.reward(success, result.collision, result.work),
            "success": bool(success),
            "collision": bool(result.collision),
            "reason": reason,
            "work": float(result.work),
            "unreachable": result.unreachable_step is not None,
            "over_limit": bool(result.over_limit),
            "ik_error": float(result.ik_error),
            "broken": bool(result.broken),
            "impact_speed": float(result.impact_speed),
            "collision_link": result.collision_link,
            "collision_joints": result.collision_joints,
            "steps_run": int(result.steps_run),
            "step_ends": list(result.step_ends),
            "collision_step": result.collision_step,
            "events": list(result.events),
            "item_position": position,
            "trajectory": result.trajectory,
            "joints": result.joints,
            "item_poses": result.item_poses,
            "sequence": sequence,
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
    def task(self) -> ShelfParams:
        """The current task."""
        if self._task is None:
            raise RuntimeError("call reset() first: there is no task yet")
        return self._task

    def reference_positions(self) -> dict[str, np.ndarray]:
        """World position (shape ``3``) of every reference point of the current task."""
        if self._task is None:
            raise RuntimeError("call reset() first: there is no task yet")
        return {name: p.copy() for name, p in self._references.items()}

    # ------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        """A perspective RGB image of the arm and the scene (``render_mode="rgb_array"``).

        After ``step`` it shows the scene as the episode ended; before, or
        after a :meth:`simulate`, the task's initial scene.
        """
        if self.render_mode != "rgb_array":
            return None
        self._require_open()
        if self._task is not None and self._world == "dirty":
            self._setup_scene()
        return self.render_view()

    def render_view(self) -> np.ndarray:
        """The current scene from the env's camera, whatever ``render_mode`` says."""
        width, height = self.render_size
        return self.sim.render(*_CAMERA, width, height, fov=_FOV)

    def goal_bodies(self) -> tuple[int, ...]:
        """The bodies of the place the item goes: the bin's walls, or the shelf and its wall."""
        names = ("shelf", "shelf_wall") if self.task.goal == "shelf" else _BIN_WALLS
        return tuple(self.obstacles[n] for n in names)

    def render_scene_layers(self, size: tuple[int, int] | None = None) -> SceneLayers:
        """The task's initial scene for labelling: picture, points, what labels must not hide.

        The item is outlined in white and the place it goes in green. Labels
        keep clear of the item and its outline (``"item"``) and of the goal,
        the bin's walls and floor or the shelf, with its outline (``"goal"``),
        all read off the renderer's segmentation and the bin's footprint.

        Args:
            size: (width, height) in pixels (default ``render_size``).

        Returns:
            :class:`~ilrl.scene_labels.SceneLayers`; ``points`` are the
            reference points' pixels (:meth:`reference_positions`).
        """
        check_size(size)
        self._require_open()
        if self._task is None:
            raise RuntimeError("call reset() first: there is no task yet")
        if self._world != "initial":
            self._setup_scene()
        width, height = size if size is not None else self.render_size
        image, camera, seg = self.sim.render_with_mask(*_CAMERA, width, height, fov=_FOV)
        assert seg is not None
        item = seg == self._item
        goal = np.isin(seg, self.goal_bodies())
        if self.task.goal == "bin":
            goal |= self._footprint(camera, width, height)
        image, ring = draw_outline(image, item, (255, 255, 255), width=2)
        image, band = draw_outline(image, goal, (20, 170, 60), width=2)
        names = list(self._references)
        pixels = project(camera, np.array([self._references[n] for n in names]), width, height)
        return SceneLayers(
            image,
            {n: (float(p[0]), float(p[1])) for n, p in zip(names, pixels, strict=True)},
            {"item": item | ring, "goal": goal | band},
        )

    def _footprint(self, camera: np.ndarray, width: int, height: int) -> np.ndarray:
        """The pixels of the bin's floor, inside its walls (the table's there, not the bin's)."""
        from PIL import Image, ImageDraw

        (bx, by), (ix, iy) = self.layout.bin_center, self.layout.bin_inner
        corners = np.array(
            [
                (bx - ix, by - iy, 0.0),
                (bx + ix, by - iy, 0.0),
                (bx + ix, by + iy, 0.0),
                (bx - ix, by + iy, 0.0),
            ]
        )
        uv = project(camera, corners, width, height)[:, :2]
        mask = Image.new("1", (width, height), 0)
        ImageDraw.Draw(mask).polygon([tuple(p) for p in uv], fill=1)
        return np.asarray(mask, dtype=bool)

    def frames(self, info: dict[str, Any], every: int = 1) -> list[np.ndarray]:
        """Images of an executed sequence: the arm and the item at every ``every``-th sample.

        Args:
            info: What :meth:`step` or :meth:`simulate` returned.
            every: Render one sample in this many.
        """
        self._require_open()
        frames = []
        joints, items = info["joints"], info["item_poses"]
        fingers = self.robot.fingers
        for k in range(0, len(joints), max(int(every), 1)):
            self.robot.set(joints[k], fingers)
            pose = items[k]
            self.sim.client.resetBasePositionAndOrientation(
                self.sim.body("item"), pose[:3].tolist(), pose[3:].tolist()
            )
            frames.append(self.render_view())
        self._world = "dirty"
        return frames

    def render_episode(self, sequence: Any, n_frames: int = 24) -> EpisodeFrames:
        """The frames of ``sequence`` simulated on the current task; the episode is unchanged.

        Args:
            sequence: Any accepted action form.
            n_frames: About how many frames to draw, evenly over the run.

        Returns:
            The frames (each with its simulated time and the step being run)
            and the run's ``info``.
        """
        if isinstance(n_frames, bool) or not isinstance(n_frames, int) or n_frames < 1:
            raise ValueError(f"n_frames must be an integer >= 1, got {n_frames!r}")
        info = self.simulate(sequence)
        n = len(info["joints"])
        every = max(1, -(-n // n_frames))
        images = self.frames(info, every)
        t = np.asarray(info["trajectory"].t)
        ends = list(info["step_ends"])
        frames = []
        for image, k in zip(images, range(0, n, every), strict=False):
            step = min(sum(k > e for e in ends), len(info["sequence"]))
            frames.append(Frame(image, float(t[min(k, len(t) - 1)]), int(step)))
        return EpisodeFrames(tuple(frames), info, fps=6.0)

    def _require_open(self) -> None:
        if self.sim.closed:
            raise RuntimeError("this environment has been closed")

    def close(self) -> None:
        """Disconnect the simulation; safe to call more than once."""
        sim = getattr(self, "sim", None)
        if sim is not None:
            sim.close()
