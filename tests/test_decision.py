from __future__ import annotations

import functools

import pytest
import torch
from botorch.models.model import Model

from _numerics import EPS64, mean_rounding
from ilrl import decision as decision_module
from ilrl.actions import ActionSpace
from ilrl.decision import ACT, DEMONSTRATE, PROPOSE, decide, decision_scores
from ilrl.models import MixtureQModel

SPACE = ActionSpace(["grasp", "push", "lift"], ["a", "b", "c"], max_length=4)
LIFT = SPACE.parse("grasp:a lift:b")
PUSH = SPACE.parse("grasp:a push:b")


def inputs(states, seqs):
    S = torch.as_tensor(states, dtype=torch.float64).reshape(-1, 2)
    return torch.cat([S, SPACE.encode(seqs)], -1)


def model_of(X, Y):
    return MixtureQModel(X, Y, state_dim=2, max_length=SPACE.max_length)


def test_no_positive_example_asks_for_demonstration():
    X = inputs([[0.5, 0.5]], [PUSH])
    model = model_of(X, torch.tensor([[-1.0]], dtype=torch.float64))
    decision = decide(model, SPACE, torch.tensor([0.5, 0.5], dtype=torch.float64), X[:0])
    assert decision.kind == DEMONSTRATE and decision.proposal is None


def test_known_good_nearby_acts():
    X = inputs([[0.5, 0.5]], [LIFT])
    Y = torch.tensor([[0.95]], dtype=torch.float64)
    state = torch.tensor([0.52, 0.5], dtype=torch.float64)
    decision = decide(model_of(X, Y), SPACE, state, X, theta=0.25, alpha=1.0)
    assert decision.kind == ACT
    assert decision.proposal == decision.example_sequence == LIFT
    # score = alpha (1 - mu) + distance, mu ~ 0.95 at the example itself.
    assert decision.score == pytest.approx(0.05 + 0.02, abs=0.01)


def test_far_state_proposes_best_known_sequence():
    X = inputs([[0.1, 0.1], [0.9, 0.9]], [LIFT, PUSH])
    Y = torch.tensor([[0.6], [0.9]], dtype=torch.float64)
    state = torch.tensor([0.85, 0.5], dtype=torch.float64)
    decision = decide(model_of(X, Y), SPACE, state, X, theta=0.25)
    assert decision.kind == PROPOSE
    assert decision.score >= 0.25
    assert decision.example_index == 1  # 0.1 + 0.4 beats 0.4 + 0.86
    assert decision.proposal == PUSH  # nearer in state, so predicted higher there


def test_argmin_trades_value_against_distance():
    X = inputs([[0.50, 0.50], [0.60, 0.50]], [PUSH, LIFT])
    Y = torch.tensor([[0.3], [0.95]], dtype=torch.float64)
    model = model_of(X, Y)
    state = torch.tensor([0.5, 0.5], dtype=torch.float64)
    scores = decision_scores(model, X, state, state_dim=2, alpha=1.0)
    mu = model.posterior(X).mean.reshape(-1)
    dist = torch.tensor([0.0, 0.1], dtype=torch.float64)
    assert torch.allclose(scores, (1 - mu) + dist)
    decision = decide(model, SPACE, state, X, theta=0.25)
    assert decision.kind == ACT and decision.example_sequence == LIFT
    # With alpha = 0 only distance counts, and the close, poor example wins.
    assert decide(model, SPACE, state, X, theta=0.25, alpha=0.0).example_sequence == PUSH


def test_bad_arguments():
    X = inputs([[0.5, 0.5]], [LIFT])
    model = model_of(X, torch.tensor([[0.9]], dtype=torch.float64))
    state = torch.tensor([0.5, 0.5], dtype=torch.float64)
    with pytest.raises(ValueError, match="theta"):
        decide(model, SPACE, state, X, theta=0.0)
    with pytest.raises(ValueError, match="positives must be n x 10"):
        decide(model, SPACE, state, X[:, :4])
    with pytest.raises(ValueError, match="1-d"):
        decide(model, SPACE, state[None], X)


