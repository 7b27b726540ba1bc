"""The primitive models' EM against a Baum-Welch written out here, and the models' guards.

The reference is the textbook forward-backward in log space with hmmlearn's
M-step for diagonal Gaussians (its covariance prior 0.01 over a weight of
one frame) and its stopping rule: stop after ``n_iter`` iterations or once
an iteration raised the log-likelihood by less than ``tol``. Data that take
13 iterations to converge tell its iteration count and tolerance apart.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest

pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

from ilrl.tasks.tabletop.library import (
    _COVAR_FLOOR,
    FEATURES,
    PrimitiveLibrary,
    _fit_model,
    _left_to_right_init,
)

F = len(FEATURES)


def _lse(a, axis):
    return np.logaddexp.reduce(a, axis=axis)


def _baum_welch(sequences, n_states, n_iter, tol):
    """Transitions, means, floored covariances and log-likelihoods of EM from the start values."""
    start, trans, means, covars = _left_to_right_init(sequences, n_states)
    with np.errstate(divide="ignore"):
        log_start = np.log(start)
    history = []
    for _ in range(n_iter):
        with np.errstate(divide="ignore"):
            log_trans = np.log(trans)
        post, obs, obs2 = np.zeros(n_states), np.zeros((n_states, F)), np.zeros((n_states, F))
        counts, total = np.zeros((n_states, n_states)), 0.0
        for x in sequences:
            T = len(x)
            squares = ((x[:, None, :] - means[None]) ** 2 / covars[None]).sum(2)
            log_b = -0.5 * (F * np.log(2 * np.pi) + np.log(covars).sum(1)[None] + squares)
            fwd, bwd = np.empty((T, n_states)), np.zeros((T, n_states))
            fwd[0] = log_start + log_b[0]
            for t in range(1, T):
                fwd[t] = _lse(fwd[t - 1][:, None] + log_trans, 0) + log_b[t]
            for t in range(T - 2, -1, -1):
                bwd[t] = _lse(log_trans + (log_b[t + 1] + bwd[t + 1])[None], 1)
            log_p = _lse(fwd[-1], 0)
            total += log_p
            gamma = np.exp(fwd + bwd - log_p)
            post, obs, obs2 = post + gamma.sum(0), obs + gamma.T @ x, obs2 + gamma.T @ x**2
            ahead = (log_b[1:] + bwd[1:])[:, None, :]
            counts += np.exp(fwd[:-1, :, None] + log_trans[None] + ahead - log_p).sum(0)
        trans = np.where(trans == 0, 0.0, counts)
        trans = trans / trans.sum(1, keepdims=True)
        means = obs / post[:, None]
        spread = obs2 - 2 * means * obs + means**2 * post[:, None]
        covars = (0.01 + spread) / post[:, None]
        history.append(total)
        if len(history) >= 2 and history[-1] - history[-2] < tol:
            break
    return trans, means, np.maximum(covars, _COVAR_FLOOR), history


@pytest.fixture(scope="module")
def overlapping():
    # Two blocks whose levels are half a standard deviation apart: EM creeps.
    rng = np.random.default_rng(1)
    return [
        np.concatenate([rng.normal(0.0, 1.0, (a, F)), rng.normal(0.5, 1.0, (b, F))])
        for a, b in rng.integers(10, 30, size=(6, 2))
    ]


@pytest.mark.parametrize(("n_iter", "iterations"), [(30, 13), (1, 1)])
def test_em_is_baum_welch_with_its_iterations_and_tolerance(overlapping, n_iter, iterations):
    trans, means, covars, history = _baum_welch(overlapping, 2, n_iter, tol=1e-3)
    assert len(history) == iterations
    if n_iter == 30:
        # Past hmmlearn's default 10 iterations, and stopped by a gain just under 1e-3
        # after gains between 1e-3 and 1e-2 (hmmlearn's default tolerance).
        gains = np.diff(history)
        assert 9e-4 < gains[-1] < 1e-3 and 1e-3 < gains[-3] < 1e-2
    model = _fit_model("push", [(x, 1.0, 0.1) for x in overlapping], 2, n_iter)
    np.testing.assert_allclose(model.transmat, trans, rtol=0, atol=1e-9)
    np.testing.assert_allclose(model.means, means, rtol=0, atol=1e-9)
    np.testing.assert_allclose(model.covars, covars, rtol=0, atol=1e-9)
    assert model.startprob.tolist() == [1.0, 0.0]


def test_training_is_quiet_even_with_hmmlearns_warnings_on(caplog):
    # The second state only ever emits a segment's last frame: no transition
    # out of it is observed, which hmmlearn warns about on every iteration.
    rng = np.random.default_rng(4)
    sequences = [
        np.concatenate([rng.normal(0.0, 0.1, (n, F)), np.full((1, F), 9.0)])
        for n in rng.integers(6, 12, size=5)
    ]
    base = logging.getLogger("hmmlearn.base")
    kept = base.level
    caplog.set_level(logging.WARNING, logger="hmmlearn")
    model = _fit_model("grasp", [(x, 1.0, 0.1) for x in sequences], 2, 5)
    assert [r for r in caplog.records if r.name.startswith("hmmlearn")] == []
    assert base.level == kept
    # The row EM could not estimate keeps its start value.
    assert model.transmat[1].tolist() == [0.0, 1.0]
    # Without the guard, hmmlearn says so.
    from hmmlearn.hmm import GaussianHMM

    start, trans, means, covars = _left_to_right_init(sequences, 2)
    plain = GaussianHMM(2, init_params="", params="tmc", n_iter=5)
    plain.startprob_, plain.transmat_, plain.means_, plain.covars_ = start, trans, means, covars
    plain.fit(np.concatenate(sequences), lengths=[len(x) for x in sequences])
    assert any("have zero sum" in r.getMessage() for r in caplog.records)


def test_a_models_hmmlearn_model_holds_its_parameters_through_a_fit(library):
    model = library.models["displace"]
    hmm = model.hmm()
    x = np.random.default_rng(0).normal(0.5, 0.3, (60, F))
    before = hmm.score(x)
    hmm.fit(x)  # nothing to initialise, nothing to re-estimate
    np.testing.assert_array_equal(hmm.startprob_, model.startprob)
    np.testing.assert_array_equal(hmm.transmat_, model.transmat)
    np.testing.assert_array_equal(hmm.means_, model.means)
    np.testing.assert_array_equal(np.diagonal(hmm.covars_, axis1=1, axis2=2), model.covars)
    assert hmm.score(x) == before


def test_a_library_needs_a_model_and_a_positive_reference_sigma(library):
    with pytest.raises(ValueError) as info:
        PrimitiveLibrary({})
    assert str(info.value) == "a PrimitiveLibrary needs at least one primitive model"
    for sigma in (0.0, -0.01, float("nan")):
        with pytest.raises(ValueError) as info:
            PrimitiveLibrary(library.models, reference_sigma=sigma)
        assert str(info.value) == f"reference_sigma must be positive, got {sigma!r}"
    assert PrimitiveLibrary(library.models, reference_sigma=1e-6).reference_sigma == 1e-6
