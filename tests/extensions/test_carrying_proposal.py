"""What the learner asks about when no candidate may run alone.

The learner proposes its best known sequence, or what its parts put in its
place (:meth:`~ilrl.extensions.base.LearnerPart.proposal`, in order). Broad
reach puts in a sequence whose approval carries across the task class: of
those that ever succeeded, one that would reach once vetted there
(:meth:`Vetting.would_reach`), predicted to succeed. An approved push
vouches for its own positions; an approved lift of proven primitives lets
the lift run alone in the whole class.
"""

from __future__ import annotations

import dataclasses

import pytest
import torch
from vetting_episodes import STATE, record

from ilrl.actions import ActionSequence
from ilrl.decision import known_sequence_means
from ilrl.extensions import LearnerPart, SafeSet
from ilrl.extensions.vetting import Vetting

LIFT = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")
PUSH = ActionSequence.parse("grasp:start_0 push:target_0 retract:rest")
STORE = ActionSequence.parse("grasp:start_0 displace:store_a_0 retract:rest")


def fed(vetting: Vetting, episodes) -> Vetting:
    for ep in episodes:
        vetting.observe(ep, torch.tensor(ep.state, dtype=torch.float64))
    return vetting


# ------------------------------------------------------------- would_reach
def test_would_reach_is_reach_without_the_count_of_vettings():
    state = torch.tensor(STATE, dtype=torch.float64)
    other = torch.tensor((*STATE[:4], 0.5, 0.0), dtype=torch.float64)  # another class
    v = fed(
        Vetting(context=(4, 5), required=2, proven=2, local=("push",)),
        [record(1, LIFT, "demonstrate"), record(2, STORE, "demonstrate")],
    )
    # grasp, displace and retract are proven (2 shown successes each); push is local.
    for seq, would in ((LIFT, True), (STORE, True), (PUSH, False)):
        assert v.would_reach(state, seq) is would
        assert v.would_reach(other, seq) is would  # never vetted there: no matter
        assert v.reaches(state, seq) is False  # vetted once, 2 needed
    approved = dataclasses.replace(record(3, LIFT, "propose", proposal=LIFT), approved=True)
    fed(v, [approved])  # vetted twice here
    assert v.reaches(state, LIFT) and not v.reaches(other, LIFT)
    # Tainted in a class (it failed there, never having worked there): not
    # there, still elsewhere.
    fed(v, [record(4, STORE, "act", success=False, state=tuple(other.tolist()))])
    assert v.blamed == set()
    assert not v.would_reach(other, STORE) and v.would_reach(state, STORE)
    # Rejected where it had worked, and a lift shown instead: its own step is
    # blamed, and it would reach nowhere.
    fed(v, [record(5, LIFT, "propose", proposal=STORE)])
    assert v.blamed == {"displace:store_a_0"}
    assert not v.would_reach(state, STORE)
    third = torch.tensor((*STATE[:4], 1.0, 0.0), dtype=torch.float64)
    assert not v.would_reach(third, STORE) and v.would_reach(third, LIFT)
    # Brute force: reaches is exactly "vetted enough" and would_reach.
    for s in (state, other, third):
        for seq in (LIFT, STORE, PUSH):
            enough = v.vetted[v._key(s, seq)] >= v.required
            assert v.reaches(s, seq) is (enough and v.would_reach(s, seq))


# ------------------------------------------------------ the policy's hook
class Propose(LearnerPart):
    """A part that proposes ``sequence`` in place of what it is given, and records it."""

    name = "propose"

    def __init__(self, sequence):
        self.sequence = sequence
        self.given: list[ActionSequence] = []

    def proposal(self, state, proposal):
        self.given.append(proposal)
        return self.sequence


@pytest.fixture(scope="module")
def env():
    pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
    from ilrl.tasks.tabletop.plugin import EnvTable, make_env

    env = make_env(EnvTable(max_boxes=1))
    yield env
    env.close()


def shown_at(env, seeds_and_sequences, decision="demonstrate"):
    out = []
    for n, (seed, seq) in enumerate(seeds_and_sequences, start=1):
        obs, _ = env.reset(seed=seed)
        out.append(record(n, seq, decision, state=tuple(float(v) for v in obs)))
    return out


def test_the_parts_replace_the_proposal_in_order_when_nothing_is_safe(env):
    from ilrl.decision import PROPOSE
    from ilrl.learner import InteractiveLearner, LearnerSettings

    first, second = Propose(STORE), Propose(PUSH)
    # A safe set no candidate passes: the learner must ask.
    settings = dataclasses.replace(LearnerSettings.paper(), theta=10.0)
    learner = InteractiveLearner(env, None, None, settings, parts=[SafeSet(1e9), first, second])
    learner.replay(shown_at(env, [(1, LIFT), (2, LIFT)]))
    state = learner.features(env.reset(seed=5)[0])
    plan = learner.plan(state)
    assert plan.kind is PROPOSE and plan.cause == "no_safe_candidate"
    assert first.given == [learner.best_known_sequence(state)] and second.given == [STORE]
    assert plan.sequence == PUSH
    # When the search admits a candidate, no part is asked.
    learner.parts = [first]
    first.given.clear()
    assert learner.plan(state).sequence != STORE and first.given == []


