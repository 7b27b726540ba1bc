"""``ilrl.teaching``'s imperfect teachers, on the sorting example's real teacher (pure NumPy).

:class:`~ilrl.teaching.Fallible` errs at its rate (a binomial tolerance), makes
every kind of mistake, each as defined (a preference works, a careless
sequence does not), the same per seed and episode whatever was asked before,
and through the learner's resume; :class:`~ilrl.teaching.OwnPlan` approves
exactly one sequence of the whole space, the plan. The tabletop's and the
Panda's hooks are tested with their teachers (tests/tasks/).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import itertools
import math
import sys
from pathlib import Path

import pytest

if importlib.util.find_spec("ilrl_sorting") is None:  # as tests/examples/conftest.py does
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples/ilrl-sorting/src"))

from ilrl_sorting import SortingSegmenter, SortingTable, SortingTeacher, make_env

from ilrl.actions import ActionSequence
from ilrl.decision import Decision
from ilrl.learner import InteractiveLearner
from ilrl.teaching import MISTAKES, Fallible, OwnPlan, Question, TeacherWrapper


@pytest.fixture
def env():
    return make_env(SortingTable())


def ask(teacher, episode: int, kind: Decision) -> None:
    teacher.on_question(Question(episode, kind, "a test", "score"))


def proposals(env) -> list[ActionSequence]:
    """Every sequence a sorting teacher could be asked about in this state that matters."""
    k = int(env.state[0])
    return [
        ActionSequence.parse(f"grasp:item {put}:bin_{b} retract:rest")
        for put in ("slide", "place")
        for b in {k, (k + 1) % 3}
    ]


class Bare:
    """A teacher with the protocol's two calls only."""

    def demonstrate(self, env):
        return SortingTeacher().demonstrate(env)

    def judge(self, env, sequence):
        return True


# ------------------------------------------------------------- the rate
def test_the_mistake_rate_is_within_a_binomial_tolerance(env):
    eps, n = 0.2, 1500
    right, teacher = SortingTeacher(), Fallible(SortingTeacher(), eps, seed=3)
    flips = demo_mistakes = 0
    for episode in range(1, n + 1):
        env.reset(seed=episode)
        sequence = proposals(env)[episode % 4]
        ask(teacher, episode, Decision.PROPOSE)
        flips += teacher.judge(env, sequence) != right.judge(env, sequence)
        ask(teacher, episode, Decision.DEMONSTRATE)
        teacher.demonstrate(env)
    demo_mistakes = sum(m.answer == "demonstrate" for m in teacher.log)
    tolerance = 4 * math.sqrt(n * eps * (1 - eps))  # four standard deviations
    assert abs(flips - n * eps) < tolerance
    assert abs(demo_mistakes - n * eps) < tolerance
    assert sum(m.answer == "judge" for m in teacher.log) == flips
    # A sorting state always offers one of the two mistakes: each drawn one is made.
    assert all(m.kind is not None for m in teacher.log)


def test_no_mistakes_is_the_teacher_itself_and_every_one_flips(env):
    never, always = Fallible(SortingTeacher(), 0.0), Fallible(SortingTeacher(), 1.0)
    for seed in range(30):
        env.reset(seed=seed)
        for sequence in proposals(env):
            right = SortingTeacher().judge(env, sequence)
            assert never.judge(env, sequence) is right
            assert always.judge(env, sequence) is not right
        assert never.demonstrate(env).intended == SortingTeacher().plan(env)
        assert always.demonstrate(env).intended != SortingTeacher().plan(env)
    assert never.log == []


