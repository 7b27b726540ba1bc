r"""The value model: a mixture of a success GP and a failure GP (:ref:`method-value-model`).

Two exact GPs with the joint (state, action-sequence) kernel: one on the
experiences with reward ``> 0``, with a wide state kernel (0.25), one on those
with reward ``<= 0``, with a narrow one (0.055), so that a failure only speaks
for its close neighbourhood. Each query combines them as a Gaussian mixture
whose weights are per query.

The weighting rule is ours (the paper gives none). Component ``c``'s weight is

.. math::

    w_c(x) \propto \pi_c \left(g_c(x) + \epsilon\right),

a prior weight ``\pi_c`` times how much its data informs the query, measured
on the posterior variance against the prior's: ``weighting="reduction"``
(the default of this class) takes the fraction of the prior variance its data
explains, ``g_c = 1 - \sigma_c^2 / \sigma_{0,c}^2``; ``weighting="precision"``
(the learner's tuned default) the precision its data adds,
``g_c = \sigma_{0,c}^2 / \sigma_c^2 - 1``, so that closer evidence outweighs
farther evidence of the other kind instead of being capped at 1.
Near failures only, ``w_f \to 1``; near successes only, ``w_s \to 1``; far
from all data both components equal the shared prior ``N(m, \sigma_0^2)``
and so does the mixture, whatever the weights. The mixture's moments are
``\mu = \sum_c w_c \mu_c`` and
``\sigma^2 = \sum_c w_c (\sigma_c^2 + \mu_c^2) - \mu^2``.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import torch
from botorch.exceptions.errors import UnsupportedError
from botorch.models.model import Model
from botorch.posteriors import Posterior
from gpytorch.kernels import ScaleKernel
from torch import Tensor

from ilrl.actions import unique_codes
from ilrl.kernels import StateActionKernel
from ilrl.models.cache import SequenceKernelCache
from ilrl.models.gp import PACKED_FROM, ExactGPComponent

__all__ = [
    "BOUND_RANK",
    "INVERSE_FROM",
    "LOCAL_FROM",
    "NEIGHBOURS",
    "WEIGHTINGS",
    "MixturePosterior",
    "MixtureQModel",
]

#: The per-query weighting rules of :class:`MixtureQModel`.
WEIGHTINGS = ("reduction", "precision")

#: The experiences from which a component keeps the inverse (``MixtureQModel(inverse_from=...)``).
#: Below it an episode costs little either way, the factor is the better
#: conditioned of the two, and the learner's short runs keep the factor's arithmetic.
INVERSE_FROM = 1000

#: The experiences from which a component predicts with local GPs
#: (``MixtureQModel(local_from=...)``, :mod:`ilrl.models.gp`); ``None``, the
#: default: never. Measured at n = 5000 of ``benchmarks/decision.py`` (local from
#: 2000, 512 neighbours), the local model was slower than the exact one and made
#: the same eq. (4) decision in 9 of 10 episodes, so it is a choice for a model
#: whose ``n x n`` inverse no longer fits in memory, not a default.
LOCAL_FROM: int | None = None

#: The rank of the pivoted factors behind :meth:`MixtureQModel.posterior_bounds`
#: (``MixtureQModel(bound_rank=...)``). At the decision benchmark's n = 5000 a rank
#: of 256 leaves one or two of its 1186 candidates to evaluate exactly; 96 left
#: nearly all (the expected deviation needs tighter variances than the argmax of
#: the mean, for which 96 left one).
BOUND_RANK = 256

#: The experiences each local GP conditions on: those nearest the query's state.
NEIGHBOURS = 512

#: The experiences of each positive's own local GP when eq. (4) scores positives
#: of a local model (:meth:`MixtureQModel.positive_posterior_mean`): at its own
#: training input a mean is its reward pulled by near-copies, which are its nearest.
POSITIVE_NEIGHBOURS = 32

#: How far above its own reward a positive's mean may lie, for eq. (4)'s pruning
#: while a component is local (no closed form bounds a local GP's mean).
LOCAL_MEAN_SLACK = 0.1


class MixturePosterior(Posterior):
    r"""Point-wise Gaussian-mixture posterior of the value of ``q`` inputs.

    The mixture is evaluated marginally at each point: joint covariances across
    the ``q`` points are not modelled (analytic acquisition functions use
    ``q = 1``).

    Args:
        means: Component means, ``batch_shape x q x C``.
        variances: Component variances, ``batch_shape x q x C``.
        weights: Component weights, ``batch_shape x q x C``, summing to one.
    """

    def __init__(self, means: Tensor, variances: Tensor, weights: Tensor) -> None:
        self.component_means = means
        self.component_variances = variances
        self.weights = weights

    @property
    def device(self) -> torch.device:
        return self.component_means.device

    @property
    def dtype(self) -> torch.dtype:
        return self.component_means.dtype

    @property
    def mean(self) -> Tensor:
        """The mixture mean, ``batch_shape x q x 1``."""
        return (self.weights * self.component_means).sum(-1, keepdim=True)

    @property
    def variance(self) -> Tensor:
        """The mixture variance, ``batch_shape x q x 1`` (never negative)."""
        second = (self.weights * (self.component_variances + self.component_means.square())).sum(
            -1, keepdim=True
        )
        return (second - self.mean.square()).clamp_min(0.0)

    def _extended_shape(self, sample_shape: torch.Size = torch.Size()) -> torch.Size:  # noqa: B008
        return torch.Size(sample_shape) + self.component_means.shape[:-1] + torch.Size([1])

    def rsample(self, sample_shape: torch.Size | None = None) -> Tensor:
        """Draw from the mixture independently at each point.

        Returns:
            A ``sample_shape x batch_shape x q x 1`` tensor. The component choice
            is not differentiable; the draw given the component is.
        """
        sample_shape = torch.Size(sample_shape or torch.Size([1]))
        shape = sample_shape + self.weights.shape[:-1]
        flat_w = self.weights.reshape(-1, self.weights.shape[-1])
        choice = torch.multinomial(flat_w, sample_shape.numel(), replacement=True)
        choice = choice.mT.reshape(*shape, 1)
        mu = self.component_means.expand(*sample_shape, *self.component_means.shape)
        var = self.component_variances.expand_as(mu)
        mu = mu.gather(-1, choice)
        sd = var.gather(-1, choice).clamp_min(0.0).sqrt()
        return mu + sd * torch.randn_like(mu)


def _scaled_state_rbf(covar: ScaleKernel, S1: Tensor, S2: Tensor) -> Tensor:
    """``outputscale * exp(-||s - s'||^2 / (2 l^2))`` between state rows, in float64."""
    with torch.no_grad():
        rbf = covar.base_kernel.state_covariance(S1.to(torch.float64), S2.to(torch.float64))
    return covar.outputscale.detach().to(torch.float64) * rbf.to(torch.float64)


def _memoised_cross(covar: ScaleKernel, cache: SequenceKernelCache):
    """``covar(X, train_X)`` from an RBF on the states and the memoised split kernel."""
    kernel: StateActionKernel = covar.base_kernel
    d = kernel.state_dim

    # The training tensor's sequence columns, one view per tensor: the cache
    # recognises a training set by its identity.
    last: list = [None, None]

    def cross(X: Tensor, train_X: Tensor) -> Tensor:
        if last[0] is not train_X:
            last[0], last[1] = train_X, train_X[:, d:]
        k_state = _scaled_state_rbf(covar, X[:, :d], train_X[:, :d])
        return (k_state * cache.cross(X[:, d:], last[1])).to(X.dtype)

    return cross


def _memoised_factored(covar: ScaleKernel, cache: SequenceKernelCache):
    """The factored cross-covariance when every query has the same state.

    Then ``k(x_c, x_i) = r_i * k_seq(a_c, a_i)`` with ``r`` the (scaled) RBF of the
    one state against the training states, and ``k_seq`` needs only the distinct
    training sequences: the neighbourhood search's case.
    """
    kernel: StateActionKernel = covar.base_kernel
    d = kernel.state_dim
    # The distinct training sequences of the last training tensor seen: the data
    # change only by replacing that tensor, and two searches per episode ask.
    groups: list = [None, None]

    def factored(
        X: Tensor, train_X: Tensor, max_groups: int | None = None
    ) -> tuple[Tensor, Tensor, Tensor] | None:
        if X.shape[0] == 0 or not bool((X[:, :d] == X[:1, :d]).all()):
            return None
        if groups[0] is not train_X:
            groups[0] = train_X
            groups[1] = unique_codes(train_X[:, d:])
        seqs, inv = groups[1]
        if max_groups is not None and seqs.shape[0] > max_groups:
            return None  # no saving over the dense path
        r = _scaled_state_rbf(covar, X[:1, :d], train_X[:, :d])[0]
        Q = cache.cross(X[:, d:], seqs)
        return r.to(X.dtype), Q.to(X.dtype), inv

    return factored


class MixtureQModel(Model):
    r"""Success GP + failure GP over (state, action sequence), as a BoTorch ``Model``.

    Inputs are ``... x d`` tensors with ``d = state_dim + 2 * max_length``: the
    state features, then the :class:`~ilrl.actions.ActionSpace` encoding.

    Args:
        train_X: A ``n x d`` tensor of experiences (``n`` may be 0).
        train_Y: A ``n x 1`` tensor of rewards.
        state_dim: The number of state features.
        max_length: The ``max_length`` of the action space.
        success_lengthscale: RBF width of the success GP's state kernel.
        failure_lengthscale: RBF width of the failure GP's state kernel.
        decay: The string kernels' decay ``lambda``.
        max_order: The string kernels' highest subsequence order (``None``: all).
        prior_mean: The constant prior mean of both GPs.
        prior_variance: The prior variance (outputscale) of both GPs.
        noise: The observation noise variance of both GPs.
        success_weight: The prior weight ``pi_s`` of the success component.
        failure_weight: The prior weight ``pi_f`` of the failure component.
        success_threshold: Rewards above this go to the success GP.
        weighting: The per-query weighting rule, one of :data:`WEIGHTINGS`
            (see the module's description).
        fit: Fit the kernel hyperparameters by marginal likelihood (the
            default keeps them fixed, as in the paper).
        inverse_from: A component keeps the inverse of its training covariance
            instead of the Cholesky factor once it holds this many experiences
            (``None``: never); see :mod:`ilrl.models.gp`. The posterior is the
            same to rounding, and much cheaper for a large model.
        packed_from: A component keeps that inverse as its packed lower
            triangle, in half the memory, once it holds this many experiences
            (``None``: never; see :mod:`ilrl.models.gp`).
        local_from: A component predicts with local GPs once it holds this many
            experiences (``None``: never, the exact model at every size): each
            query's posterior conditions on the ``neighbours`` experiences
            nearest its state. An approximation; see :mod:`ilrl.models.gp`.
        neighbours: The experiences a local GP conditions on.
        bound_rank: The rank behind :meth:`posterior_bounds` (``None``: no
            bounds; searches and :meth:`mean_argmax` then predict every query).

    Example:
        >>> model = MixtureQModel(train_X, train_Y, state_dim=6, max_length=12)
        >>> post = model.posterior(test_X)  # test_X: b x 1 x d
        >>> post.mean.shape, post.variance.shape
        (torch.Size([b, 1, 1]), torch.Size([b, 1, 1]))
    """

    _num_outputs = 1

    def __init__(
        self,
        train_X: Tensor,
        train_Y: Tensor,
        *,
        state_dim: int,
        max_length: int,
        success_lengthscale: float = 0.25,
        failure_lengthscale: float = 0.055,
        decay: float = 0.5,
        max_order: int | None = None,
        prior_mean: float = 0.0,
        prior_variance: float = 1.0,
        noise: float = 1e-4,
        success_weight: float = 0.5,
        failure_weight: float = 0.5,
        success_threshold: float = 0.0,
        weighting: str = "reduction",
        fit: bool = False,
        inverse_from: int | None = INVERSE_FROM,
        packed_from: int | None = PACKED_FROM,
        local_from: int | None = LOCAL_FROM,
        neighbours: int = NEIGHBOURS,
        bound_rank: int | None = BOUND_RANK,
    ) -> None:
        super().__init__()
        if bound_rank is not None and (isinstance(bound_rank, bool) or bound_rank < 1):
            raise ValueError(f"bound_rank must be a positive int or None, got {bound_rank!r}")
        self.bound_rank = bound_rank
        for name, value in (
            ("prior_mean", prior_mean),
            ("success_threshold", success_threshold),
            ("success_weight", success_weight),
            ("failure_weight", failure_weight),
        ):
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value}")
        if state_dim < 0 or max_length < 1:
            raise ValueError(
                f"need state_dim >= 0 and max_length >= 1, got {state_dim}, {max_length}"
            )
        for name, value in (
            ("success_lengthscale", success_lengthscale),
            ("failure_lengthscale", failure_lengthscale),
            ("prior_variance", prior_variance),
            ("noise", noise),
            ("success_weight", success_weight),
            ("failure_weight", failure_weight),
        ):
            if not value > 0:
                raise ValueError(f"{name} must be positive, got {value}")
        if weighting not in WEIGHTINGS:
            raise ValueError(
                f"weighting must be one of {', '.join(map(repr, WEIGHTINGS))}, got {weighting!r}"
            )
        self.weighting = weighting
        self.state_dim = state_dim
        self.max_length = max_length
        self.input_dim = state_dim + 2 * max_length
        self.success_threshold = float(success_threshold)
        train_X, train_Y = self._check_train(train_X, train_Y)
        dtype = train_X.dtype
        self.register_buffer(
            "prior_weights", torch.tensor([success_weight, failure_weight], dtype=dtype)
        )
        self.register_buffer("_eps", torch.tensor(1e-6, dtype=dtype))

        def component(lengthscale: float, X: Tensor, Y: Tensor) -> ExactGPComponent:
            kernel = StateActionKernel(
                state_dim=state_dim,
                max_length=max_length,
                lengthscale=lengthscale,
                decay=decay,
                max_order=max_order,
                fit_lengthscale=fit,
            )
            covar = ScaleKernel(kernel)
            covar.outputscale = prior_variance
            # The prior variance is a modelling choice shared by both components (so
            # that far from data the mixture is the prior); fit() leaves it alone.
            covar.raw_outputscale.requires_grad_(False)
            covar = covar.to(dtype=dtype, device=train_X.device)
            # Predictions memoise the string-kernel values across calls (see
            # ilrl.models.cache); gradients and fitting use the kernel itself.
            cache = SequenceKernelCache(kernel.sequence_kernel)

            def state_scores(states: Tensor, train: Tensor) -> Tensor:
                return _scaled_state_rbf(covar, states, train[:, :state_dim])

            return ExactGPComponent(
                covar,
                X,
                Y,
                mean=prior_mean,
                noise=noise,
                cross_covariance=_memoised_cross(covar, cache),
                factored_cross=_memoised_factored(covar, cache),
                inverse_from=inverse_from,
                packed_from=packed_from,
                local_from=local_from,
                neighbours=neighbours,
                local_key=lambda X: X[:, :state_dim],
                local_scores=state_scores,
            )

        success = train_Y.squeeze(-1) > self.success_threshold
        self.success_gp = component(success_lengthscale, train_X[success], train_Y[success])
        self.failure_gp = component(failure_lengthscale, train_X[~success], train_Y[~success])
        self.train_inputs = (train_X,)
        self.train_targets = train_Y.squeeze(-1)
        self._positive_memo: tuple | None = None
        if fit:
            self.fit()
        self.eval()

    # ------------------------------------------------------------------ data
    def _check_train(self, X: Tensor, Y: Tensor) -> tuple[Tensor, Tensor]:
        if not isinstance(X, Tensor) or not isinstance(Y, Tensor):
            raise TypeError("train_X and train_Y must be torch tensors")
        if not X.is_floating_point():
            raise TypeError(f"train_X must be a floating tensor, got {X.dtype}")
        if X.dim() != 2 or X.shape[-1] != self.input_dim:
            raise ValueError(
                f"train_X must be n x {self.input_dim} (state_dim={self.state_dim} + "
                f"2 * max_length={2 * self.max_length}), got {tuple(X.shape)}"
            )
        if Y.dim() == 1:
            raise ValueError(f"train_Y must be n x 1 (BoTorch convention), got {tuple(Y.shape)}")
        if Y.shape != (X.shape[0], 1):
            raise ValueError(
                f"train_Y must be {X.shape[0]} x 1 to match train_X, got {tuple(Y.shape)}"
            )
        if Y.dtype != X.dtype:
            raise TypeError(f"train_Y has dtype {Y.dtype} but train_X has {X.dtype}; use one dtype")
        if not torch.isfinite(X).all() or not torch.isfinite(Y).all():
            raise ValueError("train_X and train_Y must be finite")
        return X, Y

    @property
    def num_outputs(self) -> int:
        return 1

    @property
    def batch_shape(self) -> torch.Size:
        return torch.Size()

    @property
    def num_train(self) -> int:
        return self.success_gp.num_train + self.failure_gp.num_train

    def add_observations(self, X: Tensor, Y: Tensor) -> None:
        """Add experiences in place, extending each component's Cholesky factor.

        Args:
            X: A ``k x d`` tensor of new experiences.
            Y: A ``k x 1`` tensor of their rewards.
        """
        X, Y = self._check_train(X, Y)
        success = Y.squeeze(-1) > self.success_threshold
        self.success_gp.append(X[success], Y[success])
        self.failure_gp.append(X[~success], Y[~success])
        self.train_inputs = (torch.cat([self.train_inputs[0], X]),)
        self.train_targets = torch.cat([self.train_targets, Y.squeeze(-1)])

    def condition_on_observations(self, X: Tensor, Y: Tensor, **kwargs: Any) -> MixtureQModel:
        """A new model with ``(X, Y)`` added, by rank-k updates (BoTorch semantics)."""
        if kwargs:
            raise UnsupportedError(
                f"MixtureQModel.condition_on_observations takes no {sorted(kwargs)}"
            )
        new = copy.deepcopy(self)
        new.add_observations(X, Y)
        return new

    def fit(self, **kwargs: Any) -> MixtureQModel:
        """Fit each component's kernel hyperparameters by exact marginal likelihood.

        Uses BoTorch's ``fit_gpytorch_mll`` on a ``SingleTaskGP`` sharing the
        component's covariance module. The state lengthscale and string decay
        are fitted only if the model was built with ``fit=True`` (otherwise they
        are fixed); the prior mean, prior variance and noise always stay fixed.
        Components with fewer than two experiences keep their hyperparameters.
        """
        from botorch.fit import fit_gpytorch_mll
        from botorch.models import SingleTaskGP
        from gpytorch.mlls import ExactMarginalLogLikelihood

        for gp in (self.success_gp, self.failure_gp):
            if gp.num_train < 2:
                continue
            Y = gp.train_Y.unsqueeze(-1)
            model = SingleTaskGP(
                gp.train_X,
                Y,
                train_Yvar=gp.noise.expand_as(Y),
                covar_module=gp.covar_module,
                outcome_transform=None,
            )
            model.mean_module.constant.data.fill_(float(gp.mean))
            model.mean_module.raw_constant.requires_grad_(False)
            fit_gpytorch_mll(ExactMarginalLogLikelihood(model.likelihood, model), **kwargs)
            gp.set_train_data(gp.train_X, gp.train_Y)
        self.eval()
        return self

    # ------------------------------------------------------------ prediction
    def positive_mean_upper_bound(self) -> Tensor:
        r"""An upper bound on the posterior mean at each positive experience, cheaply.

        The mixture mean is a convex combination of the component means, so it
        is at most their maximum. At its own training inputs the success GP's
        mean is ``y - noise * alpha`` (no solve); the failure GP's mean there
        needs only a cross-covariance. Eq. (4) uses this to skip positives that
        cannot have the lowest score.

        Returns:
            A ``n+`` tensor, in the order of ``success_gp.train_X``.
        """
        gp_s, gp_f = self.success_gp, self.failure_gp
        if gp_s.is_local or gp_f.is_local:
            # Means near a training input track its reward; the slack bounds the gap
            # seen on the benchmark (no closed form bounds a local GP's mean).
            top = torch.maximum(gp_s.train_Y, gp_f.mean.expand_as(gp_s.train_Y))
            return top + LOCAL_MEAN_SLACK
        with torch.no_grad():
            mu_s = gp_s.train_Y - gp_s.noise * gp_s._alpha
            if gp_f.num_train == 0 or gp_s.num_train == 0:
                mu_f = gp_f.mean.expand_as(mu_s)
            else:
                mu_f = gp_f.mean + self._failure_mean_part_at_positives()
        return torch.maximum(mu_s, mu_f)

    def _failure_mean_part_at_positives(self) -> Tensor:
        gp_s, gp_f = self.success_gp, self.failure_gp
        if not (gp_s.keeps_inverse or gp_f.keeps_inverse):
            return gp_f.cross_covariance(gp_s.train_X, gp_f.train_X) @ gp_f._alpha
        # A large model: the n+ x n- cross-covariance costs more than the rest of
        # eq. (4), and the data only grow between resets, so it is kept and grown by
        # the new rows and columns (in a buffer with spare room both ways); the
        # failure GP's alpha is a new tensor whenever its data change.
        n_s, n_f = gp_s.num_train, gp_f.num_train
        resets = (gp_s.data_resets, gp_f.data_resets)
        memo = self._positive_memo
        if memo is None or memo["resets"] != resets:
            memo = {"resets": resets, "K": None, "rows": 0, "cols": 0, "alpha": None}
            self._positive_memo = memo
        elif memo["alpha"] is gp_f._alpha and memo["rows"] == n_s:
            return memo["part"]
        K, rows, cols = memo["K"], memo["rows"], memo["cols"]
        if K is None or K.shape[0] < n_s or K.shape[1] < n_f:
            grown = gp_s.train_X.new_empty(n_s + max(64, n_s // 4), n_f + max(64, n_f // 4))
            if K is not None:
                grown[:rows, :cols] = K[:rows, :cols]
            K = grown
        cross = gp_f.cross_covariance
        if cols < n_f and rows:
            K[:rows, cols:n_f] = cross(gp_s.train_X[:rows], gp_f.train_X[cols:])
        if rows < n_s:
            K[rows:n_s, :n_f] = cross(gp_s.train_X[rows:], gp_f.train_X)
        part = K[:n_s, :n_f] @ gp_f._alpha
        memo.update(K=K, rows=n_s, cols=n_f, alpha=gp_f._alpha, part=part)
        return part

    def positive_posterior_mean(self, index: Tensor) -> Tensor | None:
        r"""The posterior mean at the positives ``success_gp.train_X[index]``, from the data.

        At its own training input ``x_j`` an exact GP's posterior is closed-form
        in ``W = (K + noise I)^{-1}``: mean ``y_j - noise * alpha_j``, variance
        ``noise - noise^2 W_jj``. With the success GP's inverse at hand this
        replaces the ``O(|index| n^2)`` dense prediction by the failure GP's
        alone. Eq. (4) scores positives through it.

        Args:
            index: A ``k`` tensor of indices into ``success_gp.train_X``.

        While a component is local, each positive's mean comes from a local GP
        of its own ``POSITIVE_NEIGHBOURS`` nearest experiences, all at once (a
        full neighbourhood per positive would cost one large factorisation
        each): an approximation of the local posterior, whose effect on eq.
        (4) ``benchmarks/decision.py`` measures.

        Returns:
            A ``k`` tensor equal to ``posterior(success_gp.train_X[index]).mean``
            to rounding (exact components), the small local GPs' means (a local
            one), or ``None`` while the success GP keeps a Cholesky factor (then
            the posterior is as cheap).
        """
        gp_s, gp_f = self.success_gp, self.failure_gp
        if gp_s.is_local or gp_f.is_local:
            X = gp_s.train_X[index]
            with torch.no_grad():
                stats = [
                    gp.predict_each(X, POSITIVE_NEIGHBOURS) if gp.is_local else gp.predict(X)
                    for gp in (gp_s, gp_f)
                ]
                means, variances, priors = zip(*stats, strict=True)
                means, _, weights = self._mix(means, variances, priors)
            return (weights * means).sum(-1)
        if not gp_s.keeps_inverse:
            return None
        with torch.no_grad():
            X = gp_s.train_X[index]
            noise = gp_s.noise
            mu_s = gp_s.train_Y[index] - noise * gp_s._alpha[index]
            var_s = (noise - noise.square() * gp_s.inverse_diagonal()[index]).clamp_min(0.0)
            prior_s = gp_s.covar_module(X, diag=True)
            mu_f, var_f, prior_f = gp_f.predict(X)
            means, _, weights = self._mix((mu_s, mu_f), (var_s, var_f), (prior_s, prior_f))
        return (weights * means).sum(-1)

    def _mix(
        self, means: tuple[Tensor, Tensor], variances: tuple[Tensor, Tensor], priors: tuple
    ) -> tuple[Tensor, Tensor, Tensor]:
        reductions = []
        for var, prior_var in zip(variances, priors, strict=True):
            ratio = (var / prior_var.clamp_min(1e-30)).clamp(0.0, 1.0)
            if self.weighting == "precision":
                reductions.append(1.0 / ratio.clamp_min(1e-12) - 1.0)
            else:
                reductions.append(1.0 - ratio)
        w = self.prior_weights * (torch.stack(reductions, -1) + self._eps)
        w = w / w.sum(-1, keepdim=True)
        return torch.stack(means, -1), torch.stack(variances, -1), w

    def posterior_bounds(self, X: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor] | None:
        r"""Bounds on the posterior mean and variance at ``X``, without every variance.

        For ``N`` queries at one state a large component's variances cost
        ``O(N U^2)``; :meth:`~ilrl.models.gp.ExactGPComponent.predict_bounds`
        brackets them in ``O(N U R)`` (``R``: ``bound_rank``) and gives
        the exact component means. The weight ``w_s`` grows with the success
        component's variance reduction and shrinks with the failure
        component's, so it lies between its values at the brackets' corners.
        The mean ``mu_f + w_s (mu_s - mu_f)`` is monotone in ``w_s``; the
        variance ``w_s a + (1 - w_s) b - mu^2`` (``a, b``: the components'
        second moments) is concave in ``w_s`` and grows with each component's
        variance, so its range over the bracket is at the ends or the vertex.
        The bounds are widened by ``1e-12`` relative to cover rounding.

        Args:
            X: A ``N x d`` tensor.

        Returns:
            Lower and upper bounds on the mean, then on the variance, each
            ``N``; ``None`` when neither component has a cheaper bracket than
            its exact posterior (:meth:`posterior` then costs no more), or
            ``bound_rank`` is ``None``.
        """
        if X.dim() != 2 or X.shape[-1] != self.input_dim:
            raise ValueError(f"X must be N x {self.input_dim}, got {tuple(X.shape)}")
        return None if self.bound_rank is None else self._bounds(X, self.bound_rank)

    def _bounds(self, X: Tensor, rank: int) -> tuple[Tensor, Tensor, Tensor, Tensor] | None:
        with torch.no_grad():
            gps = (self.success_gp, self.failure_gp)
            found = [gp.predict_bounds(X, rank) for gp in gps]
            if all(f is None for f in found):
                return None
            for c, gp in enumerate(gps):
                if found[c] is None:
                    mean, var, prior = gp.predict(X)
                    found[c] = (mean, var, var, prior)
            (mu_s, lo_s, hi_s, prior_s), (mu_f, lo_f, hi_f, prior_f) = found
            means, priors = (mu_s, mu_f), (prior_s, prior_f)
            w_most = self._mix(means, (lo_s, hi_f), priors)[2][..., 0]
            w_least = self._mix(means, (hi_s, lo_f), priors)[2][..., 0]
            gap = mu_s - mu_f
            rising = gap > 0
            mean_hi = mu_f + torch.where(rising, w_most, w_least) * gap
            mean_lo = mu_f + torch.where(rising, w_least, w_most) * gap

            def variance(w: Tensor, var_s: Tensor, var_f: Tensor) -> Tensor:
                return (
                    w * (var_s + mu_s.square())
                    + (1 - w) * (var_f + mu_f.square())
                    - (mu_f + w * gap).square()
                )

            # The vertex of the concave parabola in w, where it lies inside the bracket.
            a, b = hi_s + mu_s.square(), hi_f + mu_f.square()
            safe_gap = torch.where(gap == 0, torch.ones_like(gap), gap)
            vertex = ((a - b) / (2 * safe_gap) - mu_f) / safe_gap
            w_top = torch.where(gap == 0, w_least, vertex.clamp(w_least, w_most))
            var_hi = torch.maximum(
                variance(w_top, hi_s, hi_f),
                torch.maximum(variance(w_least, hi_s, hi_f), variance(w_most, hi_s, hi_f)),
            )
            var_lo = torch.minimum(variance(w_least, lo_s, lo_f), variance(w_most, lo_s, lo_f))
            scale = 1e-12 * (1 + torch.maximum(mu_s.abs(), mu_f.abs()))
            return (
                mean_lo - scale,
                mean_hi + scale,
                (var_lo - scale * (1 + prior_s + prior_f)).clamp_min(0.0),
                var_hi + scale * (1 + prior_s + prior_f),
            )

    def mean_argmax(self, X: Tensor) -> int:
        r"""The index of the highest posterior mean among ``X``, exactly, with few variances.

        The queries whose mean's upper bound (:meth:`posterior_bounds`, at a
        quarter of ``bound_rank``: the mean depends on the variances only
        through the weights, and needs less) reaches the best lower bound are
        the only ones that can be highest; only those are predicted exactly. The result is that of
        ``posterior(X.unsqueeze(-2)).mean.argmax()`` (ties: the first).

        Args:
            X: A ``N x d`` tensor (``N >= 1``).

        Returns:
            The index into ``X``.
        """
        if X.dim() != 2 or X.shape[0] == 0 or X.shape[-1] != self.input_dim:
            raise ValueError(f"X must be N x {self.input_dim} with N >= 1, got {tuple(X.shape)}")
        if X.shape[0] == 1:
            return 0
        with torch.no_grad():
            bounds = None if self.bound_rank is None else self._bounds(X, -(-self.bound_rank // 4))
            if bounds is None:
                return int(self.posterior(X.unsqueeze(-2)).mean.reshape(-1).argmax())
            lower, upper = bounds[:2]
            contenders = torch.nonzero(upper >= lower.max()).reshape(-1)
            if contenders.shape[0] == 1:
                return int(contenders[0])
            exact = self.posterior(X[contenders].unsqueeze(-2)).mean.reshape(-1)
        return int(contenders[int(exact.argmax())])

    def components(self, X: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        r"""Component means, variances and weights at ``X``.

        Args:
            X: A ``batch_shape x q x d`` tensor.

        Returns:
            Three ``batch_shape x q x 2`` tensors (success, failure).
        """
        stats = [gp.predict(X) for gp in (self.success_gp, self.failure_gp)]
        means, variances, priors = zip(*stats, strict=True)
        return self._mix(means, variances, priors)

    def posterior(
        self,
        X: Tensor,
        output_indices: list[int] | None = None,
        observation_noise: bool | Tensor = False,
        posterior_transform: Any = None,
        **kwargs: Any,
    ) -> MixturePosterior:
        r"""The mixture posterior of the value at ``X``.

        Args:
            X: A ``batch_shape x q x d`` (or ``q x d``) tensor.
            output_indices: Must be ``None`` or ``[0]`` (one output).
            observation_noise: If ``True``, add the observation noise variance.
            posterior_transform: Not supported (one output, nothing to scalarise).

        Returns:
            A :class:`MixturePosterior` whose ``mean`` and ``variance`` are
            ``batch_shape x q x 1``.
        """
        if posterior_transform is not None:
            raise UnsupportedError("MixtureQModel has one output; pass posterior_transform=None")
        if output_indices not in (None, [0]):
            raise UnsupportedError(
                f"MixtureQModel has one output; got output_indices={output_indices}"
            )
        if not isinstance(X, Tensor) or X.dim() < 2 or X.shape[-1] != self.input_dim:
            shape = tuple(X.shape) if isinstance(X, Tensor) else type(X).__name__
            raise ValueError(f"X must be ... x q x {self.input_dim}, got {shape}")
        train_dtype = self.prior_weights.dtype
        if X.dtype != train_dtype:
            raise TypeError(f"X has dtype {X.dtype} but the model was built with {train_dtype}")
        means, variances, weights = self.components(X)
        if observation_noise is True:
            variances = variances + torch.stack([self.success_gp.noise, self.failure_gp.noise])
        elif isinstance(observation_noise, Tensor):
            variances = variances + observation_noise.reshape(*observation_noise.shape[:-1], 1)
        return MixturePosterior(means, variances, weights)
