"""
Safe exploration with expected deviation
========================================

Expected improvement (EI) rewards uncertainty: a sequence the model knows
nothing about has a wide posterior and so a good chance of being better. For
a robot that is exactly wrong: unknown sequences are the ones that knock
things over. Expected deviation (ED, paper eq. 5) subtracts the squared
expected *degradation* below the current best, so it changes what it does
only where the model is confident that the loss would be small.

This tutorial runs both on a toy task with a one-dimensional state, searching
the one-edit neighbourhood of a known good sequence in each episode, as the
learner does, and counts the failures each one executes.
"""

# %%
# A toy task
# ----------
# Lifting the box over to ``b`` always works (reward 0.7). Pushing is cheaper
# (0.9) but only works where the path is clear, for states below 0.5; beyond,
# it collides (-1). Every other sequence fails (-1). The learner starts from
# two lifts and one push, as if demonstrated.
import os
import warnings

import matplotlib.pyplot as plt
import torch
from botorch.acquisition.analytic import ExpectedImprovement

from ilrl.acquisition import ExpectedDeviation, optimize_neighborhood
from ilrl.actions import ActionSequence, ActionSpace
from ilrl.models import MixtureQModel

warnings.filterwarnings("ignore", message=".*ExpectedImprovement has known numerical issues")
SMOKE = os.environ.get("ILRL_SMOKE") == "1"
space = ActionSpace(["grasp", "displace", "push", "retract"], ["a", "b", "rest"], max_length=5)
LIFT = space.parse("grasp:a displace:b retract:rest")
PUSH = space.parse("grasp:a push:b retract:rest")


def reward(state: float, seq: ActionSequence) -> float:
    if seq == LIFT:
        return 0.7
    if seq == PUSH:
        return 0.9 if state < 0.5 else -1.0
    return -1.0


# %%
# The episode loop
# ----------------
# Each episode draws a state, fits the mixture model to the experience so
# far, picks the positive experience that best trades value against distance
# in state (eq. 4 with alpha = 1), and maximises the criterion over that
# sequence's neighbourhood in the current state.


def run(criterion: str, episodes: int, seed: int = 0):
    gen = torch.Generator().manual_seed(seed)
    states, seqs = [0.3, 0.8, 0.2], [LIFT, LIFT, PUSH]
    rewards = [reward(s, q) for s, q in zip(states, seqs, strict=True)]
    for _ in range(episodes):
        s = torch.rand(1, generator=gen, dtype=torch.float64)
        X = torch.cat([torch.tensor(states, dtype=torch.float64)[:, None], space.encode(seqs)], -1)
        Y = torch.tensor(rewards, dtype=torch.float64)[:, None]
        model = MixtureQModel(X, Y, state_dim=1, max_length=space.max_length)
        pos = [i for i, r in enumerate(rewards) if r > 0]
        with torch.no_grad():
            mu = model.posterior(X[pos, None]).mean.reshape(-1)
            start = seqs[pos[int(((1 - mu) + (X[pos, 0] - s).abs()).argmin())]]
            best_f = model.posterior(torch.cat([s, space.encode(start)[0]])[None, None]).mean.item()
        if criterion == "ED":
            acq = ExpectedDeviation(model, best_f=best_f, q_max=1.0)
        else:
            acq = ExpectedImprovement(model, best_f=best_f)
        choice, _ = optimize_neighborhood(acq, space, s, start)
        states.append(float(s))
        seqs.append(choice)
        rewards.append(reward(float(s), choice))
    return states[3:], seqs[3:], rewards[3:]


episodes = 10 if SMOKE else 40
results = {name: run(name, episodes) for name in ("ED", "EI")}
for name, (_, seqs, rewards) in results.items():
    fails = sum(r < 0 for r in rewards)
    pushes = sum(q == PUSH and r > 0 for q, r in zip(seqs, rewards, strict=True))
    print(f"{name}: {fails} failures, {pushes} successful pushes in {episodes} episodes")

# %%
# What each criterion did in each episode: ED mostly lifts or pushes, and its
# few failures are pushes just past the edge of the clear region, which the
# narrow failure GP then remembers. EI keeps trying sequences nobody has
# tried, because their variance is high, and most of those fail.
fig, axes = plt.subplots(1, 2, figsize=(8, 3), sharey=True)
for ax, (name, (states, seqs, rewards)) in zip(axes, results.items(), strict=True):
    for t, (s, q, r) in enumerate(zip(states, seqs, rewards, strict=True)):
        kind = "lift" if q == LIFT else "push" if q == PUSH else "other"
        color = {"lift": "tab:red", "push": "tab:blue", "other": "tab:gray"}[kind]
        ax.scatter(t, s, c=color, marker="x" if r < 0 else "o", s=25)
    ax.axhline(0.5, color="k", lw=0.8, ls="--")
    ax.set(title=f"{name}: o success, x failure", xlabel="episode")
axes[0].set_ylabel("state (push works below 0.5)")
fig.tight_layout()
plt.show()