def test_state_weights_scale_the_distance():
    X = inputs([[0.8, 0.5], [0.5, 0.9]], [PUSH, LIFT])
    Y = torch.tensor([[0.9], [0.9]], dtype=torch.float64)
    model = model_of(X, Y)
    state = torch.tensor([0.8, 0.9], dtype=torch.float64)
    plain = decision_scores(model, X, state, state_dim=2)
    w = torch.tensor([2.0, 0.5], dtype=torch.float64)
    weighted = decision_scores(model, X, state, state_dim=2, state_weights=w)
    mu = model.posterior(X).mean.reshape(-1).detach()
    expected = (1 - mu) + torch.linalg.vector_norm((X[:, :2] - state) * w, dim=-1)
    assert torch.allclose(weighted, expected)
    # Down-weighting the second feature makes the first example the nearer one.
    assert plain.argmin() == 1 and weighted.argmin() == 0
    assert decide(model, SPACE, state, X, state_weights=w).example_sequence == PUSH
    with pytest.raises(ValueError, match="state_weights"):
        decide(model, SPACE, state, X, state_weights=-w)


def chunked(monkeypatch, chunk: int) -> None:
    """Make ``decide`` score the pruned positives in chunks of ``chunk``."""
    best = functools.partial(decision_module._best_score, chunk=chunk)
    monkeypatch.setattr(decision_module, "_best_score", best)


def score_tolerance(model, alpha: float) -> float:
    """Two orders of eq. (4): ``alpha`` times the means' rounding, plus the distance's few ulps."""
    return alpha * mean_rounding(model) + 8 * EPS64


# The chunk and the thread count set the summation order of the pruned means:
# both vary between machines and settings, and the argmin must not.
@pytest.mark.parametrize("chunk", [5, 64])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pruned_argmin_equals_scoring_every_positive(seed, chunk, torch_threads, monkeypatch):
    chunked(monkeypatch, chunk)
    g = torch.Generator().manual_seed(seed)
    seqs = [LIFT, PUSH, SPACE.parse("grasp:b lift:c"), SPACE.parse("push:a")]
    n = 120
    S = torch.rand(n, 2, generator=g, dtype=torch.float64)
    X = inputs(S, [seqs[i] for i in torch.randint(4, (n,), generator=g)])
    Y = torch.where(
        torch.rand(n, 1, generator=g, dtype=torch.float64) < 0.7,
        0.3 + 0.7 * torch.rand(n, 1, generator=g, dtype=torch.float64),
        -torch.ones(n, 1, dtype=torch.float64),
    )
    model = model_of(X, Y)
    positives = model.success_gp.train_X
    tol = score_tolerance(model, 0.5)
    for _ in range(5):
        state = torch.rand(2, generator=g, dtype=torch.float64)
        pruned = decide(model, SPACE, state, positives, theta=0.25, alpha=0.5)
        scores = decision_scores(model, positives, state, state_dim=2, alpha=0.5)
        assert pruned.example_index == int(scores.argmin())
        # The chunks' means sum the products K_i alpha_i in another order than the
        # whole batch's (_numerics.mean_rounding); the index above is exact.
        assert pruned.score == pytest.approx(float(scores.min()), abs=tol)
        full = decide(model, SPACE, state, positives.clone(), theta=0.25, alpha=0.5)
        assert full.example_index == pruned.example_index


def test_best_known_sequence_needs_positives():
    from ilrl.decision import best_known_sequence

    X = inputs([[0.5, 0.5], [0.5, 0.5]], [LIFT, PUSH])
    model = model_of(X, torch.tensor([[0.6], [0.9]], dtype=torch.float64))
    state = torch.tensor([0.5, 0.5], dtype=torch.float64)
    assert best_known_sequence(model, SPACE, state, X) == PUSH
    with pytest.raises(ValueError, match="non-empty n x d tensor of positives"):
        best_known_sequence(model, SPACE, state, X[:0])


# ------------------------------------------- the pruned argmin, against brute force
def random_model(seed: int, n: int):
    g = torch.Generator().manual_seed(seed)
    seqs = [LIFT, PUSH, SPACE.parse("grasp:b lift:c"), SPACE.parse("push:a")]
    S = torch.rand(n, 2, generator=g, dtype=torch.float64)
    X = inputs(S, [seqs[i] for i in torch.randint(4, (n,), generator=g)])
    Y = torch.where(
        torch.rand(n, 1, generator=g, dtype=torch.float64) < 0.8,
        0.3 + 0.7 * torch.rand(n, 1, generator=g, dtype=torch.float64),
        -torch.ones(n, 1, dtype=torch.float64),
    )
    return model_of(X, Y), g


