from __future__ import annotations

import warnings

import pytest
import torch
from gpytorch.kernels import RBFKernel, ScaleKernel

from ilrl.models.gp import ExactGPComponent

DTYPES = [torch.float32, torch.float64]
# Rank updates against one Cholesky, 40 points, noise 1e-3: float64 agrees to within
# cond(K) n eps |alpha|_1 ~ 3e3 * 40 * 2.2e-16 * 17 ~ 5e-10 at worst (1e-15 seen, at 1 and 2
# threads); float32's worst case is vacuous, 4e-6 is seen against 5 * 2e-4.
TOL = {torch.float32: 2e-4, torch.float64: 1e-10}


def rbf(dtype, lengthscale=0.3, outputscale=1.5):
    k = ScaleKernel(RBFKernel()).to(dtype)
    k.base_kernel.lengthscale = lengthscale
    k.outputscale = outputscale
    return k


def closed_form(kernel, X, Y, Xs, mean, noise):
    """Textbook GP posterior with a dense solve."""
    K = kernel(X).to_dense().double() + noise * torch.eye(X.shape[0], dtype=torch.float64)
    Ks = kernel(Xs, X).to_dense().double()
    mu = mean + Ks @ torch.linalg.solve(K, (Y.double() - mean))
    var = kernel(Xs, diag=True).double() - (Ks * torch.linalg.solve(K, Ks.mT).mT).sum(-1)
    return mu, var


@pytest.mark.parametrize("dtype", DTYPES)
def test_matches_closed_form(dtype):
    g = torch.Generator().manual_seed(0)
    X = torch.rand(30, 2, generator=g, dtype=dtype)
    Y = torch.sin(6 * X[:, 0]) + X[:, 1]
    Xs = torch.rand(4, 5, 2, generator=g, dtype=dtype)
    gp = ExactGPComponent(rbf(dtype), X, Y, mean=0.3, noise=1e-2)
    mu, var, prior_var = gp.predict(Xs)
    assert mu.shape == var.shape == prior_var.shape == (4, 5) and mu.dtype == dtype
    ref_mu, ref_var = closed_form(gp.covar_module, X, Y, Xs.reshape(-1, 2), 0.3, 1e-2)
    assert torch.allclose(mu.double().reshape(-1), ref_mu, atol=TOL[dtype] * 10)
    assert torch.allclose(var.double().reshape(-1), ref_var, atol=TOL[dtype] * 10)
    assert torch.allclose(prior_var, torch.full_like(prior_var, 1.5))


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("k", [1, 3])
def test_append_equals_refit(dtype, k):
    g = torch.Generator().manual_seed(1)
    X = torch.rand(40, 3, generator=g, dtype=dtype)
    Y = X.sum(-1).cos()
    Xs = torch.rand(7, 1, 3, generator=g, dtype=dtype)
    incremental = ExactGPComponent(rbf(dtype), X[:10], Y[:10], noise=1e-3)
    for i in range(10, 40, k):
        incremental.append(X[i : i + k], Y[i : i + k])
    full = ExactGPComponent(rbf(dtype), X, Y, noise=1e-3)
    assert incremental.num_train == 40
    for a, b in zip(incremental.predict(Xs), full.predict(Xs), strict=True):
        assert torch.allclose(a, b, atol=TOL[dtype] * 5, rtol=0)
    assert torch.allclose(incremental._L, full._L, atol=TOL[dtype] * 5)


@torch.no_grad()
def test_empty_predicts_prior_and_grows():
    X = torch.empty(0, 2, dtype=torch.float64)
    gp = ExactGPComponent(rbf(torch.float64), X, torch.empty(0, dtype=torch.float64), mean=-0.5)
    Xs = torch.rand(3, 2, generator=torch.Generator().manual_seed(2), dtype=torch.float64)
    mu, var, prior_var = gp.predict(Xs)
    assert torch.equal(mu, torch.full((3,), -0.5, dtype=torch.float64))
    assert torch.equal(var, prior_var)
    gp.append(Xs[:1], torch.tensor([2.0], dtype=torch.float64))
    mu, var, _ = gp.predict(Xs[:1])
    assert abs(float(mu[0]) - 2.0) < 1e-3 and float(var[0]) < 1e-3


@pytest.mark.parametrize("dtype", DTYPES)
def test_exact_duplicates_jitter_with_warning(dtype):
    X = torch.zeros(5, 2, dtype=dtype)
    Y = torch.ones(5, dtype=dtype)
    kernel = rbf(dtype)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gp = ExactGPComponent(kernel, X, Y, noise=1e-30)
        gp.append(X[:2], Y[:2])
    assert any("nearly singular" in str(w.message) for w in caught)
    mu, var, _ = gp.predict(X[:1])
    assert torch.isfinite(mu).all() and torch.isfinite(var).all() and (var >= 0).all()
    assert abs(float(mu[0]) - 1.0) < 1e-2


def test_bad_input():
    kernel = rbf(torch.float64)
    with pytest.raises(ValueError, match="noise must be positive"):
        ExactGPComponent(kernel, torch.zeros(1, 2), torch.zeros(1), noise=0.0)
    with pytest.raises(ValueError, match="train_Y must hold n values"):
        ExactGPComponent(kernel, torch.zeros(3, 2), torch.zeros(2))
    gp = ExactGPComponent(kernel, torch.zeros(1, 2, dtype=torch.float64), torch.zeros(1))
    with pytest.raises(ValueError, match="X must be k x 2"):
        gp.append(torch.zeros(1, 3, dtype=torch.float64), torch.zeros(1))
