"""
Teaching the robot
==================

This tutorial runs the interactive learner on the paper's first experiment,
one box with a random start and target in every episode (see
:ref:`method-experiments`), with the scripted teacher, reads back the episode
log from the experience store, and draws the paper's figures from it.

Each episode is one whole action sequence. The learner decides (eq. 4)
whether to act alone, propose its best known sequence to the teacher, or ask
for a demonstration; a demonstration is a noisy hand trajectory that the HMM
primitive library segments back into a sequence.
"""

# %%
# Run the experiment
# ------------------
# ``run_experiment`` is what ``ilrl run`` calls: it builds the PyBullet env,
# the teacher and the learner, commits every episode to
# ``experience.sqlite`` before the next begins, and writes ``episodes.csv``,
# ``summary.json`` and the figures.
import os
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

from ilrl.experiments import run_experiment
from ilrl.experiments.figures import plot_decisions, plot_demonstrations, plot_rewards, task_config
from ilrl.experiments.run import stored_config
from ilrl.store import ExperienceStore

SMOKE = os.environ.get("ILRL_SMOKE") == "1"
out = Path(tempfile.mkdtemp()) / "single-box"
result = run_experiment("single-box", out, seed=0, episodes=8 if SMOKE else 60, figures=False)
summary = result.summary
for key in (
    "episodes",
    "teacher_requests",
    "demonstrations",
    "accepted_proposals",
    "autonomous",
    "collisions",
    "failures",
    "mean_reward",
):
    print(f"{key:20s} {summary[key]}")

# %%
# Read the episode log
# --------------------
# The store holds one :class:`~ilrl.store.Episode` per episode, with the state,
# the decision, the proposal, the executed sequence, the reward, whether it
# succeeded or collided, the work and the eq. (4) score; demonstrations keep
# their trajectories.
with ExperienceStore.open(out / "experience.sqlite", read_only=True) as store:
    episodes = list(store.episodes())
    demos = list(store.demonstrations())
    config, _ = stored_config(store)
for ep in episodes[:8]:
    score = "-" if ep.decision_score is None else f"{ep.decision_score:.2f}"
    line = f"{ep.episode:3d} {ep.decision.value:18s} score {score:>5s} reward {ep.reward:+.2f}"
    print(line, ep.executed)
number, demo = demos[0]
print(
    f"episode {number}: the teacher meant {demo.intended}, segmentation read {demo.segmented}, "
    f"from {len(demo.trajectory)} samples"
)

# %%
# The demonstrated hand trajectory of the first episode, seen from the side:
traj = demo.trajectory
fig, ax = plt.subplots(figsize=(6, 2.5))
ax.plot(traj.t, traj.hand[:, 2], lw=1.5, label="hand height")
ax.fill_between(
    traj.t, 0, traj.hand[:, 2].max(), where=traj.gripper, alpha=0.2, label="gripper closed"
)
ax.set(xlabel="time [s]", ylabel="height [m]", title="a demonstration")
ax.legend(loc="upper right")
fig.tight_layout()

# %%
# The paper's figures
# -------------------
# Fig. 2: where demonstrations were asked for (red arrows lift, blue push);
# Fig. 5: the decision in every episode; Fig. 6: the rewards and their moving
# average.
plot_demonstrations(episodes, task_config(config))
plot_decisions(episodes)
plot_rewards(episodes)
