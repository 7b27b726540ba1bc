"""The outcome model's grid fit, bookkeeping and settings, against independent references.

These pin what mutation testing found unchecked in :class:`OutcomeModel`: the
grid scores against a numpy log marginal likelihood, the chosen median and fits
against a brute-force search of the same scores plus the log prior with a
``prior_width`` other than 1, the first-of-ties rule at any magnitude and in
float32, models without context or continuous features, the model's dtype in
every stored tensor whatever torch's default, the subset rows of a huge group,
the bordered Cholesky factor, the stored settings and the exact refusal texts.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import torch

from ilrl.models.outcome import OutcomeModel, _first_max

STATE_DIM, MAX_LENGTH = 3, 2  # features: x, y (continuous), class (context)
CONTINUOUS, CONTEXT = (0, 1), (2,)
D = STATE_DIM + 2 * MAX_LENGTH
LIFT, PUSH = [0, 1, 3, 3], [2, 1, 3, 3]


def model(**kwargs):
    return OutcomeModel(STATE_DIM, MAX_LENGTH, continuous=CONTINUOUS, context=CONTEXT, **kwargs)


def rows(states, code, cls=0.0, dtype=torch.float64):
    """Inputs of one sequence ``code`` (a ``2 * MAX_LENGTH`` list of ids) at 2-d states."""
    S = torch.as_tensor(np.asarray(states, dtype=np.float64)).to(dtype).reshape(-1, 2)
    ctx = torch.full((S.shape[0], 1), cls, dtype=dtype)
    A = torch.as_tensor(code, dtype=dtype).expand(S.shape[0], -1)
    return torch.cat([S, ctx, A], -1)


def np_mll(S, y, ell, noise):
    """The log marginal likelihood of ``y`` under an RBF GP, by a dense numpy solve."""
    S, y = np.asarray(S, dtype=np.float64), np.asarray(y, dtype=np.float64)
    sq = ((S[:, None] - S[None]) ** 2).sum(-1)
    K = np.exp(-0.5 * sq / ell**2) + noise * np.eye(len(y))
    _, logdet = np.linalg.slogdet(K)
    return -0.5 * y @ np.linalg.solve(K, y) - 0.5 * logdet - 0.5 * len(y) * math.log(2 * math.pi)


def np_log_prior(ell, median, width):
    return -0.5 * ((math.log(ell) - math.log(median)) / width) ** 2


def np_fit(m, groups):
    """The median and each group's (lengthscale, noise) by enumerating the grid with numpy."""
    ells, noises = m.lengthscales, m.noises
    tables = []
    for S, y, capped in groups:
        table = np.array([[np_mll(S, y, e, s) for s in noises] for e in ells])
        if capped:
            table[np.array(ells) != m.capped_lengthscale] = -np.inf
            table[:, np.array(noises) != m.capped_noise] = -np.inf
        tables.append(table)
    free = [t for t, (_, _, capped) in zip(tables, groups, strict=True) if not capped]
    median = m.lengthscale
    if free:
        totals = [
            np_log_prior(med, m.lengthscale, m.prior_width)
            + sum(
                max(
                    t[i, j] + np_log_prior(e, med, m.prior_width)
                    for i, e in enumerate(ells)
                    for j in range(len(noises))
                )
                for t in free
            )
            for med in ells
        ]
        median = ells[int(np.argmax(totals))]
    fits = []
    for t in tables:
        scores = t + np.array([np_log_prior(e, median, m.prior_width) for e in ells])[:, None]
        i, j = np.unravel_index(int(np.argmax(scores)), scores.shape)
        fits.append((ells[i], noises[j]))
    return median, fits


# ------------------------------------------------------------------ _first_max
def test_first_max_returns_a_python_int_for_a_vector():
    first = _first_max(torch.tensor([1.0, 3.0, 2.0], dtype=torch.float64))
    assert type(first) is int and first == 1


def test_first_max_finds_the_maximum_of_large_magnitude_scores():
    # At |top| = 1e8, top - 1e-9 rounds to top: the maximum is only >= it, not >.
    values = torch.tensor([-1e8 - 5.0, -1e8, -1e8 - 3.0], dtype=torch.float64)
    assert _first_max(values) == 1
    assert _first_max(values.reshape(1, -1), dim=-1).tolist() == [1]


