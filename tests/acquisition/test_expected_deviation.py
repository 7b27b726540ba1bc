from __future__ import annotations

import math

import pytest
import torch
from botorch.models.model import Model
from botorch.posteriors import GPyTorchPosterior
from botorch.utils.testing import MockModel, MockPosterior
from gpytorch.distributions import MultivariateNormal

from ilrl.acquisition import (
    ExpectedDegradation,
    ExpectedDeviation,
    expected_deviation_and_posterior,
    expected_deviation_terms,
    optimize_neighborhood,
)
from ilrl.actions import ActionSequence, ActionSpace
from ilrl.extensions import Evidence, EvidenceSettings, PartView
from ilrl.tasks.layout import StateLayout

DTYPES = [torch.float32, torch.float64]


def quadrature(mean: float, sigma: float, best: float, n: int = 200001):
    """E[max(Q-best,0)] and E[max(best-Q,0)] by the trapezoid rule over +-12 sigma."""
    q = torch.linspace(mean - 12 * sigma, mean + 12 * sigma, n, dtype=torch.float64)
    pdf = torch.exp(-0.5 * ((q - mean) / sigma) ** 2) / (sigma * math.sqrt(2 * math.pi))
    ei = torch.trapezoid((q - best).clamp_min(0) * pdf, q)
    edeg = torch.trapezoid((best - q).clamp_min(0) * pdf, q)
    return float(ei), float(edeg)


def mock(mean: torch.Tensor, variance: torch.Tensor) -> MockModel:
    return MockModel(MockPosterior(mean=mean, variance=variance))


def untried_evidence(kappa, space, state_dim):
    """The evidence part with no outcomes yet: it admits on the value's bound alone."""
    part = Evidence(EvidenceSettings(confidence=kappa))
    layout = StateLayout(continuous=tuple(range(state_dim)))
    part.attach(PartView(space, layout, state_dim, 1.0, lambda X: (X[:, 0] * 0, X[:, 0] * 0 + 1)))
    return part


def safe_expected_deviation(
    model, X, best, *, kappa=None, space=None, state_dim=2, q_max=1.0, max_batch_size=4096
):
    """What the learner's search computes: ED, ``-inf`` where the evidence part refuses
    a sequence it has not tried (the value's bound ``mu - kappa sigma > 0``)."""
    ed, mean, variance = expected_deviation_and_posterior(
        model, X, best, q_max=q_max, max_batch_size=max_batch_size
    )
    if kappa is None:
        return ed
    everything = torch.ones_like(ed, dtype=torch.bool)
    part = untried_evidence(kappa, space, state_dim)
    admitted = part.admit(torch.zeros(state_dim), X, mean, variance, everything)
    return ed.masked_fill(~admitted, float("-inf"))


@pytest.mark.parametrize("dtype", DTYPES)
def test_closed_form_against_quadrature(dtype):
    means = torch.tensor([-1.0, -0.2, 0.0, 0.4, 0.8, 1.3], dtype=dtype)
    sigmas = torch.tensor([0.05, 0.3, 1.0, 2.0], dtype=dtype)
    best, q_max = 0.5, 1.0
    M, S = torch.meshgrid(means, sigmas, indexing="ij")
    M, S = M.reshape(-1), S.reshape(-1)
    X = torch.zeros(M.shape[0], 1, 1, dtype=dtype)
    model = mock(M.view(-1, 1, 1), S.square().view(-1, 1, 1))
    ed = ExpectedDeviation(model, best_f=best, q_max=q_max)(X)
    edeg = ExpectedDegradation(model, best_f=best)(X)
    assert ed.shape == edeg.shape == (M.shape[0],) and ed.dtype == dtype
    tol = 1e-5 if dtype == torch.float32 else 1e-8
    for i in range(M.shape[0]):
        ei_ref, edeg_ref = quadrature(float(M[i]), float(S[i]), best)
        assert float(edeg[i]) == pytest.approx(edeg_ref, abs=tol)
        assert float(ed[i]) == pytest.approx(ei_ref - (q_max - (best - edeg_ref)) ** 2, abs=4 * tol)
    # EI - EDeg = mu - best exactly (the two are the positive and negative parts).
    ei, edeg2 = expected_deviation_terms(M, S, best)
    assert torch.allclose(ei - edeg2, M - best, atol=tol)


