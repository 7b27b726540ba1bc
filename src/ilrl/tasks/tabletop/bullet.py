"""A thin wrapper around one private PyBullet client.

Every :class:`BulletSim` owns its own physics server (``DIRECT`` by default,
``GUI`` on request) through :class:`pybullet_utils.bullet_client.BulletClient`,
so several environments can live in one process without sharing the global
client. Bodies are addressed by name; the whole world state can be saved and
restored; a top-down image is rendered with the CPU TinyRenderer.

PyBullet's banners (its build time on import, ``argv[0]=`` on connecting) are
silenced at the file-descriptor level, so that a command's output is its own;
a ``GUI`` server keeps its messages, which tell why a window cannot open.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ilrl.tasks.tabletop._stdio import silence_c_output

try:
    # pybullet prints its build banner on import, from C: keep it off stdout.
    with silence_c_output():
        import pybullet
        from pybullet_utils import bullet_client
except ImportError as error:  # pragma: no cover - depends on the installation
    raise ImportError(
        "the tabletop task needs pybullet, which is missing; install it with "
        "`pip install ilrl[sim]`"
    ) from error

__all__ = ["BulletSim", "project"]


class BulletSim:
    """One PyBullet physics server with named bodies.

    Args:
        gui: Open a GUI window instead of the headless ``DIRECT`` server.
        time_step: Physics time step in seconds.
        solver_iterations: Iterations of the constraint solver per step.
        gravity: Acceleration of gravity along ``z`` (m/s², negative is down).

    Example:
        >>> sim = BulletSim()
        >>> _ = sim.add_box("cube", half_extents=(0.02, 0.02, 0.02), position=(0, 0, 1), mass=0.1)
        >>> sim.step()
        >>> sim.close(); sim.close()  # idempotent
    """

    def __init__(
        self,
        gui: bool = False,
        time_step: float = 1.0 / 240.0,
        solver_iterations: int = 20,
        gravity: float = -9.81,
    ) -> None:
        self.time_step = float(time_step)
        if gui:
            self._client: bullet_client.BulletClient | None = bullet_client.BulletClient(
                connection_mode=pybullet.GUI
            )
        else:
            with silence_c_output():
                self._client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        self.bodies: dict[str, int] = {}
        self.configure(time_step, solver_iterations, gravity)

    # ------------------------------------------------------------------ basics
    @property
    def client(self) -> bullet_client.BulletClient:
        """The private client; raises once :meth:`close` has been called."""
        if self._client is None:
            raise RuntimeError("this BulletSim has been closed")
        return self._client

    @property
    def id(self) -> int:
        """The physics client id, for direct ``pybullet.*(..., physicsClientId=id)`` calls."""
        return self.client._client

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has been called."""
        return self._client is None

    def configure(self, time_step: float, solver_iterations: int, gravity: float) -> None:
        """(Re)apply the engine parameters; :meth:`reset` calls it after ``resetSimulation``."""
        p = self.client
        p.setGravity(0.0, 0.0, gravity)
        # deterministicOverlappingPairs sorts the broadphase pairs, so a restored
        # state replays bit for bit whatever was simulated in between.
        p.setPhysicsEngineParameter(
            fixedTimeStep=time_step,
            numSolverIterations=int(solver_iterations),
            deterministicOverlappingPairs=1,
            numSubSteps=0,
        )
        self._gravity = gravity
        self._solver_iterations = solver_iterations

    def reset(self) -> None:
        """Remove every body and constraint and restore the engine parameters."""
        self.client.resetSimulation()
        self.bodies.clear()
        self.configure(self.time_step, self._solver_iterations, self._gravity)

    def step(self, n: int = 1) -> None:
        """Advance the simulation by ``n`` physics steps."""
        step = self.client.stepSimulation
        for _ in range(n):
            step()

    def body(self, name: str) -> int:
        """The unique id of the body called ``name``."""
        try:
            return self.bodies[name]
        except KeyError:
            raise KeyError(f"no body named {name!r}; bodies: {sorted(self.bodies)}") from None

    # --------------------------------------------------------------- building
    def add_box(
        self,
        name: str,
        half_extents: Sequence[float],
        position: Sequence[float],
        mass: float = 0.0,
        rgba: Sequence[float] = (0.6, 0.6, 0.6, 1.0),
        collision: bool = True,
        visual: bool = True,
        friction: float | None = None,
        restitution: float | None = None,
        visual_shape: int | None = None,
    ) -> int:
        """Create a box body and register it under ``name``.

        Args:
            name: Unique name of the body.
            half_extents: Half sizes along x, y, z (m).
            position: Centre of the box (m).
            mass: Mass in kg; 0 makes the body static.
            rgba: Colour of the visual shape.
            collision: Give the body a collision shape (else it is a marker).
            visual: Give the body a visual shape.
            friction: Lateral friction coefficient, if not PyBullet's default.
            restitution: Restitution coefficient, if not PyBullet's default.
            visual_shape: A visual shape of the caller's (``createVisualShape``
                or ``createVisualShapeArray``) to show instead of the box;
                the box stays the body's collision shape and mass.

        Returns:
            The body's unique id.
        """
        if name in self.bodies:
            raise ValueError(f"a body named {name!r} exists already")
        p = self.client
        half = [float(h) for h in half_extents]
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half) if collision else -1
        if visual_shape is not None:
            vis = int(visual_shape)
        elif visual:
            vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=list(rgba))
        else:
            vis = -1
        uid = p.createMultiBody(
            baseMass=float(mass),
            baseCollisionShapeIndex=col,
            baseVisualShapeIndex=vis,
            basePosition=[float(x) for x in position],
        )
        dynamics = {}
        if friction is not None:
            dynamics["lateralFriction"] = float(friction)
        if restitution is not None:
            dynamics["restitution"] = float(restitution)
        if mass > 0:
            # A sleeping body's deactivation timer is not part of a saved state;
            # never sleeping keeps restored replays exact.
            dynamics["activationState"] = pybullet.ACTIVATION_STATE_DISABLE_SLEEPING
        if dynamics:
            p.changeDynamics(uid, -1, **dynamics)
        self.bodies[name] = uid
        return uid

    def set_pose(
        self,
        name: str,
        position: Sequence[float],
        orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
    ) -> None:
        """Teleport a body and zero its velocity."""
        uid = self.body(name)
        p = self.client
        p.resetBasePositionAndOrientation(uid, list(position), list(orientation))
        p.resetBaseVelocity(uid, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])

    def pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Position ``(3,)`` and quaternion ``(4,)`` (x, y, z, w) of a body."""
        pos, orn = self.client.getBasePositionAndOrientation(self.body(name))
        return np.array(pos), np.array(orn)

    def set_color(self, name: str, rgba: Sequence[float]) -> None:
        """Change the colour of a body's visual shape."""
        self.client.changeVisualShape(self.body(name), -1, rgbaColor=list(rgba))

    # ------------------------------------------------------------------ state
    def save_state(self) -> int:
        """Save the whole world state in memory; returns its id for :meth:`restore_state`."""
        return int(self.client.saveState())

    def restore_state(self, state_id: int) -> None:
        """Restore a state saved by :meth:`save_state` (same bodies must exist)."""
        self.client.restoreState(stateId=int(state_id))

    def remove_state(self, state_id: int) -> None:
        """Free a saved state."""
        self.client.removeState(int(state_id))

    # --------------------------------------------------------------- rendering
    def render_top_down(
        self,
        center: Sequence[float],
        extent: float,
        width: int = 256,
        height: int = 256,
        camera_height: float = 2.0,
    ) -> np.ndarray:
        """An RGB image looking straight down on ``center``.

        Args:
            center: The point (x, y, z) the camera looks at.
            extent: Side length (m) of the square area in view.
            width: Image width in pixels.
            height: Image height in pixels.
            camera_height: Height of the camera above ``center`` (m).

        Returns:
            A ``height x width x 3`` ``uint8`` array; image up is world ``+y``.
        """
        p = self.client
        cx, cy, cz = (float(c) for c in center)
        view = p.computeViewMatrix(
            cameraEyePosition=[cx, cy, cz + camera_height],
            cameraTargetPosition=[cx, cy, cz],
            cameraUpVector=[0.0, 1.0, 0.0],
        )
        fov = float(np.degrees(2.0 * np.arctan(0.5 * extent / camera_height)))
        projection = p.computeProjectionMatrixFOV(
            fov=fov, aspect=width / height, nearVal=0.1, farVal=camera_height + 1.0
        )
        _, _, rgba, _, _ = p.getCameraImage(
            width, height, view, projection, renderer=pybullet.ER_TINY_RENDERER
        )
        image = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)
        return np.ascontiguousarray(image[:, :, :3])

    def render_perspective(
        self,
        target: Sequence[float],
        distance: float,
        yaw: float,
        pitch: float,
        width: int = 320,
        height: int = 240,
        fov: float = 45.0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """An RGB image seen by a camera orbiting ``target``, and its camera matrix.

        Rendering reads the world and changes nothing in it (the CPU renderer
        is deterministic, and a simulation run while frames are taken is
        bit for bit the one without).

        Args:
            target: The point (x, y, z) the camera looks at.
            distance: The camera's distance from ``target`` (m).
            yaw: The camera's yaw about world ``z`` (degrees; 0 looks along ``+y``).
            pitch: Its pitch (degrees; negative looks down).
            width: Image width in pixels.
            height: Image height in pixels.
            fov: Vertical field of view (degrees).

        Returns:
            A ``height x width x 3`` ``uint8`` image and the ``4 x 4`` matrix
            that maps homogeneous world points to clip coordinates
            (see :func:`project`).
        """
        p = self.client
        view = p.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=[float(c) for c in target],
            distance=float(distance),
            yaw=float(yaw),
            pitch=float(pitch),
            roll=0.0,
            upAxisIndex=2,
        )
        projection = p.computeProjectionMatrixFOV(
            fov=float(fov), aspect=width / height, nearVal=0.05, farVal=float(distance) + 3.0
        )
        _, _, rgba, _, _ = p.getCameraImage(
            width,
            height,
            view,
            projection,
            renderer=pybullet.ER_TINY_RENDERER,
            # No segmentation mask: a third of the renderer's time, and unused.
            flags=pybullet.ER_NO_SEGMENTATION_MASK,
        )
        image = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)
        # PyBullet's matrices are column-major lists of 16 numbers.
        camera = np.asarray(projection).reshape(4, 4).T @ np.asarray(view).reshape(4, 4).T
        return np.ascontiguousarray(image[:, :, :3]), camera

    def render_look_at(
        self,
        eye: Sequence[float],
        target: Sequence[float],
        width: int,
        height: int,
        fov: float = 45.0,
        segmentation: bool = False,
        shadow: bool = True,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
        """An RGB image from ``eye`` towards ``target`` (world ``z`` up), and its camera matrix.

        Lit from the front left and above, the faces of a box shaded apart;
        ``shadow`` adds cast shadows, at about 60 % more time per image.
        Rendering changes nothing in the world.

        Args:
            eye: The camera's position (m).
            target: The point it looks at (m).
            width: Image width in pixels.
            height: Image height in pixels.
            fov: Vertical field of view (degrees).
            segmentation: Also return the segmentation mask and the depth buffer.
            shadow: Cast shadows.

        Returns:
            A ``height x width x 3`` ``uint8`` image, the ``4 x 4`` camera
            matrix (see :func:`project`) and, with ``segmentation``, the
            ``height x width`` array of the body id seen at each pixel (-1
            where none) and the depth buffer (OpenGL's, in [0, 1]: the clip
            depth ``z / w`` mapped from [-1, 1]), else ``None`` twice.
        """
        view, projection = self.look_at_matrices(eye, target, width, height, fov)
        p = self.client
        _, _, rgba, depth, seg = p.getCameraImage(
            width,
            height,
            view,
            projection,
            renderer=pybullet.ER_TINY_RENDERER,
            shadow=int(bool(shadow)),
            lightDirection=(0.25, -0.45, 1.0),
            lightAmbientCoeff=0.55,
            lightDiffuseCoeff=0.45,
            lightSpecularCoeff=0.05,
            flags=0 if segmentation else pybullet.ER_NO_SEGMENTATION_MASK,
        )
        image = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)
        camera = np.asarray(projection).reshape(4, 4).T @ np.asarray(view).reshape(4, 4).T
        if not segmentation:
            return np.ascontiguousarray(image[:, :, :3]), camera, None, None
        mask = np.asarray(seg, dtype=np.int64).reshape(height, width)
        depth = np.asarray(depth, dtype=np.float64).reshape(height, width)
        return np.ascontiguousarray(image[:, :, :3]), camera, mask, depth

    def look_at_matrices(
        self,
        eye: Sequence[float],
        target: Sequence[float],
        width: int,
        height: int,
        fov: float = 45.0,
    ) -> tuple[list[float], list[float]]:
        """PyBullet's view and projection matrices (16 floats each) of :meth:`render_look_at`."""
        p = self.client
        view = p.computeViewMatrix(
            cameraEyePosition=[float(c) for c in eye],
            cameraTargetPosition=[float(c) for c in target],
            cameraUpVector=[0.0, 0.0, 1.0],
        )
        far = float(np.linalg.norm(np.subtract(eye, target))) + 3.0
        projection = p.computeProjectionMatrixFOV(
            fov=float(fov), aspect=width / height, nearVal=0.05, farVal=far
        )
        return list(view), list(projection)

    # ------------------------------------------------------------------ close
    def close(self) -> None:
        """Disconnect the physics server; safe to call more than once."""
        if self._client is not None:
            try:
                self._client.disconnect()
            except pybullet.error:  # pragma: no cover - server already gone
                pass
            self._client = None
            self.bodies.clear()

    def __del__(self) -> None:  # pragma: no cover - interpreter shutdown order varies
        try:
            self.close()
        except Exception:
            pass


def project(camera: np.ndarray, points: np.ndarray, width: int, height: int) -> np.ndarray:
    """Pixel coordinates of world points in an image of :meth:`BulletSim.render_perspective`.

    Args:
        camera: Its ``4 x 4`` camera matrix.
        points: ``n x 3`` world points.
        width: The image's width in pixels.
        height: Its height.

    Returns:
        ``n x 3``: column and row (from the top left, in pixels) and the depth
        in clip space (positive in front of the camera).
    """
    pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
    clip = np.c_[pts, np.ones(len(pts))] @ camera.T
    w = clip[:, 3]
    col = (clip[:, 0] / w + 1.0) * 0.5 * width
    row = (1.0 - clip[:, 1] / w) * 0.5 * height
    return np.c_[col, row, w]
