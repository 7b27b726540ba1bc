"""The packed symmetric triangle and its products against dense NumPy."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ilrl.models import _packed
from ilrl.models._grouped import grouped_products
from ilrl.models.gp import ExactGPComponent


def spd(n: int, rng: np.random.Generator, dtype=np.float64) -> np.ndarray:
    A = rng.standard_normal((n, n))
    return (A @ A.T / max(n, 1) + np.eye(n)).astype(dtype)


def tol(dtype, scale: float = 1.0) -> float:
    # A few hundred roundings of values of order `scale`.
    return 500 * np.finfo(dtype).eps * scale


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("n", [1, 2, 5, 130])
def test_factor_inverse_in_place_leaves_the_inverse_below_and_the_input_above(n, dtype):
    rng = np.random.default_rng(n)
    K = spd(n, rng, dtype)
    square = K.copy()
    assert _packed.factor_inverse_in_place(square) == 0
    W = np.linalg.inv(K.astype(np.float64))
    assert np.allclose(np.tril(square), np.tril(W), rtol=0, atol=tol(dtype, np.abs(W).max() * n))
    assert np.array_equal(np.triu(square, 1), np.triu(K, 1))


def test_factor_inverse_in_place_reports_a_matrix_that_is_not_positive_definite():
    square = np.array([[1.0, 2.0], [2.0, 1.0]])
    assert _packed.factor_inverse_in_place(square) == 2
    assert square[0, 1] == 2.0  # the upper triangle is the input still


@pytest.mark.parametrize("n", [1, 2, 3, 64, 257])
def test_pack_in_place_equals_the_lower_triangle_by_rows(n):
    rng = np.random.default_rng(n)
    square = rng.standard_normal((n, n))
    expected = square[np.tril_indices(n)]
    flat = _packed.pack_in_place(square)
    assert np.array_equal(flat[: _packed.offset(n)], expected)
    assert _packed.offset(n) == expected.shape[0]


def packed_of(W: np.ndarray, room: int = 0) -> np.ndarray:
    # The packed triangle with room left over (the products read only the first rows).
    return np.concatenate([W[np.tril_indices(W.shape[0])], np.full(room, np.nan)])


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("n", [1, 2, 70, 300])
@pytest.mark.parametrize("m", [1, 2, 9])
@pytest.mark.parametrize("block", [1 << 24, 300])  # one dense copy, and blocks of rows
def test_symmetric_times_equals_the_dense_product(n, m, dtype, block, monkeypatch):
    monkeypatch.setattr(_packed, "_BLOCK", block)
    rng = np.random.default_rng(7 * n + m)
    W = spd(n, rng, dtype)
    W = (W + W.T) / 2
    X = rng.standard_normal((n, m)).astype(dtype)
    got = _packed.symmetric_times(packed_of(W, room=50).astype(dtype), n, X)
    expected = W.astype(np.float64) @ X.astype(np.float64)
    assert got.shape == (n, m)
    assert np.allclose(got, expected, rtol=0, atol=tol(dtype, np.abs(expected).max() * 4))


@pytest.mark.parametrize("n", [1, 2, 65, 200])
def test_full_rows_equal_the_dense_rows(n):
    rng = np.random.default_rng(n)
    W = rng.standard_normal((n, n))
    W = W + W.T
    P = packed_of(W, room=11)
    for i0, i1 in ((0, n), (0, 1), (n // 2, n), (max(n - 3, 0), n - 1)):
        assert np.array_equal(_packed.full_rows(P, n, i0, i1), W[i0:i1])
        # The leading i1 x i1 block alone reads only its rows.
        assert np.array_equal(_packed.full_rows(P, i1, i0, i1), W[i0:i1, :i1])


def test_row_starts_are_the_offsets():
    assert (
        _packed.row_starts(5).tolist() == [_packed.offset(i) for i in range(5)] == [0, 1, 3, 6, 10]
    )
    assert _packed.row_starts(0).shape == (0,)


def test_add_lower_and_diagonal_against_dense():
    rng = np.random.default_rng(4)
    n = 50
    W = rng.standard_normal((n, n))
    W = W + W.T
    P = packed_of(W)
    T = rng.standard_normal((7, 40))  # rows 33..39, columns up to 39
    _packed.add_lower(P, 33, T)
    dense = np.tril(W)
    for a in range(7):
        dense[33 + a, : 34 + a] += T[a, : 34 + a]
    assert np.array_equal(P, dense[np.tril_indices(n)])
    assert np.array_equal(_packed.diagonal(P, n), np.diag(dense))


@pytest.mark.parametrize("groups", [1, 3, 40])
def test_grouped_products_equal_the_dense_product(groups):
    rng = np.random.default_rng(groups)
    n = 257
    W = rng.standard_normal((n, n))
    W = W + W.T
    r, inv = rng.random(n), rng.integers(0, groups, n)
    P = np.zeros((n, groups))
    P[np.arange(n), inv] = r
    expected = P.T @ W @ P
    got = grouped_products(packed_of(W, room=9), _packed.row_starts(n), r, inv, groups)
    assert np.array_equal(got, got.T)
    assert np.allclose(got, expected, rtol=0, atol=tol(np.float64, np.abs(W).max() * n))


def test_grouped_products_do_not_depend_on_the_threads():
    import numba

    rng = np.random.default_rng(5)
    n = 400
    W = rng.standard_normal((n, n))
    P = packed_of(W + W.T)
    r, inv = rng.random(n), rng.integers(0, 30, n)
    before = numba.get_num_threads()
    results = []
    try:
        for threads in (1, before):
            numba.set_num_threads(threads)
            results.append(grouped_products(P, _packed.row_starts(n), r, inv, 30))
    finally:
        numba.set_num_threads(before)
    assert np.array_equal(results[0], results[1])


def test_a_build_from_scratch_jitters_a_singular_covariance_like_the_factor():
    # Two identical experiences and no noise to speak of: singular to rounding.
    X = torch.tensor([[0.1], [0.1], [0.7]], dtype=torch.float64)
    Y = torch.tensor([0.3, 0.3, -0.2], dtype=torch.float64)
    from gpytorch.kernels import RBFKernel

    kernel = RBFKernel().double()
    with pytest.warns(Warning, match="nearly singular.*jitter"):
        gp = ExactGPComponent(kernel, X, Y, noise=1e-300, inverse_from=1, packed_from=1)
    with pytest.warns(Warning, match="nearly singular"):
        factor = ExactGPComponent(kernel, X, Y, noise=1e-300)
    assert gp.keeps_packed
    Xs = torch.tensor([[0.4], [0.1]], dtype=torch.float64)
    for a, b in zip(gp.predict(Xs)[:2], factor.predict(Xs)[:2], strict=True):
        assert torch.allclose(a, b, atol=1e-6, rtol=0)


def test_a_component_packed_on_the_way_and_grown_equals_the_factor():
    from gpytorch.kernels import RBFKernel

    g = torch.Generator().manual_seed(3)
    X = torch.rand(220, 2, generator=g, dtype=torch.float64)
    Y = torch.sin(4 * X[:, 0]) - X[:, 1]
    kernel = RBFKernel().double()
    kernel.lengthscale = 0.3
    packed = ExactGPComponent(kernel, X[:3], Y[:3], noise=1e-3, inverse_from=5, packed_from=20)
    factor = ExactGPComponent(kernel, X[:3], Y[:3], noise=1e-3)
    Xs = torch.rand(7, 2, generator=g, dtype=torch.float64)
    for i in range(3, 220):
        packed.append(X[i : i + 1], Y[i : i + 1])
        factor.append(X[i : i + 1], Y[i : i + 1])
        assert packed.keeps_packed == (i + 1 >= 20)
        if i % 37 == 0 or i == 219:  # the packed buffer has grown past its room twice by then
            for a, b in zip(packed.predict(Xs)[:2], factor.predict(Xs)[:2], strict=True):
                assert torch.allclose(a, b, atol=1e-8, rtol=0)
    with torch.no_grad():
        dense = torch.linalg.inv(kernel(X).to_dense() + 1e-3 * torch.eye(220, dtype=torch.float64))
    scale = 1e-6 * float(dense.abs().max())
    assert torch.allclose(packed.inverse, dense, atol=scale, rtol=0)
    assert torch.allclose(packed.inverse_diagonal(), dense.diagonal(), atol=scale, rtol=0)


def test_the_dense_group_products_equal_brute_force_in_their_order():
    rng = np.random.default_rng(3)
    A = rng.standard_normal((300, 300))
    A = A + A.T  # only the leading 257 x 257 block is read, and its lower triangle
    A[np.triu_indices(300, 1)] = np.nan
    r, inv = rng.random(257), rng.integers(0, 7, 257)
    T = np.zeros((7, 7))
    for h in range(7):
        for i in np.nonzero(inv == h)[0]:
            for j in range(i):
                T[h, inv[j]] += r[i] * r[j] * A[i, j]
            T[h, h] += 0.5 * r[i] * r[i] * A[i, i]
    # The same sums in the same order: equal bit for bit, from the square's rows
    # (stride 300) and from the packed triangle.
    square_rows = np.arange(257) * 300
    assert np.array_equal(grouped_products(A.reshape(-1), square_rows, r, inv, 7), T + T.T)
    packed = packed_of(np.where(np.isnan(A), 0.0, A)[:257, :257])
    assert np.array_equal(grouped_products(packed, _packed.row_starts(257), r, inv, 7), T + T.T)


@pytest.mark.parametrize("n", [0, 1, 2, 33, 100])
def test_mirror_upper_copies_the_upper_triangle_onto_the_lower(n):
    rng = np.random.default_rng(n)
    square = rng.standard_normal((n, n))
    expected = np.triu(square) + np.triu(square, 1).T
    _packed.mirror_upper(square)
    assert np.array_equal(square, expected)


def test_a_build_from_scratch_refuses_a_covariance_with_nan():
    from gpytorch.kernels import RBFKernel
    from linear_operator.utils.errors import NanError

    X = torch.tensor([[0.1], [float("nan")]], dtype=torch.float64)
    with pytest.raises(NanError, match="non-finite"):
        ExactGPComponent(
            RBFKernel().double(),
            X,
            torch.zeros(2, dtype=torch.float64),
            inverse_from=1,
            packed_from=1,
        )


def packed_component(n: int = 30):
    from gpytorch.kernels import RBFKernel

    g = torch.Generator().manual_seed(n)
    X = torch.rand(n + 20, 2, generator=g, dtype=torch.float64)
    Y = X.sum(-1).sin()
    kernel = RBFKernel().double()
    gp = ExactGPComponent(kernel, X[:n], Y[:n], noise=1e-2, inverse_from=1, packed_from=1)
    assert gp.keeps_packed
    return gp, X, Y


def test_the_packed_product_is_differentiable_twice():
    gp = packed_component()[0]
    K = torch.rand(30, 3, dtype=torch.float64, requires_grad=True)

    def product(K):
        return gp._inverse_times(K)

    assert torch.autograd.gradcheck(product, (K,))
    assert torch.autograd.gradgradcheck(product, (K,))


def test_a_graph_saved_before_the_inverse_changes_refuses_its_backward():
    gp, X, Y = packed_component()
    Xq = torch.rand(4, 2, dtype=torch.float64, requires_grad=True)
    var = gp.predict(Xq)[1]
    for i in range(30, 30 + gp._PENDING):  # enough appends to add the kept terms in
        gp.append(X[i : i + 1], Y[i : i + 1])
    with pytest.raises(RuntimeError, match="modified by an inplace operation"):
        var.sum().backward()


@pytest.mark.parametrize("store", ["packed", "dense"])
def test_add_outer_past_one_block_of_rows_equals_the_dense_sum(store):
    # 1100 rows: three blocks of 512 rows, the last one short.
    from ilrl.models._inverse import DenseInverse, PackedInverse

    rng = np.random.default_rng(8)
    n = 1100
    W = rng.standard_normal((n, n))
    W = W + W.T
    E = torch.from_numpy(rng.standard_normal((n, 3)))
    dense = DenseInverse(torch.from_numpy(W.copy()))
    inverse = dense if store == "dense" else PackedInverse.from_dense(dense, n)
    inverse.add_outer(n, E)
    expected = W + (E @ E.mT).numpy()
    got = inverse.dense(n).numpy()
    assert np.allclose(np.tril(got), np.tril(expected), rtol=0, atol=1e-12)


def test_the_inverse_of_a_square_store_is_a_copy_of_the_dense_inverse():
    from gpytorch.kernels import RBFKernel

    g = torch.Generator().manual_seed(4)
    X = torch.rand(40, 2, generator=g, dtype=torch.float64)
    kernel = RBFKernel().double()
    gp = ExactGPComponent(kernel, X, X.sum(-1), noise=1e-2, inverse_from=1)
    assert gp.keeps_inverse and not gp.keeps_packed
    with torch.no_grad():
        dense = torch.linalg.inv(kernel(X).to_dense() + 1e-2 * torch.eye(40, dtype=torch.float64))
    copy = gp.inverse
    assert torch.allclose(copy, dense, atol=1e-9 * float(dense.abs().max()), rtol=0)
    copy.zero_()  # a copy: the component's own inverse is untouched
    assert torch.allclose(gp.inverse, dense, atol=1e-9 * float(dense.abs().max()), rtol=0)
