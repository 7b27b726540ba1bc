from __future__ import annotations

import gymnasium as gym
import pytest
import torch

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

import ilrl.tasks.tabletop  # noqa: F401  (registers the envs)
from ilrl.extensions import EvidenceSettings
from ilrl.learner import InteractiveLearner, LearnerSettings
from ilrl.records import Episode
from ilrl.tasks.tabletop import PrimitiveLibrary, ScriptedTeacher
from ilrl.tasks.tabletop.vocabulary import action_space


@pytest.fixture(scope="module")
def library():
    return PrimitiveLibrary.default()


def make(library, seed=0, env_id="ilrl/TabletopSingleBox-v0", act_confidence=None, **fields):
    """A learner of the paper's method with ``fields`` changed (``act_confidence``: the
    evidence part with that ``kappa``)."""
    env = gym.make(env_id)
    teacher = ScriptedTeacher(library, seed=seed)
    if act_confidence is not None:
        fields["evidence"] = EvidenceSettings(confidence=act_confidence)
    settings = LearnerSettings(**{**LearnerSettings.paper().model_dump(), **fields})
    return InteractiveLearner(env, teacher, library, settings, seed=seed)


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
        ep.approved,
        ep.metrics,
        ep.decision_score,
    )


def test_first_episode_asks_for_a_demonstration(library):
    learner = make(library)
    outcome = learner.run_episode()
    ep = outcome.episode
    assert ep.decision == "demonstrate" and ep.proposal is None and ep.decision_score is None
    assert ep.approved is None and ep.outcome == "demonstration"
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
        assert e.decision in ("act", "propose", "demonstrate")
        if e.outcome == "proposal_accepted":
            assert e.proposal == e.executed
        if e.decision == "act":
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
    assert resumed.teacher.n_demonstrations == sum(e.demonstrated for e in full[:5])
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
    learner = make(library, seed=2, theta=10.0, act_confidence=100.0)
    eps = episodes_of(learner, 6)
    assert all(e.decision != "act" for e in eps)
    # Without the net the same (huge) theta acts alone after the first episode.
    free = episodes_of(make(library, seed=2, theta=10.0), 6)
    assert all(e.decision == "act" for e in free[1:])


def test_the_evidence_part_admits_only_confident_candidates(library):
    # After a few episodes, every candidate the search may execute has a positive
    # lower confidence bound: its outcome's if it was tried in the task class, else
    # the value's; with an absurd kappa none has, and the learner proposes its best
    # known sequence (a known positive one) instead.
    learner = make(library, seed=3, theta=10.0, act_confidence=2.0)
    episodes_of(learner, 5)
    d = learner.state_dim
    # A state the learner has succeeded in: there its own sequence is confidently good.
    state = learner.positives[-1, :d].clone()
    start = learner.decide(state).example_sequence
    choice = learner.choose_autonomously(state, start)
    assert choice is not None
    x = learner._input(state, choice).reshape(1, -1)
    (part,) = learner.parts
    if part.model.fit_of(x[0]) is not None:
        assert float(part.model.lower_bound(x, 2.0)[0]) > 0
    else:
        post = learner.model.posterior(x.unsqueeze(0))
        assert float(post.mean) - 2.0 * float(post.variance.sqrt()) > 0
    strict = make(library, seed=3, theta=10.0, act_confidence=100.0)
    episodes_of(strict, 5)
    assert strict.choose_autonomously(state, start) is None
    plan = strict.plan(state)
    assert plan.kind == "propose"
    known = set(strict.space.decode(strict.positives[:, d:]))
    assert plan.sequence in known


def test_the_recommended_settings_are_the_default_and_name_no_feature():
    from ilrl.experiments.config import LearnerConfig

    s = LearnerSettings()
    assert s == LearnerConfig().settings()
    assert s.state_scale == 0.5 and s.alpha == 0.25 and s.weighting == "precision"
    assert s.evidence == EvidenceSettings(confidence=2.0, lengthscale=0.25)
    # No setting holds a feature index or a per-feature tuple.
    values = [getattr(s, name) for name in type(s).model_fields]
    values += [getattr(s.evidence, name) for name in type(s.evidence).model_fields]
    assert not any(isinstance(v, (tuple, list)) for v in values)
    off = LearnerConfig(evidence={"enabled": False})
    assert off.settings().evidence is None
    assert off.settings() == s.without_extensions()
    paper = LearnerSettings.paper()
    assert paper.state_scale is None and paper.evidence is None
    assert (paper.alpha, paper.failure_lengthscale, paper.weighting) == (1.0, 0.055, "reduction")


def test_the_learner_reads_the_layout_and_scales_the_continuous_group(library):
    env = gym.make("ilrl/TabletopStack-v0")
    learner = InteractiveLearner(env, ScriptedTeacher(library), library)
    assert learner.layout is env.unwrapped.state_layout
    obs = [0.2, 0.4, 0.6, 0.8, 0.5, 1.0]
    expected = torch.tensor([0.1, 0.2, 0.3, 0.4, 0.5, 1.0], dtype=torch.float64)
    assert torch.equal(learner.features(obs), expected)
    # The evidence part models the continuous group per task class (the context group).
    (part,) = learner.parts
    assert part.model.continuous.tolist() == [0, 1, 2, 3]
    assert part.model.context.tolist() == [4, 5]