@pytest.mark.parametrize("dtype", DTYPES)
def test_limits_and_tails(dtype):
    best = 0.5
    # sigma -> 0: EI -> max(mu - best, 0), EDeg -> max(best - mu, 0).
    mu = torch.tensor([0.2, 0.5, 0.9], dtype=dtype)
    ei, edeg = expected_deviation_terms(mu, torch.full_like(mu, 1e-9), best)
    assert torch.allclose(ei, (mu - best).clamp_min(0), atol=1e-6)
    assert torch.allclose(edeg, (best - mu).clamp_min(0), atol=1e-6)
    # Far in the tails: no NaN, never negative, asymptotically right.
    mu = torch.tensor([-1e6, -50.0, 50.0, 1e6], dtype=dtype)
    sigma = torch.ones_like(mu)
    ei, edeg = expected_deviation_terms(mu, sigma, best)
    assert torch.isfinite(ei).all() and torch.isfinite(edeg).all()
    assert (ei >= 0).all() and (edeg >= 0).all()
    assert float(ei[0]) == 0.0 or float(ei[0]) < 1e-30
    assert float(edeg[0]) == pytest.approx(best + 1e6, rel=1e-6)
    assert float(ei[-1]) == pytest.approx(1e6 - best, rel=1e-6)
    # Through the acquisition function, with a zero variance posterior.
    X = torch.zeros(2, 1, 1, dtype=dtype)
    model = mock(
        torch.tensor([0.9, 0.1], dtype=dtype).view(2, 1, 1), torch.zeros(2, 1, 1, dtype=dtype)
    )
    val = ExpectedDeviation(model, best_f=best)(X)
    assert torch.isfinite(val).all()
    assert torch.allclose(val, torch.tensor([0.4 - 0.25, -(0.9**2)], dtype=dtype), atol=1e-5)


def test_ed_prefers_certain_over_uncertain_with_same_mean():
    X = torch.zeros(2, 1, 1, dtype=torch.float64)
    model = mock(
        torch.tensor([0.6, 0.6], dtype=torch.float64).view(2, 1, 1),
        torch.tensor([0.01, 1.0], dtype=torch.float64).view(2, 1, 1),
    )
    ed = ExpectedDeviation(model, best_f=0.6)(X)
    assert ed[0] > ed[1]


class _FunctionModel(Model):
    """A deterministic-shape toy model: mean and variance are functions of X."""

    def __init__(self, mean_fn, var_fn):
        super().__init__()
        self.mean_fn, self.var_fn = mean_fn, var_fn

    @property
    def num_outputs(self):
        return 1

    def posterior(self, X, **kwargs):
        mean, var = self.mean_fn(X), self.var_fn(X)
        return GPyTorchPosterior(MultivariateNormal(mean, torch.diag_embed(var)))


def test_optimize_neighborhood_picks_known_best():
    space = ActionSpace(["a", "b"], ["x", "y", "z"], max_length=4)
    start = space.parse("a:x b:y")
    target = space.parse("a:x b:z")  # one substitution away
    tgt = space.encode(target)[0]
    L = space.max_length

    def mean_fn(X):
        seq = X[..., 2:]
        hit = (seq == tgt).all(-1).to(X.dtype)
        return 0.5 + 0.4 * hit - 0.01 * (seq[..., :L] >= 0).sum(-1)

    model = _FunctionModel(mean_fn, lambda X: torch.full(X.shape[:-1], 1e-4, dtype=X.dtype))
    state = torch.tensor([0.3, 0.7], dtype=torch.float64)
    best, value = optimize_neighborhood(ExpectedDeviation(model, best_f=0.48), space, state, start)
    assert best == target
    # Brute force over the same candidate set.
    cands = [start, *space.neighbors(start)]
    A = space.encode(cands)
    X = torch.cat([state.expand(len(cands), -1), A], -1).unsqueeze(-2)
    vals = ExpectedDeviation(model, best_f=0.48)(X)
    assert value == pytest.approx(float(vals.max()))
    assert cands[int(vals.argmax())] == target


