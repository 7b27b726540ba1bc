"""The local GPs of a large model (``local_from``) against brute force and the exact model.

A local GP is the exact GP of the ``neighbours`` experiences nearest the
query's state, so the references are exact GPs built by hand on the subset
that brute force picks. Those comparisons are rounding (1e-8, as for the
exact model's inverse). Against the exact model on all the data the local
model is an approximation: the bounds below are the errors measured on this
workload, with a margin, and a local GP's variance is never below the exact
one's (it conditions on less).
"""

from __future__ import annotations

import pytest
import torch
from gpytorch.kernels import RBFKernel, ScaleKernel

from ilrl.acquisition import neighborhood_inputs
from ilrl.decision import decide
from ilrl.models import MixtureQModel
from ilrl.models.gp import ExactGPComponent
from models.test_gp_inverse import SPACE, STATE_DIM, experiences

TOL = 1e-8
KW = dict(state_dim=STATE_DIM, max_length=5, weighting="precision")


def rbf_component(X, Y, **kw) -> ExactGPComponent:
    k = ScaleKernel(RBFKernel()).to(X.dtype)
    k.base_kernel.lengthscale = 0.3
    k.outputscale = 1.5

    def scores(keys, train):
        return torch.exp(-0.5 * torch.cdist(keys, train).square() / 0.09)

    return ExactGPComponent(
        k, X, Y, mean=0.2, noise=1e-3, local_key=lambda Q: Q, local_scores=scores, **kw
    )


@torch.no_grad()
def brute_force(kernel, X, Y, Xs, mean, noise):
    K = kernel(X).to_dense() + noise * torch.eye(X.shape[0], dtype=X.dtype)
    Ks = kernel(Xs, X).to_dense()
    mu = mean + Ks @ torch.linalg.solve(K, Y - mean)
    var = kernel(Xs, diag=True) - (Ks * torch.linalg.solve(K, Ks.mT).mT).sum(-1)
    return mu, var


def test_settings_are_checked() -> None:
    X, Y = experiences(10)
    k = ScaleKernel(RBFKernel()).double()
    with pytest.raises(ValueError, match="local_from needs local_key and local_scores"):
        ExactGPComponent(k, X[:, :3], Y, local_from=5)
    for bad in (0, 6):
        with pytest.raises(ValueError, match="neighbours must be between 1 and local_from=5"):
            rbf_component(X[:, :3], Y, local_from=5, neighbours=bad)


def test_the_neighbourhood_is_the_top_of_the_scores_ties_to_the_earlier() -> None:
    g = torch.Generator().manual_seed(1)
    S = torch.rand(60, 2, generator=g, dtype=torch.float64)
    S[30:40] = S[10]  # ties: ten copies of one state
    gp = rbf_component(S, torch.zeros(60, dtype=torch.float64), local_from=20, neighbours=15)
    got = gp.neighbourhood(S[10])
    d = (S - S[10]).square().sum(-1)
    ranked = sorted(range(60), key=lambda i: (float(d[i]), i))  # brute force
    assert got.tolist() == sorted(ranked[:15])


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_a_local_gp_is_the_exact_gp_of_its_neighbourhood(dtype) -> None:
    g = torch.Generator().manual_seed(2)
    X = torch.rand(200, 2, generator=g, dtype=torch.float64).to(dtype)
    Y = torch.sin(6 * X[:, 0]) + X[:, 1]
    gp = rbf_component(X, Y, local_from=100, neighbours=40)
    assert gp.is_local and gp._L is None and gp._store is None
    Q = torch.rand(7, 2, generator=g, dtype=torch.float64).to(dtype)
    with torch.no_grad():
        mean, var, _ = gp.predict(Q)
    tol = TOL if dtype == torch.float64 else 1e-3
    for i in range(7):
        idx = gp.neighbourhood(Q[i])
        assert idx.numel() == 40
        mu, v = brute_force(gp.covar_module, X[idx], Y[idx], Q[i : i + 1], 0.2, 1e-3)
        assert float(mean[i]) == pytest.approx(float(mu), abs=tol)
        assert float(var[i]) == pytest.approx(float(v), abs=tol)


def test_with_every_point_a_neighbour_it_is_the_exact_model() -> None:
    X, Y = experiences(300)
    exact = MixtureQModel(X, Y, local_from=None, **KW)
    local = MixtureQModel(X, Y, local_from=50, neighbours=50, **KW)
    for gp in (local.success_gp, local.failure_gp):
        assert gp.is_local
        gp.neighbours = 10**6  # every experience
    Xs, _ = experiences(40, seed=7)
    state = Xs[0, :STATE_DIM]
    search = neighborhood_inputs(SPACE, state, SPACE.parse("grasp:a push:b")).reshape(
        -1, X.shape[-1]
    )
    for Q in (Xs, search):
        with torch.no_grad():
            a, b = exact.posterior(Q.unsqueeze(-2)), local.posterior(Q.unsqueeze(-2))
        assert torch.allclose(a.mean, b.mean, atol=TOL, rtol=0)
        assert torch.allclose(a.variance, b.variance, atol=TOL, rtol=0)


