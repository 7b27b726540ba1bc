"""Brute-force reference of the paper's eqs. (1)-(2) and random id sequences for the tests."""

from __future__ import annotations

import itertools
import math
from collections import defaultdict

import torch


def strip(row) -> list[int]:
    """The ids of a padded row."""
    return [int(v) for v in row if v >= 0]


def features(seq: list[int], order: int, decay: float) -> dict[tuple[int, ...], float]:
    """φ_u for every u of length ``order``, by enumerating every index tuple."""
    phi: dict[tuple[int, ...], float] = defaultdict(float)
    for idx in itertools.combinations(range(len(seq)), order):
        phi[tuple(seq[i] for i in idx)] += decay ** (idx[-1] - idx[0] + 1)
    return phi


def brute_kernel(s, t, decay: float, max_order: int | None, normalize: bool) -> float:
    """k(s, t) of the paper's eqs. (1)-(2) by enumeration (``s``, ``t`` padded rows)."""

    def raw(a: list[int], b: list[int]) -> float:
        top = max(len(a), len(b)) if max_order is None else max_order
        total = 0.0
        for m in range(1, top + 1):
            fa, fb = features(a, m, decay), features(b, m, decay)
            total += sum(v * fb[u] for u, v in fa.items() if u in fb)
        return total

    a, b = strip(s), strip(t)
    k = raw(a, b)
    if not normalize:
        return k
    da, db = raw(a, a), raw(b, b)
    if da == 0.0 or db == 0.0:
        return 1.0 if a == b else 0.0
    return k / math.sqrt(da * db)


def brute_matrix(X1, X2, decay, max_order, normalize) -> torch.Tensor:
    return torch.tensor(
        [[brute_kernel(s, t, decay, max_order, normalize) for t in X2] for s in X1],
        dtype=torch.float64,
    )


def random_ids(
    *shape: int,
    alphabet: int = 4,
    min_len: int = 1,
    max_len: int | None = None,
    generator: torch.Generator | None = None,
    dtype: torch.dtype = torch.float64,
) -> torch.Tensor:
    """`*shape` rows of random ids (last dim = width), right-padded with -1."""
    *batch, width = shape
    max_len = width if max_len is None else max_len
    ids = torch.randint(0, alphabet, (*batch, width), generator=generator)
    lens = torch.randint(min_len, max_len + 1, (*batch, 1), generator=generator)
    pos = torch.arange(width)
    return torch.where(pos < lens, ids, torch.full_like(ids, -1)).to(dtype)


def random_encoding(
    *shape: int,
    max_length: int,
    alphabets: tuple[int, int] = (4, 13),
    min_len: int = 1,
    generator: torch.Generator | None = None,
    dtype: torch.dtype = torch.float64,
) -> torch.Tensor:
    """`*shape x 2*max_length` encodings: primitive ids then reference ids."""
    lens = torch.randint(min_len, max_length + 1, (*shape, 1), generator=generator)
    pos = torch.arange(max_length)
    halves = []
    for alphabet in alphabets:
        ids = torch.randint(0, alphabet, (*shape, max_length), generator=generator)
        halves.append(torch.where(pos < lens, ids, torch.full_like(ids, -1)))
    return torch.cat(halves, dim=-1).to(dtype)
