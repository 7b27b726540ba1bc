"""The workshop's scripted teacher and its segmenter.

:class:`WorkshopTeacher` plans as a person looking at the bench would: of
the sequences one would consider (:func:`~ilrl_workshop.env.candidate_plans`:
lift or slide the tool where it goes, through up to two waypoints on the
bench), it shows the cheapest that puts the tool away without touching the
grinder. It approves exactly the proposals that succeed without a
collision. Its ``alternatives`` are the sequences a person might show
instead, working or not in the current state (the direct lift, the direct
slide, a slide by the front or the back spot, and, for the drill's charger,
the slide without the press), and ``perform`` demonstrates any sequence.

:class:`WorkshopSegmenter` reads a trajectory back into a sequence from the
hand's heights and the gripper, as the HMM library does for the tabletop's
recorded motion.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ilrl.actions import ActionSequence, Step
from ilrl.demonstrations import Demonstration
from ilrl.motion import Trajectory
from ilrl_workshop.env import (
    BENCH_Z,
    FEATURES,
    FLY_Z,
    LIFT_Z,
    PRESS_Z,
    WorkshopEnv,
    candidate_plans,
)

__all__ = ["WorkshopSegmenter", "WorkshopTeacher"]


def _workshop(env: Any) -> WorkshopEnv:
    workshop = getattr(env, "unwrapped", env)
    if not isinstance(workshop, WorkshopEnv):
        raise TypeError(
            f"the workshop teacher teaches a WorkshopEnv, got {type(workshop).__name__}"
        )
    return workshop


class WorkshopTeacher:
    """Plans the cheapest safe sequence; approves what succeeds without a collision.

    Args:
        seed: The run's seed (kept in the demonstrations' metadata; the
            teacher itself draws nothing).
    """

    def __init__(self, seed: int = 0) -> None:
        self.seed = int(seed)
        #: Demonstrations given so far (the learner advances it on ``--resume``).
        self.n_demonstrations = 0

    def plan(self, env: Any) -> ActionSequence:
        """The sequence this teacher demonstrates for the env's current task.

        The cheapest (highest reward) of :func:`candidate_plans` that
        succeeds; ties go to the shorter, then the first in its order.

        Raises:
            ValueError: If none succeeds (a state fixed by ``reset`` options
                that the grinder leaves unsolvable).
        """
        workshop = _workshop(env)
        best, best_key = None, None
        for plan in candidate_plans(workshop.tool, workshop.target, workshop.geometry):
            info = workshop.simulate(plan, trajectory=False)
            if info["success"]:
                key = (-info["reward"], len(plan))
                if best_key is None or key < best_key:
                    best, best_key = plan, key
        if best is None:
            raise ValueError(f"no plan puts the tool away in state {workshop.state.tolist()}")
        return best

    def alternatives(self, env: Any) -> list[ActionSequence]:
        """Sequences a person might show for this task, which may fail or collide here.

        The direct lift and the direct slide to where the tool goes, the
        slide by the front or the back spot, then lifted (a hook) or slid
        (the bin, the charger); for the drill's charger each ends with the
        press, and the direct slide is offered without it too.
        """
        workshop = _workshop(env)
        goal = workshop.goal
        end = [Step("press", goal)] if goal == "charger" else []
        last = "lift" if goal.startswith("hook") else "slide"
        out = [
            [Step("grasp", "tool"), Step("lift", goal), *end],
            [Step("grasp", "tool"), Step("slide", goal), *end],
            *(
                [Step("grasp", "tool"), Step("slide", via), Step(last, goal), *end]
                for via in ("front", "back")
            ),
        ]
        if end:
            out.append([Step("grasp", "tool"), Step("slide", goal)])
        sequences = [ActionSequence([*steps, Step("retract", "rest")]) for steps in out]
        return list(dict.fromkeys(sequences))

    def demonstrate(self, env: Any) -> Demonstration:
        """Perform the plan: its trajectory, with the plan as the intended sequence."""
        return self.perform(env, self.plan(env))

    def perform(self, env: Any, sequence: ActionSequence) -> Demonstration:
        """Run ``sequence``: its trajectory (up to a collision), with it as the intended one."""
        workshop = _workshop(env)
        trajectory = workshop.simulate(sequence)["trajectory"]
        self.n_demonstrations += 1
        metadata = {
            "task": dict(zip(FEATURES, workshop.state.tolist(), strict=True)),
            "teacher": type(self).__name__,
            "seed": self.seed,
        }
        return Demonstration(trajectory, sequence, metadata)

    def judge(self, env: Any, sequence: ActionSequence) -> bool:
        """Approve exactly the sequences that put the tool away without a collision."""
        info = _workshop(env).simulate(sequence, trajectory=False)
        return bool(info["success"] and not info["collision"])


class WorkshopSegmenter:
    """Reads the workshop's hand trajectories back into action sequences.

    A trajectory holds the start and, per step, the middle and the end of the
    hand's move (:meth:`WorkshopEnv.simulate`). The middle's height names the
    primitive: on the bench a ``slide``, low a ``press``, high a ``lift``;
    at flying height a move that ends with the gripper closed is a
    ``grasp``, one that ends open a ``retract``. The reference point is the
    one nearest the step's end: in the bench plane for a slide (which ends on
    the bench below it), in space otherwise.
    """

    #: Boundaries between the middles' heights: bench | press | fly | lift.
    bounds = (0.5 * (BENCH_Z + PRESS_Z), 0.5 * (PRESS_Z + FLY_Z), 0.5 * (FLY_Z + LIFT_Z))

    def segment(self, trajectory: Trajectory) -> ActionSequence:
        """The action sequence ``trajectory`` performs.

        Raises:
            ValueError: If the trajectory is not a start and pairs of waypoints,
                or carries no reference points.
        """
        n = len(trajectory.t)
        if n < 3 or n % 2 == 0:
            raise ValueError(
                f"a workshop trajectory holds a start and two waypoints per step, got {n} samples"
            )
        if not trajectory.references:
            raise ValueError("the trajectory carries no reference points to segment against")
        names = sorted(trajectory.references)
        points = np.stack([np.asarray(trajectory.references[name]) for name in names])
        hand, grip = trajectory.hand, trajectory.gripper
        steps = []
        for i in range(1, n, 2):
            middle, end = hand[i], hand[i + 1]
            height = float(middle[2])
            if height < self.bounds[0]:
                primitive, axes = "slide", slice(0, 2)
            elif height < self.bounds[1]:
                primitive, axes = "press", slice(0, 3)
            elif height < self.bounds[2]:
                primitive, axes = ("grasp" if grip[i + 1] else "retract"), slice(0, 3)
            else:
                primitive, axes = "lift", slice(0, 3)
            gaps = np.linalg.norm(points[:, axes] - end[axes], axis=1)
            steps.append(Step(primitive, names[int(np.argmin(gaps))]))
        return ActionSequence(steps)
