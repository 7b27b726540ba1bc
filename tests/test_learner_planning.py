"""The learner's choices: the eq. (5) search with parts' candidates, the plans' reasons, an episode.

The search is checked against a brute-force maximisation of the closed-form
expected deviation (``EI - (q_max - (Q_best - EDeg))^2``) over the candidates
it must see; the plans' reasons against eq. (4)'s own score; an episode's
record against a second env reset with the same seed and the teacher's own
demonstration.
"""

from __future__ import annotations

import math
import time

import pytest
import torch

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

from ilrl.actions import ActionSequence
from ilrl.decision import ACT, DEMONSTRATE, PROPOSE
from ilrl.demonstrations.trajectory import Demonstration
from ilrl.extensions import LearnerPart
from ilrl.learner import InteractiveLearner, LearnerSettings, Plan
from ilrl.records import Episode, metrics_from_info
from ilrl.seeding import int_seed
from ilrl.tasks.tabletop import PrimitiveLibrary, ScriptedTeacher
from ilrl.tasks.tabletop.plugin import EnvTable, make_env

LIFT = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")
PUSH = ActionSequence.parse("grasp:start_0 push:target_0 retract:rest")
# Different from LIFT at every primitive and every reference.
FAR_A = ActionSequence.parse("push:store_a_1 grasp:store_b_2 displace:start_1")
FAR_B = ActionSequence.parse("displace:store_b_0 retract:target_2 push:store_a_2")


@pytest.fixture(scope="module")
def env():
    env = make_env(EnvTable(max_boxes=1), max_length=3)
    yield env
    env.close()


@pytest.fixture(scope="module")
def library():
    return PrimitiveLibrary.default()


def stored(env, seeds_rewards):
    """Episodes at the table's states of ``seeds``, each with ``(seed, sequence, reward)``."""
    out = []
    for n, (seed, seq, reward) in enumerate(seeds_rewards, start=1):
        obs, _ = env.reset(seed=seed)
        out.append(
            Episode(
                episode=n,
                state=tuple(map(float, obs)),
                decision="demonstrate",
                approved=None,
                proposal=None,
                executed=seq,
                reward=reward,
                success=reward > 0,
                decision_score=None,
                time_s=0.0,
            )
        )
    return out


HISTORY = [(0, LIFT, 0.8), (1, PUSH, -1.0), (2, LIFT, 0.6), (3, FAR_B, 0.3)]


class Offer(LearnerPart):
    """A candidate source and filter: offers ``extra`` and admits only ``admit_only``."""

    name = "offer"

    def __init__(self, extra, admit_only=None):
        self.extra = list(extra)
        self.admit_only = admit_only
        self.seen: list[list[ActionSequence]] = []

    def candidates(self, state):
        return list(self.extra)

    def admit(self, state, X, mean, variance, admitted):
        rows = self.learner.space.decode(X[:, 0, self.learner.state_dim :])
        self.seen.append(rows)
        if self.admit_only is None:
            return admitted
        return admitted & torch.tensor([s in self.admit_only for s in rows])


def closed_form_ed(mean, sigma, best, q_max):
    u = (mean - best) / sigma
    pdf = math.exp(-0.5 * u * u) / math.sqrt(2 * math.pi)
    cdf = 0.5 * (1 + math.erf(u / math.sqrt(2)))
    cdf_neg = 0.5 * (1 + math.erf(-u / math.sqrt(2)))
    ei = (mean - best) * cdf + sigma * pdf
    edeg = (best - mean) * cdf_neg + sigma * pdf
    return ei - (q_max - (best - edeg)) ** 2


def posterior_at(learner, state, seq):
    x = torch.cat([state, learner.space.encode(seq)[0]]).reshape(1, 1, -1)
    with torch.no_grad():
        post = learner.model.posterior(x)
    return float(post.mean), max(float(post.variance), 1e-12) ** 0.5


def brute_force(learner, state, start, candidates):
    best = posterior_at(learner, state, start)[0]
    values = [
        closed_form_ed(*posterior_at(learner, state, s), best, learner.settings.q_max)
        for s in candidates
    ]
    return candidates[max(range(len(values)), key=values.__getitem__)], values


