from __future__ import annotations

import dataclasses

import gymnasium as gym
import pytest
import torch

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

import ilrl.tasks.tabletop  # noqa: F401  (registers the envs)
from ilrl.extensions import BroadReachSettings, SafeSetSettings
from ilrl.learner import InteractiveLearner, LearnerSettings
from ilrl.records import Episode
from ilrl.tasks.tabletop import PrimitiveLibrary, ScriptedTeacher
from ilrl.tasks.tabletop.vocabulary import action_space


@pytest.fixture(scope="module")
def library():
    return PrimitiveLibrary.default()


def make(library, seed=0, env_id="ilrl/TabletopSingleBox-v0", act_confidence=None, **fields):
    """A learner of the paper's method with ``fields`` changed (``act_confidence``: a safe set)."""
    env = gym.make(env_id)
    teacher = ScriptedTeacher(library, seed=seed)
    if act_confidence is not None:
        fields["safe_set"] = SafeSetSettings(act_confidence)
    settings = dataclasses.replace(LearnerSettings.paper(), **fields)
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
    learner = make(library, seed=2, theta=10.0, act_confidence=1e6)
    eps = episodes_of(learner, 6)
    assert all(e.decision != "act" for e in eps)
    # Without the net the same (huge) theta acts alone after the first episode.
    free = episodes_of(make(library, seed=2, theta=10.0), 6)
    assert all(e.decision == "act" for e in free[1:])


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


def test_the_recommended_settings_are_the_default_and_name_no_feature():
    from ilrl.experiments.config import LearnerConfig

    s = LearnerSettings()
    assert s == LearnerConfig().settings()
    assert s.state_scale == 0.5 and s.alpha == 0.25 and s.weighting == "precision"
    assert s.safe_set == SafeSetSettings(confidence=2.0)
    assert s.broad_reach == BroadReachSettings(
        scale=0.1, vetting=1, strict_confidence=5.0, proven=10
    )
    # No setting holds a feature index or a per-feature tuple.
    values = [getattr(s, f.name) for f in dataclasses.fields(s)]
    values += [getattr(s.broad_reach, f.name) for f in dataclasses.fields(s.broad_reach)]
    assert not any(isinstance(v, (tuple, list)) for v in values)
    off = LearnerConfig(safe_set={"enabled": False}, broad_reach={"enabled": False})
    assert off.settings().safe_set is None and off.settings().broad_reach is None
    assert LearnerConfig(broad_reach={"enabled": False}).settings().broad_reach is None
    paper = LearnerSettings.paper()
    assert paper.state_scale is None and paper.safe_set is None and paper.broad_reach is None
    assert (paper.alpha, paper.failure_lengthscale, paper.weighting) == (1.0, 0.055, "reduction")


def test_the_learner_reads_the_layout_and_scales_the_continuous_group(library):
    env = gym.make("ilrl/TabletopStack-v0")
    learner = InteractiveLearner(env, ScriptedTeacher(library), library)
    assert learner.layout is env.unwrapped.state_layout
    obs = [0.2, 0.4, 0.6, 0.8, 0.5, 1.0]
    expected = torch.tensor([0.1, 0.2, 0.3, 0.4, 0.5, 1.0], dtype=torch.float64)
    assert torch.equal(learner.features(obs), expected)
    # The reach model squeezes the continuous group to 0.1 / 0.5 of the model's scale.
    reach = learner.parts[1]
    assert torch.allclose(reach.factor, torch.tensor([0.2] * 4 + [1.0, 1.0], dtype=torch.float64))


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


def tabletop_learner(library, broad_reach=True, **reach):
    """The recommended learner on the single-box table, with broad reach's ``reach`` settings."""
    from ilrl.experiments.config import LearnerConfig

    table = LearnerConfig(broad_reach={"enabled": broad_reach, **reach})
    settings = table.settings()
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


def reach_part(learner):
    (part,) = [p for p in learner.parts if p.name == "broad_reach"]
    return part


def vetting_of(learner):
    return reach_part(learner).vetting


def test_a_vetted_sequence_reaches_states_its_local_evidence_does_not(library):
    from ilrl.actions import ActionSequence

    far = torch.tensor([0.6, 0.95, 0.05, 0.05, 0.0, 0.0], dtype=torch.float64)
    lift = ActionSequence.parse(LIFT)
    local = tabletop_learner(library, broad_reach=False)
    local.replay(HISTORY)
    assert local.choose_autonomously(local.features(far), lift) is None
    broad = tabletop_learner(library, vetting=3)
    broad.replay(HISTORY)
    state = broad.features(far)
    assert vetting_of(broad).reaches(state, lift)
    assert broad.choose_autonomously(state, lift) == lift
    # Whatever it may choose there is the lift: the push is blamed and needs local evidence.
    assert broad.plan(state).sequence == lift
    # Without the third vetted success the lift does not reach.
    short = tabletop_learner(library, vetting=3)
    short.replay(HISTORY[:3])
    assert short.choose_autonomously(short.features(far), lift) is None


