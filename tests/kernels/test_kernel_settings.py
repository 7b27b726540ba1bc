"""Every setting of the three kernels reaches the computation, checked by brute force;
refusals name the argument that is wrong."""

from __future__ import annotations

import math

import pytest
import torch
from gpytorch.constraints import Interval
from gpytorch.priors import NormalPrior

from ilrl.kernels import SplitSequenceKernel, StateActionKernel, SubsequenceStringKernel
from ilrl.kernels.subsequence import DecayInterval

from .reference import brute_matrix, random_encoding, random_ids

L = 4


def gen(seed: int) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def split_reference(X1, X2, decays, max_order=None, normalize=True):
    """The split kernel by enumeration: primitive half times reference half."""
    prim = brute_matrix(X1[..., :L], X2[..., :L], decays[0], max_order, normalize)
    ref = brute_matrix(X1[..., L:], X2[..., L:], decays[1], max_order, normalize)
    return prim * ref


def rbf(S1, S2, lengthscales):
    d2 = (((S1[:, None, :] - S2[None, :, :]) / torch.as_tensor(lengthscales)) ** 2).sum(-1)
    return torch.exp(-0.5 * d2)


# ------------------------------------------------------- settings reach the DP
@pytest.mark.parametrize(
    "settings",
    [
        dict(max_order=2, normalize=False, share_decay=False),
        dict(max_order=1, normalize=True, share_decay=False),
        dict(max_order=3, normalize=False, share_decay=True),
    ],
)
def test_split_kernel_settings_reach_both_halves(settings):
    X1 = random_encoding(6, max_length=L, generator=gen(0))
    X2 = random_encoding(4, max_length=L, generator=gen(1))
    k = SplitSequenceKernel(L, decay=0.5, **settings).double()
    if settings["share_decay"]:
        k.decay = 0.3
        decays = (0.3, 0.3)
    else:
        k.primitive_kernel.decay, k.reference_kernel.decay = 0.3, 0.8
        decays = (0.3, 0.8)
    with torch.no_grad():
        K = k(X1, X2).to_dense()
    ref = split_reference(X1, X2, decays, settings["max_order"], settings["normalize"])
    assert torch.allclose(K, ref, atol=1e-12, rtol=1e-10)


def test_split_kernel_decay_given_at_construction():
    X = random_encoding(5, max_length=L, generator=gen(2))
    for share in (True, False):
        with torch.no_grad():
            K = SplitSequenceKernel(L, decay=0.25, share_decay=share).double()(X).to_dense()
        # 0.25 is exact in float32: no rounding from building the kernel first.
        assert torch.allclose(K, split_reference(X, X, (0.25, 0.25)), atol=1e-12)


def test_split_kernel_with_a_batch_of_decays():
    X1 = random_encoding(5, max_length=L, generator=gen(3))
    X2 = random_encoding(3, max_length=L, generator=gen(4))
    for share in (True, False):
        k = SplitSequenceKernel(L, share_decay=share, batch_shape=torch.Size([2])).double()
        assert k.batch_shape == torch.Size([2])
        decays = torch.tensor([[0.25], [0.75]], dtype=torch.float64)
        if share:
            k.decay = decays
        else:
            k.primitive_kernel.decay = decays
            k.reference_kernel.decay = decays
        with torch.no_grad():
            K = k(X1, X2).to_dense()
        assert K.shape == (2, 5, 3)
        for b, lam in enumerate((0.25, 0.75)):
            assert torch.allclose(K[b], split_reference(X1, X2, (lam, lam)), atol=1e-12)


