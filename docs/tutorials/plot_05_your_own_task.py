"""
Writing a task plugin
=====================

Nothing in the learner is specific to stacked boxes. A *task plugin* is a
Python package that gives ilrl a task: a Gymnasium env whose ``step`` runs a
whole :class:`~ilrl.actions.ActionSequence`, the
:class:`~ilrl.tasks.layout.StateLayout` of its state, a teacher, a segmenter, and a
:class:`~ilrl.tasks.base.Task` that bundles them and is announced in the
``ilrl.tasks`` entry-point group (:mod:`ilrl.tasks.registry`).

This tutorial walks through the example plugin in ``examples/ilrl-sorting``
of the repository: a sorting station written in NumPy, without a simulator.
It imports the package's code rather than repeating it, and shows its source
where it matters. Then it runs the learner on the task with the recommended
settings, which the task does not tune, and with the paper's.
"""

# %%
# The task
# --------
# A belt runs along ``x`` from 0 to 1.2 m. An item of one of three kinds
# stands on it, and must go into the bin of its kind; bin ``k`` stands
# beside the belt at ``x = 0.2, 0.6, 1.0`` m. A tote stands on the belt too and
# must not be touched. Half the items are fragile.
#
# Four primitives, each aimed at a reference point (``item``, ``bin_0`` ..
# ``bin_2``, ``rest``): ``grasp`` and ``place`` fly the hand (a held item is
# lifted over the belt's edge, which costs work), ``slide`` drags the hand
# along the belt (cheap, but it hits whatever is in the way, and a fragile
# item tipped into a bin breaks), and ``retract`` opens the gripper and flies
# back. So ``grasp:item slide:bin_k retract:rest`` sorts a sturdy item
# cheaply where the tote is not between the item and its bin and collides
# where it is, and ``grasp:item place:bin_k retract:rest`` works everywhere
# at a higher cost.
#
# If the package is installed (``pip install -e examples/ilrl-sorting``), it
# is imported from there; otherwise from the repository's copy.
import importlib.util
import sys
from pathlib import Path

from pydantic import Field, ValidationError

from ilrl.experiments.summary import summarize
from ilrl.learner import InteractiveLearner, LearnerSettings
from ilrl.tables import Point, Table, from_toml, problems, to_toml
from ilrl.tasks import check_task
from ilrl.tasks.base import TeacherRequest

if importlib.util.find_spec("ilrl_sorting") is None:  # not installed: the repository's copy
    here = Path(__file__).resolve() if "__file__" in globals() else Path.cwd().resolve()
    root = next(p for p in here.parents if (p / "examples" / "ilrl-sorting").is_dir())
    sys.path.insert(0, str(root / "examples" / "ilrl-sorting" / "src"))

from ilrl_sorting import TASK, SortingSegmenter, SortingTable, SortingTeacher, make_env

# %%
# The state and its layout
# ------------------------
# The state has four features: the item's kind, the item's and the tote's
# positions (m) and whether the item is fragile. The kind and the fragility
# take a few values each and name a *task class*: states of different classes
# need different sequences. The positions are continuous: nearby positions
# mean similar situations. The env declares which is which, and nothing in the
# learner names a feature index:
#
# .. literalinclude:: ../../examples/ilrl-sorting/src/ilrl_sorting/env.py
#    :pyobject: state_layout
#
# The observation space holds the continuous features' true bounds: the
# learner measures each in units of its range. A continuous feature
# without a finite range is measured as it is (the learner warns, and ``ilrl
# check-task`` reports it). The context features are not scaled at all: the
# learner compares them for equality to tell a new task class, and the kernels
# compare them at the state's lengthscale, 0.25, so their values lie 0.5 or
# more apart; the sorting task uses the integers themselves (kinds 0, 1, 2;
# fragile 0 or 1), the tabletop 0, 0.5 and 1 for its box count. The task
# contract page (:ref:`task-contract`) says all an env declares.
#
# A layout may also name *local* primitives: those whose outcome depends on
# the positions in a way that a success elsewhere does not show, such as the
# tabletop's push, whose straight path clears the obstacle from one position
# and not from the next. The sorting task declares its ``slide`` local
# (``local=("slide",)``): it drags the item along the belt, past the tote or
# into it. A sequence with a local step keeps the outcome model's shortest
# lengthscale, a quarter of the default, however its successes fit, and never
# runs alone in a task class before it was tried there (see the method page,
# :ref:`method-evidence`).
env = make_env(SortingTable())
print(env.state_layout)
print("low:", env.observation_space.low, "high:", env.observation_space.high)

