from __future__ import annotations

import unittest

import pytest
import torch
from gpytorch.test.base_kernel_test_case import BaseKernelTestCase

from ilrl.kernels import DecayInterval, SubsequenceStringKernel, sequence_covariance

from .reference import brute_matrix, random_ids


def gen(seed: int) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


# Alphabet 2 makes matches dense (the table path of the DP), alphabet 9 sparse
# (the match-list path); lengths 0..7 include empty sequences.
@pytest.mark.parametrize("alphabet", [2, 9])
@pytest.mark.parametrize("decay", [0.3, 0.5, 0.9, 1.0])
@pytest.mark.parametrize("max_order", [None, 1, 2, 4])
@pytest.mark.parametrize("normalize", [True, False])
def test_matches_brute_force(alphabet, decay, max_order, normalize):
    g = gen(alphabet * 1000 + int(decay * 100) + (max_order or 0))
    X1 = random_ids(9, 7, alphabet=alphabet, min_len=0, generator=g)
    X2 = random_ids(6, 7, alphabet=alphabet, min_len=0, generator=g)
    X2[0] = X1[3]  # a shared row exercises the deduplication across x1 and x2
    for A, B in ((X1, X1), (X1, X2)):
        got = sequence_covariance(A, B, decay, max_order, normalize)
        ref = brute_matrix(A, B, decay, max_order, normalize)
        err = ((got - ref).abs() / ref.abs().clamp(min=1.0)).max().item()
        assert err <= 1e-10, err
        diag = sequence_covariance(A, A, decay, max_order, normalize, diag=True)
        ref_diag = brute_matrix(A, A, decay, max_order, normalize).diagonal()
        assert ((diag - ref_diag).abs() / ref_diag.abs().clamp(min=1.0)).max().item() <= 1e-10


@pytest.mark.parametrize("threshold", [0, 10**12])
def test_parallel_and_serial_loops_agree(monkeypatch, threshold):
    # threshold 0 sends every call through the parallel loops (chunked
    # upper triangle, flattened cross matrix, pair lists), 10**12 none.
    from ilrl.kernels import _ssk_numba

    g = gen(11)
    X = random_ids(23, 7, alphabet=3, min_len=0, generator=g)
    Z = random_ids(9, 7, alphabet=3, min_len=0, generator=g)
    B = random_ids(2, 5, 7, alphabet=3, generator=g)
    monkeypatch.setattr(_ssk_numba, "PARALLEL_MIN_PAIRS", threshold)
    for A, C in ((X, X), (X, Z)):
        got = sequence_covariance(A, C, 0.7, 4)
        ref = brute_matrix(A, C, 0.7, 4, True)
        assert (got - ref).abs().max().item() <= 1e-12
    got = sequence_covariance(B, B.flip(0), 0.7, 4)
    for i in range(2):
        ref = brute_matrix(B[i], B[1 - i], 0.7, 4, True)
        assert (got[i] - ref).abs().max().item() <= 1e-12
    d = sequence_covariance(X, X, 0.7, 4, diag=True)
    assert torch.all(d == 1.0)
    # The derivative carried by the DP, against central differences.
    lam = torch.tensor(0.7, dtype=torch.float64, requires_grad=True)
    for A, C in ((X, X), (X, Z), (B, B.flip(0))):
        (grad,) = torch.autograd.grad(sequence_covariance(A, C, lam, 4).pow(2).sum(), lam)
        h = 1e-6
        up = sequence_covariance(A, C, 0.7 + h, 4).pow(2).sum()
        down = sequence_covariance(A, C, 0.7 - h, 4).pow(2).sum()
        assert grad.item() == pytest.approx(((up - down) / (2 * h)).item(), rel=1e-6)


