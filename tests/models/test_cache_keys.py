"""The memo's integer row keys at the largest ids they are used for."""

from __future__ import annotations

import torch

from ilrl.kernels import SplitSequenceKernel
from ilrl.models.cache import SequenceKernelCache


@torch.no_grad()
def test_ids_up_to_the_digit_base_switch_to_bytes():
    """Rows of 12 ids take 5-bit digits (base 32): an id of 32 does not fit, and
    without the switch rows (32, 5) and (0, 6) would share one key."""
    L = 12
    kernel = SplitSequenceKernel(L).double()
    cache = SequenceKernelCache(kernel)
    pad = [-1] * (L - 2)
    prims = [0, 0, *pad]
    rows = [[*prims, a, b, *pad] for a, b in ((32, 5), (0, 6), (3, 4))]
    X = torch.tensor(rows, dtype=torch.float64)
    assert torch.allclose(cache.cross(X, X), kernel(X, X).to_dense(), atol=1e-12)
    assert cache.halves[1].base is None  # bytes keys
