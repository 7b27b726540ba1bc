"""The outcome model's indexing, dtypes, shapes and refusals, against brute force.

These pin what mutation testing found unchecked: the group of each query row
against a dictionary lookup of its key, the casts of queries and results to the
model's dtype, the ``batch x q x 1`` moments of BoTorch's ``Posterior``
contract against a dense closed form, and the exact text of the refusals.
"""

from __future__ import annotations

import inspect
import re

import numpy as np
import pytest
import torch
from botorch.models.model import Model

from ilrl.models.outcome import OutcomeFit, OutcomeModel

STATE_DIM, MAX_LENGTH = 3, 2  # features: x, y (continuous), class (context)
CONTINUOUS, CONTEXT = (0, 1), (2,)
D = STATE_DIM + 2 * MAX_LENGTH
LIFT, PUSH, PLACE = [0, 1, 3, 3], [2, 1, 3, 3], [1, 0, 3, 3]


def model(**kwargs):
    return OutcomeModel(STATE_DIM, MAX_LENGTH, continuous=CONTINUOUS, context=CONTEXT, **kwargs)


def rows(states, code, cls=0.0, dtype=torch.float64):
    """Inputs of one sequence ``code`` (a ``2 * MAX_LENGTH`` list of ids) at 2-d states."""
    S = torch.as_tensor(states, dtype=dtype).reshape(-1, 2)
    ctx = torch.full((S.shape[0], 1), cls, dtype=dtype)
    A = torch.as_tensor(code, dtype=dtype).expand(S.shape[0], -1)
    return torch.cat([S, ctx, A], -1)


def brute_force_index(m, X):
    """Each row's position in :meth:`OutcomeModel.groups` by looking its key up, or -1."""
    keys = list(m.groups())
    flat = X.reshape(-1, X.shape[-1]).to(m.dtype_)
    found = [keys.index(m.key(x)) if m.key(x) in keys else -1 for x in flat]
    return torch.tensor(found, dtype=torch.long).reshape(X.shape[:-1])


def tried_in_three_classes():
    """LIFT and PUSH tried in class 0.3, LIFT in class 0.7; classes 0.05 and 0.5 never."""
    rng = np.random.default_rng(3)
    m = model()
    m.add(rows(rng.uniform(0, 0.5, (4, 2)), LIFT, cls=0.3), torch.tensor([1.0, 1.0, -1.0, 1.0]))
    m.add(rows(rng.uniform(0, 0.5, (3, 2)), PUSH, cls=0.3), torch.tensor([-1.0, 1.0, -1.0]))
    m.add(rows(rng.uniform(0, 0.5, (3, 2)), LIFT, cls=0.7), torch.tensor([1.0, 1.0, 1.0]))
    return m


def test_group_index_matches_a_key_lookup_across_classes_and_untried_rows():
    m = tried_in_three_classes()
    s = [[0.1, 0.2]]
    # Row 0 sits in a class that sorts after the untried class 0.05; a tried class
    # holds an untried sequence beside tried ones; q = 3 is not d = 7.
    X = torch.stack(
        [
            torch.cat([rows(s, LIFT, 0.3), rows(s, LIFT, 0.05), rows(s, PLACE, 0.3)]),
            torch.cat([rows(s, LIFT, 0.7), rows(s, PUSH, 0.3), rows(s, PUSH, 0.7)]),
        ]
    )
    index = m.group_index(X)
    expected = brute_force_index(m, X)
    assert expected.tolist() == [[0, -1, -1], [2, 1, -1]]
    assert index.dtype == torch.long
    assert index.shape == (2, 3)
    assert torch.equal(index, expected)


def test_group_index_of_rows_in_several_classes_keeps_each_row_in_its_own_class():
    m = tried_in_three_classes()
    s = [[0.4, 0.1]]
    # The same sequence in two tried classes and an untried one, in every order.
    X = torch.cat([rows(s, LIFT, 0.7), rows(s, LIFT, 0.3), rows(s, LIFT, 0.5), rows(s, LIFT, 0.7)])
    assert torch.equal(m.group_index(X), brute_force_index(m, X))
    assert m.group_index(X).tolist() == [2, 0, -1, 2]