# ------------------------------------------------------------ the kinds
def test_each_kind_occurs_and_is_what_it_says(env):
    inner = SortingTeacher()
    teacher = Fallible(inner, 0.5, seed=0)
    for episode in range(1, 201):
        env.reset(seed=episode)
        ask(teacher, episode, Decision.DEMONSTRATE)
        demo = teacher.demonstrate(env)
        plan = inner.plan(env)
        mistake = demo.metadata.get("mistake")
        if mistake is None:
            assert demo.intended == plan
            continue
        assert teacher.log[-1].episode == episode and teacher.log[-1].kind == mistake
        assert demo.intended == teacher.log[-1].sequence != plan
        assert demo.intended in inner.alternatives(env)
        # A preference works; a careless sequence does not (the task's own judge).
        assert inner.judge(env, demo.intended) is (mistake == "prefer")
        # What was shown is what the learner reads from the trajectory; a careless
        # slide into the tote stops there, and is read up to where it stopped.
        read = SortingSegmenter().segment(demo.trajectory)
        if mistake == "prefer" or not SortingTeacher().plan(env).primitives[1] == "place":
            assert read == demo.intended
        else:
            assert read[0] == demo.intended[0] and len(read) <= len(demo.intended)
        ask(teacher, episode, Decision.PROPOSE)
        teacher.judge(env, plan)
    kinds = {m.kind for m in teacher.log}
    assert kinds == set(MISTAKES)
    assert inner.n_demonstrations == 200


def test_kinds_restrict_the_mistakes(env):
    flips_only = Fallible(SortingTeacher(), 1.0, kinds=("flip",))
    careless_only = Fallible(SortingTeacher(), 1.0, kinds="careless")
    for seed in range(40):
        env.reset(seed=seed)
        plan = SortingTeacher().plan(env)
        assert flips_only.demonstrate(env).intended == plan
        assert flips_only.judge(env, plan) is False
        assert careless_only.judge(env, plan) is True
        careless_only.demonstrate(env)
    assert {m.kind for m in careless_only.log} <= {"careless", None}
    # A fragile item can only be lifted: the careless slide is always there; a sturdy
    # one in the clear has no failing alternative, and the plan is shown.
    assert {m.kind for m in careless_only.log} == {"careless", None}


# ------------------------------------------------------- determinism
def test_the_same_seed_makes_the_same_mistakes_whatever_was_asked_before(env):
    def answers(seed: int, episodes: range) -> dict[int, tuple]:
        teacher = Fallible(SortingTeacher(), 0.3, seed=seed)
        out = {}
        for episode in episodes:
            env.reset(seed=episode)
            ask(teacher, episode, Decision.PROPOSE)
            judged = teacher.judge(env, proposals(env)[0])
            ask(teacher, episode, Decision.DEMONSTRATE)
            out[episode] = (judged, teacher.demonstrate(env).intended)
        return out

    full = answers(7, range(1, 61))
    assert answers(7, range(1, 61)) == full
    # Episodes 31-60 alone (a resumed run) answer as in the whole run.
    assert answers(7, range(31, 61)) == {e: full[e] for e in range(31, 61)}
    assert answers(8, range(1, 61)) != full


def test_answers_without_a_question_are_numbered_and_deterministic(env):
    def answers(seed: int) -> list[bool]:
        teacher = Fallible(SortingTeacher(), 0.5, seed=seed)
        env.reset(seed=0)
        return [teacher.judge(env, proposals(env)[0]) for _ in range(50)]

    assert answers(1) == answers(1) != answers(2)
    teacher = Fallible(SortingTeacher(), 1.0)
    env.reset(seed=0)
    teacher.judge(env, proposals(env)[0])
    ask(teacher, 5, Decision.DEMONSTRATE)  # a question of the other kind does not count
    teacher.judge(env, proposals(env)[0])
    assert [(m.episode, m.call) for m in teacher.log] == [(None, 0), (None, 1)]


def test_a_resumed_learner_sees_the_same_mistakes(env):
    def learner(teacher):
        return InteractiveLearner(make_env(SortingTable()), teacher, SortingSegmenter(), seed=4)

    whole = learner(Fallible(SortingTeacher(4), 0.25, seed=4))
    episodes = [o.episode for o in whole.run(30)]
    assert whole.teacher.log, "no mistake in 30 episodes: the test shows nothing"
    first = learner(Fallible(SortingTeacher(4), 0.25, seed=4))
    stored = [o.episode for o in first.run(15)]
    resumed = learner(Fallible(SortingTeacher(4), 0.25, seed=4))
    resumed.replay(stored)
    assert resumed.teacher.n_demonstrations == sum(e.demonstrated for e in stored)
    untimed = [
        dataclasses.replace(e, time_s=0.0) for e in [*stored, *(o.episode for o in resumed.run(15))]
    ]
    assert untimed == [dataclasses.replace(e, time_s=0.0) for e in episodes]
    later = [m for m in whole.teacher.log if m.episode > 15]
    assert resumed.teacher.log == later


