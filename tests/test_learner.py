from __future__ import annotations

import dataclasses

import gymnasium as gym
import pytest
import torch

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

import ilrl.envs  # noqa: F401  (registers the envs)
from ilrl.demonstrations import PrimitiveLibrary, ScriptedTeacher
from ilrl.learner import InteractiveLearner, LearnerSettings
from ilrl.store import Episode


@pytest.fixture(scope="module")
def library():
    return PrimitiveLibrary.default()


def make(library, seed=0, env_id="ilrl/TabletopSingleBox-v0", **settings):
    env = gym.make(env_id)
    teacher = ScriptedTeacher(library, seed=seed)
    return InteractiveLearner(env, teacher, library, LearnerSettings(**settings), seed=seed)


def episodes_of(learner, n):
    return [outcome.episode for outcome in learner.run(n)]


def strip_time(ep: Episode):
    return (
        ep.episode,
        ep.state,
        ep.decision,
        ep.proposal,
        ep.executed,
        ep.reward,
        ep.success,
        ep.collision,
        ep.work,
        ep.decision_score,
    )


def test_first_episode_asks_for_a_demonstration(library):
    learner = make(library)
    outcome = learner.run_episode()
    ep = outcome.episode
    assert ep.decision == "demonstration" and ep.proposal is None and ep.decision_score is None
    assert outcome.demonstration is not None
    assert outcome.demonstration.segmented == ep.executed
    # The demonstrated sequence was executed and recorded.
    assert learner.model.num_train == 1
    assert ep.success and ep.reward > 0


def test_records_every_execution_and_rejection(library):
    learner = make(library, env_id="ilrl/TabletopStack-v0")
    eps = episodes_of(learner, 12)
    assert [e.episode for e in eps] == list(range(1, 13))
    rejected = sum(e.rejected_proposal is not None for e in eps)
    assert learner.model.num_train == len(eps) + rejected
    Y = learner.model.train_targets
    assert (Y == -1.0).sum() >= rejected
    for e in eps:
        assert e.decision in ("autonomous", "proposal_accepted", "demonstration")
        if e.decision == "proposal_accepted":
            assert e.proposal == e.executed
        if e.decision == "autonomous":
            assert e.decision_score is not None and e.decision_score < learner.settings.theta
    assert set(learner.timings) == {"simulation", "model", "teacher"}


def test_same_seed_same_episodes(library):
    a = [strip_time(e) for e in episodes_of(make(library, seed=3), 6)]
    b = [strip_time(e) for e in episodes_of(make(library, seed=3), 6)]
    assert a == b


def test_replay_continues_like_an_uninterrupted_run(library):
    full = episodes_of(make(library, seed=5), 8)
    resumed = make(library, seed=5)
    resumed.replay(full[:5])
    assert resumed.next_episode == 6
    # The teacher's randomness is per demonstration; replay told it how many it gave.
    assert resumed.teacher.n_demonstrations == sum(e.decision == "demonstration" for e in full[:5])
    rest = episodes_of(resumed, 3)
    assert [strip_time(e) for e in rest] == [strip_time(e) for e in full[5:]]
    X_full = make(library, seed=5)
    X_full.replay(full)
    assert torch.equal(X_full.model.train_inputs[0], resumed.model.train_inputs[0])


def test_replay_refuses_gaps(library):
    eps = episodes_of(make(library, seed=1), 3)
    learner = make(library, seed=1)
    with pytest.raises(ValueError, match="consecutive"):
        learner.replay([eps[0], eps[2]])


def test_act_confidence_turns_unsure_choices_into_proposals(library):
    # With an absurd kappa no autonomous choice is confident enough: every episode
    # after the first demonstration goes to the teacher, and nothing collides.
    learner = make(library, seed=2, theta=10.0, act_confidence=1e6)
    eps = episodes_of(learner, 6)
    assert all(e.decision != "autonomous" for e in eps)
    # Without the net the same (huge) theta acts alone after the first episode.
    free = episodes_of(make(library, seed=2, theta=10.0), 6)
    assert all(e.decision == "autonomous" for e in free[1:])


