"""A thin wrapper around one private PyBullet client, with the Franka Panda loaded.

Each :class:`PandaSim` owns its own ``DIRECT`` physics server
(:class:`pybullet_utils.bullet_client.BulletClient`), so several envs can
live in one process. It adds static and dynamic boxes by name, loads the
Panda of ``pybullet_data`` (``franka_panda/panda.urdf``) with a fixed base,
and renders a perspective image with the CPU TinyRenderer. PyBullet's
banners are kept off the command's output.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ilrl.tasks.tabletop._stdio import silence_c_output

try:
    with silence_c_output():
        import pybullet
        import pybullet_data
        from pybullet_utils import bullet_client
except ImportError as error:  # pragma: no cover - depends on the installation
    raise ImportError(
        "the Panda task needs pybullet, which is missing; install it with `pip install ilrl[sim]`"
    ) from error

__all__ = ["PANDA_URDF", "PandaSim"]

#: The arm's description in pybullet's data package.
PANDA_URDF = "franka_panda/panda.urdf"


class PandaSim:
    """One PyBullet ``DIRECT`` server with named bodies and the Panda.

    Args:
        time_step: Physics time step (s) of the phases that simulate physics.
        solver_iterations: Constraint-solver iterations per physics step.
    """

    def __init__(self, time_step: float = 1.0 / 240.0, solver_iterations: int = 30) -> None:
        with silence_c_output():
            self._client: bullet_client.BulletClient | None = bullet_client.BulletClient(
                connection_mode=pybullet.DIRECT
            )
        self.time_step = float(time_step)
        self.bodies: dict[str, int] = {}
        p = self.client
        p.setAdditionalSearchPath(pybullet_data.getDataPath())
        p.setGravity(0.0, 0.0, -9.81)
        # Sorted broadphase pairs: the same scene settles the same way every time.
        p.setPhysicsEngineParameter(
            fixedTimeStep=self.time_step,
            numSolverIterations=int(solver_iterations),
            deterministicOverlappingPairs=1,
            numSubSteps=0,
        )

    @property
    def client(self) -> bullet_client.BulletClient:
        """The private client; raises once :meth:`close` has been called."""
        if self._client is None:
            raise RuntimeError("this PandaSim has been closed")
        return self._client

    @property
    def id(self) -> int:
        """The physics client id, for direct ``pybullet.*(..., physicsClientId=id)`` calls."""
        return self.client._client

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has been called."""
        return self._client is None

    def body(self, name: str) -> int:
        """The unique id of the body called ``name``."""
        try:
            return self.bodies[name]
        except KeyError:
            raise KeyError(f"no body named {name!r}; bodies: {sorted(self.bodies)}") from None

    def load_panda(self) -> int:
        """Load the Panda with its base fixed at the origin, as body ``"panda"``."""
        with silence_c_output():
            uid = self.client.loadURDF(
                PANDA_URDF,
                basePosition=[0, 0, 0],
                useFixedBase=True,
                flags=pybullet.URDF_USE_INERTIA_FROM_FILE,
            )
        self.bodies["panda"] = uid
        return uid

    def add_box(
        self,
        name: str,
        half_extents: Sequence[float],
        position: Sequence[float],
        mass: float = 0.0,
        rgba: Sequence[float] = (0.6, 0.6, 0.6, 1.0),
        orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
        friction: float = 0.8,
        collision: bool = True,
    ) -> int:
        """Create a box body (static when ``mass`` is 0) and register it under ``name``.

        ``collision=False`` makes a marker that nothing touches.
        """
        if name in self.bodies:
            raise ValueError(f"a body named {name!r} exists already")
        p = self.client
        half = [float(h) for h in half_extents]
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half) if collision else -1
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=list(rgba))
        uid = p.createMultiBody(
            baseMass=float(mass),
            baseCollisionShapeIndex=col,
            baseVisualShapeIndex=vis,
            basePosition=[float(x) for x in position],
            baseOrientation=[float(x) for x in orientation],
        )
        p.changeDynamics(uid, -1, lateralFriction=float(friction), restitution=0.0)
        if mass > 0:
            # Never sleeping: a sleeping body's timer would make outcomes depend on history.
            p.changeDynamics(uid, -1, activationState=pybullet.ACTIVATION_STATE_DISABLE_SLEEPING)
        self.bodies[name] = uid
        return uid

    def remove(self, name: str) -> None:
        """Remove the body called ``name``."""
        self.client.removeBody(self.bodies.pop(name))

    def render(
        self,
        eye: Sequence[float],
        target: Sequence[float],
        width: int,
        height: int,
        fov: float = 50.0,
    ) -> np.ndarray:
        """A perspective RGB image from ``eye`` towards ``target``, ``height x width x 3`` uint8."""
        p = self.client
        view = p.computeViewMatrix(
            cameraEyePosition=list(eye), cameraTargetPosition=list(target), cameraUpVector=[0, 0, 1]
        )
        projection = p.computeProjectionMatrixFOV(
            fov=fov, aspect=width / height, nearVal=0.05, farVal=6.0
        )
        _, _, rgba, _, _ = p.getCameraImage(
            width,
            height,
            view,
            projection,
            lightDirection=[1.0, -0.6, 2.0],
            shadow=1,
            renderer=pybullet.ER_TINY_RENDERER,
        )
        image = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)
        return np.ascontiguousarray(image[:, :, :3])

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
