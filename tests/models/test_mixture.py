from __future__ import annotations

import warnings

import pytest
import torch

from _numerics import mean_rounding
from ilrl.actions import ActionSpace
from ilrl.models import MixturePosterior, MixtureQModel

DTYPES = [torch.float32, torch.float64]
SPACE = ActionSpace(["grasp", "push", "lift"], ["a", "b", "c"], max_length=4)
STATE_DIM = 2
SEQ_A = SPACE.parse("grasp:a push:b")
SEQ_B = SPACE.parse("grasp:a lift:c push:b")


def inputs(states, seqs, dtype=torch.float64):
    S = torch.as_tensor(states, dtype=dtype).reshape(-1, STATE_DIM)
    A = SPACE.encode(seqs, dtype=dtype)
    return torch.cat([S, A], -1)


def gen(seed: int) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def model_of(X, Y, **kw):
    return MixtureQModel(X, Y, state_dim=STATE_DIM, max_length=SPACE.max_length, **kw)


def experiences(dtype=torch.float64):
    """Successes of SEQ_A around (0.2, 0.2); failures of SEQ_A around (0.8, 0.8)."""
    g = torch.Generator().manual_seed(0)
    s_ok = 0.2 + 0.03 * torch.randn(6, 2, generator=g)
    s_bad = 0.8 + 0.01 * torch.randn(4, 2, generator=g)
    X = torch.cat([inputs(s_ok, [SEQ_A] * 6, dtype), inputs(s_bad, [SEQ_A] * 4, dtype)])
    Y = torch.cat([torch.full((6, 1), 0.8), torch.full((4, 1), -1.0)]).to(dtype)
    return X, Y


@pytest.mark.parametrize("weighting", ["reduction", "precision"])
@pytest.mark.parametrize("dtype", DTYPES)
def test_mixture_limits(dtype, weighting):
    X, Y = experiences(dtype)
    model = model_of(X, Y, prior_mean=0.0, prior_variance=1.0, weighting=weighting)
    post = model.posterior(inputs([[0.2, 0.2], [0.8, 0.8], [5.0, 5.0]], [SEQ_A] * 3, dtype))
    mean, var = post.mean.squeeze(-1).detach(), post.variance.squeeze(-1).detach()
    assert mean.dtype == dtype
    assert mean[0] == pytest.approx(0.8, abs=0.05)  # near successes only
    assert mean[1] == pytest.approx(-1.0, abs=0.05)  # near failures only
    assert var[0] < 0.05 and var[1] < 0.05
    assert mean[2] == pytest.approx(0.0, abs=1e-4)  # far from all data: the prior
    assert var[2] == pytest.approx(1.0, abs=1e-4)
    w = post.weights
    assert w[0, 0] > 0.95 and w[1, 1] > 0.95
    assert torch.allclose(w.sum(-1), torch.ones(3, dtype=dtype))


@pytest.mark.parametrize("dtype", DTYPES)
def test_weights_follow_their_closed_forms(dtype):
    X, Y = experiences(dtype)
    Q = inputs([[0.3, 0.3], [0.5, 0.5], [0.7, 0.7]], [SEQ_A] * 3, dtype)
    for weighting in ("reduction", "precision"):
        model = model_of(X, Y, weighting=weighting, success_weight=0.7, failure_weight=0.3)
        _, variances, w = model.components(Q)
        prior = torch.stack(
            [gp.predict(Q)[2] for gp in (model.success_gp, model.failure_gp)], -1
        ).double()
        r = variances.double() / prior
        gain = 1 - r if weighting == "reduction" else 1 / r - 1
        expected = torch.tensor([0.7, 0.3], dtype=torch.float64) * (gain + 1e-6)
        expected = expected / expected.sum(-1, keepdim=True)
        tol = 1e-9 if dtype == torch.float64 else 1e-4
        assert torch.allclose(w.double(), expected, atol=tol, rtol=tol)


def test_precision_weighting_trusts_the_closer_evidence():
    """Successes right at the query and failures of the same sequence farther off.

    The fraction-of-variance rule gives the remote failures a weight that
    keeps the mixture's sigma large at a well-known good sequence; weighting by
    the precision each component adds lets the close successes decide.
    """
    s_ok = torch.tensor([[0.5, 0.5], [0.52, 0.5], [0.5, 0.52]])
    s_bad = torch.tensor([[0.62, 0.5], [0.5, 0.62], [0.62, 0.62]])
    X = torch.cat([inputs(s_ok, [SEQ_A] * 3), inputs(s_bad, [SEQ_A] * 3)])
    Y = torch.cat([torch.full((3, 1), 0.8), torch.full((3, 1), -1.0)]).double()
    q = inputs([[0.51, 0.51]], [SEQ_A]).unsqueeze(0)
    sd = {}
    for weighting in ("reduction", "precision"):
        model = model_of(X, Y, weighting=weighting, failure_lengthscale=0.1)
        post = model.posterior(q)
        sd[weighting] = float(post.variance.sqrt())
        w_f = float(post.weights[..., 1])
        if weighting == "precision":
            assert w_f < 0.01 and float(post.mean) > 0.75
        else:
            assert w_f > 0.05
    assert sd["precision"] < 0.5 * sd["reduction"]