def test_the_safe_set_keeps_only_confident_candidates(library):
    # After a few episodes, every candidate the search may execute has a positive
    # lower confidence bound; with an absurd kappa none has, and the learner
    # proposes its best known sequence (a known positive one) instead.
    learner = make(library, seed=3, theta=10.0, act_confidence=2.0)
    episodes_of(learner, 5)
    d = learner.state_dim
    # A state the learner has succeeded in: there its own sequence is confidently good.
    state = learner.positives[-1, :d].clone()
    start = learner.decide(state).example_sequence
    choice = learner.choose_autonomously(state, start)
    assert choice is not None
    post = learner.model.posterior(learner._input(state, choice).unsqueeze(0))
    assert float(post.mean) - 2.0 * float(post.variance.sqrt()) > 0
    strict = make(library, seed=3, theta=10.0, act_confidence=1e6)
    episodes_of(strict, 5)
    assert strict.choose_autonomously(state, start) is None
    plan = strict.plan(state)
    assert plan.kind == "propose"
    known = set(strict.space.decode(strict.positives[:, d:]))
    assert plan.sequence in known


def test_default_settings_of_the_experiments_are_the_tuned_ones():
    from ilrl.experiments.config import LearnerConfig

    s = LearnerSettings.tabletop()
    assert s == LearnerSettings.from_config(LearnerConfig())
    assert s.state_scale == (0.5, 0.5, 0.5, 0.5, 1.0, 1.0)
    assert s.act_confidence == 2.0 and s.weighting == "precision"
    assert s.reach_scale == s.decision_weights == (0.1, 0.1, 0.1, 0.1, 1.0, 1.0)
    assert s.reach_vetting == 1 and s.tainted_confidence == 5.0 and s.context_features == (4, 5)
    assert s.primitive_vetting == 10 and s.reach_candidates and s.reach_from_successes
    off = LearnerSettings.from_config(LearnerConfig(safe_exploration=False))
    assert off.act_confidence is None
    # Broad reach is a widening of the safe set: without the safe set there is none.
    assert off.reach_scale is None and off.decision_weights is None
    narrow = LearnerSettings.from_config(LearnerConfig(broad_reach=False))
    assert narrow.reach_scale is None and narrow.tainted_confidence is None


def test_a_plan_names_a_known_kind_and_carries_its_sequence():
    from ilrl.actions import ActionSequence
    from ilrl.learner import Plan

    seq = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")
    assert Plan("act", seq).sequence == seq and Plan("demonstrate").sequence is None
    with pytest.raises(ValueError, match="kind must be 'act', 'propose' or 'demonstrate'"):
        Plan("explore", seq)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="a plan to propose needs a sequence"):
        Plan("propose")


# ------------------------------------------------------------ broad reach (ours)
LIFT = "grasp:start_0 displace:target_0 retract:rest"
PUSH = "grasp:start_0 push:target_0 retract:rest"


def crafted(n, xy, executed, decision="autonomous", proposal=None, reward=0.8):
    from ilrl.actions import ActionSequence

    return Episode(
        episode=n,
        state=(*xy, 0.0, 0.0),
        decision=decision,
        proposal=None if proposal is None else ActionSequence.parse(proposal),
        executed=ActionSequence.parse(executed),
        reward=reward,
        success=reward > 0,
        collision=reward < 0,
        work=0.2,
        decision_score=None,
        time_s=0.0,
    )


def tabletop_learner(library, **config):
    from ilrl.experiments.config import LearnerConfig

    settings = LearnerSettings.from_config(LearnerConfig(**config))
    env = gym.make("ilrl/TabletopSingleBox-v0")
    return InteractiveLearner(env, ScriptedTeacher(library, seed=0), library, settings, seed=0)


