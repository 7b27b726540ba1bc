"""What the generic view's earlier tests left open (:class:`ilrl.web.view.GenericView`).

A typed sequence of exactly :data:`~ilrl.web.view.MAX_TYPED` characters,
once stripped, is read; one more character is too long.
"""

from __future__ import annotations

import pytest
from test_web_view import GO, Env

from ilrl.web.view import MAX_TYPED, GenericView


def test_a_sequence_of_exactly_the_longest_typed_length_is_read():
    """2000 characters after stripping (the steps spread by inner spaces) are read as typed.

    One more inner space makes 2001 characters, refused as too long.
    """
    assert MAX_TYPED == 2000
    first, last = "go:here", "stop:there"
    at = first + " " * (MAX_TYPED - len(first) - len(last)) + last
    assert len(at) == MAX_TYPED
    assert GenericView().parse(Env(), f"  {at}\n") == GO
    with pytest.raises(ValueError) as caught:
        GenericView().parse(Env(), first + " " + at[len(first) :])
    assert str(caught.value) == (
        "a sequence of 2001 characters is too long (at most 2000); give at most 3 steps"
    )
