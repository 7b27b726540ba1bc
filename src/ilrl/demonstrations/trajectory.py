"""Demonstrations and the trajectory file format.

A :class:`Demonstration` is what a teacher hands the robot: a hand
:class:`~ilrl.motion.Trajectory` and, where the teacher knows it, the action
sequence it *meant* to perform (the scripted teacher always does; a person
at a terminal who gives a file may not), plus free-form metadata such as the
task the demonstration was given for.

File format (``.npz``, version 1)
---------------------------------
One uncompressed-or-compressed NumPy ``.npz`` archive, read with
``allow_pickle=False`` (no member is an object array, so a file can never run
code when loaded). Members:

=====================  ===========  ===============================================
member                 dtype        shape / meaning
=====================  ===========  ===============================================
``format``             ``<U``       ``()``: ``"ilrl.trajectory"`` or ``"ilrl.demonstration"``
``version``            ``int64``    ``()``: ``1``
``t``                  ``float64``  ``T``: time stamps in s, strictly increasing
``hand``               ``float64``  ``T x 3``: hand positions in m (world frame)
``gripper``            ``bool``     ``T``: ``True`` where the gripper is closed
``reference_names``    ``<U``       ``R``: reference-point names (may be ``R = 0``)
``reference_points``   ``float64``  ``R x 3``: their positions in m
``intended``           ``<U``       ``()``: demonstrations only; the intended sequence in
                                    :meth:`ActionSequence.parse` syntax, ``""`` if unknown
``metadata``           ``<U``       ``()``: demonstrations only; a JSON object
=====================  ===========  ===============================================

Everything is validated on load; any problem raises :class:`TrajectoryFileError`
(a :class:`ValueError`) naming the file and what is wrong. Files are written
atomically: to a temporary file in the same directory, flushed and synced,
then moved over the destination with :func:`os.replace`, so a crash leaves
either the old file or the new one, never half of one.
"""

from __future__ import annotations

import json
import os
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ilrl.actions import ActionSequence
from ilrl.files import atomic_write
from ilrl.motion import Trajectory

__all__ = [
    "FORMAT_VERSION",
    "Demonstration",
    "TrajectoryFileError",
    "load_demonstration",
    "load_trajectory",
    "save_demonstration",
    "save_trajectory",
]

#: The version written by this module; loading refuses any other.
FORMAT_VERSION = 1

_TRAJECTORY = "ilrl.trajectory"
_DEMONSTRATION = "ilrl.demonstration"
_TRAJECTORY_KEYS = (
    "format",
    "version",
    "t",
    "hand",
    "gripper",
    "reference_names",
    "reference_points",
)
_DEMONSTRATION_KEYS = (*_TRAJECTORY_KEYS, "intended", "metadata")


class TrajectoryFileError(ValueError):
    """A trajectory or demonstration file that cannot be read or is invalid."""