def learner_with(env, part, at=4, **fields):
    """The paper's learner with ``part`` after :data:`HISTORY`, and the state of seed ``at``."""
    settings = LearnerSettings(**{**LearnerSettings.paper().model_dump(), **fields})
    learner = InteractiveLearner(env, None, None, settings, parts=[part])
    learner.replay(stored(env, HISTORY))
    obs, _ = env.reset(seed=at)
    return learner, learner.features(obs)


# ------------------------------------------------------------------- search
def test_the_search_sees_each_candidate_once_with_the_parts_additions(env):
    part = Offer([FAR_A, LIFT, FAR_B, PUSH])  # LIFT and PUSH are in LIFT's neighbourhood
    learner, state = learner_with(env, part)
    choice = learner.choose_autonomously(state, LIFT)
    (rows,) = part.seen
    neighbourhood = [LIFT, *learner.space.neighbors(LIFT)]
    assert PUSH in neighbourhood and FAR_A not in neighbourhood and FAR_B not in neighbourhood
    assert rows == [*neighbourhood, FAR_A, FAR_B]
    expected, _ = brute_force(learner, state, LIFT, rows)
    assert choice == expected


def test_the_search_maximises_expected_deviation_with_the_settings_q_max(env):
    # Admit only two candidates: which wins depends on q_max, and the search must use the
    # settings' one. The crossover of their expected deviations is found in closed form.
    other = ActionSequence.parse("displace:target_0 displace:target_0 retract:rest")

    def pick(q_max):
        part = Offer([], admit_only=[LIFT, other])
        learner, state = learner_with(env, part, at=0, q_max=q_max)
        return learner, state, learner.choose_autonomously(state, LIFT)

    learner, state, _ = pick(1.0)
    best = posterior_at(learner, state, LIFT)[0]
    (ma, sa), (mb, sb) = (posterior_at(learner, state, s) for s in (LIFT, other))

    def gap(q):
        return closed_form_ed(ma, sa, best, q) - closed_form_ed(mb, sb, best, q)

    # The gap is linear in q: take q_max on either side of its root (at about 0.68).
    slope = gap(1.0) - gap(0.0)
    root = -gap(0.0) / slope
    assert 0.2 < root < 0.9
    winners = []
    for q in (root / 2, 1.0, root + 2.0):
        assert abs(gap(q)) > 1e-6
        choice = pick(q)[2]
        assert choice == (LIFT if gap(q) > 0 else other), q
        winners.append(choice)
    assert winners[0] != winners[1] == winners[2]


def test_the_search_returns_none_when_no_part_admits_a_candidate(env):
    part = Offer([FAR_A], admit_only=[])
    learner, state = learner_with(env, part, theta=10.0)
    assert learner.choose_autonomously(state, LIFT) is None
    plan = learner.plan(state)
    decision = learner.decide(state)
    theta = learner.settings.theta
    assert decision.kind is ACT
    assert plan == Plan(
        PROPOSE,
        learner.best_known_sequence(state),
        decision.score,
        "it knows what it would do, but is not sure enough that it works here",
        "no_safe_candidate",
        theta,
        f"eq. (4) score {decision.score:.3f}, θ = {theta:g}: below θ, but no candidate of its "
        f"search passes its parts' bounds",
    )


class Asking(LearnerPart):
    """Replaces every proposal with ``instead`` and says ``note`` of it (``None``: nothing)."""

    name = "asking"

    def __init__(self, instead, note, admit_none=False):
        self.instead, self.note, self.admit_none = instead, note, admit_none
        self.proposals: list[ActionSequence] = []
        self.explained: list[ActionSequence] = []

    def admit(self, state, X, mean, variance, admitted):
        return admitted & False if self.admit_none else admitted

    def proposal(self, state, proposal):
        self.proposals.append(proposal)
        return self.instead

    def explain(self, state, sequence):
        self.explained.append(sequence)
        return None if self.note is None else (f"{self.note} ({sequence})", f"n({sequence})")


