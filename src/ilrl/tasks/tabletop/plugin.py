"""The tabletop as a task plugin: its experiments, its ``[env]`` table and its parts.

``ilrl run single-box`` and ``ilrl run stack`` come from here, announced in
ilrl's own ``ilrl.tasks`` entry point like any other plugin's. Importing this
module needs neither PyBullet nor hmmlearn; the env, the teachers and the HMM
library are imported when first built.

The ``[env]`` table (positions in normalised workspace coordinates,
``[0, 1]²``; the workspace is 0.8 m across and a box 0.05 m)::

    [env]
    obstacle_center = [0.5, 0.5]   # (x, y)
    obstacle_size = [0.2, 0.2]     # (width, height), each in (0, 1]
    obstacle_height = 0.1          # metres, in (0, 0.3]
    max_boxes = 3                  # 1 to 3
    store_a = [0.1, 0.9]           # storage locations (x, y)
    store_b = [0.9, 0.9]

The obstacle's footprint must lie inside the workspace, and a box standing at
a storage location (its footprint, with a margin) must clear the obstacle,
the other storage location and the workspace's edge.
"""

from __future__ import annotations

from typing import Any

from pydantic import Field, model_validator

from ilrl.tables import Point, Table
from ilrl.tasks.base import Experiment, Task, TeacherRequest

__all__ = [
    "BOX_HALF_WIDTH",
    "JUDGED_WORKSPACES",
    "STORAGE_MARGIN",
    "TASK",
    "TUNED_WORKSPACES",
    "EnvTable",
    "make_view",
    "random_workspace",
]

#: Half the width of a box, in normalised workspace coordinates (0.05 m of 0.8 m).
BOX_HALF_WIDTH = 0.05 / 0.8 / 2
#: Clearance a box at a storage location keeps from the obstacle, normalised (0.02 m).
STORAGE_MARGIN = 0.02 / 0.8


def _overlap(center: tuple[float, float], half: tuple[float, float], other: Any) -> bool:
    (cx, cy), (hx, hy) = center, half
    (ox, oy), (px, py) = other
    return abs(cx - ox) < hx + px and abs(cy - oy) < hy + py


class EnvTable(Table):
    """The tabletop's ``[env]`` table (see the module docs for units and ranges)."""

    obstacle_center: Point() = Field((0.5, 0.5), description="the obstacle's centre (x, y)")
    obstacle_size: Point(0.0, 1.0, low_open=True) = Field(
        (0.2, 0.2),
        description="the obstacle's footprint (width, height)",
        json_schema_extra={"components": ("width", "height")},
    )
    obstacle_height: float = Field(0.1, gt=0.0, le=0.3, description="metres above the table")
    max_boxes: int = Field(3, ge=1, le=3, description="the most boxes a stack holds")
    store_a: Point() = Field((0.1, 0.9), description="the first storage location (x, y)")
    store_b: Point() = Field((0.9, 0.9), description="the second storage location (x, y)")

    @model_validator(mode="after")
    def _layout(self) -> EnvTable:
        problems = []
        (cx, cy), (w, h) = self.obstacle_center, self.obstacle_size
        if cx - w / 2 < 0 or cx + w / 2 > 1 or cy - h / 2 < 0 or cy + h / 2 > 1:
            problems.append(
                f"obstacle_center/obstacle_size: the obstacle spans x in "
                f"[{cx - w / 2:g}, {cx + w / 2:g}], y in [{cy - h / 2:g}, {cy + h / 2:g}], "
                f"outside the workspace [0, 1]²; move its centre or make it smaller"
            )
        box = BOX_HALF_WIDTH + STORAGE_MARGIN
        obstacle = (self.obstacle_center, (w / 2, h / 2))
        for name in ("store_a", "store_b"):
            point = getattr(self, name)
            if _overlap(point, (box, box), obstacle):
                problems.append(
                    f"{name}: a box at {list(point)} would touch the obstacle (centre "
                    f"{list(self.obstacle_center)}, size {list(self.obstacle_size)}; a box "
                    f"needs {box:.3g} of clearance around its centre); put the storage "
                    f"location beside it"
                )
            if not all(BOX_HALF_WIDTH <= v <= 1 - BOX_HALF_WIDTH for v in point):
                problems.append(
                    f"{name}: a box at {list(point)} would stand over the workspace's edge; "
                    f"keep each coordinate in [{BOX_HALF_WIDTH:.3g}, {1 - BOX_HALF_WIDTH:.3g}]"
                )
        if _overlap(self.store_a, (box, box), (self.store_b, (box, box))):
            problems.append(
                f"store_b: {list(self.store_b)} is too close to store_a ({list(self.store_a)}) "
                f"for two stacks; keep them {2 * box:.3g} apart"
            )
        if problems:
            raise ValueError("; ".join(problems))
        return self


