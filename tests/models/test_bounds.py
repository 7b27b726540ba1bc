"""Variance brackets from a pivoted factor, and the exact answers found through them.

References: a plain Python pivoted Cholesky, the exact posterior of the same
model without brackets (``bound_rank=None``), brute-force argmaxes, and a grid
over each bracket for the expected deviation. A bracket must contain the exact
value up to rounding of the exact sum (its own slack covers that), so the
containment checks allow nothing beyond 1e-12; answers found through brackets
must equal the exact ones, index for index.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from ilrl.acquisition import (
    ExpectedDeviation,
    expected_deviation,
    expected_deviation_bounds,
    neighborhood_inputs,
    optimize_neighborhood,
)
from ilrl.models import MixtureQModel
from ilrl.models._lowrank import pivoted_cholesky
from ilrl.models.gp import _pivoted_cholesky
from models.test_gp_inverse import SPACE, STATE_DIM, experiences

KW = dict(state_dim=STATE_DIM, max_length=SPACE.max_length, weighting="precision")


def model(n: int = 160, bound_rank: int | None = 8, seed: int = 0, **kw) -> MixtureQModel:
    X, Y = experiences(n, seed)
    return MixtureQModel(X, Y, inverse_from=30, bound_rank=bound_rank, **{**KW, **kw})


def state(seed: int) -> torch.Tensor:
    return torch.rand(STATE_DIM, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)


def candidates(m: MixtureQModel, s: torch.Tensor) -> torch.Tensor:
    start = SPACE.decode(m.success_gp.train_X[0, STATE_DIM:])[0]
    return neighborhood_inputs(SPACE, s, start)[:, 0]


# ---------------------------------------------------------------- the factor
def reference_pivoted(M: np.ndarray, rank: int) -> tuple[np.ndarray, np.ndarray]:
    M = M.copy()
    U = M.shape[0]
    L = np.zeros((U, 0))
    for _ in range(rank):
        residual = M - L @ L.T
        d = np.clip(np.diagonal(residual), 0, None)
        j = int(np.argmax(d))
        if d[j] <= 4 * U * np.finfo(float).eps * np.diagonal(M).max():
            break
        L = np.hstack([L, (residual[:, j] / np.sqrt(d[j]))[:, None]])
    return L, np.clip(np.diagonal(M - L @ L.T), 0, None)


@pytest.mark.parametrize("rank", [1, 5, 20, 40])
def test_pivoted_cholesky_equals_the_plain_algorithm_and_leaves_a_psd_remainder(rank):
    rng = np.random.default_rng(rank)
    B = rng.standard_normal((40, 12)) * np.logspace(0, -6, 12)  # a decaying spectrum
    M = B @ B.T + 1e-9 * np.eye(40)
    L, remaining = pivoted_cholesky(M, rank)
    L_ref, remaining_ref = reference_pivoted(M, rank)
    assert L.shape == L_ref.shape
    # Columns past the spectrum's cliff carry rounding divided by a tiny pivot; their
    # products with themselves and the remainder do not.
    np.testing.assert_allclose(L[:, :5], L_ref[:, :5], rtol=0, atol=1e-12)
    np.testing.assert_allclose(L @ L.T, L_ref @ L_ref.T, rtol=0, atol=1e-12)
    np.testing.assert_allclose(remaining, remaining_ref, rtol=0, atol=1e-12)
    E = M - L @ L.T
    assert np.linalg.eigvalsh(E).min() >= -1e-12
    np.testing.assert_allclose(np.diagonal(E), remaining, rtol=0, atol=1e-12)


def test_pivoted_cholesky_stops_at_the_rank_of_the_matrix():
    B = np.random.default_rng(0).standard_normal((30, 4))
    L, remaining = pivoted_cholesky(B @ B.T, 30)
    assert L.shape == (30, 4)
    np.testing.assert_allclose(L @ L.T, B @ B.T, rtol=0, atol=1e-10)
    assert remaining.max() <= 1e-10
    assert pivoted_cholesky(np.zeros((5, 5)), 3)[0].shape == (5, 0)


def test_the_components_factor_is_float64_of_the_matrix_dtype():
    M = torch.eye(6, dtype=torch.float64) * torch.arange(1, 7, dtype=torch.float64)
    L, remaining, rounding = _pivoted_cholesky(M, 2)
    assert L.dtype == torch.float64 and L.shape == (6, 2)
    assert torch.allclose(remaining, torch.tensor([1.0, 2, 3, 4, 0, 0], dtype=torch.float64))
    assert bool((rounding > 0).all())


# ------------------------------------------------------------- the brackets
@pytest.mark.parametrize("rank", [1, 4, 16, 200])
@pytest.mark.parametrize("seed", [0, 1])
def test_component_brackets_hold_the_exact_variance_and_the_mean_is_exact(rank, seed):
    m = model(seed=seed)
    for gp in (m.success_gp, m.failure_gp):
        assert gp.keeps_inverse
        for k in range(3):
            X = candidates(m, state(10 * seed + k))
            mean, lo, hi, prior = gp.predict_bounds(X, rank)
            exact_mean, var, exact_prior = gp.predict(X)
            assert torch.allclose(mean, exact_mean, rtol=0, atol=1e-12)
            assert torch.equal(prior, exact_prior)
            assert bool((lo <= var + 1e-12).all() and (var <= hi + 1e-12).all())
            if rank >= X.shape[0]:  # a full factor: only the rounding slack is left
                assert float((hi - lo).max()) <= 1e-9


def test_brackets_narrow_with_the_rank():
    m = model()
    X = candidates(m, state(3))
    widths = [
        float((lambda b: (b[2] - b[1]).mean())(m.success_gp.predict_bounds(X, rank)))
        for rank in (1, 4, 16, 64)
    ]
    assert widths == sorted(widths, reverse=True) and widths[-1] < 1e-3 * widths[0]


def test_no_brackets_without_the_inverse_or_one_state():
    X, Y = experiences(60)
    small = MixtureQModel(X, Y, **KW)  # below INVERSE_FROM: the factor
    assert small.success_gp.predict_bounds(candidates(small, state(0)), 8) is None
    assert small.posterior_bounds(candidates(small, state(0))) is None
    m = model()
    several = torch.cat([candidates(m, state(0))[:5], candidates(m, state(1))[:5]])
    assert m.success_gp.predict_bounds(several, 8) is None
    assert model(bound_rank=None).posterior_bounds(candidates(m, state(0))) is None


@pytest.mark.parametrize("weighting", ["precision", "reduction"])
@pytest.mark.parametrize("rank", [1, 8, 64])
def test_mixture_brackets_hold_the_exact_mean_and_variance(weighting, rank):
    m = model(bound_rank=rank, weighting=weighting)
    for k in range(4):
        X = candidates(m, state(k))
        mean_lo, mean_hi, var_lo, var_hi = m.posterior_bounds(X)
        post = m.posterior(X.unsqueeze(-2))
        mean, var = post.mean.reshape(-1), post.variance.reshape(-1)
        assert bool((mean_lo <= mean).all() and (mean <= mean_hi).all())
        assert bool((var_lo <= var).all() and (var <= var_hi).all())


def test_bound_rank_is_checked():
    X, Y = experiences(20)
    for bad in (0, -3, True):
        with pytest.raises(ValueError, match="bound_rank must be a positive int or None"):
            MixtureQModel(X, Y, bound_rank=bad, **KW)


# ----------------------------------------------------- answers through them
@pytest.mark.parametrize("rank", [1, 2, 8, 256])
def test_mean_argmax_is_the_brute_force_argmax(rank):
    m = model(bound_rank=rank)
    codes = torch.unique(m.success_gp.train_X[:, STATE_DIM:], dim=0)
    for k in range(8):
        X = torch.cat([state(k).expand(codes.shape[0], -1), codes], -1)
        with torch.no_grad():
            means = m.posterior(X.unsqueeze(-2)).mean.reshape(-1)
        assert m.mean_argmax(X) == int(means.argmax())
        assert m.mean_argmax(candidates(m, state(k))) == int(
            m.posterior(candidates(m, state(k)).unsqueeze(-2)).mean.reshape(-1).argmax()
        )


def test_mean_argmax_checks_its_input():
    m = model()
    with pytest.raises(ValueError, match="N >= 1"):
        m.mean_argmax(candidates(m, state(0))[:0])


def test_expected_deviation_bounds_hold_over_a_grid_of_each_box():
    g = torch.Generator().manual_seed(0)
    for _ in range(200):
        mean_lo = torch.rand(1, generator=g, dtype=torch.float64) * 2 - 1
        mean_hi = mean_lo + torch.rand(1, generator=g, dtype=torch.float64) * 0.3
        sigma_lo = 0.01 + torch.rand(1, generator=g, dtype=torch.float64)
        sigma_hi = sigma_lo + torch.rand(1, generator=g, dtype=torch.float64) * 0.5
        best = float(torch.rand(1, generator=g)) * 1.4 - 0.2  # above q_max = 1 too
        lo, hi = expected_deviation_bounds(mean_lo, mean_hi, sigma_lo, sigma_hi, best, 1.0)
        means = torch.linspace(float(mean_lo), float(mean_hi), 25, dtype=torch.float64)
        sigmas = torch.linspace(float(sigma_lo), float(sigma_hi), 25, dtype=torch.float64)
        grid = expected_deviation(means[:, None], sigmas[None, :], best, 1.0)
        assert float(lo) <= float(grid.min()) + 1e-12
        assert float(grid.max()) <= float(hi) + 1e-12
    point = expected_deviation_bounds(
        torch.tensor([0.3]), torch.tensor([0.3]), torch.tensor([0.2]), torch.tensor([0.2]), 0.5
    )
    assert torch.allclose(point[0], point[1], rtol=0, atol=1e-12)


def safe(X, mean, variance):
    return mean - 2.0 * variance.clamp_min(0).sqrt() > 0


@pytest.mark.parametrize("rank", [1, 8, 256])
def test_the_search_through_brackets_equals_the_search_over_every_candidate(rank):
    m = model(bound_rank=rank)
    plain = copy.deepcopy(m)
    plain.bound_rank = None
    seen = []

    def admit(X, mean, variance):
        seen.append(X.shape[0])
        return safe(X, mean, variance)

    found_any = False
    for k in range(10):
        s = state(k)
        start = SPACE.decode(m.success_gp.train_X[k, STATE_DIM:])[0]
        best_f = float(m.posterior(candidates(m, s)[:1].unsqueeze(-2)).mean)
        for filt in (None, admit):
            a = optimize_neighborhood(
                ExpectedDeviation(m, best_f=best_f), SPACE, s, start, admit=filt
            )
            b = optimize_neighborhood(
                ExpectedDeviation(plain, best_f=best_f), SPACE, s, start, admit=filt
            )
            assert (a is None) == (b is None)
            if a is not None:
                found_any = True
                assert a[0] == b[0]
                assert a[1] == pytest.approx(b[1], rel=0, abs=1e-10)
    assert found_any
    # Through brackets the filter sees the two corners and then the few left, row by row.
    assert seen and min(seen) < max(seen)


def test_a_search_that_admits_nothing_finds_nothing():
    m = model()
    s = state(0)
    start = SPACE.decode(m.success_gp.train_X[0, STATE_DIM:])[0]
    acq = ExpectedDeviation(m, best_f=0.5)
    assert acq.bounds(candidates(m, s).unsqueeze(-2)) is not None
    nothing = optimize_neighborhood(acq, SPACE, s, start, admit=lambda X, mu, v: mu > 10)
    assert nothing is None


def test_the_failure_mean_at_positives_grows_with_the_data():
    # The n+ x n- cross-covariance is kept and grown past its spare room both ways.
    m = model(n=80)
    X, Y = experiences(400, seed=5)
    for i in range(0, 400, 2):
        m.add_observations(X[i : i + 2], Y[i : i + 2])
        if i % 40 == 0:
            gp_s, gp_f = m.success_gp, m.failure_gp
            direct = gp_f.cross_covariance(gp_s.train_X, gp_f.train_X) @ gp_f._alpha
            assert torch.allclose(m._failure_mean_part_at_positives(), direct, rtol=0, atol=1e-10)
    assert m._positive_memo["rows"] > 80 + 64 and m._positive_memo["cols"] > 64


def test_one_query_uses_the_memoised_products_of_its_state_and_leaves_them():
    m = model()
    gp = m.success_gp
    X = candidates(m, state(0))
    gp.predict(X)  # builds M at state 0
    held = gp._groups_memo
    plain = copy.deepcopy(gp)
    plain._groups_memo = None  # the dense row for a single query
    for one in (X[3:4], candidates(m, state(1))[5:6]):
        got, want = gp.predict(one), plain.predict(one)
        for a, b in zip(got, want, strict=True):
            assert torch.allclose(a, b, rtol=0, atol=1e-10)
        assert gp._groups_memo is held  # a query at another state did not evict it