def test_a_float32_model_fits_the_same_grid_point_as_a_float64_one():
    # Float32 scores of order 1 round top - 1e-9 back to top: the first maximum must still win.
    states = [[0.1, 0.1], [0.9, 0.2], [0.5, 0.8], [0.2, 0.6], [0.8, 0.9], [0.4, 0.4]]
    y = torch.tensor([1.0, 1.0, 1.0, 1.0, 1.0, -1.0])
    fits = []
    for dtype in (torch.float32, torch.float64):
        m = model(dtype=dtype)
        m.add(rows(states, LIFT, dtype=dtype), y.to(dtype))
        fits.append((m.median, m.fit_of(rows(states[:1], LIFT)[0])))
    median, fits64 = np_fit(model(), [(states, y.numpy(), False)])
    assert fits[0] == fits[1]
    assert (fits[1][0], fits[1][1].lengthscale, fits[1][1].noise) == (median, *fits64[0])
    assert (fits[1][1].lengthscale, fits[1][1].noise) != (model().lengthscales[0], 0.01)


# --------------------------------------------------------------- grid scores
def test_grid_scores_are_the_numpy_log_marginal_likelihood_on_an_inexact_grid():
    # 0.1, 0.3, 0.7 are not float32 numbers: the grid must be used at the model's precision.
    rng = np.random.default_rng(5)
    S = rng.uniform(0, 1, (7, 2))
    y = np.array([1.0, -1.0, 1.0, 1.0, -1.0, 1.0, 1.0])
    m = model(lengthscales=(0.1, 0.3, 0.7), noises=(0.05, 0.2))
    m.add(rows(S, LIFT), torch.as_tensor(y))
    table = m.group_of(rows(S[:1], LIFT)[0]).table
    expected = np.array([[np_mll(S, y, e, s) for s in (0.05, 0.2)] for e in (0.1, 0.3, 0.7)])
    assert table.dtype == torch.float64
    np.testing.assert_allclose(table.numpy(), expected, rtol=1e-12, atol=1e-10)


def test_a_capped_group_on_an_inexact_grid_scores_only_its_cap():
    S = [[0.1, 0.2], [0.3, 0.3], [0.6, 0.2]]
    y = np.array([1.0, 1.0, -1.0])
    m = model(
        lengthscale=0.3,
        lengthscales=(0.1, 0.3, 0.7),
        capped=(2,),
        capped_lengthscale=0.3,
        capped_noise=0.1,
    )
    m.add(rows(S, PUSH), torch.as_tensor(y))
    table = m.group_of(rows(S[:1], PUSH)[0]).table.numpy()
    expected = np.full((3, 3), -np.inf)
    expected[1, 1] = np_mll(S, y, 0.3, 0.1)
    np.testing.assert_allclose(table, expected, rtol=1e-12)
    fit = m.fit_of(rows(S[:1], PUSH)[0])
    assert (fit.lengthscale, fit.noise, fit.n) == (0.3, 0.1, 3)


# -------------------------------------------------------------- prior and fit
def test_log_prior_is_the_numpy_log_normal_in_the_model_dtype():
    m = model(lengthscales=(0.1, 0.3, 0.7), prior_width=0.5)
    prior = m._log_prior(0.3)
    assert prior.dtype == torch.float64
    expected = [np_log_prior(e, 0.3, 0.5) for e in (0.1, 0.3, 0.7)]
    np.testing.assert_allclose(prior.numpy(), expected, rtol=1e-14, atol=0)


@pytest.mark.parametrize("prior_width", [0.3, 3.0])
def test_median_and_fits_match_a_brute_force_search_with_a_prior_width(prior_width):
    rng = np.random.default_rng(11)
    groups = []
    m = model(prior_width=prior_width, capped=(2,))
    for code, n, spread, capped in [
        (LIFT, 5, 1.0, False),
        (PUSH, 4, 0.3, True),
        ([1, 0, 3, 3], 6, 0.15, False),
        ([0, 0, 3, 3], 1, 0.1, False),
    ]:
        S = rng.uniform(0, spread, (n, 2))
        y = np.where(rng.uniform(size=n) < 0.7, 1.0, -1.0)
        m.add(rows(S, code), torch.as_tensor(y))
        groups.append((S, y, capped, code))
    median, fits = np_fit(m, [(S, y, capped) for S, y, capped, _ in groups])
    assert m.median == median
    for (S, _, _, code), (ell, noise) in zip(groups, fits, strict=True):
        fit = m.fit_of(rows(S[:1], code)[0])
        assert (fit.lengthscale, fit.noise) == (ell, noise)