def make_env(table: EnvTable, *, max_length: int = 12, **kwargs: Any) -> Any:
    """The :class:`~ilrl.tasks.tabletop.TabletopStackEnv` of an ``[env]`` table."""
    from ilrl.tasks.tabletop.env import TabletopStackEnv

    return TabletopStackEnv(
        max_boxes=table.max_boxes,
        obstacle_center=table.obstacle_center,
        obstacle_size=table.obstacle_size,
        obstacle_height=table.obstacle_height,
        storage=(table.store_a, table.store_b),
        max_length=max_length,
        **kwargs,
    )


def make_view(segmenter: Any = None, seed: int = 0) -> Any:
    """The tabletop's :class:`~ilrl.tasks.tabletop.console.TabletopView`."""
    from ilrl.tasks.tabletop.console import TabletopView

    return TabletopView(segmenter, seed)


def make_teacher(request: TeacherRequest) -> Any:
    """A ``scripted``, ``terminal`` or ``web`` teacher.

    Raises:
        ValueError: For options the kind does not take, or a web console that
            cannot listen where asked.
    """
    from ilrl.tasks.tabletop.teachers import ScriptedTeacher, TerminalTeacher

    options = dict(request.options)
    if request.kind == "web":
        from ilrl.web import WebTeacher

        unknown = sorted(set(options) - {"host", "port"})
        if unknown:
            raise ValueError(f"the web teacher takes host and port, not {', '.join(unknown)}")
        return WebTeacher(
            make_view(request.segmenter, request.seed),
            request.env,
            output=request.output,
            history=request.history,
            address=getattr(request, "address", None),
            **options,
        )
    if options:
        raise ValueError(
            f"the {request.kind} teacher takes no options ({', '.join(sorted(options))}); "
            f"--host and --port are for --teacher web"
        )
    if request.kind == "scripted":
        return ScriptedTeacher(request.segmenter, seed=request.seed)
    if request.kind == "terminal":
        return TerminalTeacher(
            input=request.input,
            output=request.output,
            library=request.segmenter,
            seed=request.seed,
        )
    raise ValueError(f"the tabletop has no {request.kind!r} teacher; use scripted, terminal or web")


def make_segmenter() -> Any:
    """The default HMM :class:`~ilrl.tasks.tabletop.PrimitiveLibrary`."""
    from ilrl.tasks.tabletop.library import PrimitiveLibrary

    return PrimitiveLibrary.default()


def figures() -> dict[str, Any]:
    """Fig. 2, by file name (imported when a run draws its figures)."""
    from ilrl.tasks.tabletop.figures import FIGURES

    return dict(FIGURES)


def policy_map(*args: Any, **options: Any) -> Any:
    """Fig. 3 of a run (:func:`~ilrl.tasks.tabletop.policy_map.task_policy_map`)."""
    from ilrl.tasks.tabletop.policy_map import task_policy_map

    return task_policy_map(*args, **options)


def longest_plan(table: EnvTable) -> int:
    """The most steps the scripted teacher's plan can take under ``table``.

    Moving the top two of three boxes to storage, the base to the target and
    restacking takes 7 steps; a stack of at most two boxes is moved in 3.
    """
    return 7 if table.max_boxes >= 3 else 3


