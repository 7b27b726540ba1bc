from __future__ import annotations

import unittest

import pytest
import torch
from gpytorch.test.base_kernel_test_case import BaseKernelTestCase

from ilrl.actions import ActionSequence
from ilrl.kernels import SplitSequenceKernel, sequence_covariance
from ilrl.tasks.tabletop.vocabulary import action_space

from .reference import brute_matrix, random_encoding


def gen(seed: int) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


@pytest.mark.parametrize("normalize", [True, False])
def test_is_product_of_halves(normalize):
    X1 = random_encoding(8, max_length=6, generator=gen(0))
    X2 = random_encoding(5, max_length=6, generator=gen(1))
    k = SplitSequenceKernel(max_length=6, max_order=3, normalize=normalize).double()
    k.decay = 0.7  # after .double(): set before, it would be rounded to float32
    K = k(X1, X2).to_dense()
    ref = brute_matrix(X1[:, :6], X2[:, :6], 0.7, 3, normalize) * brute_matrix(
        X1[:, 6:], X2[:, 6:], 0.7, 3, normalize
    )
    assert ((K - ref).abs() / ref.abs().clamp(min=1.0)).max().item() <= 1e-10
    d = k(X1, diag=True)
    torch.testing.assert_close(d, k(X1).to_dense().diagonal(), rtol=1e-13, atol=1e-13)


def test_on_action_space_encoding():
    space = action_space(max_length=4)
    seqs = [
        ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest"),
        ActionSequence.parse("grasp:start_0 push:target_0 retract:rest"),
        ActionSequence.parse("grasp:start_1 displace:store_a_0 retract:rest"),
    ]
    X = space.encode(seqs)
    K = SplitSequenceKernel(max_length=4).double()(X).to_dense()
    assert torch.all(K.diagonal() == 1.0)
    assert torch.equal(K, K.mT)
    # One substituted primitive keeps more in common than two substituted references,
    # and the sequence two edits from one and three from the other is the farthest.
    assert K[0, 1] > K[0, 2] > K[1, 2] > 0


def test_separate_decays():
    X = random_encoding(6, max_length=5, generator=gen(2))
    k = SplitSequenceKernel(max_length=5, share_decay=False).double()
    k.primitive_kernel.decay = 0.3
    k.reference_kernel.decay = 0.9
    ref = sequence_covariance(X[:, :5], X[:, :5], 0.3) * sequence_covariance(
        X[:, 5:], X[:, 5:], 0.9
    )
    torch.testing.assert_close(k(X).to_dense(), ref)
    assert len(list(k.parameters())) == 2
    with pytest.raises(RuntimeError, match="one decay per half"):
        _ = k.decay
    shared = SplitSequenceKernel(max_length=5)
    assert len(list(shared.parameters())) == 1
    shared.decay = 1.0
    assert shared.decay.item() == 1.0


def test_gradcheck_decay():
    X = random_encoding(6, max_length=4, generator=gen(3))
    k = SplitSequenceKernel(max_length=4).double()
    raw = k.primitive_kernel.raw_decay

    def f(r):
        k.primitive_kernel.raw_decay.data.copy_(r.detach())
        lam = k.primitive_kernel.raw_decay_constraint.transform(r).squeeze(-1)
        p = sequence_covariance(X[:, :4], X[:, :4], lam)
        return p * sequence_covariance(X[:, 4:], X[:, 4:], lam)

    r = raw.detach().clone().requires_grad_(True)
    assert torch.autograd.gradcheck(f, (r,), eps=1e-6, atol=1e-8)
    # And through the module itself.
    k(X).to_dense().sum().backward()
    assert raw.grad is not None and torch.isfinite(raw.grad).all()


def test_bad_inputs():
    k = SplitSequenceKernel(max_length=3)
    with pytest.raises(ValueError, match="2 \\* max_length"):
        k(torch.zeros(2, 5)).to_dense()
    with pytest.raises(ValueError, match="same length"):
        k(torch.tensor([[0.0, 1.0, -1.0, 0.0, -1.0, -1.0]])).to_dense()
    with pytest.raises(ValueError, match="padding followed by an id"):
        k(torch.tensor([[0.0, -1.0, 1.0, 0.0, -1.0, 1.0]])).to_dense()
    with pytest.raises(ValueError, match="max_length"):
        SplitSequenceKernel(max_length=0)


class TestSplitSequenceKernelGPyTorch(BaseKernelTestCase, unittest.TestCase):
    seed = 0
    max_length = 5

    def create_kernel_no_ard(self, **kwargs):
        max_length = kwargs.pop("max_length", self.max_length)
        return SplitSequenceKernel(max_length=max_length, max_order=4, decay=0.6, **kwargs)

    def _data(self, *shape):
        return random_encoding(*shape, max_length=self.max_length, alphabets=(3, 5)).to(
            torch.get_default_dtype()
        )

    def create_data_no_batch(self):
        return self._data(50)

    def create_data_single_batch(self):
        return self._data(2, 3)

    def create_data_double_batch(self):
        return self._data(3, 2, 20)

    # The base tests pick columns that would cut the encoding in the wrong
    # place; these pick the first three primitives and the first three references.
    def _check_active_dims(self, active_dims):
        x = self.create_data_no_batch()
        kernel = self.create_kernel_no_ard(max_length=3, active_dims=active_dims)
        basic = self.create_kernel_no_ard(max_length=3)
        self.assertAllClose(
            kernel(x).to_dense(), basic(x[:, active_dims]).to_dense(), rtol=1e-6, atol=1e-7
        )

    def test_active_dims_list(self):
        self._check_active_dims([0, 1, 2, 5, 6, 7])

    def test_active_dims_range(self):
        self._check_active_dims(torch.tensor([0, 1, 2, 5, 6, 7]))
