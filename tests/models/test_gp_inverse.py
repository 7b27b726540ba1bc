"""The inverse-keeping exact GP (``inverse_from``) against the Cholesky-factor one and brute force.

Both hold the same exact posterior, so the tolerances are rounding: the bordered
inverse's error grows with the covariance's condition number, at most
``1 + n * outputscale / noise`` (about 1e6 here), times float64's 1e-16, times
the few hundred updates it has been through; 1e-8 leaves an order of magnitude
over that.
"""

from __future__ import annotations

import copy

import pytest
import torch
from gpytorch.kernels import RBFKernel, ScaleKernel

from ilrl.acquisition import expected_deviation_and_posterior, neighborhood_inputs
from ilrl.actions import ActionSpace
from ilrl.decision import decide, known_sequence_means
from ilrl.models import MixtureQModel
from ilrl.models.gp import ExactGPComponent

TOL = 1e-8
SPACE = ActionSpace(["grasp", "push", "lift"], ["a", "b", "c", "d"], max_length=5)
STATE_DIM = 3


def rbf(lengthscale=0.3, outputscale=1.5):
    k = ScaleKernel(RBFKernel()).double()
    k.base_kernel.lengthscale = lengthscale
    k.outputscale = outputscale
    return k


def brute_force(kernel, X, Y, Xs, mean, noise):
    K = kernel(X).to_dense() + noise * torch.eye(X.shape[0], dtype=torch.float64)
    Ks = kernel(Xs, X).to_dense()
    mu = mean + Ks @ torch.linalg.solve(K, Y - mean)
    var = kernel(Xs, diag=True) - (Ks * torch.linalg.solve(K, Ks.mT).mT).sum(-1)
    return mu, var