def test_state_action_kernel_settings_reach_both_factors():
    d = 2
    g = gen(5)
    S1, S2 = torch.rand(5, d, generator=g, dtype=torch.float64), torch.rand(3, d, generator=g)
    S2 = S2.double()
    A1 = random_encoding(5, max_length=L, generator=g)
    A2 = random_encoding(3, max_length=L, generator=g)
    X1, X2 = torch.cat([S1, A1], -1), torch.cat([S2, A2], -1)
    k = StateActionKernel(
        d, L, max_order=2, decay=0.25, normalize=False, share_decay=False, ard=True
    ).double()
    k.lengthscale = torch.tensor([[0.2, 0.7]], dtype=torch.float64)
    k.sequence_kernel.reference_kernel.decay = 0.8
    with torch.no_grad():
        K = k(X1, X2).to_dense()
    ref = rbf(S1, S2, [0.2, 0.7]) * split_reference(A1, A2, (0.25, 0.8), 2, False)
    # 1e-7: GPyTorch's squared distances (|a|^2 - 2ab + |b|^2) lose about half the digits.
    assert torch.allclose(K, ref, atol=1e-7)
    assert torch.allclose(k.state_covariance(S1, S2), rbf(S1, S2, [0.2, 0.7]), atol=1e-7)


def test_state_action_kernel_with_a_batch_shape():
    X = torch.cat(
        [torch.rand(4, 2, generator=gen(6)).double(), random_encoding(4, max_length=L)], -1
    )
    k = StateActionKernel(2, L, batch_shape=torch.Size([3])).double()
    assert k.sequence_kernel.batch_shape == torch.Size([3])
    with torch.no_grad():
        assert k(X).to_dense().shape == (3, 4, 4)


def test_one_state_feature_and_one_step_are_valid():
    X = torch.tensor([[0.1, 0.0, 1.0], [0.4, 1.0, 0.0]], dtype=torch.float64)
    k = StateActionKernel(1, 1, lengthscale=0.5).double()
    k.lengthscale = 0.5
    with torch.no_grad():
        K = k(X).to_dense()
    # Different primitives and references: the string factor is 0 off the diagonal.
    assert torch.allclose(K, torch.eye(2, dtype=torch.float64), atol=1e-14)
    assert SplitSequenceKernel(1).max_length == 1


@pytest.mark.parametrize("bad", [True, 0, -2, 2.0])
def test_sizes_that_are_not_positive_ints_are_refused_by_name(bad):
    with pytest.raises(ValueError, match=r"^state_dim must be a positive int"):
        StateActionKernel(bad, L)
    with pytest.raises(ValueError, match=r"^max_length must be a positive int"):
        SplitSequenceKernel(bad)


def test_ard_is_asked_for_by_ard_not_ard_num_dims():
    with pytest.raises(ValueError, match="use ard=True"):
        StateActionKernel(2, L, ard_num_dims=2)


def test_subsequence_kernel_diag_is_the_brute_force_diagonal():
    X1 = random_ids(6, 5, generator=gen(7))
    X2 = random_ids(6, 5, generator=gen(8))
    k = SubsequenceStringKernel(max_order=3, normalize=False).double()
    k.decay = 0.6
    with torch.no_grad():
        d = k(X1, X2, diag=True)
    assert d.shape == (6,)
    assert torch.allclose(d, brute_matrix(X1, X2, 0.6, 3, False).diagonal(), atol=1e-12)


# ------------------------------------------------------------- constraints, priors
def test_a_decay_constraint_of_ones_own_is_used():
    k = SubsequenceStringKernel(decay=0.5, decay_constraint=Interval(0.2, 0.6)).double()
    assert float(k.raw_decay_constraint.lower_bound) == pytest.approx(0.2)
    with torch.no_grad():
        k.raw_decay.fill_(50.0)  # the top of the constraint's range
    assert float(k.decay.detach()) == pytest.approx(0.6)


def test_decay_interval_keeps_its_initial_value():
    constraint = DecayInterval(initial_value=torch.tensor(0.3))
    assert constraint.initial_value is not None  # stored raw, as GPyTorch does
    assert float(constraint.transform(constraint.initial_value)) == pytest.approx(0.3)