@pytest.mark.parametrize("theta, admit_none", [(10.0, True), (1e-9, False)])
def test_every_proposal_goes_through_the_parts_and_ends_with_their_notes(env, theta, admit_none):
    # In order: each part's proposal sees the one before it; every part explains the last.
    first = Asking(FAR_A, "first says", admit_none=admit_none)
    silent = Asking(FAR_B, None)
    settings = LearnerSettings(**{**LearnerSettings.paper().model_dump(), "theta": theta})
    learner = InteractiveLearner(env, None, None, settings, parts=[first, silent])
    learner.replay(stored(env, HISTORY))
    state = learner.features(env.reset(seed=4)[0])
    decision = learner.decide(state)
    plan = learner.plan(state)
    assert plan.kind is PROPOSE and plan.sequence == FAR_B
    asked = learner.best_known_sequence(state) if admit_none else decision.proposal
    assert first.proposals == [asked] and silent.proposals == [FAR_A]
    assert first.explained == silent.explained == [FAR_B]
    if admit_none:
        base = "it knows what it would do, but is not sure enough that it works here"
        numbers = (
            f"eq. (4) score {decision.score:.3f}, θ = 10: below θ, but no candidate of its "
            f"search passes its parts' bounds"
        )
        assert plan.cause == "no_safe_candidate"
    else:
        base = (
            "none of its successes is close enough to this situation for it to be sure what to do"
        )
        numbers = (
            f"eq. (4) score {decision.score:.3f}, θ = 1e-09: not below θ (no success near "
            f"enough and good enough)"
        )
        assert plan.cause == "score"
    assert plan.reason == f"{base}; first says ({FAR_B})"
    assert plan.details == f"{numbers}; n({FAR_B})"
    # Two notes are joined with a semicolon; a plan to act asks nothing of them.
    both = InteractiveLearner(
        env, None, None, settings, parts=[Asking(LIFT, "one"), Asking(PUSH, "two")]
    )
    both.replay(stored(env, HISTORY))
    if not admit_none:
        assert both.plan(state).reason.endswith(f"; one ({PUSH}); two ({PUSH})")
        assert both.plan(state).details.endswith(f"; n({PUSH}); n({PUSH})")
    else:
        acting = both.plan(state)
        assert acting.kind is ACT and "one (" not in acting.reason and "n(" not in acting.details


def test_the_search_charges_its_time_to_the_model(env):
    learner, state = learner_with(env, Offer([FAR_A, FAR_B]))
    learner.timings["model"] = 3.0
    t0 = time.perf_counter()
    learner.choose_autonomously(state, LIFT)
    window = time.perf_counter() - t0
    assert 0 <= learner.timings["model"] - 3.0 <= window


# -------------------------------------------------------------------- plans
@pytest.mark.parametrize("theta", [10.0, 1e-9])
def test_a_plan_says_why_with_eq_4s_score(env, theta):
    learner, state = learner_with(env, Offer([]), theta=theta)
    decision = learner.decide(state)
    score = decision.score
    plan = learner.plan(state)
    if theta == 10.0:
        assert decision.kind is ACT
        choice = learner.choose_autonomously(state, decision.proposal)
        assert plan == Plan(
            ACT,
            choice,
            score,
            "it is sure enough of what to do here: it acts alone",
            "score",
            10.0,
            f"eq. (4) score {score:.3f}, θ = 10: below θ",
        )
    else:
        assert decision.kind is PROPOSE
        assert plan == Plan(
            PROPOSE,
            decision.proposal,
            score,
            "none of its successes is close enough to this situation for it to be sure what to do",
            "score",
            1e-9,
            f"eq. (4) score {score:.3f}, θ = 1e-09: not below θ (no success near enough and "
            f"good enough)",
        )


def test_a_new_task_class_is_named_in_the_proposal(library):
    env = make_env(EnvTable(max_boxes=3), max_length=3)
    try:
        learner = InteractiveLearner(env, None, None, LearnerSettings(theta=1e-9))
        seen = {}
        for seed in range(30):
            obs, _ = env.reset(seed=seed)
            seen.setdefault((obs[4], obs[5]), obs)
        (_, obs_a), (_, obs_b), *_ = seen.items()
        (seed_a,) = [k for k in range(30) if env.reset(seed=k)[0].tolist() == obs_a.tolist()]
        learner.replay(stored(env, [(seed_a, LIFT, 0.8)]))
        state = learner.features(obs_b)
        decision = learner.decide(state)
        plan = learner.plan(state)
        assert plan == Plan(
            PROPOSE,
            decision.proposal,
            decision.score,
            "this kind of task is new to it: it has not yet solved one with these context "
            "features n_boxes, box; "
            # The evidence part's note: the sequence has no outcome in this class.
            f"it has not run {decision.proposal} in this kind of task yet (it acts alone "
            f"only when 97.7 % sure)",
            "new_task_class",
            1e-9,
            f"eq. (4) score {decision.score:.3f}, θ = 1e-09: not below θ; outcome model of "
            f"{decision.proposal} in this class: no outcome, prior N(0, 1)",
        )
        # In the class of the success it is the score again.
        same = learner.plan(learner.features(obs_a))
        assert same.cause == "score" and same.kind is PROPOSE
    finally:
        env.close()