def experiences(n: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """Few distinct sequences in many states, 70 % successes, as a learner's data."""
    g = torch.Generator().manual_seed(seed)
    base = [SPACE.parse("grasp:a push:b"), SPACE.parse("grasp:c lift:d push:a")]
    pool = base + [seq for b in base for seq in SPACE.neighbors(b)[::7]]
    codes = SPACE.encode(pool)
    seqs = codes[torch.randint(0, codes.shape[0], (n,), generator=g)]
    S = torch.rand(n, STATE_DIM, generator=g, dtype=torch.float64)
    X = torch.cat([S, seqs], -1)
    ok = torch.rand(n, 1, generator=g, dtype=torch.float64) < 0.7
    Y = torch.where(ok, 0.5 + 0.4 * torch.rand(n, 1, generator=g, dtype=torch.float64), -1.0)
    return X, Y


@pytest.mark.parametrize("k", [1, 3])
@pytest.mark.parametrize("noise", [1e-2, 1e-4])
def test_bordered_inverse_matches_brute_force_and_the_factor(k, noise):
    g = torch.Generator().manual_seed(1)
    X = torch.rand(200, 2, generator=g, dtype=torch.float64)
    X[150:] = X[:50] + 1e-3 * torch.rand(50, 2, generator=g, dtype=torch.float64)  # near-copies
    Y = torch.sin(5 * X[:, 0]) + X[:, 1]
    Xs = torch.rand(9, 1, 2, generator=g, dtype=torch.float64)
    inverse = ExactGPComponent(rbf(), X[:10], Y[:10], mean=0.2, noise=noise, inverse_from=20)
    factor = ExactGPComponent(rbf(), X[:10], Y[:10], mean=0.2, noise=noise)
    assert not inverse.keeps_inverse
    for i in range(10, 200, k):
        inverse.append(X[i : i + k], Y[i : i + k])
        factor.append(X[i : i + k], Y[i : i + k])
        assert inverse.keeps_inverse == (inverse.num_train >= 20)
    # 180 appends outgrow the buffer's spare rows more than once.
    assert inverse.num_train == 200 and inverse._store.buffer.shape[0] < 250
    ref_mu, ref_var = brute_force(inverse.covar_module, X, Y, Xs.reshape(-1, 2), 0.2, noise)
    mu, var, _ = inverse.predict(Xs)
    assert torch.allclose(mu.reshape(-1), ref_mu, atol=TOL, rtol=0)
    assert torch.allclose(var.reshape(-1), ref_var.clamp_min(0), atol=TOL, rtol=0)
    for a, b in zip(inverse.predict(Xs), factor.predict(Xs), strict=True):
        assert torch.allclose(a, b, atol=TOL, rtol=0)


def test_set_train_data_past_the_threshold_keeps_the_inverse_and_resets():
    X = torch.rand(40, 2, generator=torch.Generator().manual_seed(2), dtype=torch.float64)
    Y = X.sum(-1).cos()
    gp = ExactGPComponent(rbf(), X[:5], Y[:5], inverse_from=30)
    assert not gp.keeps_inverse and gp.data_resets == 1
    gp.set_train_data(X, Y)
    assert gp.keeps_inverse and gp._L is None and gp.data_resets == 2
    gp.set_train_data(X[:5], Y[:5])
    assert not gp.keeps_inverse and gp._L is not None
    with pytest.raises(RuntimeError, match="Cholesky factor"):
        _ = gp.inverse
    with pytest.raises(ValueError, match="inverse_from"):
        ExactGPComponent(rbf(), X, Y, inverse_from=0)


def models(n: int, inverse_from: int = 40, packed_from: int | None = None):
    X, Y = experiences(n + 30)
    kw = dict(state_dim=STATE_DIM, max_length=SPACE.max_length, weighting="precision")
    fast = MixtureQModel(X[:n], Y[:n], inverse_from=inverse_from, packed_from=packed_from, **kw)
    exact = MixtureQModel(X[:n], Y[:n], inverse_from=None, **kw)
    return fast, exact, X, Y


def test_below_the_threshold_the_model_is_the_factor_bit_for_bit():
    X, Y = experiences(60)
    kw = dict(state_dim=STATE_DIM, max_length=SPACE.max_length, weighting="precision")
    default, exact = MixtureQModel(X, Y, **kw), MixtureQModel(X, Y, inverse_from=None, **kw)
    assert not default.success_gp.keeps_inverse
    state = torch.full((STATE_DIM,), 0.4, dtype=torch.float64)
    Xq = neighborhood_inputs(SPACE, state, SPACE.decode(X[0, STATE_DIM:])[0])
    a, b = default.posterior(Xq), exact.posterior(Xq)
    assert torch.equal(a.mean, b.mean) and torch.equal(a.variance, b.variance)


@pytest.mark.parametrize("packed_from", [None, 53])
def test_mixture_with_the_inverse_equals_the_factor_episode_by_episode(packed_from):
    # decide + the neighbourhood search + update, as the learner runs them: the
    # same decisions and picks, and posteriors equal to rounding, through the
    # factored (one state), dense (many states) and gradient paths. Packed from 53,
    # the success GP is built packed and the failure GP is packed on the way.
    fast, exact, X, Y = models(150, packed_from=packed_from)
    assert fast.success_gp.keeps_inverse and fast.failure_gp.keeps_inverse
    assert fast.success_gp.keeps_packed == (packed_from is not None)
    assert not fast.failure_gp.keeps_packed and fast.failure_gp.num_train == 50
    n = 150
    for episode in range(15):
        state = torch.rand(
            STATE_DIM, generator=torch.Generator().manual_seed(episode), dtype=torch.float64
        )
        results = []
        for model in (fast, exact):
            positives = model.success_gp.train_X
            a = decide(model, SPACE, state, positives, theta=0.3, alpha=0.5)
            seqs, means = known_sequence_means(model, SPACE, state, positives)
            X_c = neighborhood_inputs(SPACE, state, a.example_sequence)
            values, mean, var = expected_deviation_and_posterior(model, X_c, 0.5)
            with torch.no_grad():
                dense = model.posterior(positives[::3].unsqueeze(-2))
            X_g = X_c[:40].clone().requires_grad_(True)
            grad = model.posterior(X_g)
            (grad.mean.sum() + grad.variance.sum()).backward()
            results.append((a, seqs, means, values, mean, var, dense, grad, X_g.grad))
            model.add_observations(
                X[n + episode : n + episode + 1], Y[n + episode : n + episode + 1]
            )
        (a1, s1, m1, v1, mu1, var1, d1, g1, x1), (a2, s2, m2, v2, mu2, var2, d2, g2, x2) = results
        assert (a1.kind, a1.example_index, a1.proposal) == (a2.kind, a2.example_index, a2.proposal)
        assert s1 == s2 and int(v1.argmax()) == int(v2.argmax())
        for p, q in ((m1, m2), (v1, v2), (mu1, mu2), (var1, var2), (x1, x2)):
            assert torch.allclose(p, q, atol=TOL, rtol=0)
        for p, q in ((d1, d2), (g1, g2)):
            assert torch.allclose(p.mean.detach(), q.mean.detach(), atol=TOL, rtol=0)
            assert torch.allclose(p.variance.detach(), q.variance.detach(), atol=TOL, rtol=0)
    if packed_from is not None:
        assert fast.failure_gp.keeps_packed


def test_positive_posteriors_from_the_data_equal_the_posterior():
    fast, exact, X, Y = models(120)
    for step in range(12):  # successes and failures, so the bound's memo both grows and resets
        index = torch.arange(0, fast.success_gp.num_train, 2)
        from_data = fast.positive_posterior_mean(index)
        with torch.no_grad():
            posterior = exact.posterior(exact.success_gp.train_X[index].unsqueeze(-2)).mean
        assert torch.allclose(from_data, posterior.reshape(-1), atol=TOL, rtol=0)
        bound = fast.positive_mean_upper_bound()
        assert torch.allclose(bound, exact.positive_mean_upper_bound(), atol=TOL, rtol=0)
        assert bool((bound[index] >= from_data - TOL).all())
        for model in (fast, exact):
            model.add_observations(X[120 + step : 121 + step], Y[120 + step : 121 + step])
    assert exact.positive_posterior_mean(torch.arange(3)) is None


def test_conditioning_and_refitting_keep_the_inverse_exact():
    fast, exact, X, Y = models(100)
    new_X, new_Y = X[100:104], Y[100:104]
    conditioned = fast.condition_on_observations(new_X, new_Y)
    exact.add_observations(new_X, new_Y)
    assert fast.num_train == 100 and conditioned.num_train == 104
    assert conditioned.success_gp.keeps_inverse
    Xq = X[:50].unsqueeze(-2)
    with torch.no_grad():
        a, b = conditioned.posterior(Xq), exact.posterior(Xq)
    assert torch.allclose(a.mean, b.mean, atol=TOL, rtol=0)
    assert torch.allclose(a.variance, b.variance, atol=TOL, rtol=0)
    for gp in (conditioned.success_gp, conditioned.failure_gp):
        gp.set_train_data(gp.train_X, gp.train_Y)  # what fit() does after fitting
        assert gp.keeps_inverse == (gp.num_train >= 40)
    with torch.no_grad():
        c = conditioned.posterior(Xq)
    assert torch.allclose(c.mean, b.mean, atol=TOL, rtol=0)


def test_rank_one_terms_kept_aside_change_no_prediction():
    # Appends keep their b b^T / s aside (up to _PENDING) instead of updating all n^2
    # entries; every reader includes them, and adding them to the stored inverse
    # changes predictions by rounding only.
    fast, exact, X, _ = models(100)
    new_X, new_Y = experiences(60, seed=7)
    gp = fast.success_gp
    state = torch.full((STATE_DIM,), 0.45, dtype=torch.float64)
    Xq = neighborhood_inputs(SPACE, state, SPACE.decode(X[0, STATE_DIM:])[0])[:, 0]
    several = X[100:130]  # many states: the dense path
    seen = []
    for step in range(60):
        ok = new_Y[step, 0] > 0
        for model in (fast, exact):
            model.add_observations(new_X[step : step + 1], new_Y[step : step + 1])
        if not ok:
            continue
        seen.append(len(gp._pending))
        before = [gp.predict(Xq), gp.predict(several), gp.inverse_diagonal().clone()]
        bounds = gp.predict_bounds(Xq, 8)
        twin = copy.deepcopy(gp)
        twin._flush()
        assert twin._pending == []
        after = [twin.predict(Xq), twin.predict(several), twin.inverse_diagonal()]
        for p, q in zip(before[:2], after[:2], strict=True):
            for a, b in zip(p, q, strict=True):
                assert torch.allclose(a, b, atol=TOL, rtol=0)
        assert torch.allclose(before[2], after[2], atol=TOL * 1e4, rtol=1e-10)
        # The brute-force posterior of the exact model is inside the brackets.
        _, var, _ = exact.success_gp.predict(Xq)
        assert bool((bounds[1] <= var + TOL).all() and (var <= bounds[2] + TOL).all())
    assert (max(seen) >= 2 and 0 in seen) or 1 in seen