def test_known_value():
    # s = abc, t = ac, λ = 1/2: order 1: 2λ²; order 2 ("ac"): λ^(3+2).
    s = torch.tensor([[0.0, 1.0, 2.0]])
    t = torch.tensor([[0.0, 2.0, -1.0]])
    k = sequence_covariance(s.double(), t.double(), 0.5, None, normalize=False)
    assert k.item() == pytest.approx(2 * 0.25 + 0.5**5, abs=1e-15)


def test_symmetric_psd_and_diag():
    g = gen(1)
    X = random_ids(60, 10, alphabet=5, generator=g)
    X = torch.cat([X, X[:7]])  # duplicates
    for normalize in (True, False):
        K = sequence_covariance(X, X, 0.6, 4, normalize)
        assert torch.equal(K, K.mT)
        assert torch.linalg.eigvalsh(K).min().item() >= -1e-10 * K.diagonal().max().item()
        d = sequence_covariance(X, X, 0.6, 4, normalize, diag=True)
        torch.testing.assert_close(d, K.diagonal(), rtol=1e-13, atol=1e-13)
        if normalize:
            assert torch.all(K.diagonal() == 1.0)


def test_duplicates_and_order_do_not_change_values():
    g = gen(2)
    X = random_ids(30, 8, alphabet=6, generator=g)
    perm = torch.randperm(30, generator=g)
    Xd = torch.cat([X, X[perm[:10]]])
    K = sequence_covariance(X, X, 0.7, 3)
    Kd = sequence_covariance(Xd, Xd, 0.7, 3)
    torch.testing.assert_close(Kd[:30, :30], K, rtol=1e-14, atol=1e-14)
    torch.testing.assert_close(Kd[30:, :30], K[perm[:10]], rtol=1e-14, atol=1e-14)
    Kp = sequence_covariance(X[perm], X[perm], 0.7, 3)
    torch.testing.assert_close(Kp, K[perm][:, perm], rtol=1e-14, atol=1e-14)


def test_batch_broadcasting():
    g = gen(3)
    train = random_ids(15, 8, alphabet=5, generator=g)
    test = random_ids(11, 8, alphabet=5, generator=g)
    full = sequence_covariance(test, train, 0.5, 5)
    # b x 1 x L against n x L, as BoTorch's discrete optimiser sends them.
    res = sequence_covariance(test.unsqueeze(-2), train, 0.5, 5)
    assert res.shape == (11, 1, 15)
    torch.testing.assert_close(res.squeeze(-2), full, rtol=1e-14, atol=1e-14)
    # b x q x L against n x L.
    res = sequence_covariance(test[:10].reshape(5, 2, 8), train, 0.5, 5)
    torch.testing.assert_close(res.reshape(10, 15), full[:10], rtol=1e-14, atol=1e-14)
    # Training inputs repeated over the test batch, as GPyTorch's posterior
    # passes them: expanded (stride 0) or copied.
    for rep in (train.expand(11, 15, 8), train.expand(11, 15, 8).clone()):
        res = sequence_covariance(test.unsqueeze(-2), rep, 0.5, 5)
        assert res.shape == (11, 1, 15)
        torch.testing.assert_close(res.squeeze(-2), full, rtol=1e-14, atol=1e-14)
        res = sequence_covariance(rep, rep, 0.5, 5)
        assert res.shape == (11, 15, 15)
        torch.testing.assert_close(res[3], sequence_covariance(train, train, 0.5, 5))
    # Different batches on both sides: the pair-list path.
    A = random_ids(3, 4, 8, alphabet=5, generator=g)
    B = random_ids(3, 6, 8, alphabet=5, generator=g)
    res = sequence_covariance(A, B, 0.5, 5)
    for i in range(3):
        torch.testing.assert_close(res[i], sequence_covariance(A[i], B[i], 0.5, 5))
    res = sequence_covariance(A, A, 0.5, 5)
    for i in range(3):
        torch.testing.assert_close(res[i], sequence_covariance(A[i], A[i], 0.5, 5))
    d = sequence_covariance(A, A[:, :, :], 0.5, 5, diag=True)
    assert d.shape == (3, 4)