# ------------------------------------------------------------ own plan
def test_own_plan_approves_exactly_the_plan_of_the_whole_space(env):
    steps = env.action_sequence_space.steps
    space = [ActionSequence(c) for n in (1, 2, 3) for c in itertools.product(steps, repeat=n)]
    teacher = OwnPlan(SortingTeacher())
    for seed in range(3):
        env.reset(seed=seed)
        approved = [s for s in space if teacher.judge(env, s)]
        assert approved == [SortingTeacher().plan(env)]
    # The task's own teacher approves more: the lift where the slide is the plan.
    env.reset(seed=4)
    assert str(SortingTeacher().plan(env)[1]).startswith("slide")
    assert sum(SortingTeacher().judge(env, s) for s in proposals(env)) == 2
    assert teacher.demonstrate(env).intended == SortingTeacher().plan(env)


def test_own_plan_inside_fallible_flips_its_preference(env):
    teacher = Fallible(OwnPlan(SortingTeacher()), 1.0, kinds=("flip",))
    env.reset(seed=0)
    plan = SortingTeacher().plan(env)
    assert teacher.judge(env, plan) is False
    assert all(teacher.judge(env, s) for s in proposals(env) if s != plan)
    assert isinstance(teacher.unwrapped, SortingTeacher)


# --------------------------------------------------------- refusals
@pytest.mark.parametrize(
    ("build", "error", "message"),
    [
        (lambda: Fallible(Bare(), 0.1), TypeError, r"^Bare has no plan\(\) hook, which Fallible"),
        (lambda: OwnPlan(Bare()), TypeError, r"^Bare has no plan\(\) hook, which OwnPlan needs"),
        (lambda: Fallible(TeacherWrapper(Bare()), 0.1), TypeError, r"^Bare has no plan\(\) hook"),
        (lambda: Fallible(object()), TypeError, "wraps a teacher .with judge and demonstrate."),
        (lambda: Fallible(SortingTeacher(), 1.5), ValueError, r"in \[0, 1\], got 1\.5"),
        (lambda: Fallible(SortingTeacher(), True), ValueError, "got True"),
        (lambda: Fallible(SortingTeacher(), kinds=("flop",)), ValueError, "among flip, prefer"),
        (lambda: Fallible(SortingTeacher(), kinds=()), ValueError, "got \\[\\]"),
        (lambda: Fallible(SortingTeacher(), seed=-1), ValueError, "seed must be >= 0"),
    ],
)
def test_bad_wrappers_are_refused_in_one_line(build, error, message):
    with pytest.raises(error, match=message) as info:
        build()
    assert "\n" not in str(info.value)


def test_a_teacher_without_hooks_may_still_flip_or_be_perfect(env):
    env.reset(seed=0)
    assert Fallible(Bare(), 1.0, kinds=("flip",)).judge(env, proposals(env)[0]) is False
    assert Fallible(Bare(), 0.0).judge(env, proposals(env)[0]) is True
    with pytest.raises(TypeError, match=r"^Bare has no alternatives\(\) hook, which TeacherWr"):
        TeacherWrapper(Bare()).alternatives(env)
    assert not hasattr(TeacherWrapper(Bare()), "n_demonstrations")


def test_the_wrapper_passes_everything_through(env):
    heard = []

    class Listening(SortingTeacher):
        def on_question(self, question):
            heard.append(("question", question.episode))

        def on_outcome(self, outcome):
            heard.append(("outcome", outcome))

        def close(self, why):
            heard.append(("close", why))

    teacher = Fallible(OwnPlan(Listening()), 0.0)
    ask(teacher, 3, Decision.PROPOSE)
    teacher.on_outcome("done")
    teacher.close("finished")
    assert heard == [("question", 3), ("outcome", "done"), ("close", "finished")]
    teacher.n_demonstrations = 5
    assert teacher.teacher.teacher.n_demonstrations == 5 == teacher.n_demonstrations
    env.reset(seed=0)
    assert teacher.alternatives(env) == SortingTeacher().alternatives(env)
    assert teacher.perform(env, teacher.plan(env)).intended == SortingTeacher().plan(env)
    assert repr(teacher).startswith("Fallible(OwnPlan(")
