"""The baselines of ``ilrl.baselines`` on the real env with the real scripted teacher."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import gymnasium as gym
import pytest
import torch

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

import ilrl.tasks.tabletop  # noqa: F401  (registers the envs)
from ilrl import baselines
from ilrl.acquisition import neighborhood_inputs
from ilrl.baselines import LEARNERS, AlwaysDemo, Confidence, PureRL, make_policy
from ilrl.experiments import RunError, default_config, run_experiment
from ilrl.experiments.run import make_env, make_learner
from ilrl.learner import Eq4Policy, LearnerSettings
from ilrl.store import STORE_FILENAME, ExperienceStore
from ilrl.tasks.tabletop import PrimitiveLibrary, ScriptedTeacher

SINGLE = "ilrl/TabletopSingleBox-v0"
STACK = "ilrl/TabletopStack-v0"


@pytest.fixture(scope="module")
def library():
    return PrimitiveLibrary.default()


class CountingTeacher:
    """The real scripted teacher, counting what it is asked."""

    def __init__(self, library, seed):
        self.inner = ScriptedTeacher(library, seed=seed)
        self.judged = 0
        self.demonstrated = 0

    @property
    def n_demonstrations(self):
        return self.inner.n_demonstrations

    @n_demonstrations.setter
    def n_demonstrations(self, value):
        self.inner.n_demonstrations = value

    def judge(self, env, sequence):
        self.judged += 1
        return self.inner.judge(env, sequence)

    def demonstrate(self, env):
        self.demonstrated += 1
        return self.inner.demonstrate(env)


def make(name, library, seed=0, env_id=SINGLE, **options):
    env = gym.make(env_id)
    teacher = CountingTeacher(library, seed)
    return baselines.make_learner(name, env, teacher, library, options=options, seed=seed)


def strip_time(ep):
    return (ep.episode, ep.state, ep.decision, ep.approved, ep.proposal, ep.executed, ep.reward,
            ep.success, ep.metrics, ep.decision_score)  # fmt: skip


def run(learner, n):
    return [outcome.episode for outcome in learner.run(n)]


def test_always_demo_asks_for_a_demonstration_in_every_episode(library):
    learner = make("always-demo", library)
    eps = run(learner, 4)
    assert [e.outcome for e in eps] == ["demonstration"] * 4
    assert all(e.proposal is None for e in eps)
    assert learner.teacher.demonstrated == 4 and learner.teacher.judged == 0
    assert learner.model.num_train == 4  # every executed demonstration is recorded
    assert all(e.success for e in eps)


def test_pure_rl_never_asks_after_the_first_episode(library):
    learner = make("pure-rl", library, seed=1, env_id=STACK)
    eps = run(learner, 8)
    assert eps[0].outcome == "demonstration"
    assert [e.outcome for e in eps[1:]] == ["autonomous"] * 7
    assert learner.teacher.demonstrated == 1 and learner.teacher.judged == 0
    assert all(e.decision_score is not None for e in eps[1:])


def test_pure_rl_executes_the_expected_improvement_argmax(library):
    learner = make("pure-rl", library, seed=2)
    first = run(learner, 1)
    # A fresh learner at episode 2's state: its choice maximises plain EI over
    # the one-edit neighbourhood of the eq. (4) example.
    check = make("pure-rl", library, seed=2)
    check.replay(first)
    obs, _ = check.env.reset(seed=_env_seed(2, 2))
    state = check.features(obs)
    a_hat = check.decide(state).example_sequence
    X = neighborhood_inputs(check.space, state, a_hat)
    with torch.no_grad():
        post = check.model.posterior(X)
    mu, sigma = post.mean.reshape(-1), post.variance.sqrt().reshape(-1)
    z = (mu - mu[0]) / sigma  # best_f: the predicted value of a_hat (the first candidate)
    normal = torch.distributions.Normal(0.0, 1.0)
    ei = sigma * (normal.log_prob(z).exp() + z * normal.cdf(z))
    expected = check.space.decode(X[int(ei.argmax()), 0, state.shape[0] :])[0]
    assert len(torch.nonzero(ei == ei.max())) == 1  # no tie to break
    second = run(learner, 1)[0]
    assert second.outcome == "autonomous" and second.executed == expected


def _env_seed(seed, episode):
    from ilrl.seeding import int_seed

    return int_seed(seed, episode, "env")


def test_confidence_never_proposes(library):
    # A threshold above any posterior deviation: it acts whenever it knows a good sequence.
    bold = make("confidence", library, seed=3, max_std=10.0)
    eps = run(bold, 5)
    assert eps[0].outcome == "demonstration"
    assert [e.outcome for e in eps[1:]] == ["autonomous"] * 4
    assert bold.teacher.judged == 0
    # Below any deviation: it asks for a demonstration every time, never proposing.
    shy = make("confidence", library, seed=3, max_std=1e-9)
    eps = run(shy, 4)
    assert [e.outcome for e in eps] == ["demonstration"] * 4
    assert shy.teacher.judged == 0 and all(e.proposal is None for e in eps)
    # The recorded score is the deviation that was compared with the threshold.
    assert all(e.decision_score > 1e-9 for e in eps[1:])


def test_confidence_acts_exactly_when_the_deviation_is_below_the_threshold(library):
    learner = make("confidence", library, seed=4, env_id=STACK)
    eps = run(learner, 10)
    assert learner.teacher.judged == 0
    for e in eps[1:]:
        assert e.outcome in ("autonomous", "demonstration")
        assert (e.outcome == "autonomous") == (e.decision_score < Confidence().max_std)


def test_confidence_settings_are_checked():
    with pytest.raises(ValueError, match="max_std must be a positive"):
        Confidence(max_std=0.0)
    assert make_policy("confidence", max_std=0.3) == Confidence(max_std=0.3)


@pytest.mark.parametrize("name", ["pure-rl", "confidence"])
def test_baselines_are_deterministic_and_replay_exactly(library, name):
    options = {"max_std": 0.9} if name == "confidence" else {}
    full = run(make(name, library, seed=5, env_id=STACK, **options), 8)
    again = run(make(name, library, seed=5, env_id=STACK, **options), 8)
    assert [strip_time(e) for e in full] == [strip_time(e) for e in again]
    resumed = make(name, library, seed=5, env_id=STACK, **options)
    resumed.replay(full[:4])
    assert [strip_time(e) for e in run(resumed, 4)] == [strip_time(e) for e in full[4:]]


def test_learner_names(library):
    assert set(LEARNERS) == {"ilrl", "paper", "always-demo", "pure-rl", "confidence"}
    from ilrl.cli import _LEARNERS

    assert tuple(LEARNERS) == _LEARNERS
    with pytest.raises(ValueError, match="unknown learner 'greedy'; choose one of ilrl"):
        make_policy("greedy")
    config = default_config("single-box")
    env = make_env(config)
    try:
        teacher = ScriptedTeacher(library, seed=0)
        policies = {"ilrl": Eq4Policy, "always-demo": AlwaysDemo, "pure-rl": PureRL}
        policies |= {"confidence": Confidence, "paper": Eq4Policy}
        settings = {"ilrl": LearnerSettings(), "paper": LearnerSettings.paper()}
        for name in LEARNERS:
            learner = make_learner(env, teacher, library, config, 0, learner=name)
            assert type(learner.policy) is policies[name]
            expected = settings.get(name, LearnerSettings().without_extensions())
            assert learner.settings == expected
            assert learner.parts == [] or name == "ilrl"
        assert type(make_learner(env, teacher, library, config, 0).policy) is Eq4Policy
        with pytest.raises(RunError, match="unknown learner"):
            make_learner(env, teacher, library, config, 0, learner="greedy")
    finally:
        env.close()


# ------------------------------------------------------- through ilrl run
def rows_without_time(path: Path):
    with path.open(newline="") as f:
        return [{k: v for k, v in r.items() if k != "time_s"} for r in csv.DictReader(f)]


def test_a_baseline_run_resumes_bit_identically(tmp_path: Path):
    kw = dict(seed=6, learner="pure-rl", figures=False)
    run_experiment("stack", tmp_path / "full", episodes=6, **kw)
    run_experiment("stack", tmp_path / "part", episodes=3, **kw)
    result = run_experiment("stack", tmp_path / "part", episodes=6, resume=True, **kw)
    assert result.resumed_at == 4 and result.episodes_run == 3
    assert rows_without_time(tmp_path / "part" / "episodes.csv") == rows_without_time(
        tmp_path / "full" / "episodes.csv"
    )
    summary = json.loads((tmp_path / "part" / "summary.json").read_text())
    assert summary["learner"] == "pure-rl" and summary["demonstrations"] == 1
    assert summary["config"] == default_config("stack").to_dict()
    with ExperienceStore.open(tmp_path / "part" / STORE_FILENAME, read_only=True) as store:
        assert store.meta.config["learner_name"] == "pure-rl"
    # The learner is part of the run: resuming it as another is refused.
    with pytest.raises(RunError, match="learner: stored 'pure-rl', requested 'ilrl'"):
        run_experiment("stack", tmp_path / "part", seed=6, episodes=8, resume=True)


def test_a_store_without_a_learner_holds_an_ilrl_run(tmp_path: Path):
    config = default_config("single-box")
    ExperienceStore.create(
        tmp_path / STORE_FILENAME,
        experiment="single-box",
        seed=0,
        config={**config.to_dict(), "teacher_kind": "scripted"},
    ).close()
    with pytest.raises(RunError, match="learner: stored 'ilrl', requested 'always-demo'"):
        run_experiment("single-box", tmp_path, episodes=1, resume=True, learner="always-demo")
    result = run_experiment("single-box", tmp_path, episodes=1, resume=True, figures=False)
    assert result.episodes_run == 1 and result.summary["learner"] == "ilrl"


def test_a_baselines_own_settings_are_stored_and_checked_on_resume(tmp_path: Path):
    from ilrl.baselines import learner_options

    assert learner_options("confidence") == {"max_std": Confidence().max_std}
    assert learner_options("ilrl") == {} == learner_options("pure-rl")
    out = tmp_path / "c"
    result = run_experiment("single-box", out, episodes=1, learner="confidence", figures=False)
    assert result.summary["learner_options"] == learner_options("confidence")
    with ExperienceStore.open(out / STORE_FILENAME, read_only=True) as store:
        assert store.meta.config["learner_options"] == learner_options("confidence")
    # A run stored with another max_std (an older default) is not resumed with this one.
    config = default_config("single-box")
    ExperienceStore.create(
        tmp_path / "old" / STORE_FILENAME,
        experiment="single-box",
        seed=0,
        config={
            **config.to_dict(),
            "teacher_kind": "scripted",
            "learner_name": "confidence",
            "learner_options": {"max_std": 0.5},
        },
    ).close()
    with pytest.raises(RunError, match=r"learner_options\.max_std: stored 0\.5, requested 0\.2"):
        run_experiment(
            "single-box", tmp_path / "old", episodes=1, resume=True, learner="confidence"
        )
