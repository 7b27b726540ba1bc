"""Why the learner asks: the Question a teacher is told before each question, and the outcome after.

The reasons are checked against eq. (4) itself: a ``score`` question has a
score at or above θ, a ``no_safe_candidate`` one a score below it (the search
found nothing safe), ``new_task_class`` one comes the first time a task class
(the layout's context features) is met, and a rejection is followed by a
demonstration question naming the rejected proposal.
"""

from __future__ import annotations

import gymnasium as gym
import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

import ilrl.tasks.tabletop  # noqa: F401  (registers the envs)
from ilrl.baselines import make_learner
from ilrl.decision import DEMONSTRATE, PROPOSE
from ilrl.learner import InteractiveLearner, LearnerSettings
from ilrl.tasks.tabletop import PrimitiveLibrary, ScriptedTeacher

CAUSES = {"score", "no_safe_candidate", "new_task_class", "no_success", "rejected", "policy"}


class Listening(ScriptedTeacher):
    """The scripted teacher, keeping what it is told, and rejecting every other proposal."""

    def __init__(self, *args, reject_every: int = 0, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.told: list = []
        self.reject_every = reject_every
        self.judged = 0

    def on_question(self, question) -> None:
        self.told.append(("question", question))

    def on_outcome(self, outcome) -> None:
        self.told.append(("outcome", outcome))

    def judge(self, env, sequence) -> bool:
        self.told.append(("judge", sequence))
        self.judged += 1
        if self.reject_every and self.judged % self.reject_every == 0:
            return False
        return super().judge(env, sequence)

    def demonstrate(self, env):
        self.told.append(("demonstrate", None))
        return super().demonstrate(env)


@pytest.fixture(scope="module")
def library():
    return PrimitiveLibrary.default()


def test_every_question_says_why_against_eq_4(library):
    env = gym.make("ilrl/TabletopStack-v0")
    teacher = Listening(library, seed=0, reject_every=3)
    committed = []
    learner = InteractiveLearner(
        env, teacher, library, LearnerSettings(), seed=0, on_episode=committed.append
    )
    theta = learner.settings.theta
    outcomes = [learner.run_episode() for _ in range(25)]
    env.close()
    told = teacher.told
    questions = [q for kind, q in told if kind == "question"]
    assert questions and {q.cause for q in questions} <= CAUSES
    assert questions[0].cause == "no_success" and questions[0].kind == DEMONSTRATE
    for i, (kind, item) in enumerate(told):
        if kind in ("judge", "demonstrate"):
            assert told[i - 1][0] == "question"  # told why right before being asked
            q = told[i - 1][1]
            assert q.kind == (PROPOSE if kind == "judge" else DEMONSTRATE)
            if kind == "judge":
                assert q.proposal == item
        if kind == "question" and item.kind == PROPOSE:
            assert item.theta == theta and item.reason
            if item.cause in ("score", "new_task_class"):
                assert item.score >= theta and f"θ = {theta:g}: not below θ" in item.details
            if item.cause == "no_safe_candidate":
                assert item.score < theta
    rejected = [q for q in questions if q.cause == "rejected"]
    assert rejected, "the teacher rejected every third proposal"
    for q in rejected:
        assert q.kind == DEMONSTRATE and str(q.proposal) in q.reason
    # The first time each stack size is met after a success elsewhere, it is a new class.
    classes = [q for q in questions if q.cause == "new_task_class"]
    assert classes and all("n_boxes" in q.reason for q in classes)
    # The outcome of every episode, after it was committed.
    told_outcomes = [o for kind, o in told if kind == "outcome"]
    assert [o.episode.episode for o in told_outcomes] == list(range(1, 26))
    assert (
        [o.episode for o in told_outcomes]
        == [o.episode for o in outcomes]
        == [c.episode for c in committed]
    )


@pytest.mark.parametrize("name", ["always-demo", "confidence"])
def test_the_baselines_say_why_too(library, name):
    env = gym.make("ilrl/TabletopSingleBox-v0")
    teacher = Listening(library, seed=0)
    learner = make_learner(name, env, teacher, library, LearnerSettings(), seed=0)
    for _ in range(3):
        learner.run_episode()
    env.close()
    questions = [q for kind, q in teacher.told if kind == "question"]
    assert questions and all(q.reason and q.cause in CAUSES for q in questions)