def test_an_empty_model_indexes_every_row_of_a_batch_as_untried():
    X = rows(np.zeros((6, 2)), LIFT).reshape(2, 3, D)
    index = model().group_index(X)
    assert index.dtype == torch.long
    assert index.shape == (2, 3)
    assert index.tolist() == [[-1, -1, -1], [-1, -1, -1]]
    assert model().group_index(X[0]).tolist() == [-1, -1, -1]


def test_group_index_casts_the_query_to_the_model_dtype():
    # 0.1 is a different number in float32 and float64: a float32 model keys
    # class 0.1 by its float32 value, and a float64 query of it must find it.
    m = model(dtype=torch.float32)
    m.add(rows([[0.1, 0.2], [0.3, 0.1]], LIFT, cls=0.1, dtype=torch.float32), torch.ones(2))
    query = rows([[0.2, 0.2]], LIFT, cls=0.1, dtype=torch.float64)
    assert brute_force_index(m, query).tolist() == [0]
    assert m.group_index(query).tolist() == [0]
    assert m.lengthscales_of(query).tolist() == [m.groups()[m.key(query[0].float())].lengthscale]


def test_lengthscales_of_are_the_fits_in_the_model_dtype_and_nan_where_untried():
    m = tried_in_three_classes()
    s = [[0.1, 0.2]]
    X = torch.stack(
        [
            torch.cat([rows(s, LIFT, 0.3), rows(s, PUSH, 0.3)]),
            torch.cat([rows(s, LIFT, 0.7), rows(s, PLACE, 0.7)]),
        ]
    )
    ells = m.lengthscales_of(X)
    assert ells.dtype == m.dtype_ == torch.float64
    assert ells.shape == (2, 2)
    for x, ell in zip(X.reshape(-1, D), ells.reshape(-1).tolist(), strict=True):
        fit = m.fit_of(x)
        assert (fit is None and np.isnan(ell)) or ell == fit.lengthscale


def test_predict_casts_a_float32_query_to_the_model_dtype():
    # Class 0.5 is the same number in float32 and float64, so the float32 rows find it.
    rng = np.random.default_rng(4)
    m = model()
    m.add(rows(rng.uniform(0, 0.5, (4, 2)), LIFT, 0.5), torch.tensor([1.0, -1.0, 1.0, 1.0]))
    m.add(rows(rng.uniform(0, 0.5, (3, 2)), PUSH, 0.5), torch.tensor([-1.0, -1.0, 1.0]))
    states = rng.uniform(0, 0.5, (5, 2))
    X32 = torch.cat([rows(states, LIFT, 0.5), rows(states, PUSH, 0.5)]).float()
    mean, var = m.predict(X32)
    ref_mean, ref_var = m.predict(X32.to(torch.float64))  # the same query, cast by hand
    assert mean.dtype == var.dtype == torch.float64
    assert torch.equal(mean, ref_mean) and torch.equal(var, ref_var)
    assert bool((mean != 0).all())  # every row was judged by a fitted GP, not the prior


def test_fit_of_an_untried_row_is_none_and_of_a_tried_row_its_fit():
    m = tried_in_three_classes()
    s = [[0.1, 0.2]]
    assert m.fit_of(rows(s, PLACE, 0.3)[0]) is None
    assert m.fit_of(rows(s, LIFT, 0.5)[0]) is None
    fit = m.fit_of(rows(s, PUSH, 0.3)[0])
    assert isinstance(fit, OutcomeFit)
    assert fit == m.groups()[((0.3,), tuple(PUSH))]
    assert fit.n == 3


def test_group_of_holds_the_rows_outcomes_and_none_where_untried():
    m = model()
    X = rows([[0.1, 0.2], [0.3, 0.4], [0.2, 0.1]], LIFT, cls=0.3)
    y = torch.tensor([1.0, -1.0, 1.0])
    m.add(X, y)
    m.add(rows([[0.4, 0.4]], PUSH, cls=0.3), torch.ones(1))
    group = m.group_of(rows([[0.0, 0.0]], LIFT, cls=0.3)[0])
    assert group is not None
    assert torch.equal(group.S, X[:, list(CONTINUOUS)])
    assert torch.equal(group.y, y)
    assert group.fit == m.fit_of(X[0])
    assert m.group_of(rows([[0.1, 0.2]], PLACE, cls=0.3)[0]) is None
    assert m.group_of(rows([[0.1, 0.2]], LIFT, cls=0.7)[0]) is None


