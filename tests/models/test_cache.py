from __future__ import annotations

import random

import pytest
import torch

from ilrl.actions import ActionSequence, ActionSpace, Step
from ilrl.kernels import SplitSequenceKernel
from ilrl.models.cache import SequenceKernelCache
from ilrl.tasks.tabletop.vocabulary import action_space


def random_encodings(space: ActionSpace, n: int, seed: int, max_ref: int | None = None):
    rng = random.Random(seed)
    refs = space.references[: max_ref or len(space.references)]
    seqs = [
        ActionSequence(
            Step(rng.choice(space.primitives), rng.choice(refs))
            for _ in range(rng.randint(1, min(5, space.max_length)))
        )
        for _ in range(n)
    ]
    # Repeats, as in a learner's experience.
    seqs += [rng.choice(seqs) for _ in range(n // 2)]
    return space.encode(seqs)


@torch.no_grad()
def test_memo_equals_kernel_over_many_calls():
    space = action_space(max_length=6)
    kernel = SplitSequenceKernel(space.max_length).double()
    cache = SequenceKernelCache(kernel)
    train = random_encodings(space, 20, 0)
    for call in range(6):
        train = torch.cat([train, random_encodings(space, 3, 100 + call)])
        queries = random_encodings(space, 40, call % 3)  # queries come back
        got = cache.cross(queries, train)
        want = kernel(queries, train).to_dense()
        assert got.shape == want.shape
        assert torch.allclose(got, want, atol=1e-12, rtol=0)
    assert len(cache.halves[1].rows) < 40 * 6 + train.shape[0]  # rows are shared, not repeated


@torch.no_grad()
def test_ids_too_large_for_int_keys_switch_to_bytes():
    space = ActionSpace(["a", "b"], [f"r{i}" for i in range(40)], max_length=12)
    kernel = SplitSequenceKernel(space.max_length).double()
    cache = SequenceKernelCache(kernel)
    small = random_encodings(space, 15, 1, max_ref=10)  # ids fit in 5-bit digits
    large = random_encodings(space, 15, 2)  # reference ids up to 39 do not
    assert torch.allclose(cache.cross(small, small), kernel(small, small).to_dense(), atol=1e-12)
    assert cache.halves[1].base is not None
    assert torch.allclose(cache.cross(large, small), kernel(large, small).to_dense(), atol=1e-12)
    assert cache.halves[1].base is None
    assert torch.allclose(cache.cross(small, large), kernel(small, large).to_dense(), atol=1e-12)


@torch.no_grad()
def test_decay_change_empties_the_memo():
    space = action_space(max_length=5)
    kernel = SplitSequenceKernel(space.max_length).double()
    cache = SequenceKernelCache(kernel)
    X = random_encodings(space, 10, 3)
    cache.cross(X, X)
    kernel.decay = 0.8
    assert torch.allclose(cache.cross(X, X), kernel(X, X).to_dense(), atol=1e-12)


@pytest.mark.parametrize("max_rows", [5, 50])
@torch.no_grad()
def test_memory_bound(max_rows):
    space = action_space(max_length=5)
    kernel = SplitSequenceKernel(space.max_length).double()
    cache = SequenceKernelCache(kernel, max_rows=max_rows)
    train = random_encodings(space, 8, 4)
    for call in range(5):
        Q = random_encodings(space, 30, 10 + call)
        assert torch.allclose(cache.cross(Q, train), kernel(Q, train).to_dense(), atol=1e-12)
    assert sum(len(h.rows) for h in cache.halves) <= max_rows + 2 * (30 + 8) * 2
