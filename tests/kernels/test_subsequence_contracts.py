"""The string kernel's refusals by their whole message, its batch and decay
broadcasting against brute force, the overflow bound, and the helpers' contracts
(row deduplication with its hash collisions, batch copies collapsed)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import torch

from ilrl.kernels import (
    DecayInterval,
    SplitSequenceKernel,
    StateActionKernel,
    SubsequenceStringKernel,
    sequence_covariance,
    validate_ids,
)
from ilrl.kernels import subsequence as ssk
from ilrl.kernels.subsequence import collapse_copies

from .reference import brute_kernel, brute_matrix, random_ids


def gen(seed: int) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def t(rows) -> torch.Tensor:
    return torch.tensor(rows, dtype=torch.float64)


def refused(exc: type[Exception], message: str):
    """``pytest.raises`` for exactly ``message``, the whole of it."""
    return pytest.raises(exc, match="^" + re.escape(message) + "$")


def brute_batched(X1, X2, decay, max_order=None, normalize=True, diag=False) -> torch.Tensor:
    """The kernel by enumeration over broadcast batch shapes (decay: a float or a tensor)."""
    decay = torch.as_tensor(decay, dtype=torch.float64)
    batch = torch.broadcast_shapes(X1.shape[:-2], X2.shape[:-2], decay.shape)
    A = X1.expand(*batch, *X1.shape[-2:])
    B = X2.expand(*batch, *X2.shape[-2:])
    D = decay.expand(batch)
    out = torch.empty(*batch, A.shape[-2], *(() if diag else (B.shape[-2],)), dtype=torch.float64)
    for idx in np.ndindex(*batch):
        lam = float(D[idx])
        if diag:
            for i in range(A.shape[-2]):
                out[(*idx, i)] = brute_kernel(A[idx][i], B[idx][i], lam, max_order, normalize)
        else:
            out[idx] = brute_matrix(A[idx], B[idx], lam, max_order, normalize)
    return out


# --- refusals, by their whole message ------------------------------------------------


def test_validate_ids_names_x_by_default_and_says_what_an_id_is():
    with refused(
        ValueError,
        "x holds a non-integer id 1.5 at index (1,): ids must be integers >= 0, padded with -1",
    ):
        validate_ids(t([0.0, 1.5]))
    with refused(ValueError, "x must have at least one dimension (the sequence), got a scalar"):
        validate_ids(t(3.0))
    with refused(ValueError, "x must hold real ids, got dtype torch.complex64"):
        validate_ids(torch.tensor([1 + 0j], dtype=torch.complex64))
    with refused(
        ValueError, "x holds id -2.0 at index (0,): ids must be >= 0, and -1 is the padding"
    ):
        validate_ids(t([-2.0]))  # a single element is checked too
    big = ssk.MAX_ID + 1
    with refused(
        ValueError,
        f"x holds id {big} at index (1,): ids must be at most {ssk.MAX_ID} (2**53 - 1, the "
        "largest a float64 holds exactly; larger ids would be rounded, so different ids "
        "would match); renumber the symbols",
    ):
        validate_ids(torch.tensor([0, big], dtype=torch.int64))


def test_validate_ids_takes_one_sequence_and_empty_input():
    # One dimension is one sequence; nothing to check in an empty tensor.
    assert validate_ids(t([0.0, 1.0, -1.0])) is None
    assert validate_ids(t([2.0])) is None
    assert validate_ids(torch.empty(0, 3)) is None


def test_a_gap_is_named_by_its_sequence_and_position():
    x = torch.zeros(2, 3, 4, dtype=torch.float64)
    x[1, 2] = t([0.0, -1.0, 3.0, -1.0])  # padding at position 1, then an id
    with refused(
        ValueError,
        "x has padding followed by an id in the sequence at index (1, 2) (position 1): "
        "sequences must be right-padded with -1",
    ):
        validate_ids(x)


def test_sequence_covariance_names_the_bad_argument():
    with refused(ValueError, "inputs must be `... x n x L`, got shapes (2,) and (1, 2)"):
        sequence_covariance(t([0.0, 1.0]), t([[0.0, 1.0]]), 0.5)
    with refused(ValueError, "inputs must be `... x n x L`, got shapes (1, 2) and (2,)"):
        sequence_covariance(t([[0.0, 1.0]]), t([0.0, 1.0]), 0.5)
    with refused(ValueError, "x1 and x2 must have the same sequence width, got 3 and 4"):
        sequence_covariance(torch.zeros(1, 2, 3), torch.zeros(1, 5, 4), 0.5)
    good = t([[0.0, 1.0]])
    bad = t([[0.0, 0.5]])
    with pytest.raises(ValueError, match=r"^x1 holds a non-integer id 0\.5 "):
        sequence_covariance(bad, good, 0.5)
    with pytest.raises(ValueError, match=r"^x2 holds a non-integer id 0\.5 "):
        sequence_covariance(good, bad, 0.5)


@pytest.mark.parametrize("decay", [0.0, -0.5, 1.5, 2.5, math.inf, math.nan])
def test_a_decay_outside_0_1_is_refused(decay):
    shown = str(decay)
    with refused(ValueError, f"decay must lie in (0, 1], got {shown}"):
        sequence_covariance(t([[0.0, 1.0]]), t([[0.0, 1.0]]), decay)


def test_the_kernels_name_what_they_do_not_support():
    msg = (
        "string kernels compare whole sequences, so last_dim_is_batch (one kernel per "
        "input dimension) has no meaning for them; call the kernel without it"
    )
    x = t([[0.0, 1.0]])
    with refused(ValueError, msg):
        SubsequenceStringKernel().forward(x, x, last_dim_is_batch=True)
    enc = t([[0.0, 1.0, 2.0, 3.0]])
    with refused(ValueError, msg):
        SplitSequenceKernel(max_length=2).forward(enc, enc, last_dim_is_batch=True)
    sa = t([[0.5, 0.0, 1.0, 2.0, 3.0]])
    with refused(ValueError, msg):
        StateActionKernel(1, 2).forward(sa, sa, last_dim_is_batch=True)
    with refused(ValueError, "use ard=True for one lengthscale per state feature"):
        StateActionKernel(2, 2, ard_num_dims=2)
    with refused(
        ValueError,
        "x row (0,) has 2 primitive ids but 1 reference ids: both halves must have the same length",
    ):
        SplitSequenceKernel(max_length=2).check_input(t([[0.0, 1.0, 2.0, -1.0]]))


def test_the_split_kernels_halves_share_every_setting():
    k = SplitSequenceKernel(max_length=3, max_order=2, normalize=False, share_decay=False)
    for half in (k.primitive_kernel, k.reference_kernel):
        assert half.max_order == 2
        assert half.normalize is False


# --- dtypes and the decay's constraint -----------------------------------------------


def test_integer_ids_give_the_default_dtype():
    x = torch.tensor([[0, 1, 2], [1, 2, -1]])
    k = sequence_covariance(x, x, 0.5)
    assert k.dtype == torch.get_default_dtype()
    ref = brute_matrix(x, x, 0.5, None, True).to(k.dtype)
    torch.testing.assert_close(k, ref)


def test_decay_interval_maps_one_and_beyond_to_the_raw_bound():
    c = DecayInterval()
    raw = c.inverse_transform(t([0.25, 1.0, 1.5]))
    assert raw[0].item() == pytest.approx(math.log(0.25 / 0.75))
    assert raw[1:].tolist() == [40.0, 40.0]
    assert c.transform(raw)[1:].tolist() == [1.0, 1.0]


# --- batch shapes and batches of decays, against brute force --------------------------


def distinct_batch(*shape, generator, width=5):
    """Random rows whose batch elements differ from each other (no copies to collapse)."""
    x = random_ids(*shape, width, alphabet=3, min_len=1, generator=generator)
    x.view(-1, width)[:, 0] = torch.arange(x.numel() // width, dtype=x.dtype) % 7
    return x


@pytest.mark.parametrize(
    ("s1", "s2"),
    [((4,), (3, 5)), ((3, 4), (5,)), ((2, 1, 4), (3, 5)), ((3, 4), (2, 1, 5))],
)
@pytest.mark.parametrize("normalize", [True, False])
def test_batch_shapes_broadcast_like_torch(s1, s2, normalize):
    g = gen(7 * len(s1) + len(s2))
    X1 = distinct_batch(*s1, generator=g)
    X2 = distinct_batch(*s2, generator=g)
    got = sequence_covariance(X1, X2, 0.6, 3, normalize)
    ref = brute_batched(X1, X2, 0.6, 3, normalize)
    assert got.shape == ref.shape
    torch.testing.assert_close(got, ref, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("normalize", [True, False])
def test_a_batch_of_diagonals(normalize):
    g = gen(3)
    X1 = distinct_batch(2, 4, generator=g)
    X2 = distinct_batch(2, 4, generator=g)
    for A, B in ((X1, X2), (X1, X1)):
        got = sequence_covariance(A, B, 0.7, None, normalize, diag=True)
        ref = brute_batched(A, B, 0.7, None, normalize, diag=True)
        assert got.shape == (2, 4)
        torch.testing.assert_close(got, ref, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize(
    ("s1", "s2", "decay_shape"),
    [
        ((4,), (5,), (1,)),
        ((4,), (5,), (1, 1)),
        ((3, 1, 4), (5,), (2,)),
        ((4,), (3, 1, 5), (2,)),
        ((2, 4), (5,), (2,)),
    ],
)
def test_decays_broadcast_against_the_batch(s1, s2, decay_shape):
    g = gen(len(s1) + 10 * len(s2) + 100 * len(decay_shape))
    X1 = distinct_batch(*s1, generator=g)
    X2 = distinct_batch(*s2, generator=g)
    decay = torch.linspace(0.4, 0.9, math.prod(decay_shape), dtype=torch.float64)
    decay = decay.reshape(decay_shape)
    got = sequence_covariance(X1, X2, decay, 3)
    ref = brute_batched(X1, X2, decay, 3)
    assert got.shape == ref.shape
    torch.testing.assert_close(got, ref, rtol=1e-10, atol=1e-12)


def test_decays_broadcast_over_collapsed_copies():
    # Copies of one batch element are computed once, then restored to the full batch.
    g = gen(5)
    base = random_ids(3, 5, alphabet=3, generator=g)
    X1 = base.expand(4, 3, 5)
    X2 = random_ids(2, 5, alphabet=3, generator=g)
    decay = t([[0.5], [0.8]])  # 2 x 1: broadcasts with the copies' batch of 4
    got = sequence_covariance(X1, X2, decay, None)
    assert got.shape == (2, 4, 3, 2)
    for i, lam in enumerate((0.5, 0.8)):
        ref = brute_matrix(base, X2, lam, None, True)
        for b in range(4):
            torch.testing.assert_close(got[i, b], ref, rtol=1e-10, atol=1e-12)


def test_empty_inputs_give_empty_covariances():
    X = random_ids(3, 4, generator=gen(0))
    empty = torch.empty(0, 4, dtype=torch.float64)
    assert sequence_covariance(empty, X, 0.5).shape == (0, 3)
    assert sequence_covariance(X, empty, 0.5).shape == (3, 0)
    assert sequence_covariance(empty, empty, 0.5, diag=True).shape == (0,)
    assert sequence_covariance(torch.empty(2, 0, 4), X, 0.5).shape == (2, 0, 3)


def test_rows_shared_in_another_order():
    # x1 and x2 hold the same rows, permuted: each entry must pair the right rows.
    a, b, c = [0.0, 1.0, -1.0], [1.0, 1.0, 2.0], [2.0, -1.0, -1.0]
    for X1, X2 in ((t([b, a]), t([a, b])), (t([a, b]), t([b, a])), (t([c, a, b]), t([a, b, c]))):
        got = sequence_covariance(X1, X2, 0.6)
        torch.testing.assert_close(got, brute_matrix(X1, X2, 0.6, None, True))
    # A batch of permutations of one set of rows, against rows in yet another order.
    X1 = torch.stack([t([a, b, c]), t([c, b, a])])
    X2 = t([b, c, a])
    got = sequence_covariance(X1, X2, 0.6)
    torch.testing.assert_close(got, brute_batched(X1, X2, 0.6))


# --- the overflow bound -----------------------------------------------------------------


def zeros_row(steps: int, width: int) -> torch.Tensor:
    """One row of ``steps`` zeros (the fastest-growing sums), padded to ``width``."""
    row = torch.full((width,), -1.0, dtype=torch.float64)
    row[:steps] = 0.0
    return row


def overflows(n: int) -> bool:
    """Whether ``Σ_k C(n, k)²`` (decay 1, in exact integers) exceeds the kernel's ceiling 1e300."""
    return sum(math.comb(n, k) ** 2 for k in range(1, n + 1)) > 10**300