@pytest.mark.parametrize("normalize", [True, False])
def test_gradcheck_decay(normalize):
    g = gen(4)
    X1 = random_ids(7, 6, alphabet=3, generator=g)  # dense DP path
    X2 = random_ids(5, 6, alphabet=8, generator=g)  # mostly sparse path
    B = random_ids(2, 3, 6, alphabet=3, generator=g)
    for decay0 in (0.35, 0.8):
        decay = torch.tensor(decay0, dtype=torch.float64, requires_grad=True)
        for A, C, diag in ((X1, X1, False), (X1, X2, False), (X1, X1, True), (B, B, False)):

            def f(lam, A=A, C=C, diag=diag):
                return sequence_covariance(A, C, lam, None, normalize, diag=diag)

            assert torch.autograd.gradcheck(f, (decay,), eps=1e-6, atol=1e-8, rtol=1e-6)


def test_gradient_at_decay_one_is_finite():
    X = random_ids(6, 6, alphabet=3, generator=gen(5))
    decay = torch.tensor(1.0, dtype=torch.float64, requires_grad=True)
    K = sequence_covariance(X, X, decay, 3, normalize=False)
    K.sum().backward()
    assert torch.isfinite(decay.grad) and decay.grad > 0


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_dtypes(dtype):
    X = random_ids(12, 6, alphabet=4, generator=gen(6), dtype=dtype)
    k = SubsequenceStringKernel(max_order=3).to(dtype)
    K = k(X).to_dense()
    assert K.dtype == dtype
    d = k(X, diag=True)
    assert d.dtype == dtype
    ref = sequence_covariance(X.double(), X.double(), 0.5, 3)
    torch.testing.assert_close(
        K.double(), ref, rtol=1e-5 if dtype == torch.float32 else 1e-12, atol=1e-6
    )
    K.sum().backward()
    assert k.raw_decay.grad is not None and torch.isfinite(k.raw_decay.grad).all()


def test_decay_parameter():
    k = SubsequenceStringKernel()
    assert k.decay.item() == pytest.approx(0.5)
    k.decay = 1.0
    assert k.decay.item() == 1.0
    assert torch.isfinite(k.raw_decay).all()
    k.double()
    k.decay = 1.0
    assert k.decay.item() == 1.0
    k.initialize(decay=0.25)
    assert k.decay.item() == pytest.approx(0.25)
    assert isinstance(k.raw_decay_constraint, DecayInterval)
    for bad in (0.0, -0.1, 1.01, float("nan")):
        with pytest.raises(ValueError, match="decay"):
            k.decay = bad
        with pytest.raises(ValueError, match="decay"):
            SubsequenceStringKernel(decay=bad)


def test_batched_decays():
    k = SubsequenceStringKernel(max_order=3, batch_shape=torch.Size([2])).double()
    k.decay = torch.tensor([[0.3], [0.9]])
    X = random_ids(8, 6, alphabet=4, generator=gen(7))
    K = k(X).to_dense()
    assert K.shape == (2, 8, 8)
    for i, lam in enumerate((0.3, 0.9)):
        torch.testing.assert_close(K[i], sequence_covariance(X, X, lam, 3))


@pytest.mark.parametrize(
    ("row", "match"),
    [
        ([0.0, 1.5, -1.0], "non-integer"),
        ([0.0, float("nan"), -1.0], "non-integer"),
        ([0.0, -2.0, -1.0], ">= 0"),
        ([0.0, -1.0, 2.0], "padding followed by an id"),
    ],
)
def test_bad_ids(row, match):
    k = SubsequenceStringKernel()
    good = torch.tensor([[0.0, 1.0, -1.0]])
    bad = torch.tensor([row])
    with pytest.raises(ValueError, match=match):
        k(bad).to_dense()
    with pytest.raises(ValueError, match=match):
        k(good, bad).to_dense()
    with pytest.raises(ValueError, match=match):
        k(bad, diag=True)


