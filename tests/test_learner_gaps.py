"""The learner where ilrl's own tasks and parts do not reach: what mutation testing found untested.

Each test pins one behaviour that the tabletop with ilrl's parts cannot tell
apart from a slightly wrong one: where time is charged, two parts' eq. (4)
weights together, observations that are not flat (or a space with one bound),
candidate codes on another device, a teacher's demonstration without ``exact``,
the episode a rejection question names, an env whose ``info`` says nothing of
success, and what an episode's outcome carries. The envs are the real
tabletop, seen through small Gymnasium wrappers; the teachers are the scripted
one with one method changed; the parts are :class:`LearnerPart` subclasses.
"""

from __future__ import annotations

import itertools
import time
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
import torch

from _numerics import EPS64, mean_rounding

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

from ilrl.acquisition import neighborhood_inputs
from ilrl.actions import ActionSequence
from ilrl.decision import DEMONSTRATE, PROPOSE
from ilrl.extensions import LearnerPart
from ilrl.learner import InteractiveLearner, LearnerSettings
from ilrl.records import metrics_from_info
from ilrl.seeding import int_seed
from ilrl.tasks.contract import ContractError
from ilrl.tasks.tabletop import PrimitiveLibrary, ScriptedTeacher
from ilrl.tasks.tabletop.plugin import EnvTable, make_env
from test_learner_planning import HISTORY, LIFT, PUSH, stored

SAID = ActionSequence.parse("grasp:start_0 push:store_a_0 retract:rest")
# Continuous features 0-3 (positions), context features 4-5 (n_boxes, box).
FACTORS = (0.5, 0.5, 0.5, 0.5, 1.0, 1.0)  # LearnerSettings().state_scale on the continuous


@pytest.fixture(scope="module")
def env():
    env = make_env(EnvTable(max_boxes=1), max_length=3)
    yield env
    env.close()


@pytest.fixture(scope="module")
def library():
    return PrimitiveLibrary.default()


def paper_learner(env, parts=(), **fields):
    """The paper's learner with ``parts`` and ``fields`` changed, after :data:`HISTORY`."""
    settings = LearnerSettings(**{**LearnerSettings.paper().model_dump(), **fields})
    learner = InteractiveLearner(env, None, None, settings, parts=list(parts))
    learner.replay(stored(env, HISTORY))
    return learner


# ------------------------------------------------------------------ timings
class Ledger(dict):
    """A timings dict that keeps every value written to it, key by key."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.writes: list[tuple[str, float]] = []

    def __setitem__(self, key, value):
        self.writes.append((key, value))
        super().__setitem__(key, value)


class AdmitNone(LearnerPart):
    """A candidate filter that lets the search execute nothing."""

    name = "admit_none"

    def admit(self, state, X, mean, variance, admitted):
        return torch.zeros_like(admitted)


def test_eq_4_charges_its_time_to_the_model(env):
    learner = paper_learner(env)
    state = learner.features(env.reset(seed=5)[0])
    learner.timings["model"] = 3.0
    t0 = time.perf_counter()
    learner.decide(state)
    window = time.perf_counter() - t0
    assert 0 < learner.timings["model"] - 3.0 <= window
    assert learner.timings["teacher"] == learner.timings["simulation"] == 0.0


def test_a_proposal_after_an_empty_search_charges_every_step_to_the_model(env):
    # Eq. (4) says act, the search admits nothing, and the learner looks up its best
    # known sequence: three computations, each charged to the model's time.
    learner = paper_learner(env, [AdmitNone()], theta=10.0)
    state = learner.features(env.reset(seed=4)[0])
    learner.timings = Ledger(simulation=1.0, model=3.0, teacher=2.0)
    t0 = time.perf_counter()
    plan = learner.plan(state)
    window = time.perf_counter() - t0
    assert plan.kind is PROPOSE and plan.cause == "no_safe_candidate"
    assert plan.sequence == learner.best_known_sequence(state)
    assert {key for key, _ in learner.timings.writes} == {"model"}
    charged = [3.0] + [value for _, value in learner.timings.writes]
    assert len(charged) >= 4  # eq. (4), the search, the best known sequence
    # Each computation adds its own (positive) time to the total so far.
    assert all(b > a for a, b in itertools.pairwise(charged)), charged
    assert 0 < learner.timings["model"] - 3.0 <= window
    assert (learner.timings["simulation"], learner.timings["teacher"]) == (1.0, 2.0)


class Approving(ScriptedTeacher):
    """Judges like the scripted teacher (the same simulation), then approves; times itself."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.judging: list[float] = []

    def judge(self, env, sequence):
        t0 = time.perf_counter()
        super().judge(env, sequence)
        self.judging.append(time.perf_counter() - t0)
        return True


