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
from ilrl.tasks.tabletop.bullet import BulletSim

try:
    with silence_c_output():
        import pybullet
        import pybullet_data
except ImportError as error:  # pragma: no cover - depends on the installation
    raise ImportError(
        "the Panda task needs pybullet, which is missing; install it with `pip install ilrl[sim]`"
    ) from error

__all__ = ["PANDA_URDF", "PandaSim"]

#: The arm's description in pybullet's data package.
PANDA_URDF = "franka_panda/panda.urdf"


class PandaSim(BulletSim):
    """One PyBullet ``DIRECT`` server with named bodies and the Panda.

    The tabletop's :class:`~ilrl.tasks.tabletop.bullet.BulletSim` with the
    Panda's data path, its boxes (oriented, with friction and no bounce) and
    a free perspective camera.

    Args:
        time_step: Physics time step (s) of the phases that simulate physics.
        solver_iterations: Constraint-solver iterations per physics step.
    """

    def __init__(self, time_step: float = 1.0 / 240.0, solver_iterations: int = 30) -> None:
        super().__init__(time_step=time_step, solver_iterations=solver_iterations)
        self.client.setAdditionalSearchPath(pybullet_data.getDataPath())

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
        return self.render_with_mask(eye, target, width, height, fov, segmentation=False)[0]

    def render_with_mask(
        self,
        eye: Sequence[float],
        target: Sequence[float],
        width: int,
        height: int,
        fov: float = 50.0,
        segmentation: bool = True,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """:meth:`render`'s image, its ``4 x 4`` camera matrix and the body id at each pixel.

        The camera matrix maps world points to clip coordinates
        (:func:`ilrl.tasks.tabletop.bullet.project`); the segmentation is
        ``height x width`` (-1 where no body is seen), or ``None`` without
        ``segmentation``.
        """
        p = self.client
        view = p.computeViewMatrix(
            cameraEyePosition=list(eye), cameraTargetPosition=list(target), cameraUpVector=[0, 0, 1]
        )
        projection = p.computeProjectionMatrixFOV(
            fov=fov, aspect=width / height, nearVal=0.05, farVal=6.0
        )
        _, _, rgba, _, seg = p.getCameraImage(
            width,
            height,
            view,
            projection,
            lightDirection=[1.0, -0.6, 2.0],
            shadow=1,
            renderer=pybullet.ER_TINY_RENDERER,
            flags=0 if segmentation else pybullet.ER_NO_SEGMENTATION_MASK,
        )
        image = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)
        camera = np.asarray(projection).reshape(4, 4).T @ np.asarray(view).reshape(4, 4).T
        # Without links' indices in it, the segmentation holds each pixel's body id.
        mask = np.asarray(seg, dtype=np.int64).reshape(height, width) if segmentation else None
        return np.ascontiguousarray(image[:, :, :3]), camera, mask
