"""The outcome model against brute force: scipy's likelihood, a dense solve, an exhaustive fit."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.stats import multivariate_normal

from ilrl.models.outcome import OutcomeModel

STATE_DIM, MAX_LENGTH = 3, 2  # features: x, y (continuous), class (context)
CONTINUOUS, CONTEXT = (0, 1), (2,)


def model(**kwargs):
    return OutcomeModel(STATE_DIM, MAX_LENGTH, continuous=CONTINUOUS, context=CONTEXT, **kwargs)


def rows(states, code, cls=0.0):
    """Inputs of one sequence ``code`` (a ``2 * MAX_LENGTH`` list of ids) at 2-d states."""
    S = torch.as_tensor(states, dtype=torch.float64).reshape(-1, 2)
    ctx = torch.full((S.shape[0], 1), cls, dtype=torch.float64)
    A = torch.as_tensor(code, dtype=torch.float64).expand(S.shape[0], -1)
    return torch.cat([S, ctx, A], -1)


LIFT, PUSH = [0, 1, 3, 3], [2, 1, 3, 3]


def log_evidence(S, y, ell, noise):
    K = np.exp(-0.5 * ((S[:, None] - S[None]) ** 2).sum(-1) / ell**2) + noise * np.eye(len(y))
    return multivariate_normal(mean=np.zeros(len(y)), cov=K).logpdf(y)


def log_prior(ell, median, width):
    return -0.5 * ((math.log(ell) - math.log(median)) / width) ** 2


def brute_force_fit(m, groups):
    """The fit of :meth:`OutcomeModel._refit` by enumerating every grid point with scipy."""
    free = [(S, y) for S, y, capped in groups if not capped]
    best_median = m.lengthscale
    if free:
        totals = []
        for med in m.lengthscales:
            total = log_prior(med, m.lengthscale, m.prior_width)
            for S, y in free:
                total += max(
                    log_evidence(S, y, ell, noise) + log_prior(ell, med, m.prior_width)
                    for ell in m.lengthscales
                    for noise in m.noises
                )
            totals.append(total)
        best_median = m.lengthscales[int(np.argmax(totals))]
    fits = []
    for S, y, capped in groups:
        grid = [
            (
                log_evidence(S, y, ell, noise) + log_prior(ell, best_median, m.prior_width),
                ell,
                noise,
            )
            for ell in m.lengthscales
            if not capped or ell == min(m.lengthscales)
            for noise in m.noises
            if not capped or noise == max(m.noises)
        ]
        fits.append(max(grid, key=lambda t: t[0])[1:])
    return best_median, fits


def test_fit_matches_exhaustive_search_with_scipy():
    rng = np.random.default_rng(0)
    m = model(capped=[2])
    lift = rng.uniform(0, 0.5, (6, 2))
    push = rng.uniform(0, 0.5, (7, 2))
    push_y = np.where(push[:, 0] < 0.25, 1.0, -1.0)
    m.add(rows(lift, LIFT), torch.ones(6))
    m.add(rows(push, PUSH), torch.as_tensor(push_y))
    median, (lift_fit, push_fit) = brute_force_fit(
        m, [(lift, np.ones(6), False), (push, push_y, True)]
    )
    assert m.median == pytest.approx(median)
    fits = list(m.groups().values())
    assert (fits[0].lengthscale, fits[0].noise) == pytest.approx(lift_fit)
    assert (fits[1].lengthscale, fits[1].noise) == pytest.approx(push_fit)
    assert fits[0].n == 6 and fits[1].n == 7


def test_posterior_matches_dense_closed_form():
    rng = np.random.default_rng(1)
    m = model()
    S = rng.uniform(0, 0.5, (8, 2))
    y = np.where(S.sum(-1) < 0.5, 1.0, -1.0)
    m.add(rows(S, LIFT), torch.as_tensor(y))
    fit = next(iter(m.groups().values()))
    Q = rng.uniform(0, 0.5, (5, 2))
    post = m.posterior(rows(Q, LIFT).unsqueeze(-2))
    ell, noise = fit.lengthscale, fit.noise

    def k(a, b):
        return np.exp(-0.5 * ((a[:, None] - b[None]) ** 2).sum(-1) / ell**2)

    K = k(S, S) + noise * np.eye(len(y))
    Ks = k(Q, S)
    mu = Ks @ np.linalg.solve(K, y)
    var = 1 - np.einsum("ij,ji->i", Ks, np.linalg.solve(K, Ks.T))
    assert post.mean.shape == post.variance.shape == (5, 1, 1)
    np.testing.assert_allclose(post.mean.reshape(-1).numpy(), mu, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(post.variance.reshape(-1).numpy(), var, rtol=1e-7, atol=1e-10)


def test_untried_sequence_or_class_has_the_prior():
    m = model()
    m.add(rows([[0.1, 0.1]], LIFT, cls=0.0), torch.ones(1))
    queries = torch.cat([rows([[0.1, 0.1]], PUSH, cls=0.0), rows([[0.1, 0.1]], LIFT, cls=1.0)])
    mean, var = m.predict(queries)
    assert mean.tolist() == [0.0, 0.0] and var.tolist() == [1.0, 1.0]
    assert m.group_index(queries).tolist() == [-1, -1]
    assert torch.isnan(m.lengthscales_of(queries)).all()


def test_spread_successes_carry_further_than_successes_beside_failures():
    rng = np.random.default_rng(2)
    m = model()
    spread = rng.uniform(0, 0.5, (10, 2))
    m.add(rows(spread, LIFT), torch.ones(10))
    mixed = rng.uniform(0, 0.5, (10, 2))
    m.add(rows(mixed, PUSH), torch.as_tensor(np.where(mixed[:, 0] < 0.25, 1.0, -1.0)))
    lift, push = m.groups().values()
    assert lift.lengthscale > push.lengthscale
    far = rows([[0.45, 0.05]], LIFT)
    assert float(m.lower_bound(far, 2.0)) > 0


def test_one_contradicting_answer_is_noise_not_a_cut():
    rng = np.random.default_rng(3)
    m = model()
    S = rng.uniform(0, 0.5, (12, 2))
    y = np.ones(12)
    y[5] = -1.0  # a flipped judgement among agreeing ones
    m.add(rows(S, LIFT), torch.as_tensor(y))
    fit = next(iter(m.groups().values()))
    assert fit.noise > min(m.noises)
    # it still may run alone at most of the states where it worked
    lower = m.lower_bound(rows(S, LIFT), 2.0)
    assert int((lower > 0).sum()) >= 8


def test_a_sequence_with_one_outcome_borrows_the_fitted_median():
    rng = np.random.default_rng(4)
    m = model()
    for cls in (0.0, 1.0, 2.0):
        m.add(rows(rng.uniform(0, 0.5, (8, 2)), LIFT, cls=cls), torch.ones(8))
    m.add(rows([[0.1, 0.1]], LIFT, cls=3.0), torch.ones(1))
    assert m.median > m.lengthscale
    assert m.fit_of(rows([[0.0, 0.0]], LIFT, cls=3.0)[0]).lengthscale == m.median


def test_capped_primitives_never_fit_beyond_the_prior_median():
    rng = np.random.default_rng(5)
    m = model(capped=[2])
    m.add(rows(rng.uniform(0, 0.5, (15, 2)), PUSH), torch.ones(15))
    m.add(rows(rng.uniform(0, 0.5, (15, 2)), LIFT), torch.ones(15))
    push, lift = m.groups().values()
    assert push.lengthscale == m.capped_lengthscale == min(m.lengthscales)
    assert push.noise == m.capped_noise == max(m.noises)
    assert lift.lengthscale > m.lengthscale


def test_one_success_of_a_capped_sequence_is_not_sure_beside_it():
    # Closed form with one outcome y = 1 at distance r: mu = k / (1 + noise),
    # var = 1 - k**2 / (1 + noise), k = exp(-r**2 / (2 ell**2)).
    m = model(capped=[2])
    m.add(rows([[0.2, 0.2]], PUSH), torch.ones(1))
    m.add(rows([[0.2, 0.2]], LIFT), torch.ones(1))
    beside = [[0.2, 0.21]]
    push, lift = m.groups().values()
    for fit, code in ((push, PUSH), (lift, LIFT)):
        k = math.exp(-0.5 * 0.01**2 / fit.lengthscale**2)
        bound = k / (1 + fit.noise) - 2 * math.sqrt(1 - k**2 / (1 + fit.noise))
        assert float(m.lower_bound(rows(beside, code), 2.0)) == pytest.approx(bound, abs=1e-9)
    assert (
        float(m.lower_bound(rows(beside, PUSH), 2.0))
        < 0
        < float(m.lower_bound(rows(beside, LIFT), 2.0))
    )
    # Consistent successes close by make the capped sequence sure there too.
    m.add(rows([[0.2, 0.2]] * 4, PUSH), torch.ones(4))
    assert float(m.lower_bound(rows(beside, PUSH), 2.0)) > 0


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"lengthscale": 0.0}, "lengthscale must be a number > 0"),
        ({"prior_width": -1.0}, "prior_width must be a number > 0"),
        ({"noises": (0.0,)}, "grids must hold numbers > 0"),
        ({"capped_noise": 0.3}, "capped_noise 0.3 must be on the noise grid"),
    ],
)
def test_refuses_bad_settings(kwargs, message):
    with pytest.raises(ValueError, match=message):
        model(**kwargs)


def test_refuses_bad_outcomes():
    m = model()
    with pytest.raises(ValueError, match=r"outcomes must be \+1 or -1"):
        m.add(rows([[0.1, 0.1]], LIFT), torch.tensor([0.5]))
    with pytest.raises(ValueError, match="need one outcome per row"):
        m.add(rows([[0.1, 0.1]], LIFT), torch.ones(2))