def test_judging_a_proposal_is_charged_to_the_teacher(env, library):
    teacher = Approving(library, seed=0)
    learner = InteractiveLearner(env, teacher, library, LearnerSettings(theta=1e-9), seed=0)
    first = learner.run_episode()
    assert first.episode.decision is DEMONSTRATE
    learner.timings["teacher"] = 5.0
    t0 = time.perf_counter()
    outcome = learner.run_episode()
    window = time.perf_counter() - t0
    ep = outcome.episode
    assert ep.decision is PROPOSE and ep.approved is True and ep.executed == ep.proposal
    (judging,) = teacher.judging
    # The judge is the teacher's only time in this episode.
    assert judging <= learner.timings["teacher"] - 5.0 <= window


# ------------------------------------------------- two parts' eq. (4) weights
class Weigh(LearnerPart):
    """A part that weighs eq. (4)'s state distance by ``weights``."""

    name = "weigh"

    def __init__(self, weights, per_positive=False):
        self.weights = torch.as_tensor(weights, dtype=torch.float64)
        self.per_positive = per_positive
        self.seen: list[torch.Tensor] = []

    def decision_weights(self, positives):
        self.seen.append(positives)
        if self.per_positive:
            # One row per positive: the i-th positive's weights are ``(i + 1) * weights``.
            n = positives.shape[0]
            return torch.arange(1, n + 1, dtype=torch.float64).unsqueeze(-1) * self.weights
        return self.weights


def test_the_weights_of_two_parts_are_multiplied(env):
    a = [2.0, 1.0, 0.5, 3.0, 1.0, 2.0]
    b = [3.0, 4.0, 2.0, 0.5, 1.0, 1.5]
    learner = paper_learner(env, [Weigh(a), Weigh(b)])
    d = learner.state_dim
    positives = learner.positives
    with torch.no_grad():
        mu = learner.model.posterior(positives.unsqueeze(-2)).mean.reshape(-1)
    tol = 1.0 * mean_rounding(learner.model) + 8 * EPS64

    def scores(state, weights):
        w = torch.tensor(weights, dtype=torch.float64)
        distance = torch.linalg.vector_norm((positives[:, :d] - state) * w, dim=-1)
        return 1.0 * (1.0 - mu) + distance  # the paper's alpha = 1, q_max = 1

    product = [x * y for x, y in zip(a, b, strict=True)]
    for seed in (7, 8, 9):
        state = learner.features(env.reset(seed=seed)[0])
        expected = scores(state, product)
        assessment = learner.decide(state)
        # decide sums the means of its chunks in another order than the whole batch's.
        assert assessment.score == pytest.approx(float(expected.min()), abs=tol)
        assert assessment.example_index == int(expected.argmin())
        # Neither part's weights alone, nor their ratio, give that score.
        for other in (b, [x / y for x, y in zip(a, b, strict=True)]):
            assert abs(float(scores(state, other).min()) - assessment.score) > 1e-3


def test_per_positive_weights_weigh_each_positive_and_multiply_with_the_others(env):
    a = [2.0, 1.0, 0.5, 3.0, 1.0, 2.0]
    b = [3.0, 4.0, 2.0, 0.5, 1.0, 1.5]
    rows, flat = Weigh(a, per_positive=True), Weigh(b)
    learner = paper_learner(env, [rows, flat])
    d = learner.state_dim
    positives = learner.positives
    n = positives.shape[0]
    assert n >= 2  # the rows must differ
    with torch.no_grad():
        mu = learner.model.posterior(positives.unsqueeze(-2)).mean.reshape(-1)
    tol = 1.0 * mean_rounding(learner.model) + 8 * EPS64
    scale = torch.arange(1, n + 1, dtype=torch.float64).unsqueeze(-1)
    w = scale * torch.tensor(a, dtype=torch.float64) * torch.tensor(b, dtype=torch.float64)
    for seed in (7, 8, 9):
        state = learner.features(env.reset(seed=seed)[0])
        expected = 1.0 * (1.0 - mu) + torch.linalg.vector_norm(
            (positives[:, :d] - state) * w, dim=-1
        )
        assessment = learner.decide(state)
        # decide sums the means of its chunks in another order than the whole batch's.
        assert assessment.score == pytest.approx(float(expected.min()), abs=tol)
        assert assessment.example_index == int(expected.argmin())
    # Each part was given the positives, every time eq. (4) was asked.
    assert len(rows.seen) == len(flat.seen) == 3
    assert all(torch.equal(p, positives) for p in rows.seen + flat.seen)