def test_a_point_gets_the_same_posterior_alone_and_in_a_batch() -> None:
    X, Y = experiences(400, seed=3)
    model = MixtureQModel(X, Y, local_from=100, neighbours=60, **KW)
    state = X[5, :STATE_DIM]
    batch = neighborhood_inputs(SPACE, state, SPACE.parse("grasp:c lift:d push:a"))
    batch = batch.reshape(-1, X.shape[-1])
    mixed = torch.cat([batch[:20], X[:20]])  # one shared state and twenty others
    with torch.no_grad():
        together = model.posterior(mixed.unsqueeze(-2))
        alone = [model.posterior(mixed[i : i + 1].unsqueeze(-2)) for i in range(40)]
    mean = torch.cat([p.mean.reshape(-1) for p in alone])
    var = torch.cat([p.variance.reshape(-1) for p in alone])
    assert torch.allclose(together.mean.reshape(-1), mean, atol=1e-10, rtol=0)
    assert torch.allclose(together.variance.reshape(-1), var, atol=1e-10, rtol=0)


def test_a_local_variance_is_never_below_the_exact_one() -> None:
    g = torch.Generator().manual_seed(4)
    X = torch.rand(300, 2, generator=g, dtype=torch.float64)
    Y = torch.cos(5 * X.sum(-1))
    exact = rbf_component(X, Y)
    local = rbf_component(X, Y, local_from=100, neighbours=30)
    Q = torch.rand(50, 2, generator=g, dtype=torch.float64)
    _, v_exact, _ = exact.predict(Q)
    m_local, v_local, _ = local.predict(Q)
    m_exact, _, _ = exact.predict(Q)
    assert bool((v_local >= v_exact - 1e-10).all())
    # Thirty of 300 points at lengthscale 0.3: the error measured here is < 2e-2.
    assert float((m_local - m_exact).abs().max()) < 5e-2


def test_appending_past_local_from_equals_building_at_once() -> None:
    X, Y = experiences(260, seed=5)
    grown = MixtureQModel(X[:150], Y[:150], local_from=120, neighbours=80, **KW)
    assert not grown.success_gp.is_local
    for i in range(150, 260, 11):
        grown.add_observations(X[i : i + 11], Y[i : i + 11])
    built = MixtureQModel(X, Y, local_from=120, neighbours=80, **KW)
    assert grown.success_gp.is_local and grown.success_gp._L is None
    Q, _ = experiences(30, seed=8)
    with torch.no_grad():
        a, b = grown.posterior(Q.unsqueeze(-2)), built.posterior(Q.unsqueeze(-2))
    assert torch.equal(a.mean, b.mean) and torch.equal(a.variance, b.variance)


def test_predict_each_is_each_querys_own_exact_gp_of_its_neighbours() -> None:
    g = torch.Generator().manual_seed(7)
    X = torch.rand(150, 2, generator=g, dtype=torch.float64)
    Y = torch.sin(5 * X[:, 0]) - X[:, 1]
    gp = rbf_component(X, Y, local_from=100, neighbours=60)
    Q = torch.cat([X[:4], torch.rand(4, 2, generator=g, dtype=torch.float64)])
    mean, var, prior = gp.predict_each(Q, 12)
    for i in range(8):
        d = (X - Q[i]).square().sum(-1)
        idx = torch.tensor(sorted(sorted(range(150), key=lambda j: (float(d[j]), j))[:12]))
        mu, v = brute_force(gp.covar_module, X[idx], Y[idx], Q[i : i + 1], 0.2, 1e-3)
        assert float(mean[i]) == pytest.approx(float(mu), abs=TOL)
        assert float(var[i]) == pytest.approx(float(v), abs=TOL)
    assert torch.allclose(prior, torch.full((8,), 1.5, dtype=torch.float64))
    exact = rbf_component(X, Y)
    with pytest.raises(RuntimeError, match="predict_each needs a local component"):
        exact.predict_each(Q, 12)


def test_the_local_model_decides_as_the_exact_one_on_small_data() -> None:
    """Eq. (4) at 600 experiences, 150 neighbours: the same kind and example.

    The proposal (the known sequence with the highest mean here) is where the
    approximation shows: among 23 known sequences several lie within a few
    hundredths of the best, and a local GP that leaves out a sequence's data a
    little farther away ranks them otherwise (measured: 15 of 20 states give
    the same proposal). The bounds are the measured errors with a margin.
    """
    X, Y = experiences(600, seed=6)
    exact = MixtureQModel(X, Y, local_from=None, **KW)
    local = MixtureQModel(X, Y, local_from=200, neighbours=150, **KW)
    same_kind = same_example = 0
    errors = []
    for r in range(20):
        state = torch.rand(STATE_DIM, generator=torch.Generator().manual_seed(r), dtype=X.dtype)
        a = decide(exact, SPACE, state, exact.success_gp.train_X)
        b = decide(local, SPACE, state, local.success_gp.train_X)
        same_kind += a.kind == b.kind
        same_example += a.example_index == b.example_index
        cands = neighborhood_inputs(SPACE, state, SPACE.parse("grasp:a push:b"))
        with torch.no_grad():
            errors.append((exact.posterior(cands).mean - local.posterior(cands).mean).abs())
    err = torch.cat([e.reshape(-1) for e in errors])
    # Measured: 20 and 20; candidates' means off by 0.044 on average, 0.46 at most.
    assert same_kind >= 19 and same_example >= 19
    assert float(err.mean()) < 0.06