# %%
# The env
# -------
# A ``gymnasium.Env`` whose ``step`` takes a sequence (its text, or an
# :class:`~ilrl.actions.ActionSequence`) and always ends the episode. Its
# ``__init__`` declares what the learner reads: ``action_sequence_space``, an
# :class:`~ilrl.actions.ActionSpace` of its primitives and reference points;
# ``action_space``, the same sequences as arrays for Gymnasium's tools (so
# ``gymnasium.utils.env_checker.check_env`` passes); ``observation_space``;
# and ``state_layout``:
#
# .. literalinclude:: ../../examples/ilrl-sorting/src/ilrl_sorting/env.py
#    :pyobject: SortingEnv.__init__
#
# ``reset(seed=...)`` draws the item and the tote from ``self.np_random``, and
# ``simulate`` runs a sequence on the current task without ending the
# episode; ``step`` is ``simulate`` once. ``info`` must hold ``success`` and
# ``collision``, each a bool: the learner stops with a one-line
# :class:`~ilrl.tasks.contract.ContractError` where either is missing or not
# a bool. It records every other scalar of ``info`` as a metric of the episode
# (here ``work``, in J, ``reason`` and ``item``). The reward is positive
# exactly when ``success`` is true, since the value model counts a positive
# reward as a success; here it is the paper's eq. (7): -1 on a collision, 0 on
# a failure, and on a success a value in (0, 1) that falls with the work.
#
# Here is a sturdy item of kind 0 at 0.9 m, its bin at 0.2 m, with the tote at
# several places on the belt:
slide = "grasp:item slide:bin_0 retract:rest"
lift = "grasp:item place:bin_0 retract:rest"
print(f"{'tote at':>8}  {'slide':>20}  {'lift':>20}")
for tote in (0.1, 0.3, 0.5, 0.7, 1.1):
    env.reset(seed=0, options={"kind": 0, "item": 0.9, "tote": tote, "fragile": False})
    cells = []
    for seq in (slide, lift):
        info = env.simulate(seq)
        outcome = "collision" if info["collision"] else "success" if info["success"] else "fails"
        cells.append(f"{outcome} {info['reward']:+.2f}")
    print(f"{tote:>8}  {cells[0]:>20}  {cells[1]:>20}")