def test_a_decay_prior_is_registered_and_samples_the_decay():
    prior = NormalPrior(0.4, 0.01)
    k = SubsequenceStringKernel(decay=0.5, decay_prior=prior).double()
    (name, module, registered, closure, setting), *rest = list(k.named_priors())
    assert not rest and name == "decay_prior" and registered is prior
    assert float(closure(module)) == pytest.approx(0.5)
    setting(module, torch.tensor(0.45))
    assert float(k.decay) == pytest.approx(0.45)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        k.sample_from_prior("decay_prior")
    assert abs(float(k.decay) - 0.4) < 0.1


# ------------------------------------------------------------ refusals name the input
def kernels_and_widths():
    return [
        (StateActionKernel(2, L).double(), 2 + 2 * L),
        (SplitSequenceKernel(L).double(), 2 * L),
    ]


@pytest.mark.parametrize("which", [0, 1])
def test_a_bad_input_is_named(which):
    kernel, width = kernels_and_widths()[which]
    good = torch.cat([torch.rand(3, width - 2 * L).double(), random_encoding(3, max_length=L)], -1)
    bad = good[:, :-1]
    with torch.no_grad():
        # forward: GPyTorch's __call__ refuses different widths before the kernel sees them.
        with pytest.raises(ValueError, match=r"^x1 must be"):
            kernel.forward(bad, good)
        with pytest.raises(ValueError, match=r"^x2 must be"):
            kernel.forward(good, bad)
        with pytest.raises(ValueError, match=r"last_dim_is_batch .* has no meaning"):
            kernel.forward(good, good, last_dim_is_batch=True)
    with pytest.raises(ValueError, match=r"last_dim_is_batch .* has no meaning"):
        SubsequenceStringKernel().forward(good, good, last_dim_is_batch=True)


def test_state_action_width_error_explains_the_width():
    kernel = StateActionKernel(2, L)
    with pytest.raises(ValueError) as info:
        kernel(torch.zeros(3, 5), torch.zeros(3, 5)).to_dense()
    for part in ("`... x n x 10`", "state_dim 2", "2 * max_length 8", "(3, 5)"):
        assert part in str(info.value)


def test_halves_of_different_lengths_are_named_by_row_and_count():
    kernel = SplitSequenceKernel(L)
    X = random_encoding(2, 3, max_length=L, min_len=2, generator=gen(9))
    X[1, 2, L + 1 :] = -1  # row (1, 2): reference ids cut to one
    n_prim = int((X[1, 2, :L] >= 0).sum())
    with pytest.raises(ValueError, match=r"^x row \(1, 2\) has") as info:
        kernel.check_input(X)
    assert f"has {n_prim} primitive ids but 1 reference ids" in str(info.value)
    with pytest.raises(ValueError, match=r"^x2 row \(1, 2\)"):
        kernel(random_encoding(2, 3, max_length=L), X).to_dense()


def test_copies_of_the_training_inputs_over_a_test_batch():
    """GPyTorch hands the kernel the training inputs expanded over the test batch."""
    g = gen(10)
    train = torch.cat(
        [torch.rand(4, 2, generator=g).double(), random_encoding(4, max_length=L)], -1
    )
    test = torch.cat(
        [torch.rand(3, 1, 2, generator=g).double(), random_encoding(3, 1, max_length=L)], -1
    )
    for kernel, x_train, x_test in (
        (StateActionKernel(2, L).double(), train, test),
        (SplitSequenceKernel(L).double(), train[:, 2:], test[..., 2:]),
    ):
        expanded = x_train.expand(3, *x_train.shape)
        with torch.no_grad():
            K = kernel(x_test, expanded).to_dense()
            assert K.shape == (3, 1, 4)
            for b in range(3):
                assert torch.allclose(K[b], kernel(x_test[b], x_train).to_dense(), atol=1e-14)
            K = kernel(expanded, expanded).to_dense()
            assert K.shape == (3, 4, 4)
            assert torch.allclose(K[2], kernel(x_train).to_dense(), atol=1e-14)
            assert math.isclose(float(K[1].diagonal().min()), 1.0, abs_tol=1e-12)