# A push shown, then rejected where a lift was shown instead, and the lift approved
# twice more: three vetted lifts, an exonerated lift step, a blamed push step.
HISTORY = [
    crafted(1, (0.1, 0.1, 0.3, 0.1), PUSH, "demonstration", reward=0.9),
    crafted(2, (0.1, 0.5, 0.9, 0.5), LIFT, "demonstration", proposal=PUSH),
    crafted(3, (0.2, 0.8, 0.8, 0.3), LIFT, "proposal_accepted", proposal=LIFT),
    crafted(4, (0.9, 0.2, 0.1, 0.7), LIFT, "proposal_accepted", proposal=LIFT),
]


#: Broad reach as it was first: three vetted successes and an exonerated step.
FIRST_RULE = dict(
    reach_vetting=3, primitive_vetting=0, reach_candidates=False, reach_from_successes=False
)


def test_a_vetted_sequence_reaches_states_its_local_evidence_does_not(library):
    from ilrl.actions import ActionSequence

    far = torch.tensor([0.6, 0.95, 0.05, 0.05, 0.0, 0.0], dtype=torch.float64)
    lift = ActionSequence.parse(LIFT)
    local = tabletop_learner(library, broad_reach=False)
    local.replay(HISTORY)
    assert local.choose_autonomously(local.features(far), lift) is None
    broad = tabletop_learner(library, **FIRST_RULE)
    broad.replay(HISTORY)
    state = broad.features(far)
    assert broad.vetting.reaches(state, lift)
    assert broad.choose_autonomously(state, lift) == lift
    # Whatever it may choose there is the lift: the push is blamed and needs local evidence.
    assert broad.plan(state).sequence == lift
    # Without the third vetted success the lift does not reach either.
    short = tabletop_learner(library, **FIRST_RULE)
    short.replay(HISTORY[:3])
    assert short.choose_autonomously(short.features(far), lift) is None


def test_a_sequence_that_failed_in_the_class_needs_the_stricter_bound(library):
    from ilrl.actions import ActionSequence

    here = (0.1, 0.1, 0.3, 0.1)
    history = [crafted(1, here, PUSH, "demonstration", reward=0.9)]
    history += [crafted(n, here, PUSH, reward=0.9) for n in range(2, 6)]
    history.append(crafted(6, (0.1, 0.5, 0.9, 0.5), PUSH, reward=-1.0))  # a collision
    push = ActionSequence.parse(PUSH)
    state_obs = torch.tensor([*here, 0.0, 0.0], dtype=torch.float64)
    lenient = tabletop_learner(library, tainted_confidence=2.0)
    lenient.replay(history)
    assert lenient.choose_autonomously(lenient.features(state_obs), push) == push
    strict = tabletop_learner(library, tainted_confidence=1e6)
    strict.replay(history)
    assert strict.vetting.is_tainted(strict.features(state_obs), push)
    assert strict.choose_autonomously(strict.features(state_obs), push) is None


def test_replay_rebuilds_the_vetting_of_an_uninterrupted_run(library):
    from ilrl.experiments.config import LearnerConfig

    settings = LearnerSettings.from_config(LearnerConfig())

    def build():
        env = gym.make("ilrl/TabletopStack-v0")
        return InteractiveLearner(env, ScriptedTeacher(library, seed=6), library, settings, seed=6)

    full_learner = build()
    full = episodes_of(full_learner, 10)
    resumed = build()
    resumed.replay(full[:6])
    rest = episodes_of(resumed, 4)
    assert [strip_time(e) for e in rest] == [strip_time(e) for e in full[6:]]
    names = ("vetted", "successes", "tainted", "blamed", "exonerated", "cleared")
    names += ("step_successes", "primitive_successes")
    for name in names:
        assert getattr(resumed.vetting, name) == getattr(full_learner.vetting, name)
    assert torch.equal(
        resumed.reach_model.train_inputs[0], full_learner.reach_model.train_inputs[0]
    )