def test_the_overflow_bound_counts_the_longest_row_of_either_input():
    assert overflows(600) and not overflows(300) and not overflows(5)
    long_ = zeros_row(600, 600)[None]
    short = zeros_row(3, 600)[None]
    message = r"^sequences of 600 steps at decay 1 \(max_order 600\) would overflow"
    with pytest.raises(ValueError, match=message):
        sequence_covariance(long_, short, 1.0)
    with pytest.raises(ValueError, match=message):
        sequence_covariance(short, long_, 1.0)
    # The longest row of a batch, wherever the batch dimensions are.
    with pytest.raises(ValueError, match=message):
        sequence_covariance(long_[None], short[None], 1.0)
    with pytest.raises(ValueError, match=message):
        sequence_covariance(short[None], long_[None], 1.0)
    # An empty input has no rows; the other's are still counted.
    empty = torch.empty(0, 600, dtype=torch.float64)
    with pytest.raises(ValueError, match=message):
        sequence_covariance(empty, long_, 1.0)
    with pytest.raises(ValueError, match=message):
        sequence_covariance(long_, empty, 1.0)


def test_a_wide_encoding_of_short_rows_is_computed():
    # The width alone could overflow; the rows (300 steps each, 600 in all) cannot.
    two = torch.stack([zeros_row(300, 600), zeros_row(299, 600)])
    k = sequence_covariance(two, two, 1.0)
    assert torch.isfinite(k).all()
    assert k.diagonal().tolist() == [1.0, 1.0]
    few = torch.stack([zeros_row(5, 600), zeros_row(2, 600)])
    torch.testing.assert_close(
        sequence_covariance(few, few, 1.0, normalize=False),
        brute_matrix(few, few, 1.0, None, False),
    )


