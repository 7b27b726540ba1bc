"""Learning from demonstrations (:ref:`method-demonstrations`).

A demonstration is a hand trajectory. :class:`PrimitiveLibrary` holds one
hidden Markov model per motion primitive: it segments demonstrations into
action sequences and generates the trajectories the robot executes.
Teachers (:class:`ScriptedTeacher`, :class:`TerminalTeacher`) give
demonstrations and approve or reject proposals.

Needs the ``demos`` extra (``pip install ilrl[demos]``) for ``hmmlearn``.

Example:
    >>> from ilrl.demonstrations import PrimitiveLibrary, ScriptedTeacher, SymbolicTabletop
    >>> env = SymbolicTabletop(seed=0)           # or an ilrl.envs.TabletopStackEnv
    >>> env.reset(n_boxes=3, box_index=0)        # doctest: +ELLIPSIS
    TaskState(...)
    >>> demo = ScriptedTeacher(seed=0).demonstrate(env)
    >>> library = PrimitiveLibrary.default()
    >>> library.segment(demo.trajectory) == demo.intended
    True
    >>> len(demo.intended), demo.intended[0]
    (7, Step(primitive='grasp', reference='start_1'))
"""

from __future__ import annotations

from ilrl.demonstrations.library import (
    FEATURES,
    RATE,
    LibraryFileError,
    PrimitiveLibrary,
    PrimitiveModel,
    Segment,
    Segmentation,
    cut_examples,
    segment_features,
)
from ilrl.demonstrations.synthetic import (
    Footprint,
    HumanMotion,
    HumanStyle,
    SymbolicTabletop,
    TabletopGeometry,
    TaskState,
    ViaPointMotion,
    perform,
)
from ilrl.demonstrations.teachers import (
    ScriptedTeacher,
    Teacher,
    TeacherQuit,
    TeachingEnv,
    TerminalTeacher,
    describe_task,
    plan_sequence,
    workspace_map,
)
from ilrl.demonstrations.trajectory import (
    FORMAT_VERSION,
    Demonstration,
    TrajectoryFileError,
    atomic_write,
    load_demonstration,
    load_trajectory,
    save_demonstration,
    save_trajectory,
)

__all__ = [
    "FEATURES",
    "FORMAT_VERSION",
    "RATE",
    "Demonstration",
    "Footprint",
    "HumanMotion",
    "HumanStyle",
    "LibraryFileError",
    "PrimitiveLibrary",
    "PrimitiveModel",
    "ScriptedTeacher",
    "Segment",
    "Segmentation",
    "SymbolicTabletop",
    "TabletopGeometry",
    "TaskState",
    "Teacher",
    "TeacherQuit",
    "TeachingEnv",
    "TerminalTeacher",
    "TrajectoryFileError",
    "ViaPointMotion",
    "atomic_write",
    "cut_examples",
    "describe_task",
    "load_demonstration",
    "load_trajectory",
    "perform",
    "plan_sequence",
    "save_demonstration",
    "save_trajectory",
    "segment_features",
    "workspace_map",
]
