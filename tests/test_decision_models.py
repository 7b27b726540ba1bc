"""Eq. (4) on models without the mixture's pruning hooks, and the pruned argmin's chunks.

``decide`` takes any BoTorch model; only :class:`~ilrl.models.MixtureQModel`
offers the bound that lets it score few positives. The references here are
brute force: every positive scored from the model's own posterior.
"""

from __future__ import annotations

import pytest
import torch
from botorch.models import SingleTaskGP
from botorch.models.model import Model

from _numerics import EPS64, mean_rounding
from ilrl.actions import ActionSpace
from ilrl.decision import _best_score, decide
from ilrl.models import MixtureQModel

SPACE = ActionSpace(["grasp", "push", "lift"], ["a", "b", "c"], max_length=4)
SEQS = [SPACE.parse(t) for t in ("grasp:a lift:b", "grasp:a push:b", "grasp:b lift:c", "push:a")]


def experience(seed: int, n: int) -> tuple[torch.Tensor, torch.Tensor, torch.Generator]:
    g = torch.Generator().manual_seed(seed)
    S = torch.rand(n, 2, generator=g, dtype=torch.float64)
    A = SPACE.encode([SEQS[i] for i in torch.randint(len(SEQS), (n,), generator=g)])
    Y = 0.2 + 0.8 * torch.rand(n, 1, generator=g, dtype=torch.float64)
    return torch.cat([S, A.to(torch.float64)], -1), Y, g


def brute_force(model: Model, positives, state, *, alpha, q_max, weights=None):
    """Every positive's score ``alpha (q_max - mu) + ||w (s_i - s)||``."""
    with torch.no_grad():
        mu = model.posterior(positives.unsqueeze(-2)).mean.reshape(-1)
    w = torch.ones(2, dtype=torch.float64) if weights is None else weights
    distance = torch.linalg.vector_norm((positives[:, :2] - state) * w, dim=-1)
    return alpha * (q_max - mu) + distance


class SuccessGPOnly(Model):
    """A value model that names its success GP but offers no bound on its means."""

    num_outputs = 1

    def __init__(self, inner: MixtureQModel) -> None:
        super().__init__()
        self.inner = inner
        self.success_gp = inner.success_gp

    def posterior(self, X, *args, **kwargs):
        return self.inner.posterior(X, *args, **kwargs)


# The action codes are small integers, not unit-cube features; the GP needs no scaling here.
@pytest.mark.filterwarnings("ignore::botorch.exceptions.warnings.InputDataWarning")
@pytest.mark.parametrize("seed", [0, 1])
def test_any_botorch_model_is_scored_in_full(seed):
    """A plain GP has neither hook: every positive is scored, with the given q_max."""
    X, Y, g = experience(seed, 30)
    gp = SingleTaskGP(X, Y)
    for _ in range(3):
        state = torch.rand(2, generator=g, dtype=torch.float64)
        reference = brute_force(gp, X, state, alpha=0.5, q_max=2.0)
        d = decide(gp, SPACE, state, X, theta=1e9, alpha=0.5, q_max=2.0)
        assert d.example_index == int(reference.argmin())
        # decide scores every positive by one posterior call, as brute force does: the
        # same order, so the few ulps allowed are those of the distance's arithmetic.
        assert d.score == pytest.approx(float(reference.min()), abs=1e-12)
        # q_max moves every score by alpha * (its change): 0.5 * (2 - 1).
        d1 = decide(gp, SPACE, state, X, theta=1e9, alpha=0.5, q_max=1.0)
        assert d.score - d1.score == pytest.approx(0.5, abs=1e-10)


def test_a_model_with_a_success_gp_but_no_bound_is_scored_in_full():
    X, Y, g = experience(2, 40)
    model = SuccessGPOnly(MixtureQModel(X, Y, state_dim=2, max_length=SPACE.max_length))
    positives = model.success_gp.train_X  # the GP's own inputs, as the learner passes them
    state = torch.rand(2, generator=g, dtype=torch.float64)
    reference = brute_force(model, positives, state, alpha=0.25, q_max=1.0)
    d = decide(model, SPACE, state, positives, theta=1e9, alpha=0.25)
    assert d.example_index == int(reference.argmin())
    assert d.score == pytest.approx(float(reference.min()), abs=1e-10)


@pytest.mark.parametrize("chunk", [1, 2, 3, 7])
def test_the_pruned_argmin_is_exact_for_any_chunk(chunk, torch_threads):
    """Chunks of any size, down to one positive, stop only when none can win."""
    X, Y, g = experience(3, 50)
    model = MixtureQModel(X, Y, state_dim=2, max_length=SPACE.max_length)
    positives = model.success_gp.train_X
    # The chunks' means are summed in another order than brute force's batch.
    tol = 0.5 * mean_rounding(model) + 8 * EPS64
    weights = torch.tensor([2.0, 0.5], dtype=torch.float64)
    for _ in range(4):
        state = torch.rand(2, generator=g, dtype=torch.float64)
        reference = brute_force(model, positives, state, alpha=0.5, q_max=1.5, weights=weights)
        index, score = _best_score(
            model,
            positives,
            state,
            state_dim=2,
            alpha=0.5,
            q_max=1.5,
            state_weights=weights,
            chunk=chunk,
        )
        assert index == int(reference.argmin())
        assert score == pytest.approx(float(reference.min()), abs=tol)
