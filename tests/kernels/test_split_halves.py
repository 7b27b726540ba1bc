"""Both halves of the split kernel take the kernel's settings, defaults included."""

from __future__ import annotations

import pytest

from ilrl.kernels import SplitSequenceKernel


@pytest.mark.parametrize(
    ("kwargs", "max_order", "normalize"),
    [({}, None, True), ({"max_order": 3}, 3, True), ({"normalize": False}, None, False)],
)
def test_each_half_has_the_kernels_settings(kwargs, max_order, normalize):
    k = SplitSequenceKernel(max_length=4, share_decay=False, **kwargs)
    assert (k.max_order, k.normalize) == (max_order, normalize)
    for half in (k.primitive_kernel, k.reference_kernel):
        assert half.max_order == max_order
        assert half.normalize is normalize