def test_unknown_sequence_is_uncertain():
    X, Y = experiences()
    model = model_of(X, Y)
    post = model.posterior(inputs([[0.2, 0.2]] * 2, [SEQ_A, SEQ_B]))
    known, unknown = post.variance.squeeze().detach()
    assert unknown > 5 * known


@pytest.mark.parametrize("dtype", DTYPES)
def test_empty_components_predict(dtype):
    X, Y = experiences(dtype)
    Xq = inputs([[0.2, 0.2], [0.8, 0.8]], [SEQ_A] * 2, dtype)
    for mask in (Y.squeeze(-1) > 0, Y.squeeze(-1) <= 0):  # successes only, failures only
        model = model_of(X[mask], Y[mask], prior_mean=0.1, prior_variance=0.5)
        post = model.posterior(Xq)
        assert torch.isfinite(post.mean).all() and torch.isfinite(post.variance).all()
    model = model_of(X[:0], Y[:0], prior_mean=0.1, prior_variance=0.5)
    post = model.posterior(Xq)
    assert torch.allclose(post.mean, torch.full_like(post.mean, 0.1))
    assert torch.allclose(post.variance, torch.full_like(post.variance, 0.5))


def test_shapes():
    X, Y = experiences()
    model = model_of(X, Y)
    assert model.num_outputs == 1 and model.num_train == 10
    post = model.posterior(X)
    assert isinstance(post, MixturePosterior)
    assert post.mean.shape == post.variance.shape == (10, 1)
    Xb = X[:6].reshape(3, 2, -1)
    post = model.posterior(Xb)
    assert post.mean.shape == post.variance.shape == (3, 2, 1)
    single = model.posterior(X[:6].unsqueeze(-2))
    assert single.mean.shape == (6, 1, 1)
    assert torch.allclose(single.mean.reshape(-1), post.mean.reshape(-1))
    assert post.rsample(torch.Size([4])).shape == (4, 3, 2, 1)


@torch.no_grad()
def test_moments_match_monte_carlo():
    # A success and a failure of the same sequence close together, so that both
    # components weigh in between them.
    X = inputs([[0.50, 0.5], [0.56, 0.5]], [SEQ_A] * 2)
    Y = torch.tensor([[0.8], [-1.0]], dtype=torch.float64)
    model = model_of(X, Y)
    Xq = inputs([[0.52, 0.5], [0.54, 0.5], [0.6, 0.5]], [SEQ_A, SEQ_A, SEQ_B])
    post = model.posterior(Xq)
    assert (post.weights.min(-1).values > 0.2).all()
    # rsample draws from the global generator: seeded here, restored after.
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        draws = post.rsample(torch.Size([400_000]))
    assert torch.allclose(draws.mean(0), post.mean, atol=0.01)
    assert torch.allclose(draws.var(0), post.variance, atol=0.01, rtol=0.02)


@pytest.mark.parametrize("dtype", DTYPES)
def test_condition_on_observations_equals_refit(dtype):
    X, Y = experiences(dtype)
    base = model_of(X[:3], Y[:3])
    model = base
    for i in range(3, 10):
        model = model.condition_on_observations(X[i : i + 1], Y[i : i + 1])
    assert base.num_train == 3 and model.num_train == 10
    full = model_of(X, Y)
    Xq = inputs(torch.rand(8, 2, generator=gen(1)), [SEQ_A, SEQ_B] * 4, dtype).unsqueeze(-2)
    a, b = model.posterior(Xq), full.posterior(Xq)
    tol = 1e-4 if dtype == torch.float32 else 1e-9
    assert torch.allclose(a.mean, b.mean, atol=tol)
    assert torch.allclose(a.variance, b.variance, atol=tol)
    in_place = model_of(X[:3], Y[:3])
    in_place.add_observations(X[3:], Y[3:])
    assert torch.allclose(in_place.posterior(Xq).mean, b.mean, atol=tol)