# ------------------------------------------------ context-free and state-free
def dense_posterior(S, y, Sq, ell, noise):
    """The GP posterior mean and variance at ``Sq`` by a dense numpy solve."""
    S, Sq = np.asarray(S, dtype=np.float64), np.asarray(Sq, dtype=np.float64)
    K = np.exp(-0.5 * ((S[:, None] - S[None]) ** 2).sum(-1) / ell**2) + noise * np.eye(len(y))
    Ks = np.exp(-0.5 * ((Sq[:, None] - S[None]) ** 2).sum(-1) / ell**2)
    return Ks @ np.linalg.solve(K, y), 1 - np.einsum("ij,ji->i", Ks, np.linalg.solve(K, Ks.T))


def context_free_model():
    # Two continuous features, no context: three outcomes of one sequence.
    m = OutcomeModel(2, 1, continuous=(0, 1))
    S = np.array([[0.1, 0.2], [0.4, 0.1], [0.3, 0.7]])
    y = np.array([1.0, -1.0, 1.0])
    X = torch.cat([torch.as_tensor(S), torch.full((3, 2), 1.0, dtype=torch.float64)], -1)
    m.add(X, torch.as_tensor(y))
    return m, S, y, X


def test_a_model_without_context_features_fits_one_class():
    m, S, y, X = context_free_model()
    fit = m.fit_of(X[0])
    median, fits = np_fit(m, [(S, y, False)])
    assert (m.median, (fit.lengthscale, fit.noise)) == (median, fits[0])
    assert m.key(X[0]) == ((), (1, 1)) and list(m.groups()) == [((), (1, 1))]
    table = m.group_of(X[0]).table.numpy()
    expected = np.array([[np_mll(S, y, e, s) for s in m.noises] for e in m.lengthscales])
    np.testing.assert_allclose(table, expected, rtol=1e-12, atol=1e-10)


