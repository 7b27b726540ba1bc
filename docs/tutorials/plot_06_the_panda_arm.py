"""
The Panda arm
=============

The second task plugin that ships with ilrl, ``ilrl.tasks.panda``, gives
the learner a real arm: the Franka Panda of PyBullet's data package. Its
links can hit things, its joints have limits, and some places are out of
reach. A 5 cm cube lies on the table in front of it, sturdy (blue) or
fragile (pink). A sturdy item goes into the green bin, a fragile one onto
the shelf behind its low wall, unbroken, and the arm returns to rest.

This tutorial shows the scene, what the arm can and cannot do where, and
one episode frame by frame. Then it runs the learner on the recommended
settings, which know nothing of this task.
"""

# %%
# The scene
# ---------
# The env renders a perspective view with PyBullet's TinyRenderer
# (``render_mode="rgb_array"``). The yellow square is the hand-over pad.
import os

import matplotlib.pyplot as plt

from ilrl.experiments.summary import summarize
from ilrl.learner import InteractiveLearner, LearnerSettings
from ilrl.tasks.panda import PandaLibrary, PandaShelfEnv, ScriptedTeacher

SMOKE = os.environ.get("ILRL_SMOKE") == "1"

env = PandaShelfEnv(render_mode="rgb_array", render_size=(480, 360))
env.reset(seed=0, options={"fragile": True, "distance": 0.8, "bearing": 0.2})
plt.figure(figsize=(6.4, 4.8))
plt.imshow(env.render())
plt.axis("off")
plt.title("a fragile item far out; the shelf behind its low wall")
plt.show()

# %%
# Five primitives and what the arm makes of them
# ----------------------------------------------
# ``grasp`` comes down with the hand vertical; ``reach`` leans the hand 30°
# forward and comes in low along its axis; ``place`` sets the item down
# gently; ``drop`` opens the hand at the travel height; ``retract`` opens the
# hand and goes to a point. The reference points are ``item``, ``pad``,
# ``bin``, ``shelf`` and ``rest``.
#
# Every primitive is a path of IK waypoints; every configuration on the way
# is checked for contacts of any link (or the held item) with the table, the
# bin, the shelf and its wall. Nothing says which sequence works where.
# Here, across the item's distance from the base:
rows = [
    ("sturdy", "grasp:item drop:bin retract:rest"),
    ("sturdy", "reach:item drop:bin retract:rest"),
    ("fragile", "grasp:item place:shelf retract:rest"),
    ("fragile", "reach:item place:shelf retract:rest"),
    ("fragile", "reach:item place:pad grasp:pad place:shelf retract:rest"),
    ("fragile", "grasp:item drop:shelf retract:rest"),
]
distances = (0.5, 0.65, 0.75, 0.8)
print(f"{'item':8} {'sequence':58}" + "".join(f"{d:>12.2f} m" for d in distances))
for kind, text in rows:
    cells = []
    for d in distances:
        env.reset(seed=0, options={"fragile": kind == "fragile", "distance": d, "bearing": 0.1})
        info = env.simulate(text)
        if info["collision"]:
            cells.append("collision")
        elif info["unreachable"]:
            cells.append("no reach")
        elif info["broken"]:
            cells.append("broken")
        else:
            cells.append(f"{info['reward']:.2f}" if info["success"] else "fails")
    print(f"{kind:8} {text:58}" + "".join(f"{c:>14}" for c in cells))

# %%
# A vertical hand cannot get down to the table beyond about 0.76 m (nor stay
# above a farther item at the travel height); a leaning hand reaches every item
# the task draws, at a little more work. But a leaning hand carrying an item
# to the shelf hits the wall with its hand link (the contact query says which
# link), so a far fragile item goes by way of the pad, where the hand takes it
# again vertically. A dropped fragile item breaks: it lands at the free fall's
# speed.
#
# One episode
# -----------
# The scripted teacher tries the sequences a person would consider and shows
# the best that succeeds without a collision. Here is its plan for the far
# fragile item, executed, every few waypoints:
env.reset(seed=0, options={"fragile": True, "distance": 0.8, "bearing": 0.2})
plan = ScriptedTeacher().plan(env)
print("plan:", plan)
_, reward, _, _, info = env.step(plan)
print(f"reward {reward:.3f}, work {info['work']:.1f}, {info['reason']}")
frames = env.frames(info, every=max(len(info["joints"]) // 12, 1))[:12]
fig, axes = plt.subplots(3, 4, figsize=(9.6, 5.6))
for ax, frame in zip(axes.flat, frames, strict=False):
    ax.imshow(frame)
    ax.axis("off")
for ax in list(axes.flat)[len(frames) :]:
    ax.axis("off")
fig.suptitle(str(plan), fontsize=9)
plt.tight_layout()
plt.show()

# %%
# The learner on the recommended settings
# ---------------------------------------
# The env declares its :class:`~ilrl.tasks.layout.StateLayout`: ``fragile``
# names the task class, the item's ``distance`` and ``bearing`` are
# continuous. The learner reads it; nothing in its settings is this task's.
# The segmenter is the task's HMM library, trained on its own generated
# demonstrations (:mod:`ilrl.tasks.panda.library`). (The docs build runs a
# few episodes; ``ILRL_DOCS_FULL=1`` runs 150.)
print(env.state_layout)
library = PandaLibrary.default()
learner = InteractiveLearner(env, ScriptedTeacher(seed=0), library, LearnerSettings(), seed=0)
episodes = [outcome.episode for outcome in learner.run(6 if SMOKE else 150)]
summary = summarize(episodes)
for key in ("episodes", "teacher_requests", "demonstrations", "collisions", "last_teacher_episode"):
    print(f"{key:>22}: {summary[key]}")
print("decisions:", " ".join(ep.decision.value[0] for ep in episodes))
env.close()