def test_duplicates_do_not_crash():
    X = inputs([[0.3, 0.3]] * 5, [SEQ_A] * 5)
    Y = torch.full((5, 1), 0.7, dtype=torch.float64)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = model_of(X, Y, noise=1e-30)
    assert any("nearly singular" in str(w.message) for w in caught)
    post = model.posterior(X[:1])
    assert float(post.mean) == pytest.approx(0.7, abs=1e-2)
    model = model_of(X, Y)  # the default noise handles duplicates without jitter
    assert float(model.posterior(X[:1]).mean) == pytest.approx(0.7, abs=1e-3)


def test_fit_changes_hyperparameters():
    g = torch.Generator().manual_seed(3)
    S = torch.rand(20, 2, generator=g, dtype=torch.float64)
    X = inputs(S, [SEQ_A] * 10 + [SEQ_B] * 10)
    Y = (0.5 + 0.4 * torch.sin(4 * S[:, :1])).clamp_min(0.05)
    fixed = model_of(X, Y)
    fitted = model_of(X, Y, fit=True)
    ls_fixed = fixed.success_gp.covar_module.base_kernel
    ls_fit = fitted.success_gp.covar_module.base_kernel
    assert not torch.allclose(_lengthscale(ls_fixed), _lengthscale(ls_fit))
    post = fitted.posterior(X)
    assert torch.allclose(post.mean, Y, atol=0.05)


def _lengthscale(state_action_kernel):
    for name, value in state_action_kernel.named_parameters():
        if "lengthscale" in name:
            return value.detach()
    raise AssertionError("no lengthscale parameter")


def test_bad_input():
    X, Y = experiences()
    with pytest.raises(ValueError, match="train_X must be n x 10"):
        model_of(X[:, :-1], Y)
    with pytest.raises(ValueError, match="n x 1"):
        model_of(X, Y.squeeze(-1))
    with pytest.raises(TypeError, match="dtype"):
        model_of(X, Y.float())
    with pytest.raises(ValueError, match="finite"):
        model_of(X, torch.full_like(Y, float("nan")))
    with pytest.raises(ValueError, match="positive"):
        model_of(X, Y, noise=0.0)
    with pytest.raises(ValueError, match="weighting must be one of 'reduction', 'precision'"):
        model_of(X, Y, weighting="softmax")
    model = model_of(X, Y)
    with pytest.raises(ValueError, match=r"q x 10"):
        model.posterior(X[:, :5])
    with pytest.raises(TypeError, match="dtype"):
        model.posterior(X.float())


@pytest.mark.parametrize("dtype", DTYPES)
def test_memoised_predictions_equal_the_kernel_path(dtype):
    X, Y = experiences(dtype)
    model = model_of(X, Y)
    Xq = inputs(torch.rand(12, 2, generator=gen(2)), [SEQ_A, SEQ_B] * 6, dtype).unsqueeze(-2)
    with torch.no_grad():
        memo = [model.posterior(Xq) for _ in range(2)]  # the second call is all memo hits
    direct = model.posterior(Xq.clone().requires_grad_(True))  # gradients: the kernel itself
    tol = 1e-4 if dtype == torch.float32 else 1e-10
    for post in memo:
        assert torch.allclose(post.mean, direct.mean.detach(), atol=tol)
        assert torch.allclose(post.variance, direct.variance.detach(), atol=tol)


@pytest.mark.parametrize("dtype", DTYPES)
def test_one_state_many_sequences_equals_the_kernel_path(dtype):
    # The neighbourhood search's case: the factored covariance over the distinct
    # training sequences must give what the dense kernel path gives.
    X, Y = experiences(dtype)
    X = torch.cat([X, inputs(torch.rand(5, 2, generator=gen(3)), [SEQ_B] * 5, dtype)])
    Y = torch.cat([Y, torch.full((5, 1), 0.5, dtype=dtype)])
    model = model_of(X, Y)
    cands = [SEQ_A, *SPACE.neighbors(SEQ_A)]
    Xq = inputs([[0.3, 0.4]] * len(cands), cands, dtype).unsqueeze(-2)
    gp = model.success_gp
    with torch.no_grad():
        assert gp.factored_cross(Xq.squeeze(-2), gp.train_X) is not None
        fast = model.posterior(Xq)
    direct = model.posterior(Xq.clone().requires_grad_(True))
    tol = 1e-4 if dtype == torch.float32 else 1e-10
    assert torch.allclose(fast.mean, direct.mean.detach(), atol=tol)
    assert torch.allclose(fast.variance, direct.variance.detach(), atol=tol)


# ------------------------------------------------ closed forms of the mixture
def mixture_moments(means, variances, weights):
    """Mean and variance of a two-component Gaussian mixture, from its parts."""
    mean = (weights * means).sum(-1)
    second = (weights * (variances + means.square())).sum(-1)
    return mean, second - mean.square()