def test_optimize_neighborhood_tie_keeps_start():
    space = ActionSpace(["a"], ["x", "y"], max_length=3)
    model = _FunctionModel(
        lambda X: torch.zeros(X.shape[:-1], dtype=X.dtype),
        lambda X: torch.full(X.shape[:-1], 0.1, dtype=X.dtype),
    )
    start = ActionSequence.parse("a:x")
    best, _ = optimize_neighborhood(
        ExpectedDeviation(model, best_f=0.0), space, torch.zeros(1, dtype=torch.float64), start
    )
    assert best == start


def reference_ed(mean: float, variance: float, best: float, q_max: float) -> float:
    """ED = EI - (q_max - (best - EDeg))^2, EI and EDeg by quadrature."""
    ei, edeg = quadrature(mean, math.sqrt(max(variance, 1e-12)), best)
    return ei - (q_max - (best - edeg)) ** 2


@pytest.mark.parametrize("dtype", DTYPES)
def test_expected_deviation_and_posterior_against_quadrature(dtype):
    mean = torch.tensor([0.8, 0.5, 0.1, -0.3, 0.9], dtype=dtype).reshape(5, 1, 1)
    variance = torch.tensor([0.01, 0.04, 0.09, 0.01, 0.5], dtype=dtype).reshape(5, 1, 1)
    model = mock(mean, variance)
    X = torch.zeros(5, 1, 3, dtype=dtype)
    ed, mu, var = expected_deviation_and_posterior(model, X, 0.7, q_max=1.0)
    assert ed.shape == mu.shape == var.shape == (5,) and ed.dtype == dtype
    assert torch.equal(mu, mean.reshape(-1)) and torch.equal(var, variance.reshape(-1))
    tol = 1e-5 if dtype == torch.float32 else 1e-8
    for i in range(5):
        expected = reference_ed(float(mean[i]), float(variance[i]), 0.7, 1.0)
        assert float(ed[i]) == pytest.approx(expected, abs=tol)


def test_a_zero_variance_is_floored_not_divided_by():
    """BoTorch's floor 1e-12: a certain value's ED is its deviation's closed form."""
    model = mock(torch.tensor([0.9, 0.4]).reshape(2, 1, 1).double(), torch.zeros(2, 1, 1).double())
    ed, _, _ = expected_deviation_and_posterior(model, torch.zeros(2, 1, 1).double(), 0.7)
    # sigma -> 0: EI = max(mu - best, 0), EDeg = max(best - mu, 0).
    assert ed.tolist() == pytest.approx([0.2 - (1 - 0.7) ** 2, 0.0 - (1 - 0.4) ** 2], abs=1e-7)


# -------------------------------------------------- on the real value model
def counting(model) -> list[int]:
    """Record the number of candidates of each posterior call of ``model``."""
    calls: list[int] = []
    posterior = model.posterior

    def counted(X, *args, **kwargs):
        calls.append(X.shape[0])
        return posterior(X, *args, **kwargs)

    model.posterior = counted
    return calls


MIXTURE_SPACE = ActionSpace(["grasp", "push", "lift"], ["a", "b", "c"], max_length=4)