def dense_moments(m, X):
    """Each row's posterior mean and variance from a dense solve of its group's GP."""
    means, variances = [], []
    for x in X.reshape(-1, D):
        group = m.group_of(x)
        if group is None:
            means.append(0.0)
            variances.append(1.0)
            continue
        S, y = group.S.numpy(), group.y.numpy()
        ell, noise = group.fit.lengthscale, group.fit.noise

        def k(a, b, ell=ell):
            return np.exp(-0.5 * ((a[:, None] - b[None]) ** 2).sum(-1) / ell**2)

        q = x[list(CONTINUOUS)].numpy()[None]
        K = k(S, S) + noise * np.eye(len(y))
        Ks = k(q, S)
        means.append((Ks @ np.linalg.solve(K, y)).item())
        variances.append((1 - Ks @ np.linalg.solve(K, Ks.T)).item())
    shape = X.shape[:-1]
    return np.reshape(means, shape), np.reshape(variances, shape)


@pytest.mark.parametrize("shape", [(2, 3), (4,)], ids=["batch x q", "q"])
def test_posterior_moments_are_batch_q_1_and_match_a_dense_solve(shape):
    m = tried_in_three_classes()
    rng = np.random.default_rng(5)
    n = int(np.prod(shape))
    codes = [LIFT, PUSH, LIFT, PLACE, PUSH, LIFT][:n]
    classes = [0.3, 0.3, 0.7, 0.3, 0.3, 0.3][:n]
    X = torch.cat(
        [rows(rng.uniform(0, 0.5, (1, 2)), c, cls) for c, cls in zip(codes, classes, strict=True)]
    ).reshape(*shape, D)
    post = m.posterior(X)
    mu, var = dense_moments(m, X)
    assert post.mean.shape == post.variance.shape == (*shape, 1)
    assert post.weights.shape == (*shape, 1)
    assert bool((post.weights == 1).all())
    assert post.rsample(torch.Size([3])).shape == (3, *shape, 1)
    assert len(set(np.round(mu.reshape(-1), 6))) == n  # distinct means: a transpose shows
    np.testing.assert_allclose(post.mean[..., 0].numpy(), mu, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(post.variance[..., 0].numpy(), var, rtol=1e-7, atol=1e-10)


@pytest.mark.parametrize(
    "X",
    [torch.zeros(D), torch.zeros(2, 3, D - 2), torch.zeros(3, D + 1)],
    ids=["1-d", "batch x q x too few", "q x too many"],
)
def test_posterior_refuses_inputs_that_are_not_q_by_d(X):
    m = tried_in_three_classes()
    message = f"X must be ... x q x {D}, got {tuple(X.shape)}"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        m.posterior(X)


def test_posterior_signature_keeps_botorchs_defaults():
    ours = inspect.signature(OutcomeModel.posterior).parameters
    theirs = inspect.signature(Model.posterior).parameters
    for name in ("output_indices", "observation_noise", "posterior_transform"):
        assert ours[name].default is theirs[name].default, name


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"observation_noise": True}, "observation_noise=False"),
        ({"observation_noise": torch.ones(1, 1)}, "observation_noise=False"),
        ({"posterior_transform": object()}, "posterior_transform=None"),
        ({"output_indices": [1]}, r"output_indices=\[1\]"),
    ],
)
def test_posterior_refuses_what_it_does_not_model(kwargs, match):
    from botorch.exceptions.errors import UnsupportedError

    m = model()
    X = torch.zeros(1, 1, m.input_dim, dtype=m.dtype_)
    with pytest.raises(UnsupportedError, match=match):
        m.posterior(X, **kwargs)
    assert m.posterior(X, output_indices=[0]).mean.shape == (1, 1, 1)