@pytest.mark.parametrize("dtype", DTYPES)
def test_observation_noise_adds_to_each_component(dtype):
    X, Y = experiences(dtype)
    model = model_of(X, Y)
    Q = inputs([[0.2, 0.2], [0.5, 0.5], [0.8, 0.8]], [SEQ_A, SEQ_B, SEQ_A], dtype)
    with torch.no_grad():
        means, variances, weights = model.components(Q)
        plain = model.posterior(Q)
        noisy = model.posterior(Q, observation_noise=True)
        noise = torch.tensor([[0.01], [0.02], [0.03]], dtype=dtype)
        given = model.posterior(Q, observation_noise=noise)
    tol = dict(
        atol=1e-5 if dtype == torch.float32 else 1e-12,
        rtol=1e-4 if dtype == torch.float32 else 1e-9,
    )
    mean, var = mixture_moments(means, variances, weights)
    assert torch.allclose(plain.mean.reshape(-1), mean, **tol)
    assert torch.allclose(plain.variance.reshape(-1), var, **tol)
    component_noise = torch.stack([model.success_gp.noise, model.failure_gp.noise]).reshape(-1)
    _, var_true = mixture_moments(means, variances + component_noise, weights)
    assert torch.allclose(noisy.variance.reshape(-1), var_true, **tol)
    assert torch.allclose(noisy.mean, plain.mean, **tol)
    # The same noise on both components: the mixture's variance grows by it.
    assert torch.allclose(given.variance.reshape(-1), var + noise.reshape(-1), **tol)


def test_posterior_refuses_what_it_does_not_support():
    from botorch.exceptions.errors import UnsupportedError

    X, Y = experiences()
    model = model_of(X, Y)
    Q = inputs([[0.5, 0.5]], [SEQ_A])
    assert torch.equal(model.posterior(Q, output_indices=[0]).mean, model.posterior(Q).mean)
    with pytest.raises(UnsupportedError, match=r"^MixtureQModel has one output; pass posterior"):
        model.posterior(Q, posterior_transform=object())
    with pytest.raises(UnsupportedError, match=r"got output_indices=\[1\]$"):
        model.posterior(Q, output_indices=[1])
    with pytest.raises(ValueError, match=r"^X must be \.\.\. x q x 10, got list$"):
        model.posterior(Q.tolist())
    with pytest.raises(ValueError, match=r"^X must be \.\.\. x q x 10, got \(10,\)$"):
        model.posterior(Q[0])


@pytest.mark.parametrize("with_failures", [True, False])
def test_positive_mean_upper_bound_is_the_larger_component_mean(with_failures):
    """At the success GP's inputs: max of the two component means (closed form)."""
    X, Y = experiences()
    if not with_failures:
        X, Y = X[:6], Y[:6]
    model = model_of(X, Y)
    positives = model.success_gp.train_X
    with torch.no_grad():
        means, _, _ = model.components(positives)
        mixture = model.posterior(positives.unsqueeze(-2)).mean.reshape(-1)
    bound = model.positive_mean_upper_bound()
    assert bound.shape == (positives.shape[0],)
    # The bound takes y - noise * alpha for K alpha: they differ by the Cholesky solve's
    # residual, ~3 n eps |K| |alpha|_1, within twice the summation bound.
    tol = 2 * mean_rounding(model)
    assert torch.allclose(bound, means.max(-1).values, rtol=0, atol=tol)
    assert (bound >= mixture - tol).all()


def test_rsample_shapes_and_moments_in_a_batch():
    X, Y = experiences()
    model = model_of(X, Y)
    Q = inputs([[0.52, 0.5], [0.3, 0.3], [0.6, 0.6], [0.8, 0.7]], [SEQ_A, SEQ_B] * 2)
    post = model.posterior(Q.reshape(2, 2, -1))
    assert post.rsample().shape == (1, 2, 2, 1)  # one draw by default
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(1)
        draws = post.rsample(torch.Size([200_000]))
    assert draws.shape == (200_000, 2, 2, 1)
    assert torch.allclose(draws.mean(0), post.mean, atol=0.01)
    assert torch.allclose(draws.var(0), post.variance, atol=0.01, rtol=0.02)


@pytest.mark.parametrize("key", ["prior_mean", "success_threshold", "success_weight"])
@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_non_finite_settings_are_refused(key, value):
    # Issue 16: prior_mean=nan gave NaN posteriors silently.
    X = inputs([[0.2, 0.2]], [SEQ_A])
    with pytest.raises(ValueError, match=f"{key} must be finite"):
        model_of(X, torch.tensor([[1.0]], dtype=torch.float64), **{key: value})
