"""The outcome model past ``fit_size`` outcomes: a subset-of-data fit, an extended factor.

References: the grid scored by hand on the evenly spaced subset, and a GP
refactorised from scratch with the fitted hyperparameters.
"""

from __future__ import annotations

import math

import pytest
import torch

from ilrl.models.outcome import OutcomeModel

D_S, L_MAX = 3, 2


def _rows(states: torch.Tensor, code: tuple[int, ...] = (1, 2, 0, 0)) -> torch.Tensor:
    codes = torch.tensor(code, dtype=states.dtype).expand(states.shape[0], -1)
    return torch.cat([states, codes], -1)


def _outcomes(n: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    S = torch.rand(n, D_S, generator=g, dtype=torch.float64)
    S[:, 2] = 0.5  # one task class
    # Works on the left half of the first feature, fails on the right, with 5 % flips.
    y = torch.where(S[:, 0] < 0.5, 1.0, -1.0).to(torch.float64)
    flip = torch.rand(n, generator=g, dtype=torch.float64) < 0.05
    return _rows(S), torch.where(flip, -y, y)


def _model(**kw) -> OutcomeModel:
    return OutcomeModel(D_S, L_MAX, continuous=(0, 1), context=(2,), **kw)


def _mll_by_hand(S: torch.Tensor, y: torch.Tensor, ell: float, noise: float) -> float:
    n = len(y)
    K = torch.exp(-0.5 * torch.cdist(S, S).square() / ell**2) + noise * torch.eye(n, dtype=S.dtype)
    dist = torch.distributions.MultivariateNormal(torch.zeros(n, dtype=S.dtype), K)
    return float(dist.log_prob(y))


def test_fit_size_is_checked() -> None:
    for bad in (1, 0, 2.5, True, "256"):
        with pytest.raises(ValueError, match="fit_size must be an int >= 2"):
            _model(fit_size=bad)


def test_below_fit_size_every_outcome_is_scored() -> None:
    X, y = _outcomes(40)
    small, large = _model(fit_size=40), _model(fit_size=1000)
    for m in (small, large):
        m.add(X, y)
    g_small = next(iter(small._groups.values()))
    g_large = next(iter(large._groups.values()))
    assert torch.equal(g_small.table, g_large.table)


def test_past_fit_size_the_grid_is_scored_on_evenly_spaced_outcomes() -> None:
    X, y = _outcomes(90)
    model = _model(fit_size=30)
    model.add(X, y)
    group = next(iter(model._groups.values()))
    rows = torch.linspace(0, 89, 30, dtype=torch.float64).round().long()
    assert rows.unique().numel() == 30 and int(rows[0]) == 0 and int(rows[-1]) == 89
    S, Y = X[rows][:, :2], y[rows]
    for i, ell in enumerate(model.lengthscales):
        for j, noise in enumerate(model.noises):
            assert float(group.table[i, j]) == pytest.approx(
                _mll_by_hand(S, Y, ell, noise), rel=1e-9, abs=1e-9
            )


def test_past_fit_size_it_rescores_after_growing_by_an_eighth() -> None:
    X, y = _outcomes(200)
    model = _model(fit_size=64)
    scored = []
    for i in range(200):
        model.add(X[i : i + 1], y[i : i + 1])
        scored.append(next(iter(model._groups.values())).scored_n)
    # Every outcome up to fit_size, then at 72 (= 64 * 9/8), 81, 92, ...
    expected, last = [], 0
    for n in range(1, 201):
        if n <= 64 or 8 * n >= 9 * last:
            last = n
        expected.append(last)
    assert scored == expected
    assert expected[63] == 64 and expected[71] == 72 and expected[70] == 64


def test_the_extended_factor_equals_a_fresh_one() -> None:
    X, y = _outcomes(300, seed=3)
    model = _model(fit_size=64)
    for i in range(0, 300, 7):
        model.add(X[i : i + 7], y[i : i + 7])
    group = next(iter(model._groups.values()))
    fit = group.fit
    assert fit is not None and fit.n == 300
    S = group.S
    K = torch.exp(-0.5 * torch.cdist(S, S).square() / fit.lengthscale**2)
    L = torch.linalg.cholesky(K + fit.noise * torch.eye(300, dtype=S.dtype))
    alpha = torch.cholesky_solve(group.y.unsqueeze(-1), L).squeeze(-1)
    # Bordering and refactorising sum in different orders: a few ulps of a
    # well-conditioned (noise >= 0.01) 300 x 300 factor.
    assert torch.allclose(group.L, L, rtol=1e-10, atol=1e-12)
    assert torch.allclose(group.alpha, alpha, rtol=1e-8, atol=1e-10)
    query = _rows(torch.tensor([[0.2, 0.5, 0.5], [0.8, 0.5, 0.5]], dtype=torch.float64))
    mean, var = model.predict(query)
    Ks = torch.exp(-0.5 * torch.cdist(query[:, :2], S).square() / fit.lengthscale**2)
    assert torch.allclose(mean, Ks @ alpha, rtol=1e-8, atol=1e-10)
    V = torch.linalg.solve_triangular(L, Ks.mT, upper=False)
    assert torch.allclose(var, (1 - V.square().sum(0)).clamp_min(0), rtol=1e-8, atol=1e-10)


def test_the_subset_fit_predicts_like_the_full_fit() -> None:
    """The approximation's error on this data: the same side of zero, means close."""
    X, y = _outcomes(320, seed=5)
    full, subset = _model(fit_size=320), _model(fit_size=80)
    for m in (full, subset):
        for i in range(0, 320, 80):
            m.add(X[i : i + 80], y[i : i + 80])
    g = torch.Generator().manual_seed(9)
    Q = torch.rand(400, D_S, generator=g, dtype=torch.float64)
    Q[:, 2] = 0.5
    Q = Q[(Q[:, 0] - 0.5).abs() > 0.1]  # away from the boundary, where the sign is clear
    m_full, _ = full.predict(_rows(Q))
    m_sub, _ = subset.predict(_rows(Q))
    assert bool(((m_full > 0) == (m_sub > 0)).all())
    # Measured: 0.23 (the subset fits noise 0.1 where all 320 fit 0.5).
    assert float((m_full - m_sub).abs().max()) < 0.3
    assert math.isfinite(float(m_sub.sum()))