def test_reach_scale_must_match_the_state(library):
    env = gym.make("ilrl/TabletopSingleBox-v0")
    settings = LearnerSettings(reach_scale=(0.1, 0.1), act_confidence=2.0, context_features=(0,))
    with pytest.raises(ValueError, match="reach_scale has 2 factors"):
        InteractiveLearner(env, ScriptedTeacher(library), library, settings)
    wide = LearnerSettings(act_confidence=2.0, context_features=(4, 6))
    with pytest.raises(ValueError, match="beyond the state's 6"):
        InteractiveLearner(env, ScriptedTeacher(library), library, wide)


@pytest.mark.parametrize(
    "fields, message",
    [
        (dict(reach_scale=(0.1,) * 6, context_features=(4, 5)), "needs act_confidence"),
        (dict(reach_scale=(0.1,) * 6, act_confidence=2.0), "needs context_features"),
        (
            dict(reach_scale=(0.0,) * 6, act_confidence=2.0, context_features=(4,)),
            "reach_scale factors must be > 0",
        ),
        (dict(tainted_confidence=5.0), "it needs act_confidence"),
        (dict(tainted_confidence=1.0, act_confidence=2.0), "can only tighten"),
        (dict(reach_vetting=0), "reach_vetting must be an integer >= 1"),
        (dict(reach_vetting=2.5), "reach_vetting must be an integer"),
        (dict(primitive_vetting=10), "primitive_vetting is part of broad reach"),
        (dict(reach_candidates=True), "reach_candidates is part of broad reach"),
        (dict(reach_from_successes=True), "reach_from_successes is part of broad reach"),
        (
            dict(
                reach_scale=(0.1,) * 6,
                act_confidence=2.0,
                context_features=(4,),
                reach_candidates="no",
            ),
            "reach_candidates must be True or False",
        ),
        (
            dict(
                reach_scale=(0.1,) * 6,
                act_confidence=2.0,
                context_features=(4,),
                primitive_vetting=0,
            ),
            "primitive_vetting must be None or an integer >= 1",
        ),
        (dict(context_features=(-1,)), "context_features must be feature indices"),
    ],
)
def test_settings_that_would_do_nothing_or_harm_are_refused(fields, message):
    with pytest.raises(ValueError, match=message):
        LearnerSettings(**fields)


def test_the_baselines_drop_broad_reach(library):
    from ilrl.baselines import ConfidenceLearner, ConfidenceSettings, PureRLLearner
    from ilrl.experiments.config import LearnerConfig

    env = gym.make("ilrl/TabletopSingleBox-v0")
    teacher = ScriptedTeacher(library)
    settings = LearnerSettings.from_config(LearnerConfig())
    pure = PureRLLearner(env, teacher, library, settings)
    assert pure.reach_model is None and pure.settings.decision_weights is None
    assert pure.settings == LearnerSettings.from_config(LearnerConfig(broad_reach=False))
    confident = ConfidenceLearner(
        env, teacher, library, ConfidenceSettings.from_config(LearnerConfig(), max_std=0.3)
    )
    assert confident.reach_model is None and confident.settings.max_std == 0.3
    assert InteractiveLearner(env, teacher, library, settings).reach_model is not None


# Ten lifts shown or approved across the table: grasp, displace and retract are
# proven, and the lift is vetted in the class.
PROVEN = [crafted(1, (0.1, 0.1, 0.9, 0.9), LIFT, "demonstration")] + [
    crafted(n, (0.08 * n, 0.9 - 0.07 * n, 0.5, 0.1 * n), LIFT, "proposal_accepted", proposal=LIFT)
    for n in range(2, 11)
]


