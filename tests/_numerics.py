"""Tolerances for comparing two summation orders of the same GP computation.

Which order a posterior mean is summed in depends on the batch (a chunk of
positives, or all of them), on torch's thread count and on the BLAS build:
all of which differ between machines. These bounds are what such comparisons
must allow, sized from the model itself rather than from one machine's luck.
"""

from __future__ import annotations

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
