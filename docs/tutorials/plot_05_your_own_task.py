"""
Bringing your own task
======================

Nothing in the learner is specific to stacked boxes. It needs an
:class:`~ilrl.actions.ActionSpace` of your primitives and reference points, a
Gymnasium env whose ``step`` takes a whole :class:`~ilrl.actions.ActionSequence`,
a teacher with ``judge`` and ``demonstrate``, and something that turns a
demonstration's trajectory into a sequence.

Here is a small task without a simulator: a robot waters plants on a shelf.
A plant needs water if it is dry; watering a plant needs the can to be
filled first, and the can holds enough for two plants. Spilling (pouring with
an empty can) is the "collision".
"""

# %%
# The action space
# ----------------
import gymnasium as gym
import numpy as np

from ilrl.actions import ActionSequence, ActionSpace
from ilrl.demonstrations import Demonstration
from ilrl.learner import InteractiveLearner, LearnerSettings
from ilrl.motion import Trajectory

PLANTS = ("left", "middle", "right")
space = ActionSpace(["fill", "pour", "rest"], [*PLANTS, "tap", "home"], max_length=6)

# %%
# The environment
# ---------------
# The state is which plants are dry (three 0/1 features). One episode runs one
# sequence; the reward is 1 minus a cost per step on success, 0 on failure and
# -1 on a spill, as in the paper's eq. (7).


class WateringEnv(gym.Env):
    def __init__(self):
        self.action_sequence_space = space
        self.observation_space = gym.spaces.Box(0.0, 1.0, shape=(3,), dtype=np.float64)
        self.action_space = gym.spaces.MultiDiscrete([4] * 12)  # unused: we pass sequences
        self.dry = np.zeros(3)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.dry = self.np_random.integers(0, 2, size=3).astype(np.float64)
        if not self.dry.any():
            self.dry[self.np_random.integers(3)] = 1.0
        return self.dry.copy(), {}

    def outcome(self, seq: ActionSequence) -> dict:
        water, dry, spilled = 0, self.dry.copy(), False
        for step in seq:
            if step.primitive == "fill" and step.reference == "tap":
                water = 2
            elif step.primitive == "pour" and step.reference in PLANTS:
                if water == 0:
                    spilled = True
                    break
                water -= 1
                dry[PLANTS.index(step.reference)] = 0.0
        success = not spilled and not dry.any() and seq[-1].primitive == "rest"
        reward = -1.0 if spilled else (1.0 - 0.05 * len(seq) if success else 0.0)
        return {"success": success, "collision": spilled, "work": 0.05 * len(seq), "reward": reward}

    def step(self, seq):
        info = self.outcome(seq)
        return self.dry.copy(), info["reward"], True, False, info


# %%
# A teacher and a segmenter
# -------------------------
# The scripted teacher plans the shortest correct sequence; its "trajectory"
# is a token one (a real task would record motion and segment it with a
# :class:`~ilrl.tasks.tabletop.PrimitiveLibrary` trained on its primitives).


class GardenerTeacher:
    def plan(self, env):
        steps = []
        for i, plant in enumerate(p for p, d in zip(PLANTS, env.dry, strict=True) if d):
            if i % 2 == 0:
                steps.append("fill:tap")
            steps.append(f"pour:{plant}")
        return space.parse(" ".join([*steps, "rest:home"]))

    def judge(self, env, seq):
        info = env.unwrapped.outcome(seq)
        return info["success"] and not info["collision"]

    def demonstrate(self, env):
        plan = self.plan(env.unwrapped)
        t = np.arange(len(plan), dtype=np.float64)
        traj = Trajectory(t, np.zeros((len(plan), 3)), np.zeros(len(plan), dtype=bool))
        return Demonstration(traj, plan, {"task": env.unwrapped.dry.tolist()})


class PlanReader:
    """Stands in for segmentation: here the teacher's plan is known exactly."""

    def __init__(self, teacher):
        self.teacher, self.env = teacher, None

    def segment(self, trajectory):
        return self.teacher.plan(self.env.unwrapped)


# %%
# Learning
# --------
# The state has three 0/1 features, so distances between tasks are 0, 1, √2 or
# √3: with θ = 0.25 the learner acts alone exactly when it has seen the same
# task succeed.
env = WateringEnv()
teacher = GardenerTeacher()
reader = PlanReader(teacher)
reader.env = env
learner = InteractiveLearner(env, teacher, reader, LearnerSettings.paper(), seed=0)
outcomes = list(learner.run(20))
for outcome in outcomes:
    ep = outcome.episode
    print(f"{ep.episode:2d} dry={[int(v) for v in ep.state]} {ep.decision.value:18s} {ep.executed}")

# %%
# What happened: the learner asks for a demonstration for each kind of task it
# has not seen, proposes known sequences for tasks near those it knows, and
# acts alone where eq. (4) scores a known good sequence below θ. Acting alone,
# expected deviation sometimes tries a close variant (an extra, harmless step)
# the model is confident costs little. Whenever the best score stays above θ
# the episode goes to the teacher as a proposal, so with a real task tune θ
# and α against the scale of your state and reward.
counts = {k: 0 for k in ("demonstration", "proposal_accepted", "autonomous")}
for outcome in outcomes:
    counts[outcome.episode.decision.value] += 1
spills = sum(o.episode.collision for o in outcomes)
print(counts, "spills:", spills)
