r"""An exact GP with a cached Cholesky factor or inverse and cheap rank-k updates.

The value model adds one experience per episode. Refactorising the whole
``n x n`` covariance each time costs ``O(n^3)``; extending the Cholesky factor
by the new rows costs ``O(n^2 k)`` and gives the same posterior to rounding
(``tests/models/test_gp.py`` checks this against a full refit).

From ``inverse_from`` training points on, the component keeps the inverse
``(K + noise I)^{-1}`` itself instead of the factor, extended by bordering
(also ``O(n^2 k)``, in place in a buffer with spare capacity). That makes the
variance of ``N`` queries which share one state and fall into ``U`` training
sequence groups ``O(n^2 + N U^2)`` instead of the factor's ``O(n^2 U)``
triangular solve, the cost that dominates a large model's episode. The
posterior is the exact one, to rounding; the factor is the better conditioned
of the two, so small models keep it. From ``packed_from`` points on the
component keeps the inverse's packed lower triangle
(``ilrl.models._inverse``): half the memory of the square and half the bytes
read by the passes over it, while products with many columns pay for
unpacking. Built from scratch at that size, the covariance is filled,
factorised, inverted and packed in one ``n x n`` array, so that the build
never holds two. Each append's rank-one term of the
inverse is kept aside, up to ``_PENDING`` of them, and every reader adds them
in, so an append does not rewrite all ``n^2`` entries.
:meth:`~ilrl.models.gp.ExactGPComponent.predict_bounds` brackets the variances of queries at
one state from a pivoted factor of their group matrix, for callers that need
only which query wins (:meth:`ilrl.models.mixture.MixtureQModel.posterior_bounds`).

From ``local_from`` training points on, the component holds no ``n x n``
matrix at all. The posterior at a query is that of the exact GP conditioned on
the ``neighbours`` training points that ``local_scores`` ranks highest for the
query's ``local_key`` (for the value model: the experiences whose states are
nearest in the state kernel to the query's state), a local GP in the sense of
nearest-neighbour GP prediction. Each distinct key costs one ``m x m``
factorisation (``m = neighbours``), memoised until the data change; an append
costs ``O(d)``. The posterior at a point depends on that point alone, not on
the batch it comes in. It is an approximation: conditioning on a subset never
lowers the variance, and the farther data it leaves out are those the kernel
says matter least. ``benchmarks/decision.py`` states its error against the
exact model.

Predictions are marginal (per query point), which is all that analytic
acquisition functions and the mixture need. The cached factor is computed
without autograd: predictions are differentiable with respect to the query
inputs, and hyperparameters are fitted through the marginal likelihood
(:meth:`ilrl.models.MixtureQModel.fit`), not through predictions.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable

import numpy as np
import torch
from gpytorch.kernels import Kernel
from linear_operator import settings as linalg_settings
from linear_operator.utils.cholesky import psd_safe_cholesky
from linear_operator.utils.errors import NanError, NotPSDError
from linear_operator.utils.warnings import NumericalWarning
from torch import Tensor
from torch.nn import Module

from ilrl.models import _packed
from ilrl.models._inverse import DenseInverse, PackedInverse
from ilrl.models._lowrank import pivoted_cholesky

__all__ = ["PACKED_FROM", "ExactGPComponent"]

#: The training points from which a component keeps its inverse packed
#: (``ExactGPComponent(packed_from=...)``). Below it the square costs at most
#: 512 MB in float64, and BLAS's products on it need no unpacking.
PACKED_FROM = 8192

#: The jittered factorisations tried before a covariance is refused as not positive definite.
_JITTER_TRIES = 8


class ExactGPComponent(Module):
    r"""A zero-input-noise exact GP regression of one output.

    Prior ``f ~ GP(m, k)`` with constant mean ``m``; observations
    ``y = f(x) + e``, ``e ~ N(0, noise)``.

    Args:
        covar_module: The covariance function ``k``.
        train_X: A ``n x d`` tensor of inputs (``n`` may be 0).
        train_Y: A ``n`` or ``n x 1`` tensor of observations.
        mean: The constant prior mean ``m``.
        noise: The observation noise variance.
        cross_covariance: Optional fast ``(X, train_X) -> k(X, train_X)`` for
            ``N x d`` queries, used for predictions without gradients; it must
            equal ``covar_module(X, train_X)``.
        factored_cross: Optional ``(X, train_X, max_groups) -> (r, Q, inv)``
            or ``None`` with ``k(X, train_X)[c, i] = r[i] * Q[c, inv[i]]``
            (``r``: ``n``, ``Q``: ``N x U``, ``inv``: ``n`` indices into ``U``
            groups), e.g. when all queries share one state and ``U`` counts
            the distinct training sequences; ``None`` when there is no such
            form or ``U > max_groups`` (``max_groups=None``: any ``U``). The
            variance then costs ``O(n^2 U)`` with the factor, ``O(n^2 + N U^2)``
            with the inverse, instead of ``O(n^2 N)``.
        inverse_from: Keep the inverse instead of the Cholesky factor from
            this many training points on (``None``: never).
        packed_from: Keep the inverse as its packed lower triangle from this
            many training points on, once the inverse is kept (so from
            ``max(inverse_from, packed_from)``; ``None``: never).
        local_from: Predict with local GPs from this many training points on
            (``None``: never); needs ``local_key`` and ``local_scores``.
        neighbours: The training points each local GP conditions on.
        local_key: ``X -> keys``: ``N x d`` queries to ``N x k`` rows; queries
            with equal rows share one local GP (e.g. the state columns).
        local_scores: ``(keys, train_X) -> scores``: ``K x k`` distinct keys to
            ``K x n`` relevance of each training point (e.g. the state kernel).
    """

    def __init__(
        self,
        covar_module: Kernel,
        train_X: Tensor,
        train_Y: Tensor,
        mean: float = 0.0,
        noise: float = 1e-4,
        cross_covariance: Callable[[Tensor, Tensor], Tensor] | None = None,
        factored_cross: Callable[[Tensor, Tensor, int | None], tuple[Tensor, Tensor, Tensor] | None]
        | None = None,
        inverse_from: int | None = None,
        packed_from: int | None = PACKED_FROM,
        local_from: int | None = None,
        neighbours: int = 512,
        local_key: Callable[[Tensor], Tensor] | None = None,
        local_scores: Callable[[Tensor, Tensor], Tensor] | None = None,
    ) -> None:
        super().__init__()
        for name, value in (("inverse_from", inverse_from), ("packed_from", packed_from)):
            if value is not None and value < 1:
                raise ValueError(f"{name} must be a positive int or None, got {value}")
        if local_from is not None and (local_key is None or local_scores is None):
            raise ValueError("local_from needs local_key and local_scores")
        if local_from is not None and not 1 <= neighbours <= local_from:
            raise ValueError(
                f"neighbours must be between 1 and local_from={local_from}, got {neighbours}"
            )
        self.inverse_from = inverse_from
        self.packed_from = packed_from
        self.local_from = local_from
        self.neighbours = int(neighbours)
        self.local_key = local_key
        self.local_scores = local_scores
        # Local GPs of the last keys asked about, valid until the data change.
        self._local_memo: dict[bytes, tuple] = {}
        # The inverse, dense or packed (ilrl.models._inverse), with room for more rows.
        self._store: DenseInverse | PackedInverse | None = None
        self._pending: list[tuple[Tensor, Tensor]] = []
        self._groups_memo: tuple | None = None
        #: Calls of set_train_data so far: between two, the data only grow (append).
        self.data_resets = 0
        self.cross_covariance = cross_covariance
        self.factored_cross = factored_cross
        if noise <= 0:
            raise ValueError(f"noise must be positive, got {noise}")
        self.covar_module = covar_module
        self.register_buffer("mean", torch.as_tensor(float(mean), dtype=train_X.dtype))
        self.register_buffer("noise", torch.as_tensor(float(noise), dtype=train_X.dtype))
        self.set_train_data(train_X, train_Y)

    # ------------------------------------------------------------------ data
    @property
    def num_train(self) -> int:
        return int(self.train_X.shape[0])

    @property
    def keeps_inverse(self) -> bool:
        """Whether the component holds ``(K + noise I)^{-1}`` rather than its Cholesky factor."""
        return self._store is not None

    @property
    def keeps_packed(self) -> bool:
        """Whether the inverse is kept as its packed lower triangle."""
        return isinstance(self._store, PackedInverse)

    @property
    def inverse(self) -> Tensor:
        """``(K + noise I)^{-1}``, ``n x n`` (a copy; only when :attr:`keeps_inverse`)."""
        if self._store is None:
            raise RuntimeError("this component keeps a Cholesky factor, not the inverse")
        self._flush()
        return self._store.dense(self.num_train)

    # An append's rank-one term b b^T / s of the inverse is kept aside, up to this
    # many, and added to the stored inverse in one blocked product: applied at
    # once it would read and write all n^2 entries for every append.
    _PENDING = 16

    def _aside(self) -> Tensor | None:
        # The kept terms as E (n x k) with inverse = stored + E E^T; None: none.
        if not self._pending:
            return None
        n = self.num_train
        E = self.train_X.new_zeros(n, len(self._pending))
        for p, (b, scale) in enumerate(self._pending):
            E[: b.shape[0], p] = b * scale
        return E

    def _flush(self) -> None:
        E = self._aside()
        if E is None:
            return
        with torch.no_grad():
            self._store.add_outer(self.num_train, E)
        self._pending = []

    def inverse_diagonal(self) -> Tensor:
        """The diagonal of :attr:`inverse`, ``n`` (without applying the kept terms)."""
        diagonal = self._store.diagonal(self.num_train)
        E = self._aside()
        return diagonal if E is None else diagonal + E.square().sum(-1)

    def _inverse_times(self, K: Tensor) -> Tensor:
        # inverse @ K for K (n x m), the kept terms included; differentiable in K.
        out = self._store.times(self.num_train, K)
        E = self._aside()
        return out if E is None else out + E @ (E.mT @ K)

    def set_train_data(self, train_X: Tensor, train_Y: Tensor) -> None:
        """Replace the training data and refactorise from scratch (``O(n^3)``)."""
        train_Y = train_Y.reshape(-1)
        if train_X.dim() != 2 or train_X.shape[0] != train_Y.shape[0]:
            raise ValueError(
                f"train_X must be n x d and train_Y must hold n values; got "
                f"{tuple(train_X.shape)} and {tuple(train_Y.shape)}"
            )
        self.train_X = train_X
        self.train_Y = train_Y.to(train_X)
        self._store = None
        self._pending = []
        self._groups_memo = None
        self._local_memo = {}
        self.data_resets += 1
        if self.is_local:
            self._L = self._alpha = None
            return
        if self._packs(self.num_train):
            self._L = None
            self._build_packed()
            self._update_alpha()
            return
        with torch.no_grad():  # no data: the factor of a 0 x 0 covariance, 0 x 0
            self._L = self._cholesky(self._train_covariance(train_X))
        self._update_alpha()
        self._maybe_switch_to_inverse()

    @property
    def is_local(self) -> bool:
        """Whether predictions come from local GPs (``local_from`` points or more)."""
        return self.local_from is not None and self.num_train >= self.local_from

    def _maybe_switch_to_inverse(self) -> None:
        n = self.num_train
        if self.inverse_from is None or n < self.inverse_from or self.keeps_inverse:
            return
        with torch.no_grad():
            # LAPACK's potri fills one triangle and PyTorch mirrors it: exactly
            # symmetric. Dropping the factor first keeps two n x n arrays at most.
            inverse = torch.cholesky_inverse(self._L)
            self._L = None
            self._store = DenseInverse(inverse)
            del inverse
        self._maybe_pack()

    def _packs(self, n: int) -> bool:
        packed_from, inverse_from = self.packed_from, self.inverse_from
        return None not in (packed_from, inverse_from) and n >= max(packed_from, inverse_from)

    def _maybe_pack(self) -> None:
        if self._packs(self.num_train) and isinstance(self._store, DenseInverse):
            self._flush()
            self._store = PackedInverse.from_dense(self._store, self.num_train)

    @torch.no_grad()
    def _build_packed(self) -> None:
        # The covariance in one n x n array, by blocks of rows; factorised, inverted
        # and packed in it; then the array shrunk to the packed rows and their room.
        X, n = self.train_X, self.num_train
        dtype = torch.empty((), dtype=X.dtype).numpy().dtype
        square = np.empty((n, n), dtype=dtype)
        for start in range(0, n, 1024):
            rows = X[start : start + 1024]
            if self.cross_covariance is not None:
                block = self.cross_covariance(rows, X)
            else:
                block = self.covar_module(rows, X).to_dense()
            square[start : start + 1024] = block.numpy()
        if not np.isfinite(square).all():
            raise NanError("the training covariance has non-finite entries")
        diagonal = np.diagonal(square).copy() + float(self.noise)
        # psd_safe_cholesky's jitter schedule, in place.
        jitter = 0.0
        for attempt in range(_JITTER_TRIES + 1):
            np.fill_diagonal(square, diagonal + jitter)
            info = _packed.factor_inverse_in_place(square)
            if info == 0:
                break
            if attempt == _JITTER_TRIES:
                raise NotPSDError(
                    f"the training covariance is not positive definite even with {jitter:.1e} "
                    f"added to its diagonal; use a larger noise"
                )
            # The strict upper triangle still holds the covariance: restore the lower.
            _packed.mirror_upper(square)
            jitter = linalg_settings.cholesky_jitter.value(X.dtype) * 10.0**attempt
            warnings.warn(
                f"the training covariance is nearly singular (duplicate or almost identical "
                f"experiences); added jitter of {jitter:.1e} to the diagonal. Predictions "
                f"stay usable; consider a larger noise.",
                category=NumericalWarning,
                stacklevel=4,
            )
        self._store = PackedInverse.from_square_in_place(square)

    def append(self, X: Tensor, Y: Tensor) -> None:
        r"""Add ``k`` observations by extending the factor or the inverse (``O(n^2 k)``).

        Args:
            X: A ``k x d`` tensor of new inputs.
            Y: A ``k`` or ``k x 1`` tensor of new observations.
        """
        Y = Y.reshape(-1).to(self.train_X)
        if X.dim() != 2 or X.shape[0] != Y.shape[0] or X.shape[-1] != self.train_X.shape[-1]:
            raise ValueError(
                f"X must be k x {self.train_X.shape[-1]} and Y must hold k values; got "
                f"{tuple(X.shape)} and {tuple(Y.shape)}"
            )
        if X.shape[0] == 0:
            return
        if self.num_train == 0 or (
            self.local_from is not None
            and self.num_train < self.local_from <= self.num_train + X.shape[0]
        ):
            self.set_train_data(torch.cat([self.train_X, X]), torch.cat([self.train_Y, Y]))
            return
        self._groups_memo = None
        if self.is_local:
            self._local_memo = {}
            self.train_X = torch.cat([self.train_X, X])
            self.train_Y = torch.cat([self.train_Y, Y])
            return
        if self.keeps_inverse:
            for i in range(X.shape[0]):
                self._border_inverse(X[i : i + 1], Y[i : i + 1])
            return
        with torch.no_grad():
            K12 = self.covar_module(self.train_X, X).to_dense()
            K22 = self._train_covariance(X)
            # [L 0; B^T C] with L B = K12 and C C^T = K22 - B^T B.
            B = torch.linalg.solve_triangular(self._L, K12, upper=False)
            S = K22 - B.mT @ B
            S = 0.5 * (S + S.mT)
            C = self._cholesky(S)
            n, k = self.num_train, X.shape[0]
            L = self._L.new_zeros(n + k, n + k)
            L[:n, :n] = self._L
            L[n:, :n] = B.mT
            L[n:, n:] = C
        self._L = L
        self.train_X = torch.cat([self.train_X, X])
        self.train_Y = torch.cat([self.train_Y, Y])
        self._update_alpha()
        self._maybe_switch_to_inverse()

    @torch.no_grad()
    def _border_inverse(self, x: Tensor, y: Tensor) -> None:
        # [A k; k^T c]^{-1} = [A^{-1} + b b^T / s, -b / s; -b^T / s, 1 / s] with
        # b = A^{-1} k and s = c - k^T b, the noisy posterior variance at x (>= noise).
        n = self.num_train
        if self.cross_covariance is not None:
            k = self.cross_covariance(x, self.train_X)[0]
        else:
            k = self.covar_module(x, self.train_X).to_dense()[0]
        c = self.covar_module(x, diag=True)[0] + self.noise
        b = self._inverse_times(k.unsqueeze(-1)).squeeze(-1)
        s = torch.maximum(c - k @ b, self.noise)
        gain = (y[0] - self.mean - k @ self._alpha) / s
        # The leading block gains b b^T / s: kept aside (see _PENDING).
        self._pending.append((b, (1.0 / s).sqrt()))
        self._store.append_row(n, -b / s, 1.0 / s)
        # The same block formula applied to the residuals: O(n) instead of a matvec.
        self._alpha = torch.cat([self._alpha - gain * b, gain.reshape(1)])
        self.train_X = torch.cat([self.train_X, x])
        self.train_Y = torch.cat([self.train_Y, y])
        if len(self._pending) >= self._PENDING:
            self._flush()
        self._maybe_pack()

    def _train_covariance(self, X: Tensor) -> Tensor:
        K = self.covar_module(X).to_dense()
        return K + self.noise * torch.eye(X.shape[0], dtype=K.dtype, device=K.device)

    def _cholesky(self, K: Tensor) -> Tensor:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            L = psd_safe_cholesky(K, max_tries=_JITTER_TRIES)
        for w in caught:
            warnings.warn(
                f"the training covariance is nearly singular (duplicate or almost identical "
                f"experiences); {w.message}. Predictions stay usable; consider a larger noise.",
                category=w.category,
                stacklevel=3,
            )
        return L

    def _update_alpha(self) -> None:
        resid = (self.train_Y - self.mean).unsqueeze(-1)
        with torch.no_grad():
            if self.keeps_inverse:
                self._alpha = self._inverse_times(resid).squeeze(-1)
            else:
                self._alpha = torch.cholesky_solve(resid, self._L).squeeze(-1)

    # ------------------------------------------------------------ prediction
    def predict(self, X: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        r"""Marginal posterior at ``X``.

        Args:
            X: A ``batch_shape x q x d`` tensor.

        Returns:
            The posterior mean and variance, and the prior variance, each
            ``batch_shape x q``.
        """
        # Track gradients only towards the queries; the cache holds none to the
        # hyperparameters, so a graph to them would be both useless and wrong.
        with torch.set_grad_enabled(torch.is_grad_enabled() and X.requires_grad):
            return self._predict(X)

    def _factored(self, r: Tensor, Q: Tensor, inv: Tensor) -> tuple[Tensor, Tensor]:
        # K*[c, i] = r_i Q[c, inv_i]: K* = Q (D_r P)^T with P the n x U group indicator.
        if self.keeps_inverse:
            return self._factored_inverse(r, Q, inv)
        n, U = self.num_train, Q.shape[-1]
        DP = Q.new_zeros(n, U)
        DP[torch.arange(n), inv] = r
        mean_part = Q @ (DP.mT @ self._alpha)
        B = torch.linalg.solve_triangular(self._L, DP, upper=False)  # n x U
        reduction = ((Q @ (B.mT @ B)) * Q).sum(-1)
        return mean_part, reduction

    def _factored_inverse(self, r: Tensor, Q: Tensor, inv: Tensor) -> tuple[Tensor, Tensor]:
        # With W = (K + noise I)^{-1}: mean = Q g with g = P^T D_r alpha, and the
        # variance reduction is diag(Q M Q^T) with M = P^T D_r W D_r P (U x U). M and g
        # depend on the state (through r) and the data only, so the searches of one
        # episode, all at the current state, share them.
        M, g, _ = self._group_products(r, Q.shape[-1], inv)
        return Q @ g, ((Q @ M) * Q).sum(-1)

    def _holds_products(self, r: Tensor) -> bool:
        memo = self._groups_memo
        return memo is not None and memo[0].shape == r.shape and torch.equal(memo[0], r)

    def _group_products(self, r: Tensor, U: int, inv: Tensor) -> tuple[Tensor, Tensor, dict]:
        # M and g of _factored_inverse, memoised per state, with a dict for what derives
        # from them (the pivoted factors of predict_bounds).
        if self._holds_products(r):
            memo = self._groups_memo
            return memo[1], memo[2], memo[3]
        n = self.num_train
        groups = inv.numpy().astype(np.int64)
        M = self._store.grouped(n, r.numpy(), groups, U)
        M = torch.from_numpy(M).to(r.dtype)
        E = self._aside()
        if E is not None:  # P^T D_r (E E^T) D_r P = G G^T
            G = E.new_zeros(U, E.shape[1]).index_add_(0, inv, E * r[:, None])
            M = M + G @ G.mT
        g = r.new_zeros(U).index_add_(0, inv, r * self._alpha)
        self._groups_memo = (r.clone(), M, g, {})
        return M, g, self._groups_memo[3]

    @torch.no_grad()
    def predict_bounds(self, X: Tensor, rank: int) -> tuple[Tensor, Tensor, Tensor, Tensor] | None:
        r"""The exact posterior mean and bounds on the variance at ``X``, cheaply, or ``None``.

        For ``N`` queries that share one state, with the inverse kept, the
        variance reduction is ``q_c^T M q_c`` (``M``: ``U x U``, positive
        semi-definite; see :meth:`_factored_inverse`), ``O(N U^2)`` in all. A
        pivoted Cholesky factor of rank ``R``, ``M = L L^T + E``, gives
        ``q^T L L^T q <= q^T M q <= q^T L L^T q + (sum_u |q_u| sqrt(E_uu))^2``
        (``E`` is positive semi-definite, so ``|E_uv| <= sqrt(E_uu E_vv)``) in
        ``O(N U R)``, widened on both sides by the rounding of the exact sum
        (``4 U eps (sum_u |q_u| sqrt(M_uu))^2``).

        Args:
            X: A ``N x d`` tensor.
            rank: The largest rank ``R`` of the pivoted factor.

        Returns:
            The posterior mean, a lower and an upper bound on the posterior
            variance, and the prior variance, each ``N``; ``None`` where there
            is no such form (a factor kept, queries at several states, no data):
            then :meth:`predict` costs no more.
        """
        if not (self.keeps_inverse and not self.is_local and self.factored_cross is not None):
            return None
        parts = self.factored_cross(X, self.train_X, None)
        if parts is None:
            return None
        r, Q, inv = parts
        M, g, derived = self._group_products(r, Q.shape[-1], inv)
        if rank not in derived:
            derived[rank] = _pivoted_cholesky(M, rank)
        L, residual, rounding = derived[rank]
        prior = self.covar_module(X, diag=True)
        absQ = Q.abs()
        low = (Q @ L).square().sum(-1)
        slack = (absQ @ rounding).square()
        gap = (absQ @ residual.sqrt()).square()
        var_hi = (prior - low + slack).clamp_min(0.0)
        var_lo = (prior - low - gap - slack).clamp_min(0.0)
        return self.mean + Q @ g, var_lo, var_hi, prior

    # ------------------------------------------------------------ local GPs
    #: Local GPs memoised at once: one episode asks at its state and a few more.
    _LOCAL_MEMO_SIZE = 4

    def neighbourhood(self, key: Tensor) -> Tensor:
        """The sorted indices of the training points a local GP at ``key`` (``k``) conditions on."""
        scores = self.local_scores(key.unsqueeze(0), self.train_X)[0]
        m = min(self.neighbours, scores.shape[0])
        # Ties go to the earlier experience, so that the set does not depend on topk's order.
        order = torch.argsort(-scores, stable=True)[:m]
        return order.sort().values

    @torch.no_grad()
    def _local_gp(self, key: Tensor) -> tuple:
        tag = key.detach().cpu().numpy().tobytes()
        hit = self._local_memo.get(tag)
        if hit is not None:
            return hit
        index = self.neighbourhood(key)
        T = self.train_X[index]
        if self.cross_covariance is not None:
            K = self.cross_covariance(T, T)
        else:
            K = self.covar_module(T).to_dense()
        K = 0.5 * (K + K.mT) + self.noise * torch.eye(T.shape[0], dtype=K.dtype, device=K.device)
        L = self._cholesky(K)
        resid = (self.train_Y[index] - self.mean).unsqueeze(-1)
        alpha = torch.cholesky_solve(resid, L).squeeze(-1)
        entry = (index, T, L, alpha, {})
        if len(self._local_memo) >= self._LOCAL_MEMO_SIZE:
            self._local_memo.pop(next(iter(self._local_memo)))
        self._local_memo[tag] = entry
        return entry

    @torch.no_grad()
    def predict_each(self, X: Tensor, neighbours: int) -> tuple[Tensor, Tensor, Tensor]:
        r"""Each query's own small local GP, batched (only while :attr:`is_local`).

        Query ``c`` conditions on the ``neighbours`` training points ranked
        highest for its key, like :meth:`predict` with that many neighbours,
        but the ``N`` factorisations run as one batch: for queries at ``N``
        different states (eq. 4's positives) where a full neighbourhood each
        would cost ``N`` ``m x m`` factorisations.

        Args:
            X: A ``N x d`` tensor.
            neighbours: The training points of each query's local GP.

        Returns:
            The posterior mean and variance and the prior variance, each ``N``.
        """
        if not self.is_local:
            raise RuntimeError("predict_each needs a local component (local_from points or more)")
        prior_var = self.covar_module(X, diag=True)
        scores = self.local_scores(self.local_key(X), self.train_X)  # N x n
        m = min(int(neighbours), self.num_train)
        index = torch.argsort(-scores, dim=-1, stable=True)[:, :m].sort(-1).values
        cross = self.cross_covariance or (lambda A, B: self.covar_module(A, B).to_dense())
        blocks = []
        for c in range(X.shape[0]):
            T = self.train_X[index[c]]
            blocks.append(cross(torch.cat([X[c : c + 1], T]), T))  # (1 + m) x m
        B = torch.stack(blocks)
        k_x, K = B[:, 0], B[:, 1:]
        K = 0.5 * (K + K.mT) + self.noise * torch.eye(m, dtype=K.dtype, device=K.device)
        L = torch.linalg.cholesky(K)
        resid = (self.train_Y[index] - self.mean).unsqueeze(-1)
        alpha = torch.cholesky_solve(resid, L).squeeze(-1)
        mean = self.mean + (k_x * alpha).sum(-1)
        V = torch.linalg.solve_triangular(L, k_x.unsqueeze(-1), upper=False).squeeze(-1)
        var = (prior_var - V.square().sum(-1)).clamp_min(0.0)
        return mean, var, prior_var

    def _local_predict(self, flat: Tensor) -> tuple[Tensor, Tensor]:
        keys = self.local_key(flat)
        distinct, which = torch.unique(keys, dim=0, return_inverse=True)
        mean_part = flat.new_empty(flat.shape[0])
        reduction = flat.new_empty(flat.shape[0])
        fast = not torch.is_grad_enabled()
        for j in range(distinct.shape[0]):
            rows = torch.nonzero(which == j).reshape(-1)
            X = flat if distinct.shape[0] == 1 else flat[rows]
            _, T, L, alpha, groups = self._local_gp(distinct[j])
            parts = None
            if fast and self.factored_cross is not None and X.shape[0] > 1:
                parts = self.factored_cross(X, T, X.shape[0] - 1)
            if parts is not None:
                r, Q, inv = parts
                # r depends on the shared state alone, which is this local GP's key:
                # every batch at it has the same M and g.
                if "M" not in groups:
                    DP = Q.new_zeros(T.shape[0], Q.shape[-1])
                    DP[torch.arange(T.shape[0]), inv] = r
                    B = torch.linalg.solve_triangular(L, DP, upper=False)  # m x U
                    groups["M"], groups["g"] = B.mT @ B, DP.mT @ alpha
                M, g = groups["M"], groups["g"]
                mu, red = Q @ g, ((Q @ M) * Q).sum(-1)
            else:
                if fast and self.cross_covariance is not None:
                    Kxs = self.cross_covariance(X, T)
                else:
                    Kxs = self.covar_module(X, T).to_dense()
                mu = Kxs @ alpha
                V = torch.linalg.solve_triangular(L, Kxs.mT, upper=False)
                red = V.square().sum(0)
            if distinct.shape[0] == 1:
                return mu, red
            mean_part = mean_part.index_put((rows,), mu)
            reduction = reduction.index_put((rows,), red)
        return mean_part, reduction

    def _predict(self, X: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        # One 2-d kernel call over all query points: broadcasting `b x 1 x d`
        # against `n x d` inside the kernel would materialise b copies of train_X.
        batch = X.shape[:-1]
        flat = X.reshape(-1, X.shape[-1])
        prior_var = self.covar_module(flat, diag=True)
        mean = self.mean.expand_as(prior_var)
        if self.num_train == 0:
            var = prior_var
        elif self.is_local:
            mean_part, reduction = self._local_predict(flat)
            mean = mean + mean_part
            var = (prior_var - reduction).clamp_min(0.0)
        else:
            fast = not torch.is_grad_enabled()
            # The factor's variance costs O(n^2 U) against the dense O(n^2 N): factor only
            # for fewer groups than queries. The inverse's O(n^2 + N U^2) always wins.
            max_groups = None if self.keeps_inverse else flat.shape[0] - 1
            parts = (
                self.factored_cross(flat, self.train_X, max_groups)
                if fast and self.factored_cross
                else None
            )
            if parts is not None and flat.shape[0] == 1 and not self._holds_products(parts[0]):
                # One query at a state of its own: the dense row costs less than
                # building M there (and would evict the episode's M from the memo).
                parts = None
            if parts is not None:
                mean_part, reduction = self._factored(*parts)
            else:
                if fast and self.cross_covariance is not None:
                    Kxs = self.cross_covariance(flat, self.train_X)
                else:
                    Kxs = self.covar_module(flat, self.train_X).to_dense()  # N x n
                mean_part = Kxs @ self._alpha
                if self.keeps_inverse:
                    reduction = (self._inverse_times(Kxs.mT).mT * Kxs).sum(-1)
                else:
                    V = torch.linalg.solve_triangular(self._L, Kxs.mT, upper=False)
                    reduction = V.square().sum(0)
            mean = mean + mean_part
            var = (prior_var - reduction).clamp_min(0.0)
        return mean.reshape(batch), var.reshape(batch), prior_var.reshape(batch)


def _pivoted_cholesky(M: Tensor, rank: int) -> tuple[Tensor, Tensor, Tensor]:
    """The pivoted factor of ``M`` for :meth:`ExactGPComponent.predict_bounds`: ``L``
    (``U x k``), the remainder's diagonal (``U``) and the rounding scale
    ``sqrt(4 U eps M_uu)`` (``U``): the factor's and the exact sum's rounding are of its order."""
    L, remaining = pivoted_cholesky(M.detach().cpu().numpy(), rank)
    eps = torch.finfo(M.dtype).eps
    rounding = (4 * M.shape[0] * eps * M.diagonal().clamp_min(0.0)).sqrt()
    as_m = dict(dtype=M.dtype, device=M.device)
    return torch.from_numpy(L).to(**as_m), torch.from_numpy(remaining).to(**as_m), rounding