def test_a_sequence_that_failed_in_the_class_needs_the_stricter_bound(library):
    from ilrl.actions import ActionSequence

    here = (0.1, 0.1, 0.3, 0.1)
    two = (0.5, 0.0)  # two boxes, the base highlighted

    def at(n, xy, executed, decision="autonomous", proposal=None, reward=0.8, cls=two):
        ep = crafted(n, xy, executed, decision, proposal, reward)
        return dataclasses.replace(ep, state=(*xy, *cls))

    # In the one-box class the lift was shown where the push was rejected: its
    # steps are cleared. In the two-box class it failed the first time it was
    # tried (so nothing is blamed), then worked here four times.
    history = [
        at(1, (0.2, 0.2, 0.4, 0.2), PUSH, "demonstration", reward=0.9, cls=(0.0, 0.0)),
        at(2, (0.1, 0.5, 0.9, 0.5), LIFT, "demonstration", proposal=PUSH, cls=(0.0, 0.0)),
        at(3, (0.9, 0.9, 0.1, 0.1), LIFT, reward=-1.0),
    ]
    history += [at(n, here, LIFT) for n in range(4, 8)]
    lift = ActionSequence.parse(LIFT)
    obs = torch.tensor([*here, *two], dtype=torch.float64)
    for confidence, expected in ((2.0, lift), (1e6, None)):
        learner = tabletop_learner(library, strict_confidence=confidence)
        learner.replay(history)
        vetting = vetting_of(learner)
        assert {"grasp:start_0", "displace:target_0", "retract:rest"} <= vetting.cleared
        assert vetting.blamed == {"push:target_0"}
        assert vetting.is_tainted(learner.features(obs), lift)
        assert learner.choose_autonomously(learner.features(obs), lift) == expected


def test_replay_rebuilds_the_vetting_of_an_uninterrupted_run(library):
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
    names = ("vetted", "successes", "tainted", "blamed", "exonerated", "cleared")
    names += ("step_successes", "primitive_successes")
    for name in names:
        assert getattr(vetting_of(resumed), name) == getattr(vetting_of(full_learner), name)
    assert torch.equal(
        reach_part(resumed).model.train_inputs[0], reach_part(full_learner).model.train_inputs[0]
    )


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
        (dict(safe_set=None), "needs safe_set"),
        (dict(state_scale=None), "needs state_scale"),
        (dict(safe_set=SafeSetSettings(6.0)), "can only tighten"),
        (dict(theta=0.0), "theta must be > 0"),
        (dict(alpha=float("nan")), "alpha must be a finite number"),
        (dict(weighting="mean"), "weighting must be one of"),
        (dict(broad_reach=None, safe_set="yes"), "safe_set must be SafeSetSettings"),
    ],
)
def test_settings_that_would_do_nothing_or_harm_are_refused(fields, message):
    with pytest.raises(ValueError, match=message):
        LearnerSettings(**fields)


@pytest.mark.parametrize(
    "fields, message",
    [
        (dict(vetting=0), "vetting must be an integer >= 1"),
        (dict(vetting=2.5), "vetting must be an integer"),
        (dict(proven=True), "proven must be an integer"),
        (dict(scale=0.0), "scale must be a number > 0"),
    ],
)
def test_broad_reach_settings_are_checked(fields, message):
    with pytest.raises(ValueError, match=message):
        BroadReachSettings(**fields)


def test_the_baselines_run_without_ilrls_parts(library):
    from ilrl.baselines import Confidence, PureRL, make_learner

    env = gym.make("ilrl/TabletopSingleBox-v0")
    teacher = ScriptedTeacher(library)
    pure = make_learner("pure-rl", env, teacher, library)
    assert isinstance(pure.policy, PureRL) and pure.parts == []
    assert pure.settings == LearnerSettings().without_extensions()
    confident = make_learner("confidence", env, teacher, library, options={"max_std": 0.3})
    assert confident.parts == [] and confident.policy == Confidence(max_std=0.3)
    assert [p.name for p in make_learner("ilrl", env, teacher, library).parts] == [
        "safe_set",
        "broad_reach",
    ]
    with pytest.raises(ValueError, match="has no option 'max_sd'"):
        make_learner("confidence", env, teacher, library, options={"max_sd": 0.3})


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
    assert not vetting_of(learner).reaches(learner.features(far), lift)
    learner.replay(PROVEN[9:])
    state = learner.features(far)
    assert vetting_of(learner).is_proven("displace") and vetting_of(learner).reaches(state, lift)
    assert learner.choose_autonomously(state, lift) == lift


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
    narrow = tabletop_learner(library, broad_reach=False)
    narrow.replay(PROVEN)
    assert narrow.choose_autonomously(narrow.features(far), start) is None


def learner_neighbours(sequence):

    return set(action_space().neighbors(sequence))


def test_the_reach_model_learns_from_successes_alone(library):
    # HISTORY holds a rejected push (-1) among four executed successes.
    only = tabletop_learner(library)
    only.replay(HISTORY)
    assert only.model.num_train == 5 and reach_part(only).model.num_train == 4
    assert bool((reach_part(only).model.train_targets > 0).all())


def test_a_sequence_with_a_blamed_step_is_not_run_alone_in_any_class(library):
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
    # However close and many its own successes here, and however lenient the
    # bound: nothing says that a failure of the push would be harmless.
    for confidence in (2.0, 1e6):
        learner = tabletop_learner(library, strict_confidence=confidence)
        learner.replay(history)
        assert vetting_of(learner).blamed == {"push:target_0"}
        assert vetting_of(learner).harmless == set()
        assert not vetting_of(learner).is_tainted(learner.features(obs), push)
        assert learner.choose_autonomously(learner.features(obs), push) is None
    # Without broad reach (no vetting) the same push is admitted: the safe set alone allows it.
    plain = tabletop_learner(library, broad_reach=False)
    plain.replay(history)
    assert plain.choose_autonomously(plain.features(obs), push) == push
    # The lift, one edit from the push, its steps cleared by the rejection, keeps
    # the plain bound: with its own successes here it is chosen.
    lifted = tabletop_learner(library)
    lifted.replay(history + [at(n, here, LIFT, reward=0.85) for n in range(8, 13)])
    assert lifted.choose_autonomously(lifted.features(obs), push) == lift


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
