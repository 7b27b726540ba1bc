"""Hand trajectories and the contract between primitive models and the executor.

A :class:`Trajectory` is what a primitive is turned into and what a teacher
demonstrates: time stamps, hand positions and the gripper state, together with
the scene's reference-point positions at the time, so that it can be segmented
and labelled with nothing else (:ref:`method-demonstrations`).

A :class:`MotionModel` turns one :class:`~ilrl.actions.Step` into a
:class:`Trajectory` in a given :class:`Scene`. An env's executor runs
whatever motion model it is given; the tabletop's are a scripted
minimum-jerk profile and its HMM primitive library.

Nothing here is required of a task plugin. The learner needs a trajectory
only as a demonstration's, for the task's own segmenter to read back, and a
task that makes its trajectories otherwise (the sorting example's are
waypoints) never builds a :class:`Scene` or a :class:`MotionModel`. The
scene's heights and held count are what the tabletop's motion models use; a
plugin that builds scenes may leave them at their defaults.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from ilrl.actions import Step

__all__ = ["MotionModel", "Scene", "Trajectory"]


def _as_points(name: str, value: np.ndarray, n: int | None = None) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != 3 or (n is not None and array.shape[0] != n):
        want = f"{n} x 3" if n is not None else "T x 3"
        raise ValueError(f"{name} must have shape {want}, got {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} holds non-finite values")
    return array


def _as_references(references: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    out = {}
    for name, point in references.items():
        p = np.asarray(point, dtype=np.float64)
        if p.shape != (3,) or not np.isfinite(p).all():
            raise ValueError(f"reference point {name!r} must be 3 finite numbers, got {point!r}")
        p = p.copy()
        p.flags.writeable = False
        out[str(name)] = p
    return out


@dataclass(frozen=True)
class Scene:
    """What a motion model needs to know about the scene, in world coordinates (m).

    Args:
        hand: The hand's current position, shape ``3``.
        references: Reference-point name to position, each of shape ``3``.
        table_height: Height of the surface the task works on (the
            tabletop: its table's top; default 0).
        clearance_height: Height a carried object's bottom must exceed to pass
            over every obstacle (default 0: none).
        holding: How many objects the hand holds (0 if it is empty); a
            motion model that carries a stack uses it (the tabletop's boxes).
    """

    hand: np.ndarray
    references: Mapping[str, np.ndarray]
    table_height: float = 0.0
    clearance_height: float = 0.0
    holding: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "hand", _as_points("Scene.hand", np.reshape(self.hand, (1, 3)))[0])
        object.__setattr__(self, "references", _as_references(self.references))

    def position(self, reference: str) -> np.ndarray:
        """The position of a reference point, with a clear error for unknown names."""
        try:
            return self.references[reference]
        except KeyError:
            raise ValueError(
                f"unknown reference point {reference!r}; this scene has {sorted(self.references)}"
            ) from None


@dataclass(frozen=True)
class Trajectory:
    """A hand trajectory: ``T`` samples of time, position and gripper state.

    Args:
        t: Time stamps in seconds, strictly increasing, shape ``T``.
        hand: Hand positions in metres, shape ``T x 3``.
        gripper: Gripper state, ``True`` where closed, shape ``T``.
        references: The scene's reference-point positions at recording time.
    """

    t: np.ndarray
    hand: np.ndarray
    gripper: np.ndarray
    references: Mapping[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=np.float64)
        if t.ndim != 1 or t.shape[0] < 1:
            raise ValueError(f"Trajectory.t must be a non-empty 1-d array, got shape {t.shape}")
        if not np.isfinite(t).all() or (t.shape[0] > 1 and not (np.diff(t) > 0).all()):
            raise ValueError("Trajectory.t must be finite and strictly increasing")
        hand = _as_points("Trajectory.hand", self.hand, t.shape[0])
        gripper = np.asarray(self.gripper)
        if gripper.shape != t.shape:
            raise ValueError(f"Trajectory.gripper must have shape {t.shape}, got {gripper.shape}")
        if gripper.dtype != np.bool_:
            if not np.isin(gripper, (0, 1)).all():
                raise ValueError("Trajectory.gripper must be boolean (True = closed) or 0/1")
            gripper = gripper.astype(bool)
        for name, array in (("t", t), ("hand", hand), ("gripper", gripper)):
            array = np.array(array, copy=True)
            array.flags.writeable = False
            object.__setattr__(self, name, array)
        object.__setattr__(self, "references", _as_references(self.references))

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def __eq__(self, other: object) -> bool:
        # The generated dataclass __eq__ would compare arrays element-wise and
        # fail on their truth value; equal means identical samples and references.
        if not isinstance(other, Trajectory):
            return NotImplemented
        return (
            np.array_equal(self.t, other.t)
            and np.array_equal(self.hand, other.hand)
            and np.array_equal(self.gripper, other.gripper)
            and self.references.keys() == other.references.keys()
            and all(np.array_equal(v, other.references[k]) for k, v in self.references.items())
        )

    __hash__ = None  # type: ignore[assignment]  # holds mutable-typed arrays

    @property
    def duration(self) -> float:
        """Seconds from the first sample to the last."""
        return float(self.t[-1] - self.t[0])

    def concatenate(self, other: Trajectory) -> Trajectory:
        """This trajectory followed by ``other``, whose clock is shifted to continue this one's.

        The references of ``self`` are kept.
        """
        if len(other) == 0:
            return self
        dt = np.median(np.diff(self.t)) if len(self) > 1 else 1e-3
        shift = self.t[-1] + dt - other.t[0]
        return Trajectory(
            np.concatenate([self.t, other.t + shift]),
            np.concatenate([self.hand, other.hand]),
            np.concatenate([self.gripper, other.gripper]),
            self.references,
        )


@runtime_checkable
class MotionModel(Protocol):
    """Turns a step into a hand trajectory; what the executor runs."""

    def generate(self, step: Step, scene: Scene, rng: np.random.Generator) -> Trajectory:
        """A trajectory of ``step.primitive`` from ``scene.hand`` to ``step.reference``.

        It starts at ``scene.hand``; its gripper is closed where the primitive
        holds an object, as the task's primitives define (the tabletop's
        ``grasp`` closes at its end, its ``displace`` and ``push`` open at theirs).
        """
        ...