def mixture_model():
    """The learner's value model (MixtureQModel) on successes and failures of two sequences."""
    from ilrl.models import MixtureQModel

    space = MIXTURE_SPACE
    good, bad = space.parse("grasp:a push:b"), space.parse("grasp:a lift:c push:b")
    g = torch.Generator().manual_seed(7)
    states = torch.rand(12, 2, generator=g, dtype=torch.float64)
    seqs = [good, bad] * 6
    rewards = [0.85 if s == good else -1.0 for s in seqs]
    X = torch.cat([states, space.encode(seqs)], -1)
    Y = torch.tensor(rewards, dtype=torch.float64).unsqueeze(-1)
    model = MixtureQModel(X, Y, state_dim=2, max_length=space.max_length)
    # Candidates: both sequences and a one-edit neighbour, near and far from the data.
    other = space.parse("grasp:b push:b")
    cand_states = torch.cat([states[:3], torch.tensor([[3.0, 3.0]], dtype=torch.float64)])
    cands = [(s, q) for s in cand_states for q in (good, bad, other)]
    Xc = torch.stack([torch.cat([s, space.encode([q])[0]]) for s, q in cands]).unsqueeze(-2)
    return model, Xc


@pytest.mark.parametrize(("kappa", "max_batch_size"), [(None, 4096), (1.0, 4096), (1.0, 5)])
def test_expected_deviation_of_the_mixture_posterior_against_quadrature(kappa, max_batch_size):
    model, X = mixture_model()
    with torch.no_grad():
        post = model.posterior(X)
        mean, variance = post.mean.reshape(-1), post.variance.reshape(-1)
    # The candidates span the regimes: a confident success, a confident
    # failure, and the prior far from the data.
    assert mean.max() > 0.5 and mean.min() < -0.5 and variance.max() > 10 * variance.min()
    best, q_max = 0.6, 1.5
    expected = torch.tensor(
        [
            reference_ed(float(m), float(v), best, q_max)
            for m, v in zip(mean, variance, strict=True)
        ],
        dtype=torch.float64,
    )
    batch = dict(q_max=q_max, max_batch_size=max_batch_size)
    calls = counting(model)
    ed, mu, var = expected_deviation_and_posterior(model, X, best, **batch)
    assert calls == [min(n, max_batch_size) for n in range(X.shape[0], 0, -max_batch_size)]
    assert torch.allclose(mu, mean) and torch.allclose(var, variance)
    assert torch.allclose(ed, expected, atol=1e-7)
    acq = ExpectedDeviation(model, best_f=best, q_max=q_max)(X).detach()
    assert torch.allclose(acq, expected, atol=1e-6)
    # The moments the search's filters read are the same posterior's.
    values, m2, v2 = ExpectedDeviation(model, best_f=best, q_max=q_max).moments(X)
    assert torch.allclose(values, expected, atol=1e-7)
    assert torch.allclose(m2, mean) and torch.allclose(v2, variance)
    safe = safe_expected_deviation(model, X, best, kappa=kappa, space=MIXTURE_SPACE, **batch)
    if kappa is None:
        assert torch.allclose(safe, expected, atol=1e-7)
    else:
        inside = mean - kappa * variance.sqrt() > 0
        assert inside.any() and not inside.all()
        assert torch.allclose(safe[inside], expected[inside], atol=1e-7)
        assert torch.isneginf(safe[~inside]).all()


def test_the_defaults_are_q_max_1_and_no_filter():
    model, X = mixture_model()
    with torch.no_grad():
        post = model.posterior(X)
    mean, variance = post.mean.reshape(-1), post.variance.reshape(-1)
    expected = [
        reference_ed(float(m), float(v), 0.6, 1.0) for m, v in zip(mean, variance, strict=True)
    ]
    got = safe_expected_deviation(model, X, 0.6)
    assert got.tolist() == pytest.approx(expected, abs=1e-7)


def test_the_value_bound_excludes_a_lower_bound_of_exactly_zero():
    # mu - kappa sigma = 0.5 - 1 * 0.5 = 0 exactly: not above zero, so excluded.
    mean = torch.tensor([0.5, 0.5], dtype=torch.float64).reshape(2, 1, 1)
    variance = torch.tensor([0.25, 0.0625], dtype=torch.float64).reshape(2, 1, 1)
    space = ActionSpace(["a"], ["x"], max_length=1)
    safe = safe_expected_deviation(
        mock(mean, variance),
        torch.zeros(2, 1, 3).double(),
        0.4,
        kappa=1.0,
        space=space,
        state_dim=1,
    )
    assert torch.isneginf(safe[0]) and torch.isfinite(safe[1])