# ----------------------------------------------- broad reach's proposal
def tabletop_learner(env, episodes, **reach):
    from ilrl.extensions import BroadReachSettings
    from ilrl.learner import InteractiveLearner, LearnerSettings

    settings = LearnerSettings(broad_reach=BroadReachSettings(**reach))
    learner = InteractiveLearner(env, None, None, settings)
    learner.replay(episodes)
    (part,) = [p for p in learner.parts if p.name == "broad_reach"]
    return learner, part


def known_at(learner, state):
    """The distinct sequences that ever succeeded, with their posterior means at ``state``."""
    d = learner.state_dim
    known = list(dict.fromkeys(learner.space.decode(learner.positives[:, d:])))
    means = [
        float(learner.model.posterior(
            torch.cat([state, learner.space.encode(s)[0]]).reshape(1, 1, -1)
        ).mean)
        for s in known
    ]  # fmt: skip
    return dict(zip(known, means, strict=True))


def test_broad_reach_asks_about_a_sequence_whose_approval_carries(env):
    # The lift's primitives are proven (one shown success each, proven=1); the
    # push is local. Asked about the push, broad reach asks about the lift.
    learner, part = tabletop_learner(env, shown_at(env, [(1, LIFT), (2, PUSH)]), proven=1)
    state = learner.features(env.reset(seed=7)[0])
    assert part.vetting.would_reach(state, LIFT) and not part.vetting.would_reach(state, PUSH)
    assert part.proposal(state, PUSH) == LIFT
    # A proposal that would reach already is kept, known or not.
    assert STORE not in known_at(learner, state) and part.vetting.would_reach(state, STORE)
    assert part.proposal(state, STORE) == STORE
    # Brute force: of the sequences that ever succeeded, the one that would
    # reach with the highest posterior mean.
    means = {
        s: m for s, m in known_at(learner, state).items() if part.vetting.would_reach(state, s)
    }
    assert max(means, key=means.get) == LIFT and means[LIFT] > 0
    # The shared lookup gives the same sequences and means, in one query.
    seqs, mean = known_sequence_means(learner.model, learner.space, state, learner.positives)
    assert dict(zip(seqs, mean.tolist(), strict=True)) == pytest.approx(known_at(learner, state))


def test_only_a_sequence_that_ever_succeeded_is_asked_about(env):
    # One edit from the push, "grasp:start_0 grasp:target_0 retract:rest" is
    # made of proven primitives too, and the model may rate it well; but it
    # never succeeded anywhere, and the teacher would reject it.
    learner, part = tabletop_learner(env, shown_at(env, [(1, PUSH), (2, PUSH)]), proven=1)
    state = learner.features(env.reset(seed=7)[0])
    odd = ActionSequence.parse("grasp:start_0 grasp:target_0 retract:rest")
    assert part.vetting.would_reach(state, odd)
    assert part.proposal(state, PUSH) == PUSH  # the only sequence it knows would not reach
    for seed in (3, 7, 11):
        s = learner.features(env.reset(seed=seed)[0])
        assert part.proposal(s, PUSH) in known_at(learner, s)


def test_broad_reach_keeps_the_proposal_when_nothing_would_carry(env):
    # With proof out of reach (proven=100) no sequence would reach: the push stays.
    learner, part = tabletop_learner(env, shown_at(env, [(1, LIFT), (2, PUSH)]), proven=100)
    state = learner.features(env.reset(seed=7)[0])
    assert part.proposal(state, PUSH) == PUSH
    # Nor when the only one that would carry failed in this class.
    episodes = [*shown_at(env, [(1, LIFT), (2, PUSH)])]
    obs, _ = env.reset(seed=7)
    episodes.append(record(3, LIFT, "act", success=False, state=tuple(float(v) for v in obs)))
    learner, part = tabletop_learner(env, episodes, proven=1)
    state = learner.features(obs)
    assert not part.vetting.would_reach(state, LIFT)
    assert part.proposal(state, PUSH) == PUSH


def test_broad_reach_keeps_the_proposal_when_none_is_predicted_to_succeed(env):
    from botorch.utils.testing import MockModel, MockPosterior

    episodes = shown_at(env, [(1, LIFT), (2, STORE), (3, PUSH)])
    learner, part = tabletop_learner(env, episodes, proven=1)
    state = learner.features(env.reset(seed=7)[0])
    known = list(known_at(learner, state))
    carrying = [s for s in known if part.vetting.would_reach(state, s)]
    assert known == [LIFT, STORE, PUSH] and carrying == [LIFT, STORE]
    real = learner.model

    def means(*values):
        mean = torch.tensor(values, dtype=torch.float64).reshape(-1, 1, 1)
        mock = MockModel(MockPosterior(mean=mean, variance=torch.ones_like(mean)))
        mock.success_gp = real.success_gp  # the known successes, which the part reads too
        learner.model = mock

    for value, expected in ((0.0, PUSH), (-0.5, PUSH), (1e-9, LIFT)):
        # The same mean for every known sequence: at or below zero, nothing is
        # predicted to succeed; above it, the first of the ties.
        means(value, value, value)
        assert part.proposal(state, PUSH) == expected, value
    # Unequal means: the highest of those that would carry wins; the push,
    # rated higher still, would not carry.
    means(0.2, 0.7, 5.0)
    assert part.proposal(state, PUSH) == STORE
