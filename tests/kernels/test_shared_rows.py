"""Covariances between inputs that share rows in other orders and batches, against brute force.

The kernel computes each distinct row's DP once and spreads the results over
the output; these inputs make the spreading (and its shortcut when no
spreading is needed) pair every entry with the right rows.
"""

from __future__ import annotations

import itertools

import torch

from ilrl.kernels import sequence_covariance

from .reference import brute_matrix

ROWS = ([0.0, 1.0, -1.0], [1.0, 1.0, 2.0], [2.0, -1.0, -1.0])


def t(rows) -> torch.Tensor:
    return torch.tensor(rows, dtype=torch.float64)


def brute_over_batch(X1: torch.Tensor, X2: torch.Tensor, decay: float) -> torch.Tensor:
    batch = torch.broadcast_shapes(X1.shape[:-2], X2.shape[:-2])
    A = X1.expand(*batch, *X1.shape[-2:])
    B = X2.expand(*batch, *X2.shape[-2:])
    return torch.stack(
        [brute_matrix(A[b], B[b], decay, None, True) for b in range(batch.numel())]
    ).reshape(*batch, A.shape[-2], B.shape[-2])


def test_one_input_in_every_order_against_a_batch_of_permutations():
    batch = torch.stack([t([ROWS[1], ROWS[2], ROWS[0]]), t([ROWS[2], ROWS[0], ROWS[1]])])
    for order in itertools.permutations(ROWS):
        plain = t(list(order))
        for X1, X2 in ((plain, batch), (batch, plain)):
            got = sequence_covariance(X1, X2, 0.6)
            torch.testing.assert_close(got, brute_over_batch(X1, X2, 0.6))