def test_a_plan_names_a_known_kind_and_carries_its_sequence():
    from ilrl.actions import ActionSequence
    from ilrl.learner import Plan

    seq = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")
    assert Plan("act", seq).sequence == seq and Plan("demonstrate").sequence is None
    with pytest.raises(ValueError, match="kind must be 'act', 'propose' or 'demonstrate'"):
        Plan("explore", seq)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="a plan to propose needs a sequence"):
        Plan("propose")


# ---------------------------------------------------------- the evidence part (ours)
LIFT = "grasp:start_0 displace:target_0 retract:rest"
PUSH = "grasp:start_0 push:target_0 retract:rest"


def crafted(n, xy, executed, decision="autonomous", proposal=None, reward=0.8):
    from ilrl.actions import ActionSequence

    if decision == "demonstration" and proposal is not None:
        decision = "proposal_rejected"  # shown after the teacher rejected the proposal
    kind, approved = {
        "autonomous": ("act", None),
        "proposal_accepted": ("propose", True),
        "proposal_rejected": ("propose", False),
        "demonstration": ("demonstrate", None),
    }[decision]
    return Episode(
        episode=n,
        state=(*xy, 0.0, 0.0),
        decision=kind,
        approved=approved,
        proposal=None if proposal is None else ActionSequence.parse(proposal),
        executed=ActionSequence.parse(executed),
        reward=reward,
        success=reward > 0,
        decision_score=None,
        time_s=0.0,
        metrics={"collision": reward < 0, "work": 0.2},
    )


def tabletop_learner(library, evidence=True, **fields):
    """The recommended learner on the single-box table, with the evidence part's ``fields``."""
    from ilrl.experiments.config import LearnerConfig

    table = LearnerConfig(evidence={"enabled": evidence, **fields})
    settings = table.settings()
    env = gym.make("ilrl/TabletopSingleBox-v0")
    return InteractiveLearner(env, ScriptedTeacher(library, seed=0), library, settings, seed=0)


def evidence_of(learner):
    (part,) = [p for p in learner.parts if p.name == "evidence"]
    return part


def test_replay_rebuilds_the_evidence_of_an_uninterrupted_run(library):
    from ilrl.experiments.config import LearnerConfig

    settings = LearnerConfig().settings()

    def build():
        env = gym.make("ilrl/TabletopStack-v0")
        return InteractiveLearner(env, ScriptedTeacher(library, seed=6), library, settings, seed=6)

    full_learner = build()
    full = episodes_of(full_learner, 10)
    resumed = build()
    resumed.replay(full[:6])
    rest = episodes_of(resumed, 4)
    assert [strip_time(e) for e in rest] == [strip_time(e) for e in full[6:]]
    a, b = evidence_of(resumed).model, evidence_of(full_learner).model
    assert a.groups() == b.groups() and a.groups()
    assert a.median == b.median
    X = full_learner.model.train_inputs[0]
    for x in X:
        ga, gb = a.group_of(x), b.group_of(x)
        assert (ga is None) == (gb is None)
        if ga is not None:
            assert torch.equal(ga.S, gb.S) and torch.equal(ga.y, gb.y)


def test_an_env_without_a_layout_gets_an_error_that_shows_how_to_declare_one(library):
    env = gym.make("ilrl/TabletopSingleBox-v0")
    del env.unwrapped.state_layout
    with pytest.raises(TypeError, match=r"declares no state_layout.*StateLayout\(continuous="):
        InteractiveLearner(env, ScriptedTeacher(library), library)
    # The paper's method as written needs none.
    InteractiveLearner(env, ScriptedTeacher(library), library, LearnerSettings.paper())


def test_a_layout_that_does_not_fit_the_observation_is_refused(library):
    from ilrl.tasks import StateLayout

    env = gym.make("ilrl/TabletopSingleBox-v0")
    env.unwrapped.state_layout = StateLayout(continuous=(0, 1), context=(2,))
    with pytest.raises(ValueError, match="describes 3 features but the env's observation has 6"):
        InteractiveLearner(env, ScriptedTeacher(library), library)


@pytest.mark.parametrize(
    "fields, message",
    [
        (dict(theta=0.0), "theta"),
        (dict(alpha=float("nan")), "alpha"),
        (dict(weighting="mean"), "weighting"),
        (dict(evidence="yes"), "evidence"),
        (dict(evidence=EvidenceSettings(), model_kwargs={}), "model_kwargs"),
    ],
)
def test_settings_that_would_do_nothing_or_harm_are_refused(fields, message):
    with pytest.raises(ValueError, match=message):
        LearnerSettings(**fields)