def counting(model):
    """Record how many candidates each posterior call of ``model`` evaluates."""
    rows: list[int] = []
    posterior = model.posterior

    def counted(X, *args, **kwargs):
        rows.append(X.reshape(-1, X.shape[-1]).shape[0])
        return posterior(X, *args, **kwargs)

    model.posterior = counted
    return rows


@pytest.mark.parametrize("chunk", [64, 23])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pruning_scores_exactly_the_chunks_that_can_win(seed, chunk, torch_threads, monkeypatch):
    """Scored in chunks (64 by default) in order of the bound, until no unscored one can win.

    The reference: score every positive (brute force), then count the positives
    whose lower bound ``alpha (q_max - upper bound of mu) + distance`` is not above
    the best score: every chunk holding one must be scored, no other.
    """
    chunked(monkeypatch, chunk)
    model, g = random_model(seed, 300)
    positives = model.success_gp.train_X
    n = positives.shape[0]
    assert n > 3 * chunk
    tol = score_tolerance(model, 0.5)
    weights = torch.tensor([1.5, 0.5], dtype=torch.float64)
    kw = dict(alpha=0.5, q_max=1.5, state_weights=weights)
    bound = model.positive_mean_upper_bound()
    rows = counting(model)
    for _ in range(4):
        state = torch.rand(2, generator=g, dtype=torch.float64)
        scores = decision_scores(model, positives, state, state_dim=2, **kw)
        rows.clear()
        # theta so large that it acts: no second posterior for a proposal.
        pruned = decide(model, SPACE, state, positives, theta=1e9, **kw)
        assert pruned.kind == ACT
        assert pruned.example_index == int(scores.argmin())
        # The chunks' means sum the products K_i alpha_i in another order than the
        # whole batch's (_numerics.mean_rounding); the index above is exact.
        assert pruned.score == pytest.approx(float(scores.min()), abs=tol)
        assert torch.equal(pruned.example_state, positives[pruned.example_index, :2])
        distance = torch.linalg.vector_norm((positives[:, :2] - state) * weights, dim=-1)
        lower = 0.5 * (1.5 - bound) + distance - 1e-9
        must = int((lower <= float(scores.min())).sum())
        # A positive within rounding of the boundary could go either way: none is.
        near = (lower - float(scores.min())).abs() <= tol
        assert not near.any()
        assert sum(rows) == min(n, chunk * -(-must // chunk)) < n
        # Not the success GP's own inputs: every positive is scored, once.
        rows.clear()
        full = decide(model, SPACE, state, positives.clone(), theta=1e9, **kw)
        assert rows == [n] and full.example_index == pruned.example_index


def test_ties_go_to_the_first_positive():
    X = inputs([[0.3, 0.3], [0.5, 0.5], [0.5, 0.5], [0.7, 0.2]], [PUSH, LIFT, LIFT, PUSH])
    Y = torch.tensor([[0.6], [0.9], [0.9], [0.6]], dtype=torch.float64)
    model = model_of(X, Y)
    positives = model.success_gp.train_X
    state = torch.tensor([0.5, 0.5], dtype=torch.float64)
    for p in (positives, positives.clone()):
        assert decide(model, SPACE, state, p, theta=1e9).example_index == 1


def test_defaults_and_the_threshold():
    X = inputs([[0.5, 0.5]], [LIFT])
    model = model_of(X, torch.tensor([[0.95]], dtype=torch.float64))
    state = torch.tensor([0.8, 0.5], dtype=torch.float64)
    d = decide(model, SPACE, state, X)
    # Defaults: alpha = 1, q_max = 1; theta = 0.25.
    reference = decision_scores(model, X, state, state_dim=2, alpha=1.0, q_max=1.0)
    # One positive, not the GP's own tensor: decide scores it by the same call, so exactly.
    assert d.score == float(reference[0])
    assert 0.25 < d.score < 1.25 and d.kind == PROPOSE
    # Act only *below* theta: at exactly the score it proposes.
    assert decide(model, SPACE, state, X, theta=d.score).kind == PROPOSE
    assert decide(model, SPACE, state, X, theta=d.score + 1e-9).kind == ACT
    assert torch.equal(d.example_state, X[0, :2])
    # A zero weight is allowed: that feature is ignored.
    w = torch.tensor([0.0, 1.0], dtype=torch.float64)
    assert decide(model, SPACE, state, X, state_weights=w).kind == ACT
    assert decision_scores(model, X[:0], state, state_dim=2).shape == (0,)


def test_decide_in_float32():
    X = inputs([[0.1, 0.1], [0.9, 0.9]], [LIFT, PUSH]).float()
    Y = torch.tensor([[0.6], [0.9]])
    model = model_of(X, Y)
    state = torch.tensor([0.85, 0.5])
    decision = decide(model, SPACE, state, X, theta=0.25)
    assert decision.kind == PROPOSE and decision.proposal == PUSH
    from ilrl.decision import best_known_sequence

    assert best_known_sequence(model, SPACE, state, X) == PUSH


def test_known_sequence_means_are_each_distinct_sequence_in_first_seen_order_at_the_state():
    third = SPACE.parse("grasp:c lift:a")
    seqs = [PUSH, LIFT, PUSH, third, LIFT]
    X = inputs([[0.1, 0.2], [0.3, 0.4], [0.5, 0.6], [0.7, 0.8], [0.9, 0.1]], seqs)
    Y = torch.tensor([[0.9], [0.7], [0.8], [0.6], [-1.0]], dtype=torch.float64)
    model = model_of(X, Y)
    state = torch.tensor([0.45, 0.55], dtype=torch.float64)
    found, means = decision_module.known_sequence_means(model, SPACE, state, X)
    assert found == [PUSH, LIFT, third]
    # each mean is the model's posterior at (state, sequence), asked one at a time
    for seq, mean in zip(found, means, strict=True):
        x = torch.cat([state, SPACE.encode([seq])[0]])[None, None]
        with torch.no_grad():
            alone = model.posterior(x).mean.reshape(())
        assert float(mean) == pytest.approx(float(alone), rel=1e-12, abs=1e-14)
    assert means.shape == (3,) and not means.requires_grad


def test_a_sequence_first_seen_after_many_rows_keeps_its_own_first_row():
    # More rows than the encoding is wide (2 * max_length = 8): a new sequence at row 10.
    seqs = [PUSH] * 10 + [LIFT, PUSH]
    X = inputs([[0.05 * i, 0.5] for i in range(12)], seqs)
    Y = torch.full((12, 1), 0.8, dtype=torch.float64)
    state = torch.tensor([0.3, 0.5], dtype=torch.float64)
    found, means = decision_module.known_sequence_means(model_of(X, Y), SPACE, state, X)
    assert found == [PUSH, LIFT] and means.shape == (2,)


def test_the_distinct_codes_take_the_states_dtype():
    X = inputs([[0.1, 0.2], [0.3, 0.4]], [PUSH, LIFT])
    codes = decision_module._distinct_codes(X, torch.tensor([0.5, 0.5], dtype=torch.float32))
    assert codes.dtype == torch.float32
    assert torch.equal(codes, X[:, 2:].to(torch.float32))


def test_best_known_sequence_asks_a_models_own_argmax_with_every_distinct_sequence():
    third = SPACE.parse("grasp:c lift:a")
    X = inputs([[0.1, 0.2], [0.3, 0.4], [0.5, 0.6], [0.7, 0.8]], [PUSH, LIFT, PUSH, third])
    model = model_of(X, torch.tensor([[0.9], [0.7], [0.8], [0.6]], dtype=torch.float64))
    state = torch.tensor([0.45, 0.55], dtype=torch.float64)
    asked = []
    # an argmax that names the last candidate, whatever the means say
    model.mean_argmax = lambda Xq: asked.append(Xq) or Xq.shape[0] - 1
    assert decision_module.best_known_sequence(model, SPACE, state, X) == third
    (Xq,) = asked
    assert torch.equal(Xq[:, :2], state.expand(3, -1))
    assert torch.equal(Xq[:, 2:], SPACE.encode([PUSH, LIFT, third]).to(Xq))


class _MeansOnly(Model):
    """A value model with a posterior and nothing else (no argmax of its own)."""

    def __init__(self, inner: MixtureQModel) -> None:
        super().__init__()
        self.inner = inner

    @property
    def num_outputs(self) -> int:
        return 1

    def posterior(self, X, **kwargs):
        return self.inner.posterior(X, **kwargs)


def test_best_known_sequence_of_a_model_without_its_own_argmax_is_the_best_mean_one_by_one():
    third = SPACE.parse("grasp:c lift:a")
    seqs = [PUSH, LIFT, third, LIFT]
    X = inputs([[0.1, 0.2], [0.6, 0.5], [0.2, 0.9], [0.5, 0.6]], seqs)
    model = model_of(X, torch.tensor([[0.6], [0.95], [0.7], [0.9]], dtype=torch.float64))
    state = torch.tensor([0.55, 0.55], dtype=torch.float64)
    means = []
    for seq in (PUSH, LIFT, third):
        x = torch.cat([state, SPACE.encode([seq])[0]])[None, None]
        with torch.no_grad():
            means.append(float(model.posterior(x).mean))
    best = (PUSH, LIFT, third)[max(range(3), key=means.__getitem__)]
    assert best != PUSH  # not the first: the argmax is needed
    assert decision_module.best_known_sequence(_MeansOnly(model), SPACE, state, X) == best
    assert decision_module.best_known_sequence(model, SPACE, state, X) == best


def _many_positives(n=80, seed=3):
    g = torch.Generator().manual_seed(seed)
    seqs = [(PUSH, LIFT, SPACE.parse("grasp:c lift:a"))[i % 3] for i in range(n)]
    X = inputs(torch.rand(n, 2, generator=g, dtype=torch.float64), seqs)
    Y = 0.5 + 0.4 * torch.rand(n, 1, generator=g, dtype=torch.float64)
    return model_of(X, Y)


class _BoundOnly(_MeansOnly):
    """The mixture's bound and success GP, but no means at the positives of its own."""

    def __init__(self, inner: MixtureQModel) -> None:
        super().__init__(inner)
        self.success_gp = inner.success_gp

    def positive_mean_upper_bound(self):
        return self.inner.positive_mean_upper_bound()


def test_the_pruned_argmin_asks_the_models_means_at_positives_by_chunks():
    model = _many_positives()
    positives = model.success_gp.train_X
    state = torch.tensor([0.4, 0.6], dtype=torch.float64)
    asked = []
    own = model.positive_posterior_mean

    def recorded(index):
        asked.append(index.clone())
        return own(index)

    model.positive_posterior_mean = recorded
    index, score = decision_module._best_score(
        model, positives, state, state_dim=2, alpha=1.0, q_max=1.0, state_weights=None
    )
    scores = decision_scores(model, positives, state, state_dim=2, alpha=1.0)
    assert index == int(scores.argmin())
    assert score == pytest.approx(float(scores.min()), rel=1e-12, abs=1e-12)
    # chunks of at most 64 distinct positives, each asked by index
    assert asked and all(0 < a.numel() <= 64 for a in asked)
    seen = torch.cat(asked)
    assert seen.unique().numel() == seen.numel() and int(seen.max()) < positives.shape[0]


def test_the_pruned_argmin_of_a_model_without_means_at_positives_uses_its_posterior():
    model = _many_positives()
    positives = model.success_gp.train_X
    state = torch.tensor([0.4, 0.6], dtype=torch.float64)
    kw = dict(state_dim=2, alpha=1.0, q_max=1.0, state_weights=None)
    index, score = decision_module._best_score(_BoundOnly(model), positives, state, **kw)
    scores = decision_scores(model, positives, state, state_dim=2, alpha=1.0)
    assert index == int(scores.argmin())
    assert score == pytest.approx(float(scores.min()), rel=1e-12, abs=1e-12)


def test_state_weights_may_be_given_per_positive():
    X = inputs([[0.1, 0.2], [0.6, 0.5], [0.2, 0.9]], [PUSH, LIFT, PUSH])
    model = model_of(X, torch.tensor([[0.6], [0.95], [0.7]], dtype=torch.float64))
    state = torch.tensor([0.55, 0.55], dtype=torch.float64)
    plain = decide(model, SPACE, state, X)
    # one row of weights per positive (3 rows, not the encoding's 10 columns)
    ones = decide(model, SPACE, state, X, state_weights=torch.ones(3, 2, dtype=torch.float64))
    assert (ones.kind, ones.example_index, ones.score) == (
        plain.kind,
        plain.example_index,
        pytest.approx(plain.score, rel=1e-12, abs=1e-12),
    )
    far = torch.tensor([[1.0, 1.0], [50.0, 50.0], [1.0, 1.0]], dtype=torch.float64)
    weighted = decide(model, SPACE, state, X, state_weights=far)
    assert weighted.example_index != 1  # the second positive is now far away
