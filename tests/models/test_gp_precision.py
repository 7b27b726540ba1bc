"""ExactGPComponent to float64 precision, and what it tells the caller."""

from __future__ import annotations

import warnings

import pytest
import torch
from gpytorch.kernels import RBFKernel, ScaleKernel
from linear_operator.utils.warnings import NumericalWarning

from ilrl.models.gp import ExactGPComponent


def rbf(lengthscale=0.3, outputscale=1.5):
    k = ScaleKernel(RBFKernel()).double()
    k.base_kernel.lengthscale = lengthscale  # set in float64: exact
    k.outputscale = outputscale
    return k


def closed_form(kernel, X, Y, Xs, mean, noise):
    """Textbook GP posterior, dense solves in float64."""
    K = kernel(X).to_dense() + noise * torch.eye(X.shape[0], dtype=torch.float64)
    Ks = kernel(Xs, X).to_dense()
    mu = mean + Ks @ torch.linalg.solve(K, Y - mean)
    var = kernel(Xs, diag=True) - (Ks * torch.linalg.solve(K, Ks.mT).mT).sum(-1)
    return mu, var


@torch.no_grad()
def test_float64_posterior_is_exact_to_float64():
    """A well-conditioned float64 GP agrees with the dense closed form to 1e-12,
    also where the prior mean matters (queries away from the data)."""
    g = torch.Generator().manual_seed(5)
    X = torch.rand(8, 2, generator=g, dtype=torch.float64) * 3  # well apart: well conditioned
    Y = torch.sin(2 * X[:, 0]) + X[:, 1]
    Xs = torch.cat([X[:3] + 0.05, torch.rand(4, 2, generator=g, dtype=torch.float64) * 3 + 0.5])
    gp = ExactGPComponent(rbf(), X, Y, mean=0.3, noise=0.1)
    mu, var, _ = gp.predict(Xs)
    ref_mu, ref_var = closed_form(gp.covar_module, X, Y, Xs, 0.3, 0.1)
    # Cholesky against LU, in any summation order: they differ by about
    # cond(K) n eps |alpha|_1 ~ 30 * 10 * 2.2e-16 * 5 ~ 3e-13 here, under 1e-12.
    assert torch.allclose(mu, ref_mu, atol=1e-12, rtol=0)
    assert torch.allclose(var, ref_var, atol=1e-12, rtol=0)
    gp.append(Xs[:2], Y[:2])  # and after a rank-2 update
    mu, var, _ = gp.predict(Xs)
    ref_mu, ref_var = closed_form(
        gp.covar_module, torch.cat([X, Xs[:2]]), torch.cat([Y, Y[:2]]), Xs, 0.3, 0.1
    )
    assert torch.allclose(mu, ref_mu, atol=1e-12, rtol=0)
    assert torch.allclose(var, ref_var, atol=1e-12, rtol=0)


@torch.no_grad()
def test_the_default_prior_mean_is_zero():
    X = torch.tensor([[0.0, 0.0]], dtype=torch.float64)
    gp = ExactGPComponent(rbf(), X, torch.tensor([1.0], dtype=torch.float64))
    mu, var, prior = gp.predict(torch.tensor([[9.0, 9.0]], dtype=torch.float64))
    assert float(mu[0]) == 0.0 and float(var[0]) == pytest.approx(float(prior[0]))


@torch.no_grad()
def test_append_refuses_mismatched_rows_and_takes_none():
    X = torch.rand(4, 2, generator=torch.Generator().manual_seed(6), dtype=torch.float64)
    Y = X.sum(-1)
    gp = ExactGPComponent(rbf(), X, Y)
    with pytest.raises(ValueError, match="Y must hold k values") as info:
        gp.append(X[:2], Y[:3])
    assert "(2, 2) and (3,)" in str(info.value)
    before = gp.predict(X + 0.1)
    gp.append(X[:0], Y[:0])  # nothing to add
    assert gp.num_train == 4
    for a, b in zip(before, gp.predict(X + 0.1), strict=True):
        assert torch.equal(a, b)


def test_jitter_warns_as_a_numerical_warning():
    X = torch.zeros(5, 2, dtype=torch.float64)
    Y = torch.ones(5, dtype=torch.float64)
    gp = ExactGPComponent(rbf(), X[:1], Y[:1], noise=1e-30)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gp.append(X, Y)  # duplicates of the one training input
    ours = [w for w in caught if "nearly singular" in str(w.message)]
    assert ours, [str(w.message) for w in caught]
    for w in ours:
        assert issubclass(w.category, NumericalWarning)
