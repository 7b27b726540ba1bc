"""Approximations of the success GP on a budget, measured against the exact GP.

Past some size an exact GP costs too much per episode (``n^2`` per state to
build ``M``, ``n^2`` per update, ``N U^2`` for ``N`` variances over ``U``
distinct sequences). A model on a budget of ``B`` experiences bounds all of
them. This script measures how far three such models are from the exact
success GP of the decision benchmark's workload at the same ``n``: the
posterior mean and standard deviation at the search's candidates (the
neighbourhood of the benchmark's long sequence) at several states.

- ``window``: an exact GP on the last ``B`` experiences.
- ``per-sequence``: an exact GP on the last ``c`` experiences of each
  distinct sequence, ``c`` the largest that keeps at most ``B``.
- ``sparse online``: Csato and Opper's sparse online GP (Neural Computation
  14, 2002) on a basis of at most ``B`` experiences. Every experience
  updates the posterior; one that the basis already spans (relative novelty
  below ``--tolerance``) changes only the weights, and past ``B`` the basis
  point whose removal changes the posterior least (the score
  ``alpha_j^2 / (Q_jj + C_jj)``) is projected out. With ``B >= n`` it is the
  exact GP.

    python benchmarks/approximations.py --n 5000 --budgets 2000 3000
"""

from __future__ import annotations

import argparse
import collections
import statistics
import sys
import time
from pathlib import Path

import torch
from torch import Tensor

sys.path.insert(0, str(Path(__file__).resolve().parent))
import decision as D
from ilrl.acquisition.neighborhood import neighborhood_inputs
from ilrl.models import MixtureQModel
from ilrl.models.gp import ExactGPComponent


class SparseOnlineGP:
    """Csato and Opper's sparse online GP regression, dense, with a basis budget.

    The posterior is ``mean(x) = m + k(x, Z) alpha`` and ``cov(x, x') =
    k(x, x') + k(x, Z) C k(Z, x')`` over the basis ``Z``; ``Q = K(Z, Z)^{-1}``.
    """

    def __init__(self, gp: ExactGPComponent, budget: int, tolerance: float) -> None:
        self.kernel, self.budget, self.tolerance = gp.cross_covariance, budget, tolerance
        self.mean, self.noise = float(gp.mean), float(gp.noise)
        X = gp.train_X
        self.prior = float(gp.covar_module(X[:1], diag=True).detach()[0])
        cap = budget + 1
        self.Z = X.new_zeros(cap, X.shape[1])
        self.alpha = X.new_zeros(cap)
        self.C = X.new_zeros(cap, cap)
        self.Q = X.new_zeros(cap, cap)
        self.m = 0
        self.weight_only = self.removed = 0

    def add(self, x: Tensor, y: float) -> None:
        m = self.m
        k = self.kernel(x, self.Z[:m])[0] if m else x.new_zeros(0)
        C, Q, alpha = self.C[:m, :m], self.Q[:m, :m], self.alpha[:m]
        Ck = C @ k
        variance = self.prior + k @ Ck
        q = (y - self.mean - k @ alpha) / (variance + self.noise)
        r = -1.0 / (variance + self.noise)
        e = Q @ k
        gamma = self.prior - k @ e
        if gamma < self.tolerance * self.prior:
            s = Ck + e
            alpha += q * s
            C += r * torch.outer(s, s)
            self.weight_only += 1
            return
        s = torch.cat([Ck, k.new_ones(1)])
        self.Z[m] = x[0]
        self.alpha[: m + 1] += q * s
        self.C[: m + 1, : m + 1] += r * torch.outer(s, s)
        e1 = torch.cat([e, -k.new_ones(1)])
        self.Q[: m + 1, : m + 1] += torch.outer(e1, e1) / gamma
        self.m = m + 1
        if self.m > self.budget:
            self._remove_least_informative()

    def _remove_least_informative(self) -> None:
        m = self.m
        C, Q, alpha = self.C[:m, :m], self.Q[:m, :m], self.alpha[:m]
        j = int((alpha.square() / (Q.diagonal() + C.diagonal())).argmin())
        last = m - 1
        # Move j to the end, then project its basis function onto the others.
        for buf in (self.C, self.Q):
            buf[[j, last], :m] = buf[[last, j], :m]
            buf[:m, [j, last]] = buf[:m, [last, j]]
        self.alpha[[j, last]] = self.alpha[[last, j]]
        self.Z[[j, last]] = self.Z[[last, j]]
        a, c, qs = float(alpha[last]), float(C[last, last]), float(Q[last, last])
        Cs, Qs = C[:last, last].clone(), Q[:last, last].clone()
        alpha[:last] -= a * Qs / qs
        C[:last, :last] += c * torch.outer(Qs, Qs) / qs**2
        C[:last, :last] -= (torch.outer(Qs, Cs) + torch.outer(Cs, Qs)) / qs
        Q[:last, :last] -= torch.outer(Qs, Qs) / qs
        for buf in (self.C, self.Q):
            buf[last, :m] = 0.0
            buf[:m, last] = 0.0
        self.alpha[last] = 0.0
        self.m = last
        self.removed += 1

    def predict(self, X: Tensor) -> tuple[Tensor, Tensor]:
        m = self.m
        K = self.kernel(X, self.Z[:m])
        mean = self.mean + K @ self.alpha[:m]
        variance = self.prior + ((K @ self.C[:m, :m]) * K).sum(-1)
        return mean, variance