# %%
# The outcomes follow from the geometry and the state alone: the slide
# collides exactly where the tote lies between the item and its bin, and
# nothing in the env looks at the episode's number.
#
# The teacher and the segmenter
# -----------------------------
# A teacher answers ``demonstrate(env)`` and ``judge(env, sequence)``
# (:mod:`ilrl.teaching`). The scripted one plans from the geometry, as a
# person looking at the belt would:
#
# .. literalinclude:: ../../examples/ilrl-sorting/src/ilrl_sorting/teaching.py
#    :pyobject: SortingTeacher.plan
#
# It demonstrates by performing its plan, so a demonstration's trajectory is
# the hand's waypoints and its ``intended`` sequence is the plan; it approves
# exactly the proposals that sort the item without a collision. Three
# optional hooks let :class:`~ilrl.teaching.OwnPlan` and
# :class:`~ilrl.teaching.Fallible` make it a less perfect teacher (the
# ``[teacher]`` table, ``ilrl run --teacher-mistakes 0.1``): ``plan(env)``,
# ``alternatives(env)`` (here the slide and the lift, whether they work or
# not) and ``perform(env, sequence)`` (a demonstration of any sequence). It
# counts its demonstrations in ``n_demonstrations``
# (:class:`~ilrl.teaching.CountingTeacher`), which a resumed run advances by
# the demonstrations it does not ask for again; a teacher that draws noise per
# demonstration needs it to stay deterministic, and one that draws nothing may
# leave it out. The segmenter reads a trajectory back into a sequence, from
# the hand's height (on the belt or in the air), the gripper and the nearest
# reference point:
teacher, segmenter = SortingTeacher(), SortingSegmenter()
env.reset(seed=0, options={"kind": 0, "item": 0.9, "tote": 0.5, "fragile": False})
demo = teacher.demonstrate(env)
print("intended: ", demo.intended)
print("segmented:", segmenter.segment(demo.trajectory))
print("approves the slide:", teacher.judge(env, env.action_sequence_space.parse(slide)))

# %%
# The Task and its entry point
# ----------------------------
# The package bundles the parts in one :class:`~ilrl.tasks.base.Task`: its
# experiments, the schema of its ``[env]`` table (a strict pydantic model
# whose fields have defaults and ranges), and the factories:
#
# .. literalinclude:: ../../examples/ilrl-sorting/src/ilrl_sorting/__init__.py
#    :start-at: TASK = Task(
#    :end-at: longest_plan=
#
# and announces it in its ``pyproject.toml``, so that ``pip install`` is all
# it takes for ilrl to find it:
#
# .. literalinclude:: ../../examples/ilrl-sorting/pyproject.toml
#    :language: toml
#    :start-at: [project.entry-points
#    :end-at: sorting =
#
# ilrl builds an experiment's env, teacher and segmenter through the Task, as
# here. A person teaches the plugin from the browser with no more code
# (``ilrl run sorting --teacher web``): its console is built from the task
# contract (:class:`~ilrl.web.view.GenericView`: the action space, the state
# by the layout's feature names, dry runs by ``simulate``); a plugin that
# wants a richer one gives ``Task.view`` (see the page on teaching from the
# browser).
experiment = TASK.experiment("sorting")
for e in TASK.experiments:
    print(f"{e.name}: {e.episodes} episodes, [env] {dict(e.env)} - {e.description}")


# %%
# The ``[env]`` table
# -------------------
# ``[env]`` tables come from TOML files (``ilrl run sorting --config F``) and
# go into the experience store, so their keys must read back from TOML as they
# went in. :mod:`ilrl.tables` has what a table needs:
# :class:`~ilrl.tables.Table` (strict: ``"2"`` is not a number, and no
# unknown keys), :func:`~ilrl.tables.Point` for a pair of numbers in a range,
# :func:`~ilrl.tables.problems` for one line per problem of a validation
# error, naming the key, and :func:`~ilrl.tables.to_toml` and
# :func:`~ilrl.tables.from_toml` to write tables out and read them back. The
# sorting table holds single numbers only; a task with a position in the
# plane declares it as a ``Point``, since TOML has arrays and no tuples, and a
# plain ``tuple[float, float]`` refuses them:
class FeederTable(Table):
    """An ``[env]`` table with a position: where a feeder stands, normalised."""

    feeder: Point(0.0, 1.0) = Field((0.5, 0.0), description="the feeder's (x, y)")
    speed: float = Field(0.2, gt=0.0, le=1.0, description="the belt's speed (m/s)")


class PlainTable(Table):
    """The same position as a plain tuple."""

    feeder: tuple[float, float] = (0.5, 0.0)


text = to_toml({"env": {"feeder": [0.3, 0.1], "speed": 0.25}})
print(text)
data = from_toml(text)["env"]
print(FeederTable.model_validate(data))
try:
    PlainTable.model_validate({"feeder": data["feeder"]})