# --- the helpers: deduplication and collapsed copies -----------------------------------


def check_unique(rows: np.ndarray, uniq: np.ndarray, inv: np.ndarray) -> None:
    """``uniq`` holds each distinct row once, and ``uniq[inv]`` rebuilds ``rows``."""
    assert inv.shape == (len(rows),)
    assert uniq.shape[1:] == rows.shape[1:]
    np.testing.assert_array_equal(uniq[inv], rows)
    assert len({r.tobytes() for r in uniq}) == len(uniq) == len({r.tobytes() for r in rows})


@pytest.mark.parametrize("n", [0, 1, 2, 3, 50])
def test_hashed_unique_rows_dedups_without_falling_back(n):
    rng = np.random.default_rng(n)
    rows = rng.integers(-1, 3, size=(n, 6))
    if n > 2:
        rows[n // 2] = rows[0]
    got = ssk._hashed_unique_rows(rows)
    assert got is not None
    check_unique(rows, *got)
    check_unique(rows, *ssk._unique_rows(rows))


def test_rows_wider_than_the_hash_fall_back_to_numpy():
    width = len(ssk._HASH_WEIGHTS)
    rows = np.zeros((3, width), dtype=np.int64)
    rows[1, -1] = 1
    assert ssk._hashed_unique_rows(rows) is not None
    wide = np.zeros((3, width + 1), dtype=np.int64)
    wide[1, -1] = 1
    assert ssk._hashed_unique_rows(wide) is None
    uniq, inv = ssk._unique_rows(wide)
    check_unique(wide, uniq, inv)
    assert len(uniq) == 2


def colliding_rows() -> np.ndarray:
    """Two different rows with the same 64-bit hash.

    The hash is ``Σ_i (r_i + 2) w_i mod 2^64`` with odd weights ``w``; rows
    ``(c + s, b)`` and ``(c, b + k)`` collide when ``s w_0 = k w_1 (mod 2^64)``,
    i.e. ``s = k w_1 w_0^{-1}``.
    """
    w0, w1 = (int(w) for w in ssk._HASH_WEIGHTS[:2])
    inverse = pow(w0, -1, 2**64)
    for k in range(1, 100):
        s = k * w1 * inverse % 2**64
        if s < 2**62:
            return np.array([[s, 0], [0, k], [1, 1]], dtype=np.int64)
    raise AssertionError("no colliding pair found")  # pragma: no cover


def test_a_hash_collision_falls_back_to_numpy():
    rows = colliding_rows()
    keys = ((rows + 2).astype(np.uint64) * ssk._HASH_WEIGHTS[:2]).sum(axis=1, dtype=np.uint64)
    assert keys[0] == keys[1] and not np.array_equal(rows[0], rows[1])
    assert ssk._hashed_unique_rows(rows) is None
    uniq, inv = ssk._unique_rows(rows)
    check_unique(rows, uniq, inv)
    assert len(uniq) == 3


def test_collapse_copies_narrows_every_repeated_batch_dimension():
    g = gen(1)
    base = random_ids(3, 4, generator=g)
    other = base.flip(-1).clamp(min=0) + 5  # differs from base in every entry
    expanded = base.expand(2, 3, 3, 4)  # copies by stride 0
    repeated = base.repeat(2, 2, 1, 1)  # copies in memory
    mixed = torch.stack([base, other]).expand(3, 2, 3, 4)  # dim 1 is not a copy
    for x, shape in (
        (expanded, (1, 1, 3, 4)),
        (repeated, (1, 1, 3, 4)),
        (mixed, (1, 2, 3, 4)),
        (torch.stack([base, other]), (2, 3, 4)),
    ):
        c1, c2, full = collapse_copies(x, base)
        assert c1.shape == shape
        torch.testing.assert_close(c1.expand(x.shape), x)
        assert full == x.shape[:-2]
        assert c2.shape == base.shape
    c1, c2, full = collapse_copies(expanded, expanded)
    assert c2 is c1 and full == (2, 3)
    c1, c2, full = collapse_copies(base, torch.stack([base, other]))
    assert full == (2,) and c2.shape == (2, 3, 4)