def last_per_group(keys: list, cap: int) -> list[int]:
    seen: collections.Counter = collections.Counter()
    keep = []
    for i in range(len(keys) - 1, -1, -1):
        if seen[keys[i]] < cap:
            seen[keys[i]] += 1
            keep.append(i)
    return sorted(keep)


def per_sequence(X: Tensor, budget: int) -> list[int]:
    keys = [tuple(row.tolist()) for row in X[:, D.STATE_DIM :]]
    low, high = 1, len(keys)
    while low < high:
        cap = (low + high + 1) // 2
        if len(last_per_group(keys, cap)) <= budget:
            low = cap
        else:
            high = cap - 1
    return last_per_group(keys, low)


def component(X: Tensor, Y: Tensor) -> ExactGPComponent:
    kw = dict(state_dim=D.STATE_DIM, max_length=12, weighting="precision")
    return MixtureQModel(X, Y.reshape(-1, 1), **kw).success_gp


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=5000, help="experiences (both outcomes)")
    parser.add_argument(
        "--budgets", type=int, nargs="+", default=[2500], help="experiences each model keeps"
    )
    parser.add_argument("--states", type=int, default=6, help="states whose candidates count")
    parser.add_argument(
        "--tolerance", type=float, default=1e-6, help="the relative novelty of a basis point"
    )
    args = parser.parse_args()
    torch.set_num_threads(2)
    space = D.action_space(max_length=12)
    X, Y = D.experiences(space, args.n)
    exact = component(X, Y)
    Xs, Ys = exact.train_X, exact.train_Y
    long_seq = D.long_sequence()
    states = [
        torch.rand(D.STATE_DIM, dtype=torch.float64, generator=torch.Generator().manual_seed(r))
        for r in range(args.states)
    ]
    queries = [neighborhood_inputs(space, s, long_seq).reshape(-1, Xs.shape[1]) for s in states]
    reference = [exact.predict(q)[:2] for q in queries]

    def report(name: str, predictions: list[tuple[Tensor, Tensor]], extra: str = "") -> None:
        mean_err = torch.cat(
            [(p[0] - r[0]).abs() for p, r in zip(predictions, reference, strict=True)]
        )
        sd_err = torch.cat(
            [
                (p[1].clamp_min(0).sqrt() - r[1].clamp_min(0).sqrt()).abs()
                for p, r in zip(predictions, reference, strict=True)
            ]
        )
        print(
            f"{name}: mean error {mean_err.mean():.2e} (p99 {mean_err.quantile(0.99):.2e}, "
            f"max {mean_err.max():.2e}); sd error {sd_err.mean():.2e} "
            f"(p99 {sd_err.quantile(0.99):.2e}, max {sd_err.max():.2e}){extra}"
        )

    sd = torch.cat([r[1] for r in reference]).clamp_min(0).sqrt()
    print(
        f"n={args.n}: the success GP holds {Xs.shape[0]} experiences of "
        f"{len(set(map(tuple, Xs[:, D.STATE_DIM :].tolist())))} sequences; "
        f"{sum(q.shape[0] for q in queries)} candidates at {args.states} states, exact sd "
        f"median {sd.median():.3f}"
    )
    for budget in args.budgets:
        B = min(budget, Xs.shape[0])
        subsets = {
            "window": list(range(Xs.shape[0] - B, Xs.shape[0])),
            "per-sequence": per_sequence(Xs, B),
        }
        for name, keep in subsets.items():
            index = torch.tensor(keep)
            model = component(Xs[index], Ys[index])
            predictions = [model.predict(q)[:2] for q in queries]
            report(f"budget {B}, {name} ({len(keep)} kept)", predictions)
        sparse = SparseOnlineGP(exact, B, args.tolerance)
        times = []
        for i in range(Xs.shape[0]):
            t0 = time.perf_counter()
            sparse.add(Xs[i : i + 1], float(Ys[i]))
            times.append(time.perf_counter() - t0)
        report(
            f"budget {B}, sparse online ({sparse.m} in the basis)",
            [sparse.predict(q) for q in queries],
            f"; {sparse.weight_only} weight-only updates, {sparse.removed} removals, "
            f"update median {statistics.median(times[-200:]) * 1e3:.1f} ms",
        )


if __name__ == "__main__":
    main()