def test_bad_shapes_and_options():
    k = SubsequenceStringKernel()
    with pytest.raises((ValueError, RuntimeError), match="same"):
        k(torch.zeros(2, 3), torch.zeros(2, 4)).to_dense()
    with pytest.raises(ValueError, match="same sequence width"):
        sequence_covariance(torch.zeros(2, 3), torch.zeros(2, 4), 0.5)
    with pytest.raises(ValueError, match="diag"):
        sequence_covariance(torch.zeros(2, 3), torch.zeros(3, 3), 0.5, diag=True)
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="max_order"):
            SubsequenceStringKernel(max_order=bad)


def test_fits_with_botorch():
    from botorch.fit import fit_gpytorch_mll
    from botorch.models import SingleTaskGP
    from gpytorch.kernels import ScaleKernel
    from gpytorch.mlls import ExactMarginalLogLikelihood

    g = gen(8)
    X = random_ids(40, 8, alphabet=4, generator=g)
    # Value: how often the pattern (0, 1) occurs as a subsequence, decayed.
    Y = sequence_covariance(X, torch.tensor([[0.0, 1.0] + [-1.0] * 6]), 0.4, 2, False)
    model = SingleTaskGP(X, Y, covar_module=ScaleKernel(SubsequenceStringKernel(decay=0.9)))
    fit_gpytorch_mll(ExactMarginalLogLikelihood(model.likelihood, model))
    lam = model.covar_module.base_kernel.decay.item()
    assert 0.0 < lam <= 1.0 and lam != pytest.approx(0.9)


class TestSubsequenceStringKernelGPyTorch(BaseKernelTestCase, unittest.TestCase):
    seed = 0

    def create_kernel_no_ard(self, **kwargs):
        return SubsequenceStringKernel(max_order=4, decay=0.6, **kwargs)

    def create_data_no_batch(self):
        return random_ids(50, 10, alphabet=4, dtype=torch.get_default_dtype())

    def create_data_single_batch(self):
        return random_ids(2, 3, 2, alphabet=4, dtype=torch.get_default_dtype())

    def create_data_double_batch(self):
        return random_ids(3, 2, 50, 2, alphabet=4, dtype=torch.get_default_dtype())


@pytest.mark.parametrize("big", [2**53, 2**62, 2**63 - 1])
def test_ids_beyond_the_exact_range_are_refused(big):
    # Issue 16: ids of 2**63 or more were cast silently, so different sequences got k = 1.
    from ilrl.kernels.subsequence import MAX_ID

    x1 = torch.tensor([[big, 1]], dtype=torch.int64)
    x2 = torch.tensor([[big - 1, 1]], dtype=torch.int64)
    with pytest.raises(ValueError, match=rf"at most {MAX_ID}"):
        sequence_covariance(x1, x2, 0.5, max_order=2)
    assert sequence_covariance(x1 * 0 + MAX_ID, x1 * 0 + MAX_ID, 0.5, max_order=2).item() > 0


def test_sequences_that_would_overflow_are_refused_not_nan():
    """At decay 1 the sums grow like C(2n, n): 600 steps overflow float64, 500 do not."""
    from ilrl.kernels.subsequence import sequence_covariance

    def pair(n):
        x = torch.zeros(1, n, dtype=torch.float64)
        return x, torch.cat([x[:, :-1], torch.ones(1, 1, dtype=torch.float64)], -1)

    k = sequence_covariance(*pair(500), 1.0, max_order=None, normalize=True)
    assert torch.isfinite(k).all() and 0 < float(k) < 1
    with pytest.raises(ValueError, match=r"600 steps at decay 1 .* would overflow"):
        sequence_covariance(*pair(600), 1.0, max_order=None, normalize=True)
    # A smaller decay or order keeps the sums finite, and is computed.
    assert torch.isfinite(sequence_covariance(*pair(600), 0.5, max_order=None)).all()
    assert torch.isfinite(sequence_covariance(*pair(600), 1.0, max_order=3)).all()