def test_a_model_without_context_features_predicts_like_a_dense_gp():
    m, S, y, X = context_free_model()
    fit = m.fit_of(X[0])
    mean, var = m.predict(X[:2])
    ref_mean, ref_var = dense_posterior(S, y, S[:2], fit.lengthscale, fit.noise)
    np.testing.assert_allclose(mean.numpy(), ref_mean, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(var.numpy(), ref_var, rtol=1e-9, atol=1e-12)


def test_a_model_without_continuous_features_treats_a_class_as_one_point():
    # No continuous features: every state of a class is the same point, K = 1 1^T + noise I.
    m = OutcomeModel(1, 1, continuous=(), context=(0,))
    X = torch.tensor([[0.5, 1.0, 1.0]] * 4, dtype=torch.float64)
    y = np.array([1.0, 1.0, -1.0, 1.0])
    m.add(X, torch.as_tensor(y))
    table = m.group_of(X[0]).table.numpy()
    S0 = np.zeros((4, 0))
    expected = np.array([[np_mll(S0, y, e, s) for s in m.noises] for e in m.lengthscales])
    np.testing.assert_allclose(table, expected, rtol=1e-12, atol=1e-10)
    fit = m.fit_of(X[0])
    mean, var = m.predict(X[:1])
    ref_mean, ref_var = dense_posterior(S0, y, S0[:1], fit.lengthscale, fit.noise)
    np.testing.assert_allclose(mean.numpy(), ref_mean, rtol=1e-9)
    np.testing.assert_allclose(var.numpy(), ref_var, rtol=1e-9, atol=1e-12)


# ---------------------------------------------------------------------- dtypes
@pytest.fixture
def float64_default():
    before = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    yield
    torch.set_default_dtype(before)


def group_dtypes(group):
    return {name: getattr(group, name).dtype for name in ("S", "y", "table", "L", "alpha")}


def test_a_float32_model_stores_float32_from_float64_inputs_and_outcomes():
    m = model(dtype=torch.float32)
    X = rows([[0.1, 0.2], [0.3, 0.1], [0.2, 0.5]], LIFT, dtype=torch.float64)
    m.add(X, torch.tensor([1.0, -1.0, 1.0], dtype=torch.float64))
    m.add(
        X[:1] + 0.01 * torch.tensor([1, 1, 0, 0, 0, 0, 0]), torch.tensor([1.0], dtype=torch.float64)
    )
    assert set(group_dtypes(m.group_of(X[0])).values()) == {torch.float32}


def test_a_float32_model_stays_float32_under_a_float64_default(float64_default):
    m = model(dtype=torch.float32)
    X = rows([[0.1, 0.2], [0.3, 0.1], [0.2, 0.5]], LIFT, dtype=torch.float32)
    m.add(X, torch.tensor([1.0, -1.0, 1.0], dtype=torch.float32))
    m.add(X[:1] + 0.01, torch.tensor([1.0], dtype=torch.float32))
    assert set(group_dtypes(m.group_of(X[0])).values()) == {torch.float32}
    assert m._key_rows.dtype == torch.float32
    c = OutcomeModel(1, 1, continuous=(), context=(0,), dtype=torch.float32)
    Xc = torch.tensor([[0.5, 1.0, 1.0]] * 3, dtype=torch.float32)
    c.add(Xc, torch.tensor([1.0, -1.0, 1.0], dtype=torch.float32))
    assert set(group_dtypes(c.group_of(Xc[0])).values()) == {torch.float32}


# ------------------------------------------------------------ subset and factor
def test_the_subset_rows_of_a_huge_group_are_the_rounded_even_spacing():
    m = model(fit_size=256)
    n = 123_456_789
    expected = np.round(np.linspace(0, n - 1, 256)).astype(np.int64)
    np.testing.assert_array_equal(m._fit_rows(n).numpy(), expected)
    assert m._fit_rows(256) is None


def test_a_new_outcome_borders_the_factor_and_keeps_its_old_block_bit_for_bit():
    rng = np.random.default_rng(2)
    S = rng.uniform(0, 1, (400, 2))
    y = torch.as_tensor(np.where(S[:, 0] < 0.5, 1.0, -1.0))
    m = model(lengthscales=(0.2,), noises=(0.1,))
    m.add(rows(S[:399], LIFT), y[:399])
    before = m.group_of(rows(S[:1], LIFT)[0]).L.clone()
    m.add(rows(S[399:], LIFT), y[399:])
    after = m.group_of(rows(S[:1], LIFT)[0]).L
    assert torch.equal(after[:399, :399], before)


# -------------------------------------------------------------------- settings
def test_default_settings_are_stored():
    m = model()
    assert (m.lengthscale, m.prior_width, m.fit_size, m.median) == (0.25, 1.0, 256, 0.25)
    assert m.lengthscales == tuple(0.25 * 2.0**k for k in range(-2, 6))
    assert m.noises == (0.01, 0.1, 0.5)
    assert (m.capped_lengthscale, m.capped_noise) == (0.0625, 0.5)
    assert m.continuous.dtype == m.context.dtype == torch.long
    assert m._key_rows.shape == (0, len(CONTEXT) + 2 * MAX_LENGTH)


def test_given_settings_are_stored_as_floats():
    m = model(lengthscale=1, prior_width=2, lengthscales=(1, 3), capped_lengthscale=3.0, fit_size=2)
    assert m.lengthscales == (1.0, 3.0) and all(type(v) is float for v in m.lengthscales)
    assert (m.lengthscale, m.prior_width, m.median) == (1.0, 2.0, 1.0)
    assert (m.capped_lengthscale, m.fit_size) == (3.0, 2)


GRIDS = "the lengthscale and noise grids must hold numbers > 0"


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"prior_width": 0.0}, "prior_width must be a number > 0, got 0.0"),
        ({"lengthscales": ()}, GRIDS),
        ({"lengthscales": (0.5, -1.0)}, GRIDS),
        ({"lengthscales": (0.0, 0.5)}, GRIDS),
        ({"fit_size": 1}, "fit_size must be an int >= 2, got 1"),
        (
            {"lengthscales": (0.5, 1.0), "capped_lengthscale": 0.7},
            "capped_lengthscale 0.7 must be on the lengthscale grid [0.5, 1.0]",
        ),
    ],
)
def test_refuses_bad_settings_with_the_exact_message(kwargs, message):
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        model(**kwargs)


@pytest.mark.parametrize("X", [torch.zeros(D), torch.zeros(2, D + 1), torch.zeros(1, 2, D)])
def test_add_refuses_inputs_that_are_not_k_by_d_with_the_exact_message(X):
    message = f"X must be k x {D}, got {tuple(X.shape)}"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        model().add(X, torch.ones(1))


def test_a_model_whose_groups_are_all_capped_fits_them_at_the_cautious_point():
    m = OutcomeModel(
        2,
        1,
        continuous=(0, 1),
        lengthscale=0.25,  # not on the grid: the median while every group is capped
        lengthscales=(0.1, 0.3, 0.7),
        capped=(2,),
        capped_lengthscale=0.3,
    )
    X = torch.tensor([[0.1, 0.2, 2.0, 1.0], [0.5, 0.5, 2.0, 1.0]], dtype=torch.float64)
    m.add(X, torch.tensor([1.0, -1.0], dtype=torch.float64))
    fit = m.fit_of(X[0])
    assert (fit.lengthscale, fit.noise, m.median) == (0.3, max(m.noises), 0.25)