# ----------------------------------------------------- non-flat observations
class Grid(gym.ObservationWrapper):
    """The table's six features as a ``2 x 3`` grid, with per-feature upper bounds."""

    HIGH = np.array([[1.0, 2.0, 4.0], [1.5, 1.0, 1.0]])

    def __init__(self, env):
        super().__init__(env)
        self.observation_space = gym.spaces.Box(
            low=np.zeros((2, 3)), high=self.HIGH, dtype=np.float64
        )

    def observation(self, observation):
        return np.asarray(observation, dtype=np.float64).reshape(2, 3)


def test_a_grid_observation_is_read_in_the_order_of_its_bounds(env):
    grid = Grid(env)
    learner = InteractiveLearner(grid, None, None, LearnerSettings())
    assert learner.state_dim == 6
    obs, _ = grid.reset(seed=3)
    assert obs.shape == (2, 3)
    flat = obs.reshape(-1)
    high = Grid.HIGH.reshape(-1)
    # Continuous features in units of their declared range (low is 0), context as is.
    expected = [flat[i] / high[i] * FACTORS[i] if i < 4 else flat[i] for i in range(6)]
    assert torch.allclose(
        learner.features(obs), torch.tensor(expected, dtype=torch.float64), rtol=0, atol=1e-15
    )


def test_an_episode_on_a_grid_observation_stores_the_flat_state(env, library):
    grid = Grid(env)
    learner = InteractiveLearner(grid, ScriptedTeacher(library, seed=0), library, seed=4)
    outcome = learner.run_episode()
    obs, _ = grid.reset(seed=int_seed(4, 1, "env"))
    assert outcome.episode.state == tuple(float(v) for v in obs.reshape(-1))
    assert len(outcome.episode.state) == 6
    d = learner.state_dim
    assert torch.equal(learner.model.train_inputs[0][0, :d], learner.features(obs))


class LowerBounded(gym.spaces.Space):
    """A space of ``d`` reals that declares a lower bound and no upper bound."""

    def __init__(self, low):
        self.low = np.asarray(low, dtype=np.float64)
        super().__init__(shape=self.low.shape, dtype=np.float64)

    def contains(self, x):
        return bool(np.all(np.asarray(x) >= self.low))


class LowerBoundOnly(gym.ObservationWrapper):
    """The table, its observation space declaring only a lower bound."""

    def __init__(self, env):
        super().__init__(env)
        self.observation_space = LowerBounded(np.full(6, -1.0))

    def observation(self, observation):
        return observation


def test_a_space_with_a_lower_bound_only_is_not_rescaled(env):
    wrapped = LowerBoundOnly(env)
    with pytest.warns(UserWarning, match="no finite range for the continuous features start_x, "):
        learner = InteractiveLearner(wrapped, None, None, LearnerSettings())
    assert learner.unranged == ("start_x", "start_y", "target_x", "target_y")
    obs, _ = wrapped.reset(seed=6)
    # No finite range: the continuous features keep their values, times the scale.
    expected = torch.tensor([v * f for v, f in zip(obs, FACTORS, strict=True)], dtype=torch.float64)
    assert torch.equal(learner.features(obs), expected)


# ------------------------------------------------------ codes on any device
def test_holds_primitive_answers_on_the_candidates_device(env):
    learner = paper_learner(env)
    d = learner.state_dim
    state = learner.features(env.reset(seed=4)[0])
    X = neighborhood_inputs(learner.space, state, LIFT)
    codes = X[:, 0, d:]
    rows = learner.space.decode(codes)
    primitives = ["push", "retract"]
    expected = torch.tensor([any(p in primitives for p in seq.primitives) for seq in rows])
    assert PUSH in rows and 0 < int(expected.sum()) <= len(rows)
    assert torch.equal(learner.space.holds_primitive(codes, primitives), expected)
    only_push = torch.tensor(["push" in seq.primitives for seq in rows])
    assert 0 < int(only_push.sum()) < len(rows)
    devices = ["meta"] + (["cuda"] if torch.cuda.is_available() else [])
    for device in devices:
        there = codes.to(device)
        for names, want in ((primitives, expected), (["push"], only_push)):
            got = learner.space.holds_primitive(there, names)
            assert got.device == there.device and got.dtype == torch.bool
            assert got.shape == want.shape
            if device != "meta":  # a meta tensor has no values
                assert torch.equal(got.cpu(), want)


