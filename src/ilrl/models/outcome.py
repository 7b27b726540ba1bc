r"""The outcome model: whether a sequence works in a state, and how far that carries.

The value model (:class:`~ilrl.models.MixtureQModel`) has one state-kernel
width for every sequence. But a lift over an obstacle works anywhere in its
task class, while a push works only where its path is clear: how far one
success speaks for other states is a property of the sequence, and the data
say it. :class:`OutcomeModel` holds one exact GP per *task class and
sequence* (the class is the state's context features, see
:class:`~ilrl.tasks.layout.StateLayout`) over the continuous state features,
on the outcomes ``+1`` (it worked) and ``-1`` (it failed or collided). Each
GP's RBF lengthscale and noise are its own,
fitted by type-II maximum a posteriori: the log marginal likelihood plus a
log-normal prior on the lengthscale around ``lengthscale``, which keeps it
sane while the sequence has few outcomes. Successes spread across a class
with no failure among them fit a long lengthscale, so they carry across it;
successes next to failures fit a short one; a single contradicting answer
among many fits a larger noise instead of cutting the lengthscale.

A sequence with a step of a ``capped`` primitive (a task's local one) is held
at the grid's most cautious point, the shortest lengthscale and the largest
noise: its successes say little of states beside them.

The fit is a search over a fixed grid of lengthscales and noises: it is
deterministic, costs ``O(G n^3)`` for the ``n`` outcomes of one sequence, and
is redone only for the sequence that gained an outcome. A sequence that runs
for weeks gathers thousands of outcomes in one class, so past ``fit_size``
outcomes the grid is scored on ``fit_size`` of them, evenly spaced in the
order they came (a subset-of-data fit: ``O(G fit_size^3)``), and only when the
group has grown by an eighth since it was last scored. The GP itself always
conditions on every outcome; while the fit stays, each new outcome extends
its Cholesky factor (``O(n^2)``) instead of refactorising it.

The posterior of a query ``(s, a)`` is that of the GP of ``a`` in ``s``'s
class; a sequence never tried in that class has the prior ``N(0, 1)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from botorch.exceptions.errors import UnsupportedError
from botorch.models.model import Model
from torch import Tensor

from ilrl.models.mixture import MixturePosterior

__all__ = ["OutcomeFit", "OutcomeModel"]

_LOG_2PI = math.log(2 * math.pi)


def _first_max(values: Tensor, dim: int = 0) -> int | Tensor:
    """The first index within ``1e-9`` of the maximum along ``dim``: ties go to the first."""
    top = values.max(dim, keepdim=True).values
    first = (values >= top - 1e-9).to(torch.int8).argmax(dim)
    return int(first) if first.dim() == 0 else first


@dataclass(frozen=True)
class OutcomeFit:
    """The fitted hyperparameters of one (class, sequence) GP.

    Attributes:
        lengthscale: The RBF lengthscale over the continuous features.
        noise: The outcome noise variance.
        n: How many outcomes it was fitted on.
    """

    lengthscale: float
    noise: float
    n: int


class _Group:
    """The outcomes of one sequence in one task class, and its fitted GP."""

    def __init__(self, width: int, dtype: torch.dtype) -> None:
        self.S = torch.empty(0, width, dtype=dtype)
        self.y = torch.empty(0, dtype=dtype)
        self.fit: OutcomeFit | None = None
        self.table: Tensor | None = None
        self.capped = False
        self.L: Tensor | None = None
        self.alpha: Tensor | None = None
        #: How many outcomes the group had when its grid was last scored.
        self.scored_n = 0


class OutcomeModel(Model):
    r"""One GP per (task class, sequence) of whether the sequence works (see the module docs).

    Inputs are ``... x d`` tensors with ``d = state_dim + 2 * max_length``: the
    model's state features, then the :class:`~ilrl.actions.ActionSpace` encoding.

    Args:
        state_dim: The number of state features ``d_s``.
        max_length: The ``max_length`` of the action space.
        continuous: Indices of the continuous state features (the RBF's inputs).
        context: Indices of the context features (they name the task class).
        lengthscale: The prior's median lengthscale, in the model's state units.
        prior_width: The standard deviation of the prior on ``log(lengthscale)``.
        lengthscales: The grid the lengthscale is fitted on (``None``: ``lengthscale``
            times ``2**k`` for ``k = -2 .. 5``).
        noises: The grid the noise variance is fitted on.
        capped: Primitive ids whose sequences' GPs are held at the grid's most
            cautious point, ``capped_lengthscale`` and ``capped_noise`` (the
            layout's local primitives).
        capped_lengthscale: Their lengthscale (``None``: the grid's shortest).
        capped_noise: Their noise variance (``None``: the grid's largest).
        fit_size: The most outcomes of one group that its grid is scored on
            (see the module's description).

    Example:
        >>> model = OutcomeModel(6, 12, continuous=(0, 1, 2, 3), context=(4, 5))
        >>> model.add(X, torch.tensor([1.0, -1.0]))   # X: 2 x d
        >>> model.posterior(X.unsqueeze(-2)).mean.shape
        torch.Size([2, 1, 1])
    """

    _num_outputs = 1

    def __init__(
        self,
        state_dim: int,
        max_length: int,
        *,
        continuous: Sequence[int],
        context: Sequence[int] = (),
        lengthscale: float = 0.25,
        prior_width: float = 1.0,
        lengthscales: Sequence[float] | None = None,
        noises: Sequence[float] = (0.01, 0.1, 0.5),
        capped: Sequence[int] = (),
        capped_lengthscale: float | None = None,
        capped_noise: float | None = None,
        fit_size: int = 256,
        dtype: torch.dtype = torch.float64,
    ) -> None:
        super().__init__()
        if isinstance(fit_size, bool) or not isinstance(fit_size, int) or fit_size < 2:
            raise ValueError(f"fit_size must be an int >= 2, got {fit_size!r}")
        self.fit_size = fit_size
        if not (isinstance(lengthscale, (int, float)) and lengthscale > 0):
            raise ValueError(f"lengthscale must be a number > 0, got {lengthscale!r}")
        if not (isinstance(prior_width, (int, float)) and prior_width > 0):
            raise ValueError(f"prior_width must be a number > 0, got {prior_width!r}")
        grid = (
            [lengthscale * 2.0**k for k in range(-2, 6)]
            if lengthscales is None
            else [float(v) for v in lengthscales]
        )
        if not grid or any(not v > 0 for v in grid) or any(not v > 0 for v in noises):
            raise ValueError("the lengthscale and noise grids must hold numbers > 0")
        self.state_dim = int(state_dim)
        self.max_length = int(max_length)
        self.input_dim = self.state_dim + 2 * self.max_length
        self.continuous = torch.as_tensor(tuple(continuous), dtype=torch.long)
        self.context = torch.as_tensor(tuple(context), dtype=torch.long)
        self.lengthscale = float(lengthscale)
        self.prior_width = float(prior_width)
        self.lengthscales = tuple(grid)
        self.noises = tuple(float(v) for v in noises)
        self.capped = frozenset(int(i) for i in capped)
        self.capped_lengthscale = min(grid) if capped_lengthscale is None else capped_lengthscale
        if self.capped_lengthscale not in grid:
            raise ValueError(
                f"capped_lengthscale {self.capped_lengthscale} must be on the lengthscale "
                f"grid {grid}"
            )
        self.capped_noise = max(self.noises) if capped_noise is None else capped_noise
        if self.capped_noise not in self.noises:
            raise ValueError(
                f"capped_noise {self.capped_noise} must be on the noise grid {list(self.noises)}"
            )
        self.dtype_ = dtype
        self._groups: dict[tuple, _Group] = {}
        # The groups' keys as rows (context values, then the encoding), to match queries at
        # once; a class's features are the same floats in every state of it, so they match exactly.
        self._key_rows = torch.empty(0, len(self.context) + 2 * self.max_length, dtype=dtype)
        self._key_list: list[tuple] = []
        #: The fitted median of the lengthscale prior (see :meth:`_refit`).
        self.median = self.lengthscale

    # ------------------------------------------------------------------ data
    @property
    def num_outputs(self) -> int:
        return 1

    def key(self, x: Tensor) -> tuple:
        """The (task class, sequence) key of one input row ``x`` (``d``)."""
        d = self.state_dim
        ctx = tuple(float(v) for v in x[self.context])
        return ctx, tuple(int(v) for v in x[d:].tolist())

    def groups(self) -> dict[tuple, OutcomeFit | None]:
        """Every (class, sequence) key and its fit."""
        return {k: g.fit for k, g in self._groups.items()}

    def group_of(self, x: Tensor) -> _Group | None:
        """The outcomes and fit of the GP that judges input row ``x`` (``None``: never tried)."""
        return self._groups.get(self.key(x))

    def fit_of(self, x: Tensor) -> OutcomeFit | None:
        """The fit of the GP that judges input row ``x`` (``None``: never tried there)."""
        group = self._groups.get(self.key(x))
        return None if group is None else group.fit

    def group_index(self, X: Tensor) -> Tensor:
        """The group of each row of ``X`` (``... x d``): an index into :meth:`groups`, or -1."""
        flat = X.reshape(-1, X.shape[-1]).to(self.dtype_)
        index = torch.full((flat.shape[0],), -1, dtype=torch.long)
        if not self._key_list:
            return index.reshape(X.shape[:-1])
        c = len(self.context)
        ctx, codes = flat[:, self.context], flat[:, self.state_dim :]
        # Queries come in few task classes (one, in a search): match the class first.
        if c:
            classes, inverse = torch.unique(ctx, dim=0, return_inverse=True)
        else:  # no context features: every row is of the one class
            classes, inverse = ctx[:1], torch.zeros(flat.shape[0], dtype=torch.long)
        for j, cls in enumerate(classes):
            keys = torch.nonzero((self._key_rows[:, :c] == cls).all(-1)).reshape(-1)
            if keys.numel() == 0:
                continue
            rows = torch.nonzero(inverse == j).reshape(-1)
            hit = (codes[rows].unsqueeze(1) == self._key_rows[keys, c:]).all(-1)
            found = hit.any(-1)
            index[rows[found]] = keys[hit[found].to(torch.int8).argmax(-1)]
        return index.reshape(X.shape[:-1])

    def lengthscales_of(self, X: Tensor) -> Tensor:
        """The fitted lengthscale judging each row of ``X`` (``... x d``); NaN: never tried."""
        index = self.group_index(X)
        fitted = torch.tensor(
            [self._groups[k].fit.lengthscale for k in self._key_list] + [math.nan],
            dtype=self.dtype_,
        )
        return fitted[index]

    def add(self, X: Tensor, outcomes: Tensor) -> None:
        """Add outcomes and refit the GPs of the keys that gained one.

        Args:
            X: A ``k x d`` tensor of inputs.
            outcomes: A ``k`` tensor of ``+1`` (worked) or ``-1`` (did not).
        """
        if X.dim() != 2 or X.shape[-1] != self.input_dim:
            raise ValueError(f"X must be k x {self.input_dim}, got {tuple(X.shape)}")
        outcomes = torch.as_tensor(outcomes, dtype=self.dtype_).reshape(-1)
        if outcomes.shape[0] != X.shape[0]:
            raise ValueError(f"need one outcome per row of X, got {outcomes.shape[0]}")
        if not bool(((outcomes == 1) | (outcomes == -1)).all()):
            raise ValueError(f"outcomes must be +1 or -1, got {outcomes.tolist()}")
        touched = []
        for x, y in zip(X.to(self.dtype_), outcomes, strict=True):
            k = self.key(x)
            group = self._groups.get(k)
            if group is None:
                group = self._groups[k] = _Group(len(self.continuous), self.dtype_)
                self._key_list.append(k)
                row = torch.cat([x[self.context], x[self.state_dim :]]).unsqueeze(0)
                self._key_rows = torch.cat([self._key_rows, row])
            group.S = torch.cat([group.S, x[self.continuous].unsqueeze(0)])
            group.y = torch.cat([group.y, y.reshape(1)])
            if k not in touched:
                touched.append(k)
        for k in touched:
            group = self._groups[k]
            n = group.y.shape[0]
            # Past fit_size outcomes a few more barely move a fit on fit_size of them.
            if n <= self.fit_size or n * 8 >= group.scored_n * 9:
                self._score(k, group)
        self._refit()

    def _fit_rows(self, n: int) -> Tensor | None:
        """The outcomes a group of ``n`` is scored on: ``fit_size`` evenly spaced (None: all)."""
        if n <= self.fit_size:
            return None
        return torch.linspace(0, n - 1, self.fit_size, dtype=torch.float64).round().long()

    def _score(self, key: tuple, group: _Group) -> None:
        """The group's log marginal likelihood at every grid point (``-inf`` above a cap)."""
        S, y = group.S, group.y
        group.scored_n = y.shape[0]
        rows = self._fit_rows(y.shape[0])
        if rows is not None:
            S, y = S[rows], y[rows]
        n = y.shape[0]
        sq = torch.cdist(S, S).square() if S.shape[-1] else torch.zeros(n, n, dtype=S.dtype)
        ells = torch.tensor(self.lengthscales, dtype=S.dtype)
        noises = torch.tensor(self.noises, dtype=S.dtype)
        # Every grid point at once: one batch of len(ells) * len(noises) factorisations.
        K = torch.exp(-0.5 * sq / ells.reshape(-1, 1, 1, 1).square())
        K = K + noises.reshape(1, -1, 1, 1) * torch.eye(n, dtype=S.dtype)
        L = torch.linalg.cholesky(K)
        alpha = torch.cholesky_solve(y.reshape(1, 1, n, 1).expand(*L.shape[:2], n, 1), L)
        mll = (
            -0.5 * (alpha.squeeze(-1) * y).sum(-1)
            - torch.log(torch.diagonal(L, dim1=-2, dim2=-1)).sum(-1)
            - 0.5 * n * _LOG_2PI
        )
        group.capped = bool(self.capped & set(key[1][: self.max_length]))
        if group.capped:
            mll[ells != self.capped_lengthscale] = -math.inf
            mll[:, noises != self.capped_noise] = -math.inf
        group.table = mll

    def _log_prior(self, median: float) -> Tensor:
        ells = torch.tensor(self.lengthscales, dtype=self.dtype_)
        return -0.5 * ((ells.log() - math.log(median)) / self.prior_width).square()

    def _refit(self) -> None:
        """Choose the shared prior median, then each group's lengthscale and noise.

        The median is fitted across the groups that are not capped (type-II MAP:
        the sum of each group's best posterior score, plus a prior on the median
        around ``lengthscale``), so that a sequence with one outcome carries as
        far as the task's other sequences do; each group then takes its own best
        grid point under that prior (ties: the shorter lengthscale, the smaller noise).
        """
        groups = [self._groups[k] for k in self._key_list]
        tables = torch.stack([g.table for g in groups])  # groups x lengthscales x noises
        free = torch.tensor([not g.capped for g in groups])
        ells = torch.tensor(self.lengthscales, dtype=self.dtype_).log()
        # priors[m, l]: the log prior of lengthscale l under median m.
        priors = -0.5 * ((ells.unsqueeze(1) - ells) / self.prior_width).square()
        median = self.lengthscale
        if bool(free.any()):
            best = tables[free].max(-1).values  # free groups x lengthscales
            total = (best.unsqueeze(0) + priors.unsqueeze(1)).max(-1).values.sum(-1)
            total = total + self._log_prior(self.lengthscale)
            median = self.lengthscales[_first_max(total)]
        self.median = median
        # With no group fitted freely the median is `lengthscale`, which a custom
        # grid need not hold.
        if median in self.lengthscales:
            prior = priors[self.lengthscales.index(median)]
        else:
            prior = self._log_prior(median)
        scores = (tables + prior.reshape(1, -1, 1)).flatten(1)
        for g, flat in zip(groups, _first_max(scores, dim=-1).tolist(), strict=True):
            i, j = divmod(flat, len(self.noises))
            ell, noise = self.lengthscales[i], self.noises[j]
            if g.fit is None or (g.fit.lengthscale, g.fit.noise, g.fit.n) != (
                ell,
                noise,
                g.y.shape[0],
            ):
                self._factor(g, ell, noise)

    def _factor(self, group: _Group, ell: float, noise: float) -> None:
        S, y = group.S, group.y
        fit = group.fit
        done = 0 if group.L is None else group.L.shape[0]
        if fit is not None and (fit.lengthscale, fit.noise) == (ell, noise) and 0 < done < len(y):
            # The same fit, more outcomes: [L 0; B^T C] with L B = K12, C C^T = K22 - B^T B.
            K12 = torch.exp(-0.5 * torch.cdist(S[:done], S[done:]).square() / ell**2)
            K22 = torch.exp(-0.5 * torch.cdist(S[done:], S[done:]).square() / ell**2)
            K22 = K22 + noise * torch.eye(len(y) - done, dtype=S.dtype)
            B = torch.linalg.solve_triangular(group.L, K12, upper=False)
            C = torch.linalg.cholesky(K22 - B.mT @ B)
            L = group.L.new_zeros(len(y), len(y))
            L[:done, :done] = group.L
            L[done:, :done] = B.mT
            L[done:, done:] = C
        else:
            K = torch.exp(-0.5 * torch.cdist(S, S).square() / ell**2)
            L = torch.linalg.cholesky(K + noise * torch.eye(y.shape[0], dtype=S.dtype))
        group.L = L
        group.alpha = torch.cholesky_solve(y.unsqueeze(-1), L).squeeze(-1)
        group.fit = OutcomeFit(ell, noise, int(y.shape[0]))

    # ------------------------------------------------------------ prediction
    def predict(self, X: Tensor) -> tuple[Tensor, Tensor]:
        """The posterior mean and variance of the outcome at ``X`` (``... x d``), each ``...``."""
        batch = X.shape[:-1]
        flat = X.reshape(-1, X.shape[-1]).to(self.dtype_)
        mean = torch.zeros(flat.shape[0], dtype=self.dtype_)
        var = torch.ones(flat.shape[0], dtype=self.dtype_)
        groups = self.group_index(flat)
        for g in torch.unique(groups[groups >= 0]).tolist():
            group = self._groups[self._key_list[g]]
            assert group.fit is not None
            ell = group.fit.lengthscale
            index = torch.nonzero(groups == g).reshape(-1)
            Sq = flat[index][:, self.continuous]
            Ks = torch.exp(-0.5 * torch.cdist(Sq, group.S).square() / ell**2)
            mean[index] = Ks @ group.alpha
            V = torch.linalg.solve_triangular(group.L, Ks.mT, upper=False)
            var[index] = (1.0 - V.square().sum(0)).clamp_min(0.0)
        return mean.reshape(batch), var.reshape(batch)

    def posterior(
        self,
        X: Tensor,
        output_indices: list[int] | None = None,
        observation_noise: bool | Tensor = False,
        posterior_transform: object = None,
        **kwargs: object,
    ) -> MixturePosterior:
        """The outcome's posterior at ``X`` (``batch x q x d``), ``batch x q x 1`` moments.

        The posterior of the outcome itself: each GP's noise is fitted per group
        and an untried row has none, so ``observation_noise`` is refused, as are
        ``output_indices`` other than ``[0]`` and a ``posterior_transform``.
        """
        if observation_noise is not False:
            raise UnsupportedError(
                "OutcomeModel.posterior gives the outcome without observation noise; "
                "pass observation_noise=False"
            )
        if posterior_transform is not None:
            raise UnsupportedError("OutcomeModel has one output; pass posterior_transform=None")
        if output_indices not in (None, [0]):
            raise UnsupportedError(
                f"OutcomeModel has one output; got output_indices={output_indices}"
            )
        if X.dim() < 2 or X.shape[-1] != self.input_dim:
            raise ValueError(f"X must be ... x q x {self.input_dim}, got {tuple(X.shape)}")
        mean, var = self.predict(X)
        return MixturePosterior(
            mean.unsqueeze(-1), var.unsqueeze(-1), torch.ones_like(mean).unsqueeze(-1)
        )

    def lower_bound(self, X: Tensor, confidence: float) -> Tensor:
        """``mu - confidence * sigma`` of the outcome at ``X`` (``... x d``), a ``...`` tensor."""
        mean, var = self.predict(X)
        return mean - confidence * var.sqrt()
