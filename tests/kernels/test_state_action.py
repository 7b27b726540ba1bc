from __future__ import annotations

import math
import unittest

import pytest
import torch
from botorch.fit import fit_gpytorch_mll
from botorch.models import SingleTaskGP
from gpytorch.kernels import ScaleKernel
from gpytorch.mlls import ExactMarginalLogLikelihood
from gpytorch.test.base_kernel_test_case import BaseKernelTestCase

from ilrl.actions import ActionSequence, ActionSpace
from ilrl.kernels import SplitSequenceKernel, StateActionKernel
from ilrl.tasks.tabletop.vocabulary import action_space

from .reference import random_encoding


def gen(seed: int) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def random_inputs(*shape, state_dim=6, max_length=12, generator=None, dtype=torch.float64):
    states = torch.rand(*shape, state_dim, generator=generator, dtype=torch.float64)
    seqs = random_encoding(*shape, max_length=max_length, generator=generator)
    return torch.cat([states, seqs], dim=-1).to(dtype)


def test_is_rbf_times_split():
    X1 = random_inputs(7, generator=gen(0))
    X2 = random_inputs(4, generator=gen(1))
    k = StateActionKernel(state_dim=6, max_length=12, max_order=5).double()
    k.lengthscale = 0.25  # set in float32 by the constructor, so not exactly 0.25
    K = k(X1, X2).to_dense()
    d2 = torch.cdist(X1[:, :6], X2[:, :6]).pow(2)
    rbf = torch.exp(-0.5 * d2 / 0.25**2)
    split = SplitSequenceKernel(max_length=12, max_order=5).double()(X1[:, 6:], X2[:, 6:])
    torch.testing.assert_close(K, rbf * split.to_dense(), rtol=1e-10, atol=1e-12)
    d = k(X1, diag=True)
    torch.testing.assert_close(d, k(X1).to_dense().diagonal(), rtol=1e-12, atol=1e-12)
    assert torch.allclose(d, torch.ones_like(d))


def test_lengthscale_fixed_by_default():
    k = StateActionKernel(state_dim=6, max_length=12)
    assert k.lengthscale.item() == pytest.approx(0.25)
    assert not k.raw_lengthscale.requires_grad
    names = {n for n, p in k.named_parameters() if p.requires_grad}
    assert names == {"sequence_kernel.primitive_kernel.raw_decay"}
    k2 = StateActionKernel(state_dim=6, max_length=12, lengthscale=0.055, fit_lengthscale=True)
    assert k2.lengthscale.item() == pytest.approx(0.055)
    assert k2.raw_lengthscale.requires_grad
    k2.lengthscale = 0.1
    assert k2.lengthscale.item() == pytest.approx(0.1)


@pytest.mark.filterwarnings("ignore:The model inputs are of type torch.float32")
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_inside_botorch_posterior(dtype):
    g = gen(2)
    train_X = random_inputs(30, generator=g, dtype=dtype)
    train_Y = torch.rand(30, 1, generator=g, dtype=torch.float64).to(dtype)
    covar = ScaleKernel(StateActionKernel(state_dim=6, max_length=12)).to(dtype)
    model = SingleTaskGP(train_X, train_Y, covar_module=covar)
    model.eval()
    for shape in ((5, 1), (4, 3)):
        X = random_inputs(*shape, generator=g, dtype=dtype)
        post = model.posterior(X)
        assert post.mean.shape == (*shape, 1)
        assert post.mean.dtype == dtype
        assert torch.isfinite(post.variance).all() and (post.variance > 0).all()
        if shape[1] == 3:
            # The joint posterior over q points equals the q-point posteriors one by one.
            for b in range(shape[0]):
                single = model.posterior(X[b])
                torch.testing.assert_close(post.mean[b], single.mean, rtol=1e-3, atol=1e-4)
    # A training input is predicted close to its (noisy) value: within a tenth
    # of the values' spread, and with a small fraction of their variance.
    post = model.posterior(train_X[:3].unsqueeze(-2))
    assert post.mean.shape == (3, 1, 1)
    mean, variance = post.mean.detach().reshape(-1), post.variance.detach().reshape(-1)
    spread = train_Y.std()
    assert (mean - train_Y[:3].reshape(-1)).abs().max() < 0.1 * spread
    assert variance.max() < 0.05 * spread**2
    # A far-away input is not: it falls back towards the mean with the prior's variance.
    far = train_X[:1].clone().unsqueeze(-2)
    far[..., :6] += 10.0  # the same sequence in a state far from every training state
    far = model.posterior(far)
    assert far.variance.item() > 10 * variance.max()


PROTOTYPES = (
    "grasp:start_0 displace:target_0 retract:rest",
    "grasp:start_0 push:target_0 retract:rest",
    "grasp:start_2 displace:store_a_0 retract:rest grasp:start_1 displace:target_0 retract:rest",
)


