"""Issue 29 (15): ``--seeds`` parses in linear time and is bounded."""

from __future__ import annotations

import time

import pytest

from ilrl.experiments.sweep import MAX_SEEDS, parse_seeds


def test_the_most_seeds_parse_at_once():
    t0 = time.perf_counter()
    assert parse_seeds(f"0-{MAX_SEEDS - 1}") == list(range(MAX_SEEDS))
    items = ",".join(str(s) for s in range(MAX_SEEDS))  # one item each: the same check
    assert len(parse_seeds(items)) == MAX_SEEDS
    assert time.perf_counter() - t0 < 2.0  # was quadratic: 71 s for 0-100000


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("0-100000", f"more than {MAX_SEEDS} seeds"),
        ("0-" + "9" * 19, f"more than {MAX_SEEDS} seeds"),  # never expanded
        ("0-5000,5001-10001", f"more than {MAX_SEEDS} seeds"),
        ("0-9,5", "seed 5 is given twice"),
        ("3,0-9", "seed 3 is given twice"),
        ("9" * 5000, "at most 20 digits"),
        ("0," * 50_000 + "x", "seed 0 is given twice"),
    ],
)
def test_too_many_seeds_or_duplicates_are_refused_in_a_short_line(text: str, words: str):
    with pytest.raises(ValueError) as caught:
        parse_seeds(text)
    assert words in str(caught.value) and len(str(caught.value)) < 300
