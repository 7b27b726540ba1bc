"""Another planning policy in the learner's loop: what it plans is what the teacher is told.

The loop must pass a policy's own score and threshold with its question (a
baseline may ask with a score of its own), not only what ilrl's eq. (4)
policy happens to give (``None`` for a demonstration).
"""

from __future__ import annotations

import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

from ilrl.decision import DEMONSTRATE
from ilrl.learner import InteractiveLearner, LearnerSettings, Plan
from ilrl.tasks.tabletop import PrimitiveLibrary, ScriptedTeacher
from ilrl.tasks.tabletop.plugin import EnvTable, make_env
from ilrl.teaching import Question


class AlwaysAsk:
    """Asks for a demonstration every episode, with a score and the threshold it used."""

    name = "always-ask"

    def plan(self, learner, state):
        return Plan(DEMONSTRATE, None, 0.7, "the policy always asks", "policy", 0.5)


class Listening(ScriptedTeacher):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.questions: list[Question] = []

    def on_question(self, question):
        self.questions.append(question)


def test_a_policys_demonstration_question_carries_its_score_and_threshold():
    library = PrimitiveLibrary.default()
    env = make_env(EnvTable(max_boxes=1))
    try:
        teacher = Listening(library, seed=0)
        learner = InteractiveLearner(
            env, teacher, library, LearnerSettings(), policy=AlwaysAsk(), seed=0
        )
        outcomes = [learner.run_episode() for _ in range(2)]
    finally:
        env.close()
    assert teacher.questions == [
        Question(n, DEMONSTRATE, "the policy always asks", "policy", 0.7, 0.5) for n in (1, 2)
    ]
    assert [o.episode.decision_score for o in outcomes] == [0.7, 0.7]
    assert all(o.episode.decision is DEMONSTRATE for o in outcomes)