def test_with_no_success_the_plan_asks_for_a_demonstration(env):
    learner = InteractiveLearner(env, None, None, LearnerSettings())
    state = learner.features(env.reset(seed=0)[0])
    assert learner.plan(state) == Plan(
        DEMONSTRATE,
        None,
        None,
        "it has not succeeded at anything yet, so it needs you to show it once",
        "no_success",
        None,
    )


# ----------------------------------------------------------------- episodes
class Saying(ScriptedTeacher):
    """Shows the scripted demonstration but says it shows ``said`` (``exact``: and means it)."""

    def __init__(self, library, said, exact, **kwargs):
        super().__init__(library, **kwargs)
        self.said, self.exact = said, exact
        self.shown: list[Demonstration] = []
        self.questions: list = []

    def demonstrate(self, env):
        demo = super().demonstrate(env)
        out = Demonstration(demo.trajectory, self.said, demo.metadata, exact=self.exact)
        self.shown.append(out)
        return out

    def on_question(self, question):
        self.questions.append(question)


SAID = ActionSequence.parse("grasp:start_0 push:store_a_0 retract:rest")


@pytest.fixture(scope="module")
def table():
    env = make_env(EnvTable(max_boxes=1))
    yield env
    env.close()


@pytest.mark.parametrize("exact", [True, False])
def test_an_exact_demonstration_is_executed_as_given_else_its_segmentation(table, library, exact):
    teacher = Saying(library, SAID, exact, seed=0)
    learner = InteractiveLearner(table, teacher, library, LearnerSettings(), seed=2)
    learner.timings["teacher"] = 5.0
    learner.timings["simulation"] = 7.0
    t0 = time.perf_counter()
    outcome = learner.run_episode()
    window = time.perf_counter() - t0
    (shown,) = teacher.shown
    segmentation = library.segment(shown.trajectory)
    assert segmentation != SAID  # the trajectory does not show what is said
    executed = SAID if exact else segmentation
    ep = outcome.episode
    assert ep.executed == executed and ep.decision is DEMONSTRATE
    assert outcome.demonstration.segmented == executed
    assert outcome.demonstration.intended == SAID
    # The teacher was told why before it was asked.
    (question,) = teacher.questions
    assert (question.episode, question.kind, question.cause) == (1, DEMONSTRATE, "no_success")
    assert (
        question.reason == "it has not succeeded at anything yet, so it needs you to show it once"
    )
    # A second computation of the episode: the same reset, the same sequence.
    obs, _ = table.reset(seed=int_seed(2, 1, "env"))
    assert ep.state == tuple(map(float, obs))
    _, reward, _, _, info = table.step(executed)
    assert (ep.reward, ep.success) == (float(reward), bool(info["success"]))
    assert ep.metrics == metrics_from_info(info)
    assert learner.model.num_train == 1
    assert float(learner.model.train_targets.reshape(-1)[0]) == ep.reward
    assert 0 < learner.timings["teacher"] - 5.0 <= window
    assert 0 < learner.timings["simulation"] - 7.0 <= window


def test_an_episode_without_a_demonstration_records_none(table, library):
    teacher = Saying(library, SAID, False, seed=0)
    seen = []
    learner = InteractiveLearner(
        table, teacher, library, LearnerSettings(theta=10.0), seed=1, on_episode=seen.append
    )
    first = learner.run_episode()
    assert first.episode.success
    second = learner.run_episode()
    assert second.episode.decision is not DEMONSTRATE
    assert second.demonstration is None
    assert [o.episode.episode for o in seen] == [1, 2] and seen[1] is second
    assert learner.next_episode == 3
    # Each question names the episode it was asked in.
    assert [q.episode for q in teacher.questions] == [1] + [2] * (len(teacher.questions) - 1)
