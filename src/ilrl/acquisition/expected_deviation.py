r"""Expected deviation and expected degradation (paper eq. 5, :ref:`method-expected-deviation`).

With the posterior ``N(mu, sigma^2)`` of the value ``Q`` at ``x`` and
``z = (mu - Q_best) / sigma``:

.. math::

    \mathrm{EI}(x)   &= E[\max(Q - Q_{best}, 0)] = \sigma\, h(z), \\
    \mathrm{EDeg}(x) &= E[\max(Q_{best} - Q, 0)] = \sigma\, h(-z), \\
    \mathrm{ED}(x)   &= \mathrm{EI}(x) - \left(Q_{max} - (Q_{best} - \mathrm{EDeg}(x))\right)^2,

where ``h(u) = phi(u) + u Phi(u)``. ``h`` is evaluated as
``exp(log h(u))`` with BoTorch's ``_log_ei_helper``, which is accurate far in
both tails (``u`` down to ``-1e100`` in float64), so neither term loses
precision or turns negative when the posterior is confident.
"""

from __future__ import annotations

import torch
from botorch.acquisition.analytic import AnalyticAcquisitionFunction, _log_ei_helper
from botorch.models.model import Model
from botorch.utils.transforms import t_batch_mode_transform
from torch import Tensor

__all__ = [
    "ExpectedDegradation",
    "ExpectedDeviation",
    "expected_deviation",
    "expected_deviation_and_posterior",
    "expected_deviation_bounds",
    "expected_deviation_terms",
]


def _h(u: Tensor) -> Tensor:
    return _log_ei_helper(u).exp()


def expected_deviation_terms(
    mean: Tensor, sigma: Tensor, best_f: Tensor | float
) -> tuple[Tensor, Tensor]:
    r"""Expected improvement and expected degradation of ``N(mean, sigma^2)`` over ``best_f``.

    Args:
        mean: Posterior means, any shape.
        sigma: Posterior standard deviations, broadcastable to ``mean``; must
            be positive (clamp before calling).
        best_f: The reference value ``Q_best``, broadcastable to ``mean``.

    Returns:
        ``(EI, EDeg)``, both non-negative, of the broadcast shape.
    """
    u = (mean - best_f) / sigma
    return sigma * _h(u), sigma * _h(-u)


def expected_deviation(
    mean: Tensor, sigma: Tensor, best_f: Tensor | float, q_max: Tensor | float = 1.0
) -> Tensor:
    r"""Expected deviation of ``N(mean, sigma^2)``: ``EI - (q_max - (best_f - EDeg))^2``.

    The one implementation behind :class:`ExpectedDeviation` and
    :func:`expected_deviation_and_posterior`.

    Args:
        mean: Posterior means, any shape.
        sigma: Posterior standard deviations, broadcastable to ``mean``; positive.
        best_f: The reference value ``Q_best``, broadcastable to ``mean``.
        q_max: The best possible value.

    Returns:
        Expected deviation, of the broadcast shape.
    """
    ei, edeg = expected_deviation_terms(mean, sigma, best_f)
    return ei - (q_max - (best_f - edeg)).square()


def expected_deviation_bounds(
    mean_lo: Tensor,
    mean_hi: Tensor,
    sigma_lo: Tensor,
    sigma_hi: Tensor,
    best_f: Tensor | float,
    q_max: Tensor | float = 1.0,
) -> tuple[Tensor, Tensor]:
    r"""Bounds on expected deviation over a box of posteriors ``mean x sigma``.

    ``EI`` grows with the mean and with ``sigma`` (its derivatives are
    ``Phi(z)`` and ``phi(z)``); ``EDeg`` falls with the mean and grows with
    ``sigma``; the penalty ``(q_max - best_f + EDeg)^2`` ranges over the
    squares of that interval. So ``ED`` lies between
    ``EI(mean_lo, sigma_lo) - max penalty`` and ``EI(mean_hi, sigma_hi) - min penalty``.

    Args:
        mean_lo, mean_hi: Bounds on the posterior means, any shape.
        sigma_lo, sigma_hi: Bounds on the standard deviations, positive.
        best_f: The reference value ``Q_best``.
        q_max: The best possible value.

    Returns:
        The lower and the upper bound, of the broadcast shape.
    """
    ei_lo = expected_deviation_terms(mean_lo, sigma_lo, best_f)[0]
    ei_hi = expected_deviation_terms(mean_hi, sigma_hi, best_f)[0]
    edeg_lo = expected_deviation_terms(mean_hi, sigma_lo, best_f)[1]
    edeg_hi = expected_deviation_terms(mean_lo, sigma_hi, best_f)[1]
    t_lo, t_hi = q_max - best_f + edeg_lo, q_max - best_f + edeg_hi
    most = torch.maximum(t_lo.square(), t_hi.square())
    least = torch.where(
        (t_lo <= 0) & (t_hi >= 0),
        torch.zeros_like(t_lo),
        torch.minimum(t_lo.square(), t_hi.square()),
    )
    return ei_lo - most, ei_hi - least


def _finite(name: str, value: float | Tensor) -> Tensor:
    """``value`` as a tensor; a NaN or infinite value is refused (it would give NaN silently)."""
    tensor = torch.as_tensor(value)
    if tensor.is_complex() or tensor.dtype == torch.bool:
        raise TypeError(f"{name} must be a real number, got a {tensor.dtype} value")
    if not torch.isfinite(tensor).all():
        raise ValueError(f"{name} must be finite, got {value!r}")
    return tensor


