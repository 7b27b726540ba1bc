"""SequenceKernelCache under every setting of the split kernel, and at its edges."""

from __future__ import annotations

import random

import numpy as np
import pytest
import torch

from ilrl.actions import ActionSequence, ActionSpace, Step
from ilrl.kernels import SplitSequenceKernel
from ilrl.models.cache import SequenceKernelCache


def encodings(space: ActionSpace, n: int, seed: int) -> torch.Tensor:
    rng = random.Random(seed)
    seqs = [
        ActionSequence(
            Step(rng.choice(space.primitives), rng.choice(space.references))
            for _ in range(rng.randint(1, space.max_length))
        )
        for _ in range(n)
    ]
    return space.encode(seqs + seqs[: n // 2])  # with repeats


def space_of(max_length: int, n_refs: int = 6) -> ActionSpace:
    return ActionSpace(["a", "b", "c"], [f"r{i}" for i in range(n_refs)], max_length=max_length)


@pytest.mark.parametrize(
    "settings",
    [dict(max_order=2), dict(normalize=False), dict(max_order=1, normalize=False)],
    ids=["max_order=2", "unnormalised", "order-1-unnormalised"],
)
@torch.no_grad()
def test_memo_follows_the_kernels_settings(settings):
    space = space_of(5)
    kernel = SplitSequenceKernel(space.max_length, **settings).double()
    cache = SequenceKernelCache(kernel)
    train = encodings(space, 12, 0)
    for call in range(3):
        Q = encodings(space, 20, 10 + call)
        assert torch.allclose(cache.cross(Q, train), kernel(Q, train).to_dense(), atol=1e-12)


@torch.no_grad()
def test_memo_with_a_decay_per_half():
    space = space_of(5)
    kernel = SplitSequenceKernel(space.max_length, share_decay=False).double()
    kernel.primitive_kernel.decay = 0.3
    kernel.reference_kernel.decay = 0.8
    cache = SequenceKernelCache(kernel)
    train, Q = encodings(space, 12, 1), encodings(space, 20, 2)
    assert torch.allclose(cache.cross(Q, train), kernel(Q, train).to_dense(), atol=1e-12)
    kernel.primitive_kernel.decay = 0.6  # one half's decay changes: the memo follows
    assert torch.allclose(cache.cross(Q, train), kernel(Q, train).to_dense(), atol=1e-12)


@pytest.mark.parametrize("max_length", [1, 3, 7, 12, 20])
@torch.no_grad()
def test_rows_that_differ_in_one_id_stay_apart(max_length):
    """Full-length rows that differ only in their first id, the lowest digit of an
    integer key, with the highest ids the alphabet has in every other place."""
    space = space_of(max_length, n_refs=6)
    top_p, top_r = len(space.primitives) - 1, len(space.references) - 1
    rows = []
    for first in range(len(space.references)):
        prims = [top_p] * max_length
        refs = [first] + [top_r] * (max_length - 1)
        rows.append(prims + refs)
    X = torch.tensor(rows, dtype=torch.float64)
    kernel = SplitSequenceKernel(max_length).double()
    cache = SequenceKernelCache(kernel)
    assert torch.allclose(cache.cross(X, X), kernel(X, X).to_dense(), atol=1e-12)
    assert len(cache.halves[1].rows) == len(rows)


@torch.no_grad()
def test_no_queries_or_no_training_rows():
    space = space_of(4)
    kernel = SplitSequenceKernel(space.max_length).double()
    cache = SequenceKernelCache(kernel)
    X = encodings(space, 6, 3)
    assert cache.cross(X[:0], X).shape == (0, X.shape[0])
    assert cache.cross(X, X[:0]).shape == (X.shape[0], 0)
    assert torch.allclose(cache.cross(X, X), kernel(X, X).to_dense(), atol=1e-12)


@torch.no_grad()
def test_memo_keeps_what_it_computed():
    """Values computed once stay in the memo as it grows (none is recomputed)."""
    space = space_of(5)
    kernel = SplitSequenceKernel(space.max_length).double()
    cache = SequenceKernelCache(kernel)
    train = encodings(space, 10, 4)
    asked = []
    for call in range(4):
        asked.append(encodings(space, 15, 20 + call))
        cache.cross(asked[-1], train)
        queries = torch.cat(asked)
        for half, part in zip(cache.halves, cache._split(queries), strict=True):
            # Every query so far was asked for against every training column.
            assert half.values.shape == (len(half.rows), len(half.columns))
            assert not np.isnan(half.values[half.ids(part)]).any()