def test_the_baselines_run_without_ilrls_parts(library):
    from ilrl.baselines import Confidence, PureRL, make_learner

    env = gym.make("ilrl/TabletopSingleBox-v0")
    teacher = ScriptedTeacher(library)
    pure = make_learner("pure-rl", env, teacher, library)
    assert isinstance(pure.policy, PureRL) and pure.parts == []
    assert pure.settings == LearnerSettings().without_extensions()
    confident = make_learner("confidence", env, teacher, library, options={"max_std": 0.3})
    assert confident.parts == [] and confident.policy == Confidence(max_std=0.3)
    assert [p.name for p in make_learner("ilrl", env, teacher, library).parts] == ["evidence"]
    with pytest.raises(ValueError, match="has no option 'max_sd'"):
        make_learner("confidence", env, teacher, library, options={"max_sd": 0.3})


# Ten lifts shown or approved across the table: the lift worked all over its class.
PROVEN = [crafted(1, (0.1, 0.1, 0.9, 0.9), LIFT, "demonstration")] + [
    crafted(n, (0.08 * n, 0.9 - 0.07 * n, 0.5, 0.1 * n), LIFT, "proposal_accepted", proposal=LIFT)
    for n in range(2, 11)
]


def test_a_carrying_sequence_is_a_candidate_beyond_the_neighbourhood(library):
    from ilrl.actions import ActionSequence

    far = torch.tensor([0.95, 0.05, 0.05, 0.95, 0.0, 0.0], dtype=torch.float64)
    # Two edits from the lift: the one-edit neighbourhood does not hold it.
    start = ActionSequence.parse("grasp:start_0 push:store_a_0 push:store_b_0 retract:rest")
    lift = ActionSequence.parse(LIFT)
    assert lift not in learner_neighbours(start)
    wide = tabletop_learner(library)
    wide.replay(PROVEN)
    assert lift in evidence_of(wide).candidates(wide.features(far))
    assert wide.choose_autonomously(wide.features(far), start) == lift
    narrow = tabletop_learner(library, evidence=False)
    narrow.replay(PROVEN)
    assert narrow.choose_autonomously(narrow.features(far), start) != lift


def learner_neighbours(sequence):

    return set(action_space().neighbors(sequence))


# ------------------------------------------------ the paper's loop, written out
def paper_loop(library, seed, n, env_id):
    """The paper's method as an independent loop: eq. (4), then eq. (5) by BoTorch's class."""
    from ilrl.acquisition import ExpectedDeviation, optimize_neighborhood
    from ilrl.decision import decide
    from ilrl.models import MixtureQModel
    from ilrl.seeding import int_seed

    env = gym.make(env_id)
    teacher = ScriptedTeacher(library, seed=seed)
    space = env.unwrapped.action_sequence_space
    d = env.observation_space.shape[0]
    f64 = torch.float64
    empty = torch.empty(0, d + space.dim, dtype=f64)
    model = MixtureQModel(
        empty,
        empty[:, :1],
        state_dim=d,
        max_length=space.max_length,
        success_lengthscale=0.25,
        failure_lengthscale=0.055,
        weighting="reduction",
    )

    def add(state, seq, reward):
        x = torch.cat([state, space.encode(seq)[0]]).unsqueeze(0)
        model.add_observations(x, torch.tensor([[float(reward)]], dtype=f64))

    out = []
    for t in range(1, n + 1):
        obs, _ = env.reset(seed=int_seed(seed, t, "env"))
        state = torch.as_tensor(obs, dtype=f64)
        decision = decide(
            model, space, state, model.success_gp.train_X, theta=0.25, alpha=1.0, q_max=1.0
        )
        rejected = None
        if decision.kind == "act":
            start = decision.proposal
            with torch.no_grad():
                x = torch.cat([state, space.encode(start)[0]]).reshape(1, 1, -1)
                best_f = model.posterior(x).mean.reshape(())
            acq = ExpectedDeviation(model, best_f=best_f, q_max=torch.tensor(1.0, dtype=f64))
            seq, _ = optimize_neighborhood(acq, space, state, start)
            kind = "autonomous"
        elif decision.kind == "propose" and teacher.judge(env, decision.proposal):
            seq, kind = decision.proposal, "proposal_accepted"
        else:
            if decision.kind == "propose":
                rejected = decision.proposal
                add(state, rejected, -1.0)
            seq = library.segment(teacher.demonstrate(env).trajectory)
            kind = "demonstration" if rejected is None else "proposal_rejected"
        _, reward, _, _, _ = env.step(seq)
        add(state, seq, reward)
        out.append((t, kind, rejected, seq, float(reward)))
    return out


@pytest.mark.parametrize(
    "env_id, seed, n, kinds",
    [
        ("ilrl/TabletopSingleBox-v0", 0, 20, {"demonstration", "proposal_accepted"}),
        ("ilrl/TabletopStack-v0", 1, 12, {"demonstration", "proposal_accepted", "autonomous"}),
    ],
)
def test_with_no_parts_the_loop_is_the_papers_method(library, env_id, seed, n, kinds):
    learner = make(library, seed=seed, env_id=env_id)  # LearnerSettings.paper()
    assert learner.parts == []
    got = [
        (e.episode, e.outcome, e.rejected_proposal, e.executed, e.reward)
        for e in episodes_of(learner, n)
    ]
    assert got == paper_loop(library, seed, n, env_id)
    assert {row[1] for row in got} >= kinds  # the paths compared