# ------------------------------------------- the search with filters and extras
def test_optimize_neighborhood_admits_from_the_posterior_the_values_came_from():
    model, X = mixture_model()
    space = MIXTURE_SPACE
    state = X[0, 0, :2]
    start = space.parse("grasp:a push:b")
    acq = ExpectedDeviation(model, best_f=0.6)
    cands = [start, *space.neighbors(start)]
    rows = torch.cat([state.expand(len(cands), -1), space.encode(cands)], -1).unsqueeze(-2)
    values, mean, variance = acq.moments(rows)
    seen = []

    def admit(Xa, m, v):
        seen.append((Xa, m, v))
        return m - 1.0 * v.sqrt() > 0

    best, value = optimize_neighborhood(acq, space, state, start, admit=admit)
    ((Xa, m, v),) = seen
    assert torch.equal(Xa, rows) and torch.allclose(m, mean) and torch.allclose(v, variance)
    inside = mean - variance.sqrt() > 0
    assert inside.any() and not inside.all()
    masked = values.masked_fill(~inside, float("-inf"))
    assert best == cands[int(masked.argmax())]
    assert value == pytest.approx(float(masked.max()))
    # Admitting everything is the plain search; admitting nothing finds nothing.
    everything = optimize_neighborhood(
        acq, space, state, start, admit=lambda Xa, m, v: torch.ones(Xa.shape[0], dtype=torch.bool)
    )
    assert everything == optimize_neighborhood(acq, space, state, start)
    nothing = lambda Xa, m, v: torch.zeros(Xa.shape[0], dtype=torch.bool)  # noqa: E731
    assert optimize_neighborhood(acq, space, state, start, admit=nothing) is None


def test_optimize_neighborhood_adds_the_extra_candidates_once():
    space = ActionSpace(["a", "b"], ["x", "y", "z"], max_length=4)
    start = space.parse("a:x")
    far = space.parse("b:z b:z b:z")  # three edits away
    far_code = space.encode(far)[0]
    sizes = []

    def mean_fn(X):
        sizes.append(X.shape[0])
        return 0.2 + 0.6 * (X[..., 1:] == far_code).all(-1).to(X.dtype)

    model = _FunctionModel(mean_fn, lambda X: torch.full(X.shape[:-1], 1e-4, dtype=X.dtype))
    acq = ExpectedDeviation(model, best_f=0.2)
    state = torch.zeros(1, dtype=torch.float64)
    n = 1 + len(space.neighbors(start))
    assert far not in space.neighbors(start)
    assert optimize_neighborhood(acq, space, state, start)[0] != far
    sizes.clear()
    # An extra already in the neighbourhood (the start) is not repeated.
    best, _ = optimize_neighborhood(acq, space, state, start, extra=[far, start])
    assert best == far and sizes == [n + 1]
    sizes.clear()
    best, _ = optimize_neighborhood(acq, space, state, start, extra=[start], admit=None)
    assert sizes == [n]


def test_nan_and_non_finite_values_are_reported():
    nan = mock(torch.full((2, 1, 1), float("nan")), torch.ones(2, 1, 1))
    with pytest.raises(RuntimeError, match=r"^expected deviation is NaN for some candidates$"):
        expected_deviation_and_posterior(nan, torch.zeros(2, 1, 1), 0.5)
    space = ActionSpace(["a"], ["x", "y"], max_length=2)
    inf = _FunctionModel(
        lambda X: torch.full(X.shape[:-1], float("inf"), dtype=X.dtype),
        lambda X: torch.ones(X.shape[:-1], dtype=X.dtype),
    )
    with pytest.raises(
        RuntimeError, match=r"^the acquisition function returned non-finite values$"
    ):
        optimize_neighborhood(
            ExpectedDeviation(inf, best_f=0.0), space, torch.zeros(1).double(), space.parse("a:x")
        )