# ------------------------------------------------------ random workspaces
#: Workspace seeds a setting may be tuned on.
TUNED_WORKSPACES = range(0, 100)
#: The first workspace seed of those a setting is judged on (never tuned on).
JUDGED_WORKSPACES = 1000

# The obstacle's footprint: each side in [0.05, 0.6] of the workspace, at most
# 0.16 of its area (the rest must hold starts, targets and storage), its
# height within what the hand lifts a 3-box stack over (the hand rests 0.25 m up).
_SIDE = (0.05, 0.6)
_MAX_AREA = 0.16
_HEIGHT = (0.04, 0.2)
# The obstacle's footprint keeps this much of the workspace free on every side.
_BORDER = 0.1


def random_workspace(seed: int, table: EnvTable | None = None) -> dict[str, Any]:
    """A random valid workspace: the geometry keys of the ``[env]`` table.

    A learner tuned on one workspace (the obstacle in the middle, storage at
    the far corners) may lean on that geometry without anyone noticing. This
    draws others: the obstacle's centre, footprint (from a near-square block
    to a long, low wall) and height, and both storage locations, each redrawn
    until :class:`EnvTable` accepts the whole, so a generated workspace passes
    exactly the validation a hand-written ``[env]`` table does.
    ``ilrl sweep stack --workspaces K`` runs on the workspaces of seeds
    ``W .. W + K - 1`` (``--first-workspace W``, default
    :data:`JUDGED_WORKSPACES`); settings are tuned on
    :data:`TUNED_WORKSPACES` only (docs: results, "Random workspaces").

    Args:
        seed: The workspace's seed (an integer >= 0); the same seed gives the
            same workspace on every machine.
        table: The experiment's ``[env]`` table, for its ``max_boxes`` (default 3).

    Returns:
        ``obstacle_center``, ``obstacle_size`` (each an ``(x, y)`` tuple,
        normalised), ``obstacle_height`` (metres), ``store_a`` and ``store_b``,
        rounded to 3 decimals so that they read well in a config file.

    Raises:
        ValueError: If ``seed`` is not a non-negative integer.
    """
    import numpy as np

    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"a workspace seed must be an integer >= 0, got {seed!r}")
    max_boxes = 3 if table is None else table.max_boxes
    rng = np.random.default_rng([int(seed), 0x57AB])
    while True:
        width, depth = rng.uniform(*_SIDE, size=2)
        if width * depth > _MAX_AREA:
            continue
        cx = rng.uniform(_BORDER + width / 2, 1 - _BORDER - width / 2)
        cy = rng.uniform(_BORDER + depth / 2, 1 - _BORDER - depth / 2)
        geometry: dict[str, Any] = {
            "obstacle_center": (round(float(cx), 3), round(float(cy), 3)),
            "obstacle_size": (round(float(width), 3), round(float(depth), 3)),
            "obstacle_height": round(float(rng.uniform(*_HEIGHT)), 3),
        }
        for _ in range(100):
            a, b = rng.uniform(0.08, 0.92, size=(2, 2)).round(3)
            geometry["store_a"] = (float(a[0]), float(a[1]))
            geometry["store_b"] = (float(b[0]), float(b[1]))
            try:
                EnvTable(**geometry, max_boxes=max_boxes)
            except ValueError:
                continue
            return geometry


#: The tabletop task plugin.
TASK = Task(
    name="tabletop",
    description="stacked boxes, an obstacle and a floating hand in PyBullet (the paper's task)",
    experiments=(
        # 60 episodes: the paper's Fig. 3 shows the single-box policy after 10,
        # 20, 30 and 60 episodes.
        Experiment("single-box", 60, {"max_boxes": 1}, "one box, random start and target"),
        Experiment("stack", 150, {"max_boxes": 3}, "up to 3 boxes, 150 random episodes"),
    ),
    env_table=EnvTable,
    make_env=make_env,
    make_teacher=make_teacher,
    make_segmenter=make_segmenter,
    teachers=("scripted", "terminal", "web"),
    figures=figures,
    longest_plan=longest_plan,
    random_workspace=random_workspace,
    view=make_view,
    policy_map=policy_map,
)
