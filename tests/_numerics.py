"""Tolerances for comparing two summation orders of the same GP computation.

Which order a posterior mean is summed in depends on the batch (a chunk of
positives, or all of them), on torch's thread count and on the BLAS build:
all of which differ between machines. These bounds are what such comparisons
must allow, sized from the model itself rather than from one machine's luck.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator

import torch

EPS64 = torch.finfo(torch.float64).eps


def mean_rounding(model) -> float:
    r"""A bound on how far two summation orders of ``model``'s posterior mean can differ.

    Each GP's mean is :math:`\sum_i K_i \alpha_i` over its ``n`` training
    points, with :math:`|K_i| \le` the outputscale; recursive or blocked
    summation of ``n`` terms errs by at most :math:`n\,\varepsilon \sum_i |K_i \alpha_i|`
    (Higham's :math:`\gamma_n`), so two orders differ by at most twice that.
    With a noise of 1e-4, :math:`|\alpha_i|` reaches thousands: the mean is
    O(1) only by cancellation, and a tolerance relative to it would be meaningless.
    """
    gps = [getattr(model, name, None) for name in ("success_gp", "failure_gp")]
    gps = [gp for gp in gps if gp is not None and gp.num_train]
    if not gps:
        raise TypeError(f"{type(model).__name__} has no success/failure GP to bound")
    return sum(
        2 * gp.num_train * EPS64 * float(gp.covar_module.outputscale) * float(gp._alpha.abs().sum())
        for gp in gps
    )


def _numba():
    """numba if it is imported and has a threading layer, else ``None``."""
    numba = sys.modules.get("numba")
    try:
        if numba is not None:
            numba.get_num_threads()
    except Exception:  # no threading layer
        return None
    return numba


@contextlib.contextmanager
def threads(n: int) -> Iterator[None]:
    """Torch (and numba, if loaded) at ``n`` threads inside; the counts before restored after.

    A run compared bit for bit with another must use the same count: a sweep's
    workers run at one thread (``ilrl.experiments.sweep._limit_threads``).
    """
    numba = _numba()
    before = torch.get_num_threads(), numba.get_num_threads() if numba else None
    torch.set_num_threads(n)
    if numba:
        numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
    try:
        yield
    finally:
        torch.set_num_threads(before[0])
        if numba:
            numba.set_num_threads(before[1])