# ---------------------------------------------- a demonstration without exact
class Unmarked(ScriptedTeacher):
    """Shows the scripted demonstration, says it shows ``SAID``, and has no ``exact``."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.shown: list = []

    def demonstrate(self, env):
        demo = super().demonstrate(env)
        out = SimpleNamespace(trajectory=demo.trajectory, intended=SAID)
        self.shown.append(out)
        return out


def test_a_demonstration_that_does_not_say_exact_is_segmented(env, library):
    teacher = Unmarked(library, seed=0)
    learner = InteractiveLearner(env, teacher, library, LearnerSettings(), seed=2)
    outcome = learner.run_episode()
    (shown,) = teacher.shown
    segmentation = library.segment(shown.trajectory)
    assert segmentation != SAID
    assert outcome.episode.executed == segmentation
    assert outcome.demonstration.segmented == segmentation
    assert outcome.demonstration.intended == SAID


# ------------------------------------------------ the question after a rejection
class Rejecting(ScriptedTeacher):
    """Rejects every proposal; keeps what it is told, in order."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.told: list = []

    def on_question(self, question):
        self.told.append(question)

    def judge(self, env, sequence):
        return False


def test_the_question_after_a_rejection_names_its_episode(env, library):
    teacher = Rejecting(library, seed=0)
    learner = InteractiveLearner(env, teacher, library, LearnerSettings(theta=1e-9), seed=3)
    outcomes = [learner.run_episode() for _ in range(3)]
    assert [o.episode.decision for o in outcomes] == [DEMONSTRATE, PROPOSE, PROPOSE]
    assert [o.episode.approved for o in outcomes] == [None, False, False]
    told = [(q.episode, q.kind, q.cause) for q in teacher.told]
    assert told == [
        (1, DEMONSTRATE, "no_success"),
        (2, PROPOSE, "score"),
        (2, DEMONSTRATE, "rejected"),
        (3, PROPOSE, "score"),
        (3, DEMONSTRATE, "rejected"),
    ]
    for question, outcome in zip(teacher.told[2::2], outcomes[1:], strict=True):
        assert question.proposal == outcome.episode.proposal


# --------------------------------------------------- what an episode reports
class Recording(gym.Wrapper):
    """Keeps the ``info`` of every step; ``silent``: leaves ``"success"`` out of it."""

    def __init__(self, env, silent=False):
        super().__init__(env)
        self.silent = silent
        self.infos: list[dict] = []

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self.silent:
            info = {k: v for k, v in info.items() if k != "success"}
        self.infos.append(info)
        return obs, reward, terminated, truncated, info


def test_an_env_that_does_not_say_success_is_refused_in_one_line(env, library):
    silent = Recording(env, silent=True)
    learner = InteractiveLearner(silent, ScriptedTeacher(library, seed=0), library, seed=1)
    with pytest.raises(ContractError) as caught:
        learner.run_episode()
    (info,) = silent.infos
    assert "success" not in info and info["reward"] > 0  # it did succeed, but did not say so
    message = str(caught.value)
    assert "\n" not in message
    assert message.startswith("TabletopStackEnv.step(grasp:")
    assert "info has no 'success': add it as a bool" in message


def test_an_outcome_carries_its_steps_info_and_the_episodes_duration(env, library):
    recording = Recording(env)
    learner = InteractiveLearner(recording, ScriptedTeacher(library, seed=0), library, seed=1)
    t0 = time.perf_counter()
    outcome = learner.run_episode()
    window = time.perf_counter() - t0
    (info,) = recording.infos
    assert outcome.info is info
    assert outcome.episode.success is bool(info["success"])
    assert outcome.episode.metrics == metrics_from_info(info)
    assert 0 < outcome.episode.time_s <= window
    assert outcome.episode.decision is DEMONSTRATE