def test_a_sequence_of_proven_primitives_reaches_without_a_rejection(library):
    from ilrl.actions import ActionSequence

    far = torch.tensor([0.95, 0.05, 0.05, 0.95, 0.0, 0.0], dtype=torch.float64)
    lift = ActionSequence.parse(LIFT)
    learner = tabletop_learner(library)
    learner.replay(PROVEN[:9])
    assert not learner.vetting.reaches(learner.features(far), lift)
    learner.replay(PROVEN[9:])
    state = learner.features(far)
    assert learner.vetting.is_proven("displace") and learner.vetting.reaches(state, lift)
    assert learner.choose_autonomously(state, lift) == lift
    first = tabletop_learner(library, **FIRST_RULE)
    first.replay(PROVEN)
    assert first.choose_autonomously(first.features(far), lift) is None


def test_a_reaching_sequence_is_a_candidate_beyond_the_neighbourhood(library):
    from ilrl.actions import ActionSequence

    far = torch.tensor([0.95, 0.05, 0.05, 0.95, 0.0, 0.0], dtype=torch.float64)
    # Two edits from the lift: the one-edit neighbourhood does not hold it.
    start = ActionSequence.parse("grasp:start_0 push:store_a_0 push:store_b_0 retract:rest")
    lift = ActionSequence.parse(LIFT)
    assert lift not in learner_neighbours(start)
    wide = tabletop_learner(library)
    wide.replay(PROVEN)
    assert wide.choose_autonomously(wide.features(far), start) == lift
    narrow = tabletop_learner(library, reach_candidates=False)
    narrow.replay(PROVEN)
    assert narrow.choose_autonomously(narrow.features(far), start) is None


def learner_neighbours(sequence):
    from ilrl.actions import ActionSpace

    return set(ActionSpace.tabletop().neighbors(sequence))


def test_the_reach_model_learns_from_successes_alone(library):
    # HISTORY holds a rejected push (-1) among four executed successes.
    only = tabletop_learner(library)
    only.replay(HISTORY)
    assert only.model.num_train == 5 and only.reach_model.num_train == 4
    every = tabletop_learner(library, reach_from_successes=False)
    every.replay(HISTORY)
    assert every.reach_model.num_train == 5


def test_a_sequence_with_a_blamed_step_needs_the_stricter_bound_in_every_class(library):
    from ilrl.actions import ActionSequence

    here = (0.1, 0.1, 0.3, 0.1)
    two = (0.5, 0.0)  # two boxes, the base highlighted: a class of its own

    def at(n, xy, executed, decision="autonomous", proposal=None, reward=0.9, cls=two):
        ep = crafted(n, xy, executed, decision, proposal, reward)
        return dataclasses.replace(ep, state=(*xy, *cls))

    history = [at(1, here, PUSH, "demonstration")]
    history += [at(n, here, PUSH) for n in range(2, 6)]
    # In the one-box class the push worked, then was rejected for a lift.
    history += [
        at(6, (0.2, 0.2, 0.4, 0.2), PUSH, "demonstration", cls=(0.0, 0.0)),
        at(7, (0.1, 0.5, 0.9, 0.5), LIFT, "demonstration", proposal=PUSH, cls=(0.0, 0.0)),
    ]
    push, lift = ActionSequence.parse(PUSH), ActionSequence.parse(LIFT)
    obs = torch.tensor([*here, *two], dtype=torch.float64)
    strict = tabletop_learner(library, tainted_confidence=1e6)
    strict.replay(history)
    assert strict.vetting.blamed == {"push:target_0"}
    assert not strict.vetting.is_tainted(strict.features(obs), push)
    assert strict.choose_autonomously(strict.features(obs), push) is None
    first = tabletop_learner(library, tainted_confidence=1e6, **FIRST_RULE)
    first.replay(history)
    assert first.choose_autonomously(first.features(obs), push) == push
    # The lift, one edit from the push and with no blamed step, keeps the plain
    # bound: with its own successes here it is chosen.
    lifted = tabletop_learner(library, tainted_confidence=1e6)
    lifted.replay(history + [at(n, here, LIFT, reward=0.85) for n in range(8, 13)])
    assert lifted.choose_autonomously(lifted.features(obs), push) == lift