except ValidationError as exc:  # the plain tuple refuses TOML's array
    print(problems(exc, "env", PlainTable))
try:
    FeederTable.model_validate({"feeder": [0.3, 1.5], "sped": 0.25})
except ValidationError as exc:
    print("\n".join(problems(exc, "env", FeederTable)))

# %%
# Checking the plugin
# -------------------
# ``ilrl check-task sorting`` (:func:`ilrl.tasks.check_task` in Python)
# checks a plugin against the task contract in a few seconds: the layout
# against the observation space and its bounds, the context encoding, that
# ``reset`` is deterministic per seed, the ``info`` keys and their types, that
# reward and success agree, that the teacher's demonstrations succeed and that
# it approves them, that the segmenter reads them back, that ``[env]``
# round-trips through TOML and that each experiment builds. Each problem gets
# one line that names what to fix:
report = check_task(TASK)
print("passes:", report.ok, "| checks:", ", ".join(report.passed))


def run(settings: LearnerSettings | None, seed: int = 0) -> dict:
    """One run of the ``sorting`` experiment; ``settings=None``: the recommended ones."""
    env = TASK.make_env(TASK.env_table(**experiment.env), max_length=12)
    segmenter = TASK.make_segmenter()
    teacher = TASK.make_teacher(TeacherRequest("scripted", env, segmenter, seed=seed))
    learner = InteractiveLearner(env, teacher, segmenter, settings, seed=seed)
    episodes = [outcome.episode for outcome in learner.run(experiment.episodes)]
    marks = {"demonstration": "D", "proposal_rejected": "R", "proposal_accepted": "P"}
    line = "".join("x" if ep.collision else marks.get(ep.outcome, ".") for ep in episodes)
    hits = [
        f"episode {ep.episode}: {tuple(round(v, 2) for v in ep.state)} {ep.executed}"
        for ep in episodes
        if ep.collision
    ]
    return {**summarize(episodes), "line": line, "hits": hits}


# %%
# Running it
# ----------
# The learner is built with no settings: ``LearnerSettings()``, ilrl's
# recommended method, reads the env's layout to scale the positions and to
# keep the outcome model's evidence per task class. The sorting task sets nothing
# of its own. Beside it, :meth:`~ilrl.learner.LearnerSettings.paper` is the
# paper's method as written: the ``paper`` preset, ``[learner] preset =
# "paper"`` in a config file, or ``ilrl run sorting --learner paper`` (and
# ``ilrl sweep sorting --learners ilrl,paper``). Each run has 100 episodes, seed 0; in the lines
# below an episode is ``D`` (a demonstration), ``P`` (an approved proposal),
# ``.`` (the learner acted alone) or ``x`` (a collision).
runs = {"recommended": run(None), "paper": run(LearnerSettings.paper())}
keys = ("teacher_requests", "demonstrations", "last_teacher_episode", "collisions")
print(f"{'':>12} " + " ".join(f"{k:>20}" for k in keys))
for name, summary in runs.items():
    print(f"{name:>12} " + " ".join(f"{summary[k]!s:>20}" for k in keys))
for name, summary in runs.items():
    print(f"\n{name}:\n{summary['line'][:50]}\n{summary['line'][50:]}")
    for hit in summary["hits"]:
        print("  collision in", hit)

# %%
# What the output shows: with the paper's settings eq. (4) sends every
# episode, or nearly every one, to the teacher. With the recommended settings
# the teacher is asked in the first episodes and rarely after. A collision is
# listed with its state (kind, item, tote, fragile) and the sequence the
# learner executed alone.
#
# One run on one seed is an anecdote. ``scripts/plugin_check.py`` runs a
# task's experiment on many seeds with both settings and prints the medians;
# seeds 40 to 59 are kept untuned for that check::
#
#     python scripts/plugin_check.py sorting --seeds 40-59 \
#         --task ilrl_sorting:TASK --path examples/ilrl-sorting/src