def lcs(a, b) -> int:
    d = [0] * (len(b) + 1)
    for x in a:
        prev = 0
        for j, y in enumerate(b, 1):
            prev, d[j] = d[j], prev + 1 if x == y else max(d[j], d[j - 1])
    return d[-1]


def sequence_value(states: torch.Tensor, seqs) -> torch.Tensor:
    """A synthetic value of (state, sequence), unlike the kernel itself: how much of
    the pushing prototype a sequence keeps (longest common subsequences of primitives
    and of references), worth more on one side of the table."""
    target = ActionSequence.parse(PROTOTYPES[1])
    vals = []
    for s, seq in zip(states, seqs, strict=True):
        sim = lcs(seq.primitives, target.primitives) + lcs(seq.references, target.references)
        sim /= 2 * max(len(seq), len(target))
        vals.append(sim * (0.6 + 0.4 * math.cos(2.0 * float(s[0]))))
    return torch.tensor(vals, dtype=torch.float64).unsqueeze(-1)


def sampled_sequences(space: ActionSpace, n: int, rng: torch.Generator):
    """Random walks of 0-3 edits from the prototypes, like a learner's experience
    around a few demonstrations."""
    out = []
    for _ in range(n):
        seq = ActionSequence.parse(PROTOTYPES[int(torch.randint(3, (1,), generator=rng))])
        for _ in range(int(torch.randint(4, (1,), generator=rng))):
            nbrs = space.neighbors(seq)
            seq = nbrs[int(torch.randint(len(nbrs), (1,), generator=rng))]
        out.append(seq)
    return out


def test_end_to_end_fit_and_predict():
    space = action_space(max_length=12)
    rng = gen(3)
    n_train, n_test = 100, 100
    states = torch.rand(n_train + n_test, 2, generator=rng, dtype=torch.float64)
    seqs = sampled_sequences(space, n_train + n_test, rng)
    X = torch.cat([states, space.encode(seqs)], dim=-1)
    Y = sequence_value(states, seqs)
    covar = ScaleKernel(StateActionKernel(state_dim=2, max_length=12, lengthscale=0.5))
    model = SingleTaskGP(X[:n_train], Y[:n_train], covar_module=covar)
    fit_gpytorch_mll(ExactMarginalLogLikelihood(model.likelihood, model))
    with torch.no_grad():
        pred = model.posterior(X[n_train:]).mean
    rmse = (pred - Y[n_train:]).pow(2).mean().sqrt()
    rmse_const = (Y[:n_train].mean() - Y[n_train:]).pow(2).mean().sqrt()
    # Measured 0.3x on this seed: the held-out error is well under the constant's.
    assert rmse / rmse_const < 0.5, (rmse, rmse_const)


def test_bad_inputs():
    k = StateActionKernel(state_dim=2, max_length=3)
    with pytest.raises(ValueError, match="state_dim 2"):
        k(torch.zeros(4, 7)).to_dense()
    with pytest.raises(ValueError, match="non-integer"):
        k(torch.tensor([[0.1, 0.2, 0.5, -1.0, -1.0, 0.0, -1.0, -1.0]])).to_dense()
    with pytest.raises(ValueError, match="state_dim"):
        StateActionKernel(state_dim=0, max_length=3)


class TestStateActionKernelGPyTorch(BaseKernelTestCase, unittest.TestCase):
    seed = 0
    state_dim = 2
    max_length = 4

    def create_kernel_no_ard(self, **kwargs):
        max_length = kwargs.pop("max_length", self.max_length)
        return StateActionKernel(
            state_dim=self.state_dim, max_length=max_length, max_order=3, lengthscale=0.5, **kwargs
        )

    def create_kernel_ard(self, num_dims, **kwargs):
        return self.create_kernel_no_ard(ard=True, **kwargs)

    def _data(self, *shape):
        return random_inputs(
            *shape, state_dim=self.state_dim, max_length=self.max_length, dtype=torch.float64
        ).to(torch.get_default_dtype())

    def create_data_no_batch(self):
        return self._data(50)

    def create_data_single_batch(self):
        return self._data(2, 3)

    def create_data_double_batch(self):
        return self._data(3, 2, 20)

    def _check_active_dims(self, active_dims):
        x = self.create_data_no_batch()
        kernel = self.create_kernel_no_ard(max_length=2, active_dims=active_dims)
        basic = self.create_kernel_no_ard(max_length=2)
        self.assertAllClose(
            kernel(x).to_dense(), basic(x[:, active_dims]).to_dense(), rtol=1e-6, atol=1e-7
        )

    # State columns, then the first two primitives and the first two references.
    def test_active_dims_list(self):
        self._check_active_dims([0, 1, 2, 3, 6, 7])

    def test_active_dims_range(self):
        self._check_active_dims(torch.tensor([0, 1, 2, 3, 6, 7]))