@dataclass(frozen=True)
class Demonstration:
    """A teacher's demonstration.

    Args:
        trajectory: The demonstrated hand trajectory; it carries the
            reference-point positions, so it can be segmented on its own.
        intended: The action sequence the teacher meant to perform, or
            ``None`` when it is not known (e.g. a recorded file).
        metadata: JSON-serialisable facts about the demonstration, e.g.
            ``{"task": {"start": [x, y], "target": [x, y], "n_boxes": 3,
            "box_index": 0}, "teacher": "ScriptedTeacher", "seed": 7}``.
        exact: The teacher gave ``intended`` itself (typed it, built it, or
            chose it over a differing segmentation): the learner executes it
            as given and does not segment the trajectory, which is only its
            performance. ``False``: the trajectory is what was shown, and its
            segmentation is what the learner executes.
    """

    trajectory: Trajectory
    intended: ActionSequence | None = None
    metadata: Mapping[str, Any] = field(default_factory=dict)
    exact: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.trajectory, Trajectory):
            raise TypeError(
                f"Demonstration.trajectory must be a Trajectory, got "
                f"{type(self.trajectory).__name__}"
            )
        if self.intended is not None and not isinstance(self.intended, ActionSequence):
            raise TypeError(
                f"Demonstration.intended must be an ActionSequence or None, got "
                f"{type(self.intended).__name__}"
            )
        if not isinstance(self.exact, bool):
            raise TypeError(f"Demonstration.exact must be a bool, got {self.exact!r}")
        if self.exact and self.intended is None:
            raise ValueError("an exact Demonstration needs the intended sequence it gives")
        try:
            text = json.dumps(dict(self.metadata), sort_keys=True)
        except (TypeError, ValueError) as error:
            raise ValueError(f"Demonstration.metadata must be JSON-serialisable: {error}") from None
        # A private, normalised copy: the metadata is what the file will hold.
        object.__setattr__(self, "metadata", json.loads(text))

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write this demonstration to ``path`` (see the module docs); returns the path."""
        return save_demonstration(path, self)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Demonstration:
        """Read a demonstration written by :meth:`save`."""
        return load_demonstration(path)


def _trajectory_arrays(trajectory: Trajectory, kind: str) -> dict[str, np.ndarray]:
    names = sorted(trajectory.references)
    points = (
        np.stack([trajectory.references[n] for n in names])
        if names
        else np.zeros((0, 3), dtype=np.float64)
    )
    return {
        "format": np.array(kind),
        "version": np.array(FORMAT_VERSION, dtype=np.int64),
        "t": np.asarray(trajectory.t, dtype=np.float64),
        "hand": np.asarray(trajectory.hand, dtype=np.float64),
        "gripper": np.asarray(trajectory.gripper, dtype=bool),
        "reference_names": np.array(names, dtype=str),
        "reference_points": np.asarray(points, dtype=np.float64),
    }


def _savez(path: str | os.PathLike[str], arrays: dict[str, np.ndarray]) -> Path:
    return atomic_write(path, lambda handle: np.savez_compressed(handle, **arrays))


def save_trajectory(path: str | os.PathLike[str], trajectory: Trajectory) -> Path:
    """Write a trajectory to ``path`` in the ``.npz`` format of this module, atomically.

    ``path`` is used as given (NumPy's habit of appending ``.npz`` is avoided).
    """
    if not isinstance(trajectory, Trajectory):
        raise TypeError(f"save_trajectory takes a Trajectory, got {type(trajectory).__name__}")
    return _savez(path, _trajectory_arrays(trajectory, _TRAJECTORY))


def save_demonstration(path: str | os.PathLike[str], demonstration: Demonstration) -> Path:
    """Write a demonstration to ``path`` in the ``.npz`` format of this module, atomically."""
    if not isinstance(demonstration, Demonstration):
        raise TypeError(
            f"save_demonstration takes a Demonstration, got {type(demonstration).__name__}"
        )
    arrays = _trajectory_arrays(demonstration.trajectory, _DEMONSTRATION)
    intended = "" if demonstration.intended is None else str(demonstration.intended)
    arrays["intended"] = np.array(intended)
    arrays["metadata"] = np.array(json.dumps(demonstration.metadata, sort_keys=True))
    return _savez(path, arrays)


# ---------------------------------------------------------------- reading
def _read(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    path = Path(path)
    if not path.is_file():
        raise TrajectoryFileError(f"{path}: no such file")
    try:
        with np.load(path, allow_pickle=False) as archive:
            return {name: archive[name] for name in archive.files}
    except ValueError as error:
        # np.load raises ValueError for object arrays under allow_pickle=False
        # and for files that are not NumPy files at all.
        raise TrajectoryFileError(f"{path}: not a valid ilrl trajectory file ({error})") from None
    except (zipfile.BadZipFile, OSError, EOFError, KeyError) as error:
        raise TrajectoryFileError(
            f"{path}: the file is truncated or corrupted ({type(error).__name__}: {error})"
        ) from None


def _scalar_str(path: Path, arrays: dict[str, np.ndarray], key: str) -> str:
    value = arrays[key]
    if value.shape != () or value.dtype.kind != "U":
        raise TrajectoryFileError(f"{path}: member {key!r} must be a text scalar, got {value!r}")
    return str(value)


def _validate(path: Path, arrays: dict[str, np.ndarray], keys: tuple[str, ...]) -> Trajectory:
    missing = [k for k in keys if k not in arrays]
    if "format" in arrays and "version" in arrays:
        # Check the header first: a wrong format or version explains missing keys.
        kind = _scalar_str(path, arrays, "format")
        if kind not in (_TRAJECTORY, _DEMONSTRATION):
            raise TrajectoryFileError(f"{path}: format {kind!r} is not an ilrl trajectory file")
        version = arrays["version"]
        if version.shape != () or version.dtype.kind not in "iu":
            raise TrajectoryFileError(f"{path}: member 'version' must be an integer scalar")
        if int(version) != FORMAT_VERSION:
            raise TrajectoryFileError(
                f"{path}: file format version {int(version)} is not supported (this ilrl reads "
                f"version {FORMAT_VERSION})"
            )
    if missing:
        raise TrajectoryFileError(
            f"{path}: missing member(s) {missing}; this kind of ilrl file needs {list(keys)}"
        )
    t, hand, gripper = arrays["t"], arrays["hand"], arrays["gripper"]
    names, points = arrays["reference_names"], arrays["reference_points"]
    if t.ndim != 1 or t.shape[0] < 1 or t.dtype != np.float64:
        raise TrajectoryFileError(
            f"{path}: 't' must be a non-empty float64 vector, got {t.dtype}{t.shape}"
        )
    T = t.shape[0]
    if hand.shape != (T, 3) or hand.dtype != np.float64:
        raise TrajectoryFileError(
            f"{path}: 'hand' must be float64 of shape ({T}, 3), got {hand.dtype}{hand.shape}"
        )
    if gripper.shape != (T,) or gripper.dtype != np.bool_:
        raise TrajectoryFileError(
            f"{path}: 'gripper' must be bool of shape ({T},), got {gripper.dtype}{gripper.shape}"
        )
    if not (np.isfinite(t).all() and np.isfinite(hand).all()):
        raise TrajectoryFileError(f"{path}: 't' and 'hand' must be finite")
    if T > 1 and not (np.diff(t) > 0).all():
        bad = int(np.argmin(np.diff(t) > 0))
        raise TrajectoryFileError(
            f"{path}: time stamps must be strictly increasing; t[{bad}]={t[bad]!r} is followed "
            f"by t[{bad + 1}]={t[bad + 1]!r}"
        )
    if names.ndim != 1 or (names.size and names.dtype.kind != "U"):
        raise TrajectoryFileError(f"{path}: 'reference_names' must be a vector of text")
    R = names.shape[0]
    if points.shape != (R, 3) or points.dtype != np.float64 or not np.isfinite(points).all():
        raise TrajectoryFileError(
            f"{path}: 'reference_points' must be finite float64 of shape ({R}, 3), got "
            f"{points.dtype}{points.shape}"
        )
    if len(set(names.tolist())) != R:
        raise TrajectoryFileError(f"{path}: 'reference_names' holds duplicates")
    return Trajectory(t, hand, gripper, dict(zip(names.tolist(), points, strict=True)))


def load_trajectory(path: str | os.PathLike[str]) -> Trajectory:
    """Read a trajectory (or the trajectory of a demonstration file).

    Raises:
        TrajectoryFileError: If the file is missing, truncated, corrupted, of
            another format or version, or holds invalid arrays.
    """
    path = Path(path)
    return _validate(path, _read(path), _TRAJECTORY_KEYS)


def load_demonstration(path: str | os.PathLike[str]) -> Demonstration:
    """Read a demonstration file; a plain trajectory file gives ``intended=None``.

    Raises:
        TrajectoryFileError: As :func:`load_trajectory`, and for an invalid
            ``intended`` sequence or ``metadata``.
    """
    path = Path(path)
    arrays = _read(path)
    kind = _scalar_str(path, arrays, "format") if "format" in arrays else None
    if kind == _TRAJECTORY:
        return Demonstration(_validate(path, arrays, _TRAJECTORY_KEYS))
    trajectory = _validate(path, arrays, _DEMONSTRATION_KEYS)
    text = _scalar_str(path, arrays, "intended")
    try:
        intended = ActionSequence.parse(text) if text.strip() else None
    except ValueError as error:
        raise TrajectoryFileError(f"{path}: invalid 'intended' sequence: {error}") from None
    try:
        metadata = json.loads(_scalar_str(path, arrays, "metadata"))
    except json.JSONDecodeError as error:
        raise TrajectoryFileError(f"{path}: 'metadata' is not valid JSON: {error}") from None
    if not isinstance(metadata, dict):
        raise TrajectoryFileError(f"{path}: 'metadata' must be a JSON object")
    return Demonstration(trajectory, intended, metadata)