def test_a_posterior_transform_reaches_botorch():
    """Keyword arguments go to BoTorch: here a scaling of the posterior by 2."""
    from botorch.acquisition.objective import ScalarizedPosteriorTransform

    mean = torch.tensor([0.3, 0.6], dtype=torch.float64)
    variance = torch.tensor([0.04, 0.01], dtype=torch.float64)

    class Transformed(_FunctionModel):
        def posterior(self, X, posterior_transform=None, **kwargs):
            post = super().posterior(X)
            return post if posterior_transform is None else posterior_transform(post)

    model = Transformed(lambda X: mean[X[..., 0].long()], lambda X: variance[X[..., 0].long()])
    transform = ScalarizedPosteriorTransform(weights=torch.tensor([2.0], dtype=torch.float64))
    X = torch.tensor([0.0, 1.0], dtype=torch.float64).reshape(2, 1, 1)
    ed = ExpectedDeviation(model, best_f=0.9, posterior_transform=transform)(X)
    edeg = ExpectedDegradation(model, best_f=0.9, posterior_transform=transform)(X)
    for i in range(2):
        m, v = 2 * float(mean[i]), 4 * float(variance[i])
        assert float(ed[i]) == pytest.approx(reference_ed(m, v, 0.9, 1.0), abs=1e-7)
        assert float(edeg[i]) == pytest.approx(quadrature(m, math.sqrt(v), 0.9)[1], abs=1e-7)


@pytest.mark.parametrize("dtype", DTYPES)
def test_neighborhood_inputs(dtype):
    from ilrl.acquisition import neighborhood_inputs

    space = ActionSpace(["a", "b"], ["x", "y"], max_length=3)
    start = space.parse("a:x b:y")
    state = torch.tensor([0.25, 0.75], dtype=dtype)
    X = neighborhood_inputs(space, state, start)
    cands = [start, *space.neighbors(start)]
    assert X.shape == (len(cands), 1, 2 + space.dim) and X.dtype == dtype
    assert (X[:, 0, :2] == state).all()
    assert space.decode(X[:, 0, 2:]) == cands  # the start first, by default
    without = neighborhood_inputs(space, state, start, include_start=False)
    assert space.decode(without[:, 0, 2:]) == cands[1:]
    with pytest.raises(
        ValueError, match=r"^state must be a 1-d tensor of features, got shape \(1, 2\)$"
    ):
        neighborhood_inputs(space, state[None], start)


def test_optimize_neighborhood_without_the_start():
    """The start is the best candidate, but excluded: the best neighbour wins."""
    space = ActionSpace(["a"], ["x", "y", "z"], max_length=2)
    start = space.parse("a:x")
    code = space.encode(start)[0]
    second = space.encode(space.parse("a:z"))[0]

    def mean_fn(X):
        seq = X[..., 1:]
        return 0.2 + 0.6 * (seq == code).all(-1).to(X.dtype) + 0.3 * (seq == second).all(-1)

    model = _FunctionModel(mean_fn, lambda X: torch.full(X.shape[:-1], 1e-4, dtype=X.dtype))
    acq = ExpectedDeviation(model, best_f=0.5)
    state = torch.zeros(1, dtype=torch.float64)
    assert optimize_neighborhood(acq, space, state, start)[0] == start
    best, _ = optimize_neighborhood(acq, space, state, start, include_start=False)
    assert best == space.parse("a:z")


@pytest.mark.parametrize("key", ["best_f", "q_max"])
@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
def test_expected_deviation_refuses_non_finite_reference_values(key, value):
    # Issue 16: a NaN or infinite best_f or q_max gave NaN silently.
    from ilrl.acquisition import ExpectedDeviation

    model = MockModel(MockPosterior(mean=torch.zeros(1, 1), variance=torch.ones(1, 1)))
    kwargs = {"best_f": 0.5, "q_max": 1.0, key: value}
    with pytest.raises(ValueError, match=f"{key} must be finite"):
        ExpectedDeviation(model, **kwargs)