class _ReferenceValueAcquisition(AnalyticAcquisitionFunction):
    def __init__(self, model: Model, best_f: float | Tensor, **kwargs) -> None:
        super().__init__(model=model, **kwargs)
        self.register_buffer("best_f", _finite("best_f", best_f))

    def _terms(self, X: Tensor) -> tuple[Tensor, Tensor]:
        mean, sigma = self._mean_and_sigma(X)
        return expected_deviation_terms(mean.squeeze(-1), sigma.squeeze(-1), self.best_f)


class ExpectedDegradation(_ReferenceValueAcquisition):
    r"""Expected degradation ``E[max(Q_best - Q, 0)]``: the expected loss below ``best_f``.

    Args:
        model: A single-output model.
        best_f: The reference value ``Q_best`` (a scalar or a ``b``-dim tensor).

    Example:
        >>> edeg = ExpectedDegradation(model, best_f=0.8)
        >>> edeg(X)  # X: b x 1 x d -> b
    """

    @t_batch_mode_transform(expected_q=1)
    def forward(self, X: Tensor) -> Tensor:
        """Evaluate on a ``b x 1 x d`` tensor; returns a ``b`` tensor."""
        return self._terms(X)[1]


class ExpectedDeviation(_ReferenceValueAcquisition):
    r"""Expected deviation: expected improvement minus a squared degradation penalty.

    ``ED(x) = EI(x) - (q_max - (best_f - EDeg(x)))^2`` (paper eq. 5). Candidates
    whose value is uncertain have a large expected degradation and are
    avoided, so exploration stays close to what is known to work.

    Args:
        model: A single-output model.
        best_f: The reference value ``Q_best``: the predicted value of the
            known good sequence in the current state.
        q_max: The best possible value (1 for the stacked-boxes reward).

    Example:
        >>> ed = ExpectedDeviation(model, best_f=0.8, q_max=1.0)
        >>> ed(X)  # X: b x 1 x d -> b
    """

    def __init__(
        self, model: Model, best_f: float | Tensor, q_max: float | Tensor = 1.0, **kwargs
    ) -> None:
        super().__init__(model=model, best_f=best_f, **kwargs)
        self.register_buffer("q_max", _finite("q_max", q_max))

    @t_batch_mode_transform(expected_q=1)
    def forward(self, X: Tensor) -> Tensor:
        """Evaluate on a ``b x 1 x d`` tensor; returns a ``b`` tensor."""
        mean, sigma = self._mean_and_sigma(X)
        return expected_deviation(mean.squeeze(-1), sigma.squeeze(-1), self.best_f, self.q_max)

    def bounds(self, X: Tensor) -> tuple[Tensor, ...] | None:
        """Bounds on the values at ``X`` (``b x 1 x d``) from the model's bounds on its
        posterior (``posterior_bounds``), or ``None`` where the model has none cheaper
        than its posterior. Returns ``(lo, hi, mean_lo, mean_hi, var_lo, var_hi)``, each ``b``."""
        posterior_bounds = getattr(self.model, "posterior_bounds", None)
        if posterior_bounds is None or X.dim() != 3 or X.shape[-2] != 1:
            return None
        with torch.no_grad():
            found = posterior_bounds(X[:, 0, :])
            if found is None:
                return None
            mean_lo, mean_hi, var_lo, var_hi = found
            lo, hi = expected_deviation_bounds(
                mean_lo,
                mean_hi,
                var_lo.clamp_min(1e-12).sqrt(),
                var_hi.clamp_min(1e-12).sqrt(),
                self.best_f,
                self.q_max,
            )
        return lo, hi, mean_lo, mean_hi, var_lo, var_hi

    def moments(self, X: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """The values at ``X`` (``b x 1 x d``) and the posterior mean and variance they
        came from, each ``b``: for a search whose filters read the same posterior."""
        return expected_deviation_and_posterior(
            self.model, X, float(self.best_f), q_max=float(self.q_max)
        )


def expected_deviation_and_posterior(
    model: Model,
    X: Tensor,
    best_f: float,
    *,
    q_max: float = 1.0,
    max_batch_size: int = 4096,
) -> tuple[Tensor, Tensor, Tensor]:
    r"""Expected deviation of candidates with the posterior mean and variance it came from.

    The same arithmetic as :class:`ExpectedDeviation` (with BoTorch's variance
    floor of ``1e-12``), batched; for callers that also need confidence
    bounds of the same candidates without a second posterior.

    Args:
        model: A single-output model.
        X: A ``b x 1 x d`` tensor of candidates.
        best_f: The reference value ``Q_best``.
        q_max: The best possible value.
        max_batch_size: Candidates per posterior call, to bound memory.

    Returns:
        ``(ed, mean, variance)``, each a ``b`` tensor.

    Raises:
        RuntimeError: If the model's predictions make a value NaN.
    """
    eds, means, variances = [], [], []
    with torch.no_grad():
        for chunk in X.split(max_batch_size):
            post = model.posterior(chunk)
            mean = post.mean.reshape(-1)
            variance = post.variance.reshape(-1)
            sigma = variance.clamp_min(1e-12).sqrt()
            eds.append(expected_deviation(mean, sigma, best_f, q_max))
            means.append(mean)
            variances.append(variance)
    ed = torch.cat(eds)
    if torch.isnan(ed).any():
        raise RuntimeError("expected deviation is NaN for some candidates")
    return ed, torch.cat(means), torch.cat(variances)
