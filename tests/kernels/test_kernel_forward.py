"""The kernels' ``forward``, called directly as GPyTorch's API allows."""

from __future__ import annotations

import pytest
import torch

from ilrl.kernels import StateActionKernel, SubsequenceStringKernel

from .reference import brute_matrix, random_encoding, random_ids


def gen(seed: int) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


@torch.no_grad()
def test_subsequence_forward_full_and_diagonal():
    X1 = random_ids(5, 4, generator=gen(0))
    X2 = random_ids(5, 4, generator=gen(1))
    k = SubsequenceStringKernel(max_order=2).double()
    k.decay = 0.7
    ref = brute_matrix(X1, X2, 0.7, 2, True)
    assert torch.allclose(k.forward(X1, X2), ref, atol=1e-12)
    d = k.forward(X1, X2, diag=True)
    assert d.shape == (5,) and torch.allclose(d, ref.diagonal(), atol=1e-12)


def test_state_action_forward_names_a_bad_x2_and_the_width_it_needs():
    kernel = StateActionKernel(2, 4)
    good = torch.cat([torch.rand(3, 2, generator=gen(2)), random_encoding(3, max_length=4)], -1)
    with pytest.raises(ValueError, match=r"^x2 must be `\.\.\. x n x 10` \(state_dim 2"):
        kernel.forward(good, good[:, :-1])
