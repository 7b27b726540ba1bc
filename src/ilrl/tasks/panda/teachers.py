"""The shelf task's scripted teacher: it plans the best safe sequence and shows it like a person.

:func:`candidate_plans` lists the sequences a person would consider for a
task: take the item with a vertical hand (``grasp``) or a leaning one
(``reach``), put it to its goal (``drop`` into the bin, ``place`` anywhere),
perhaps by way of the hand-over pad, and go back to rest. The
:class:`ScriptedTeacher` tries every one in simulation and demonstrates
the one with the highest reward among those that succeed without a
collision (the least work), as a person who looks before acting would; it approves a
proposal that succeeds without a collision and is no longer than its own
plan.

A demonstration is the plan performed on the arm and recorded as a person
would move it (kinesthetic teaching): :func:`perform` re-times the arm's
tool path with a person's speed, pauses and tremor (:class:`PersonStyle`),
sampled at the person's recording rate. It is a
:class:`~ilrl.demonstrations.Demonstration` in the tabletop's file format.
"""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy.ndimage import gaussian_filter1d

from ilrl.actions import ActionSequence
from ilrl.demonstrations.trajectory import Demonstration
from ilrl.motion import Trajectory

__all__ = ["PersonStyle", "ScriptedTeacher", "candidate_plans", "perform"]


def candidate_plans(fragile: bool) -> list[ActionSequence]:
    """The sequences a person considers for an item (sturdy: the bin; fragile: the shelf).

    Direct: ``<grasp|reach>:item <drop|place>:<goal> retract:rest``; by way of
    the pad: ``<grasp|reach>:item place:pad <grasp|reach>:pad <drop|place>:<goal>
    retract:rest``.
    """
    goal = "shelf" if fragile else "bin"
    takes, puts = ("grasp", "reach"), ("drop", "place")
    plans = [
        ActionSequence.parse(f"{take}:item {put}:{goal} retract:rest")
        for take, put in itertools.product(takes, puts)
    ]
    plans += [
        ActionSequence.parse(f"{a}:item place:pad {b}:pad {put}:{goal} retract:rest")
        for a, b, put in itertools.product(takes, takes, puts)
    ]
    return plans


#: The fewest steps of a candidate plan.
_SHORTEST = 3


def _unwrapped(env: Any) -> Any:
    return getattr(env, "unwrapped", env)


@dataclass(frozen=True)
class PersonStyle:
    """How one person moves the arm when demonstrating (lengths m, times s).

    Args:
        rate: Sampling rate of the recording (Hz).
        speed: Mean tool speed while moving (m/s).
        speed_jitter: Log-normal spread of the speed from step to step.
        pause: Range of the pause at the end of a step.
        tremor: Standard deviation of the hand's tremor.
    """

    rate: float = 60.0
    speed: float = 0.25
    speed_jitter: float = 0.15
    pause: tuple[float, float] = (0.2, 0.6)
    tremor: float = 0.0008

    @classmethod
    def sample(cls, rng: np.random.Generator) -> PersonStyle:
        """A random person."""
        return cls(
            rate=float(rng.choice([30.0, 50.0, 60.0, 100.0, 120.0])),
            speed=float(rng.uniform(0.15, 0.4)),
            speed_jitter=float(rng.uniform(0.05, 0.25)),
            pause=(0.15, float(rng.uniform(0.3, 0.8))),
            tremor=float(rng.uniform(0.0003, 0.0015)),
        )


def perform(
    trajectory: Trajectory,
    step_ends: list[int],
    style: PersonStyle,
    rng: np.random.Generator,
) -> tuple[Trajectory, list[int]]:
    """A person's recording of an executed tool path: re-timed, paused, trembling.

    Every step is one fluid minimum-jerk motion along the arm's path at the
    person's speed, then a pause; the gripper switches at the step's last
    sample.

    Args:
        trajectory: The arm's executed trajectory, as
            :meth:`~ilrl.tasks.panda.env.PandaShelfEnv.simulate` returns it.
        step_ends: Its last sample of every step.
        style: The person.
        rng: The person's randomness.

    Returns:
        The recording and, for every step, the index of its last sample.
    """
    hand, grip = trajectory.hand, trajectory.gripper
    dt = 1.0 / style.rate
    points = [hand[0]]
    gripper = [bool(grip[0])]
    ends = []
    start = 0
    for end in step_ends:
        path = hand[start : end + 1]
        before, after = bool(grip[start]), bool(grip[end])
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        speed = style.speed * float(np.exp(rng.normal(0.0, style.speed_jitter)))
        duration = 0.4 + arc[-1] / speed
        n = max(round(duration / dt), 6)
        u = np.linspace(0.0, 1.0, n + 1)[1:]
        s = (10 * u**3 - 15 * u**4 + 6 * u**5) * arc[-1]
        if arc[-1] > 0:
            moving = np.stack([np.interp(s, arc, path[:, k]) for k in range(3)], axis=1)
        else:
            moving = np.repeat(path[-1:], n, axis=0)
        pause = max(round(rng.uniform(*style.pause) / dt), 2)
        still = np.repeat(moving[-1:], pause, axis=0)
        piece = np.concatenate([moving, still])
        points.extend(piece)
        g = [before] * len(piece)
        g[-1] = after
        gripper.extend(g)
        ends.append(len(points) - 1)
        start = end
    hand_out = np.asarray(points)
    n = len(hand_out)
    white = rng.standard_normal((n, 3))
    tremor = gaussian_filter1d(white, max(0.02 * style.rate, 0.5), axis=0, mode="nearest")
    tremor *= style.tremor / (tremor.std(axis=0, keepdims=True) + 1e-12)
    tremor[0] = 0.0
    hand_out = hand_out + tremor
    t = np.arange(n) * dt
    return Trajectory(t, hand_out, np.asarray(gripper, dtype=bool), trajectory.references), ends


