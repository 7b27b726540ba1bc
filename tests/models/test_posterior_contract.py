"""MixturePosterior and MixtureQModel against BoTorch's Posterior and Model contracts."""

from __future__ import annotations

import pytest
import torch

from _numerics import mean_rounding
from ilrl.actions import ActionSpace
from ilrl.models import MixtureQModel

SPACE = ActionSpace(["grasp", "push", "lift"], ["a", "b", "c"], max_length=4)
SEQ_A = SPACE.parse("grasp:a push:b")
SEQ_B = SPACE.parse("grasp:a lift:c push:b")


def inputs(states, seqs, dtype=torch.float64):
    S = torch.as_tensor(states, dtype=dtype).reshape(-1, 2)
    return torch.cat([S, SPACE.encode(seqs, dtype=dtype)], -1)


def model():
    X = inputs([[0.3, 0.4], [0.35, 0.45], [0.6, 0.5], [0.62, 0.55]], [SEQ_A, SEQ_B] * 2)
    Y = torch.tensor([[0.8], [0.6], [-1.0], [-0.5]], dtype=torch.float64)
    return MixtureQModel(X, Y, state_dim=2, max_length=SPACE.max_length)


@pytest.mark.parametrize("sample_shape", [torch.Size([]), torch.Size([5]), torch.Size([2, 3])])
def test_extended_shape_is_the_shape_of_a_draw(sample_shape):
    """BoTorch's samplers size their base samples by ``_extended_shape``."""
    Q = inputs(torch.rand(6, 2, generator=torch.Generator().manual_seed(0)), [SEQ_A, SEQ_B] * 3)
    post = model().posterior(Q.reshape(2, 3, -1))
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        draw = post.rsample(sample_shape if len(sample_shape) else None)
    expected = (sample_shape if len(sample_shape) else torch.Size([1])) + torch.Size([2, 3, 1])
    assert draw.shape == expected
    assert post._extended_shape(sample_shape) == sample_shape + torch.Size([2, 3, 1])


def test_rsample_draws_each_point_from_its_own_mixture():
    """Three points per batch (``q`` differs from the two components): each point's
    draws have its own mixture mean and variance."""
    Q = inputs([[0.31, 0.41], [0.5, 0.5], [0.61, 0.52]] * 2, [SEQ_A, SEQ_B, SEQ_A] * 2)
    post = model().posterior(Q.reshape(2, 3, -1))
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(2)
        draws = post.rsample(torch.Size([200_000]))
    assert draws.shape == (200_000, 2, 3, 1)
    assert torch.allclose(draws.mean(0), post.mean, atol=0.01)
    assert torch.allclose(draws.var(0), post.variance, atol=0.01, rtol=0.02)


def test_posterior_is_differentiable_in_the_state():
    """Gradients of the mean and variance with respect to the query's state
    features agree with central finite differences."""
    m = model()
    q = inputs([[0.45, 0.5]], [SEQ_A])
    x = q.clone().requires_grad_(True)
    post = m.posterior(x)
    g_mean, g_var = (
        torch.autograd.grad(post.mean.sum(), x, retain_graph=True)[0],
        torch.autograd.grad(post.variance.sum(), x)[0],
    )
    h = 1e-6
    for j in range(2):
        step = torch.zeros_like(q)
        step[0, j] = h
        with torch.no_grad():
            up, down = m.posterior(q + step), m.posterior(q - step)
        fd_mean = float(up.mean - down.mean) / (2 * h)
        fd_var = float(up.variance - down.variance) / (2 * h)
        assert float(g_mean[0, j]) == pytest.approx(fd_mean, rel=1e-4, abs=1e-6)
        assert float(g_var[0, j]) == pytest.approx(fd_var, rel=1e-4, abs=1e-6)
    assert abs(float(g_mean[0, 0])) > 1e-3  # the test point is where the mean moves


@pytest.mark.parametrize("n_success", [1, 3])
def test_positive_mean_upper_bound_sees_a_close_failure(n_success):
    """A weak success next to a failure of the same sequence, under a high prior
    mean: at the success the failure GP's mean is far below its prior (the failure
    speaks there), and the bound is the larger of the two component means, each
    from its GP's own prediction."""
    states = [*[[0.5, 0.5], [0.9, 0.1], [0.1, 0.9]][:n_success], [0.52, 0.5]]
    X = inputs(states, [SEQ_A] * (n_success + 1))
    Y = torch.tensor([[0.1]] * n_success + [[-1.0]], dtype=torch.float64)
    m = MixtureQModel(
        X, Y, state_dim=2, max_length=SPACE.max_length, failure_lengthscale=0.1, prior_mean=0.5
    )
    positives = m.success_gp.train_X
    with torch.no_grad():
        mu_s = m.success_gp.predict(positives)[0]
        mu_f = m.failure_gp.predict(positives)[0]
    assert float(mu_f[0]) < -0.5  # the failure is close: its GP speaks at the success
    bound = m.positive_mean_upper_bound()
    assert float(bound[0]) < 0.5  # neither component's mean there is the prior's
    # y - noise * alpha against the GPs' K alpha: they differ by the solve's residual.
    assert torch.allclose(bound, torch.maximum(mu_s, mu_f), rtol=0, atol=2 * mean_rounding(m))
