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
from ilrl.experiments.figures import plot_decisions, plot_rewards
from ilrl.experiments.run import stored_config
from ilrl.plotting import show
from ilrl.store import ExperienceStore
from ilrl.tasks.tabletop.figures import plot_demonstrations, task_config

SMOKE = os.environ.get("ILRL_SMOKE") == "1"
EPISODES = 8 if SMOKE else 60
out = Path(tempfile.mkdtemp()) / "single-box"
result = run_experiment("single-box", out, seed=0, episodes=EPISODES, figures=False)

# %%
# What the run counted, beside the full run of 60 episodes. The documentation
# is built in a fast smoke mode (``ILRL_SMOKE=1``) that stops after 8 episodes.
# The full run's column was measured with the same seed and the real command,
# ``ilrl run single-box --seed 0`` (19 s on the shared 2-core machine): one
# demonstration in episode 1 and one approved proposal in episode 2, then 58
# episodes on its own, with no collision or failure. The lift it was shown
# worked in both states, with no failure near them, so its outcome model fits
# a lengthscale that carries it across the table (see :ref:`method-evidence`).
FULL_RUN = {
    "episodes": 60,
    "teacher_requests": 2,
    "demonstrations": 1,
    "accepted_proposals": 1,
    "autonomous": 58,
    "collisions": 0,
    "failures": 0,
    "mean_reward": 0.855,
}
short = f"this run ({EPISODES} episodes{', smoke mode' if SMOKE else ''})"
print(f"{'':20s} {short:>34s} {'ilrl run single-box --seed 0':>30s}")
for key, full in FULL_RUN.items():
    value = result.summary[key]
    mine, theirs = (f"{value:.3f}", f"{full:.3f}") if key == "mean_reward" else (value, full)
    print(f"{key:20s} {mine:>34} {theirs:>30}")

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
plt.show()

# %%
# The paper's figures
# -------------------
# The ``plot_*`` functions draw without pyplot (so that ``ilrl run`` can draw
# in any thread); :func:`~ilrl.plotting.show` hands their figures
# to pyplot to display them. Fig. 2: where demonstrations were asked for, an
# arrow from the start to the target of each move (red: lifted, blue:
# pushed).
show(plot_demonstrations(episodes, task_config(config.env)))

# %%
# Fig. 5: the decision in every episode, and the running counts of teacher
# requests and demonstrations.
show(plot_decisions(episodes))

# %%
# Fig. 6: the reward of every episode and its moving average over the last 50.
show(plot_rewards(episodes))