class ScriptedTeacher:
    """Plans by trying :func:`candidate_plans` in simulation; performs like a person.

    Args:
        seed: Seed of the performances; the ``i``-th demonstration of a seed
            and task is always the same.
        max_extra_steps: :meth:`judge` rejects a proposal more than this many
            steps longer than the teacher's own plan (``None``: any length).
        style: A fixed :class:`PersonStyle`; ``None`` draws one per demonstration.
    """

    def __init__(
        self, seed: int = 0, max_extra_steps: int | None = 0, style: PersonStyle | None = None
    ) -> None:
        if max_extra_steps is not None and (
            isinstance(max_extra_steps, bool)
            or not isinstance(max_extra_steps, int)
            or max_extra_steps < 0
        ):
            raise ValueError(
                f"max_extra_steps must be a non-negative int or None, got {max_extra_steps!r}"
            )
        self.seed = int(seed)
        self.max_extra_steps = max_extra_steps
        self.style = style
        #: Demonstrations given so far (the learner advances it on ``--resume``).
        self.n_demonstrations = 0
        self._planned: tuple[Any, Any, ActionSequence] | None = None

    def plan(self, env: Any) -> ActionSequence:
        """The best safe sequence for the env's current task.

        Raises:
            RuntimeError: If no candidate succeeds (the task cannot be done).
        """
        u = _unwrapped(env)
        if self._planned is not None and self._planned[0] == u.task and self._planned[1] is u:
            return self._planned[2]
        best, best_work = None, np.inf
        for plan in candidate_plans(bool(u.task.fragile)):
            # Branch and bound: the reward falls with the work, so a candidate
            # is stopped once it has done more work than the best so far.
            info = u.simulate(plan, work_limit=None if best is None else best_work)
            if info["success"] and not info["collision"] and info["work"] < best_work:
                best, best_work = plan, float(info["work"])
        if best is None:
            raise RuntimeError(f"no sequence the teacher knows solves the task {u.task}")
        self._planned = (u.task, u, best)
        return best

    def alternatives(self, env: Any) -> list[ActionSequence]:
        """What a person considers for the item (:func:`candidate_plans`), working or not."""
        return candidate_plans(bool(_unwrapped(env).task.fragile))

    def demonstrate(self, env: Any) -> Demonstration:
        """Plan the task and perform the plan on the arm as a person would."""
        return self.perform(env, self.plan(env))

    def perform(self, env: Any, sequence: ActionSequence) -> Demonstration:
        """Run ``sequence`` on the arm and record it as a person would move it.

        The ``i``-th demonstration of a seed (this or :meth:`demonstrate`)
        draws from ``(seed, i)``. A sequence that collides or fails is
        recorded up to its last completed step, where the arm stops.

        Raises:
            ValueError: If not even its first step can be done (out of
                reach): there is nothing to record.
        """
        u = _unwrapped(env)
        info = u.simulate(sequence)
        if not info["step_ends"]:
            raise ValueError(f"{sequence} cannot be performed: {info['reason']}")
        index = self.n_demonstrations
        self.n_demonstrations += 1
        rng = np.random.default_rng([self.seed, index])
        style = self.style if self.style is not None else PersonStyle.sample(rng)
        trajectory, _ = perform(info["trajectory"], info["step_ends"], style, rng)
        metadata = {
            "task": u.task.as_dict(),
            "teacher": type(self).__name__,
            "seed": self.seed,
            "index": index,
            "style": asdict(style),
            "source": "performed",
        }
        return Demonstration(trajectory, sequence, metadata)

    def judge(self, env: Any, sequence: ActionSequence) -> bool:
        """Approve iff ``sequence`` succeeds without a collision and is not longer than the plan."""
        u = _unwrapped(env)
        try:
            sequence = u.action_sequence_space.validate(sequence)
        except (TypeError, ValueError):
            return False
        info = u.simulate(sequence)
        if not (info["success"] and not info["collision"]):
            return False
        if self.max_extra_steps is None or len(sequence) <= _SHORTEST + self.max_extra_steps:
            return True  # no plan is shorter: no need to plan
        return len(sequence) <= len(self.plan(u)) + self.max_extra_steps
