"""MixtureQModel's settings, each against what it promises (closed forms, the docs).

The value model's settings (lengthscales, decay, max_order, the prior, the
weights, the success threshold) are checked here one by one: each component
against the one-point GP posterior in closed form, with the string kernel by
brute-force enumeration (``tests/kernels/reference.py``); the refusals by what
their messages name; ``fit`` against the exact marginal likelihood it is to
maximise.
"""

from __future__ import annotations

import math
import warnings

import pytest
import torch
from botorch.exceptions.errors import UnsupportedError

from ilrl.actions import ActionSpace
from ilrl.models import MixtureQModel
from kernels.reference import brute_kernel  # tests/kernels: the brute-force reference

SPACE = ActionSpace(["grasp", "push", "lift"], ["a", "b", "c"], max_length=4)
STATE_DIM = 2
L = SPACE.max_length
SEQ_A = SPACE.parse("grasp:a push:b")
SEQ_B = SPACE.parse("grasp:a lift:c push:b")
SEQ_A_REVERSED = SPACE.parse("push:b grasp:a")


def inputs(states, seqs, dtype=torch.float64, space=SPACE):
    S = torch.as_tensor(states, dtype=dtype).reshape(-1, STATE_DIM)
    return torch.cat([S, space.encode(seqs, dtype=dtype)], -1)


def model_of(X, Y, **kw):
    kw.setdefault("state_dim", STATE_DIM)
    kw.setdefault("max_length", L)
    return MixtureQModel(X, Y, **kw)


def split_kernel(x, y, decay, max_order=None):
    """The split string kernel between two encoded rows, by enumeration."""
    xa, ya = x[STATE_DIM:], y[STATE_DIM:]
    prim = brute_kernel(xa[:L].tolist(), ya[:L].tolist(), decay, max_order, True)
    ref = brute_kernel(xa[L:].tolist(), ya[L:].tolist(), decay, max_order, True)
    return prim * ref


def one_point_posterior(x, y, q, *, lengthscale, decay, prior_mean, prior_variance, noise):
    """The GP posterior at ``q`` given one observation ``(x, y)``, in closed form."""
    d2 = float(((q[:STATE_DIM] - x[:STATE_DIM]) ** 2).sum())
    k = prior_variance * math.exp(-d2 / (2 * lengthscale**2)) * split_kernel(q, x, decay)
    gain = k / (prior_variance + noise)
    return prior_mean + gain * (y - prior_mean), prior_variance - gain * k


# ------------------------------------------------------------ the components
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_each_component_is_its_one_point_closed_form(dtype):
    """One success and one failure: each GP is the textbook posterior of its point."""
    settings = dict(prior_mean=0.1, prior_variance=0.7, noise=1e-3)
    X = inputs([[0.30, 0.40], [0.60, 0.50]], [SEQ_A, SEQ_B], dtype)
    Y = torch.tensor([[0.8], [-1.0]], dtype=dtype)
    model = model_of(X, Y, success_lengthscale=0.3, failure_lengthscale=0.07, decay=0.3, **settings)
    Q = inputs([[0.35, 0.42], [0.62, 0.48], [0.5, 0.5]], [SEQ_B, SEQ_A, SEQ_A], dtype)
    with torch.no_grad():
        means, variances, _ = model.components(Q)
    # Not 1e-12 in float64: the kernels are built in the default dtype (float32) and
    # then converted, so a lengthscale of 0.3 is 0.3 to float32's precision.
    tol = 1e-7 if dtype == torch.float64 else 1e-5
    for c, (lengthscale, row) in enumerate([(0.3, 0), (0.07, 1)]):
        for i in range(Q.shape[0]):
            mu, var = one_point_posterior(
                X[row].double(),
                float(Y[row]),
                Q[i].double(),
                lengthscale=lengthscale,
                decay=0.3,
                **settings,
            )
            assert float(means[i, c]) == pytest.approx(mu, abs=tol)
            assert float(variances[i, c]) == pytest.approx(var, abs=tol)


def test_max_order_reaches_the_string_kernels():
    """With max_order=1 only the multiset of steps counts: a reversed sequence is the same."""
    X = inputs([[0.3, 0.4]], [SEQ_A])
    Y = torch.tensor([[0.8]], dtype=torch.float64)
    Q = inputs([[0.3, 0.4], [0.3, 0.4]], [SEQ_A, SEQ_A_REVERSED])
    first_order = model_of(X, Y, max_order=1).posterior(Q)
    assert torch.allclose(first_order.mean[0], first_order.mean[1], atol=1e-12)
    assert torch.allclose(first_order.variance[0], first_order.variance[1], atol=1e-12)
    all_orders = model_of(X, Y).posterior(Q)  # order 2 tells the two apart
    assert float(all_orders.mean[0] - all_orders.mean[1]) > 0.05


def test_defaults_far_from_data_are_the_documented_prior():
    """Defaults: prior N(0, 1), equal prior weights 0.5 / 0.5."""
    X = inputs([[0.3, 0.4], [0.6, 0.5]], [SEQ_A, SEQ_B])
    Y = torch.tensor([[0.8], [-1.0]], dtype=torch.float64)
    post = model_of(X, Y).posterior(inputs([[9.0, 9.0]], [SEQ_A]))
    assert float(post.mean) == pytest.approx(0.0, abs=1e-12)
    # 1.0 to float32's precision: the kernels are built in float32, then converted.
    assert float(post.variance) == pytest.approx(1.0, abs=1e-7)
    # Far from all data neither component is informed: the weights are the prior's.
    assert torch.allclose(post.weights, torch.tensor([0.5, 0.5], dtype=torch.float64))
    skewed = model_of(X, Y, success_weight=0.2, failure_weight=0.6)
    far = skewed.posterior(inputs([[9.0, 9.0]], [SEQ_A]))
    assert torch.allclose(far.weights, torch.tensor([0.25, 0.75], dtype=torch.float64))


def test_a_reward_at_the_threshold_is_a_failure():
    """Rewards ``> success_threshold`` go to the success GP, the rest (``<=``) to the failure GP."""
    X = inputs([[0.3, 0.4], [0.6, 0.5], [0.1, 0.1]], [SEQ_A, SEQ_B, SEQ_A])
    Y = torch.tensor([[0.0], [0.5], [0.2]], dtype=torch.float64)
    model = model_of(X[:2], Y[:2])
    assert (model.success_gp.num_train, model.failure_gp.num_train) == (1, 1)
    assert float(model.failure_gp.train_Y[0]) == 0.0
    model.add_observations(X[2:], torch.tensor([[0.5]], dtype=torch.float64))
    model.add_observations(X[2:], torch.tensor([[0.5 - 1e-12]], dtype=torch.float64))
    raised = model_of(X[:2], Y[:2], success_threshold=0.5)
    assert (raised.success_gp.num_train, raised.failure_gp.num_train) == (0, 2)
    raised.add_observations(X[2:], torch.tensor([[0.5]], dtype=torch.float64))
    assert (raised.success_gp.num_train, raised.failure_gp.num_train) == (0, 3)


def test_added_observations_are_the_models_training_data():
    """BoTorch reads ``train_inputs`` and ``train_targets``: they follow every addition."""
    X = inputs([[0.3, 0.4], [0.6, 0.5], [0.1, 0.1]], [SEQ_A, SEQ_B, SEQ_A])
    Y = torch.tensor([[0.8], [-1.0], [0.3]], dtype=torch.float64)
    model = model_of(X[:1], Y[:1])
    model.add_observations(X[1:], Y[1:])
    assert torch.equal(model.train_inputs[0], X)
    assert torch.equal(model.train_targets, Y.squeeze(-1))
    new = model_of(X[:2], Y[:2]).condition_on_observations(X[2:], Y[2:])
    assert torch.equal(new.train_inputs[0], X) and torch.equal(new.train_targets, Y[:, 0])


def test_one_step_sequences_are_a_valid_space():
    """``max_length=1`` (one primitive at a time) is a valid action space."""
    space = ActionSpace(["grasp", "push"], ["a", "b"], max_length=1)
    one = [space.parse("grasp:a"), space.parse("push:b")]
    X = inputs([[0.3, 0.4], [0.6, 0.5]], one, space=space)
    Y = torch.tensor([[0.8], [-1.0]], dtype=torch.float64)
    model = model_of(X, Y, max_length=1)
    post = model.posterior(X)
    assert torch.allclose(post.mean.squeeze(-1), Y.squeeze(-1), atol=0.01)


# ---------------------------------------------------------------- refusals
POSITIVE = [
    "success_lengthscale",
    "failure_lengthscale",
    "prior_variance",
    "noise",
    "success_weight",
    "failure_weight",
]


@pytest.mark.parametrize("value", [0.0, -0.5])
@pytest.mark.parametrize("name", POSITIVE)
def test_settings_that_must_be_positive_are_refused_by_name(name, value):
    X = inputs([[0.3, 0.4]], [SEQ_A])
    Y = torch.tensor([[0.8]], dtype=torch.float64)
    with pytest.raises(ValueError, match="must be positive") as info:
        model_of(X, Y, **{name: value})
    assert name in str(info.value) and str(value) in str(info.value)


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_a_non_finite_failure_weight_is_refused_by_name(value):
    X = inputs([[0.3, 0.4]], [SEQ_A])
    with pytest.raises(ValueError, match="failure_weight must be finite"):
        model_of(X, torch.tensor([[0.8]], dtype=torch.float64), failure_weight=value)


def test_negative_sizes_are_refused_by_name():
    X = inputs([[0.3, 0.4]], [SEQ_A])
    Y = torch.tensor([[0.8]], dtype=torch.float64)
    with pytest.raises(ValueError, match="state_dim") as info:
        model_of(X, Y, state_dim=-1)
    assert "-1" in str(info.value)
    with pytest.raises(ValueError, match="max_length") as info:
        model_of(X, Y, max_length=0)


def test_bad_training_data_is_refused_naming_what_is_wrong():
    X = inputs([[0.3, 0.4], [0.6, 0.5]], [SEQ_A, SEQ_B])
    Y = torch.tensor([[0.8], [-1.0]], dtype=torch.float64)
    with pytest.raises(TypeError, match="train_Y must be torch tensors"):
        model_of(X, Y.tolist())
    with pytest.raises(TypeError, match="train_X and train_Y must be torch tensors"):
        model_of(X.tolist(), Y)
    with pytest.raises(TypeError, match="train_X must be a floating tensor"):
        model_of(X.long(), Y)
    with pytest.raises(ValueError) as info:
        model_of(X[:, :-1], Y)
    # The message says which width is expected and why: 2 + 2 * 4 = 10 columns.
    for part in ("train_X must be n x 10", "state_dim=2", "2 * max_length=8", "(2, 9)"):
        assert part in str(info.value)
    with pytest.raises(ValueError) as info:
        model_of(X, torch.cat([Y, Y]))
    for part in ("train_Y must be 2 x 1", "(4, 1)"):
        assert part in str(info.value)
    with pytest.raises(ValueError, match="train_Y must be finite"):
        model_of(X, torch.full_like(Y, float("inf")))


def test_condition_on_observations_names_the_options_it_refuses():
    X = inputs([[0.3, 0.4]], [SEQ_A])
    Y = torch.tensor([[0.8]], dtype=torch.float64)
    with pytest.raises(UnsupportedError, match="noise"):
        model_of(X, Y).condition_on_observations(X, Y, noise=torch.ones(1, 1))


def test_observation_noise_of_a_batch():
    """A ``batch x q x 1`` observation noise adds to every component at each point."""
    X = inputs([[0.3, 0.4], [0.6, 0.5]], [SEQ_A, SEQ_B])
    Y = torch.tensor([[0.8], [-1.0]], dtype=torch.float64)
    model = model_of(X, Y)
    Q = inputs([[0.3, 0.4], [0.5, 0.5], [0.6, 0.5], [0.1, 0.9]], [SEQ_A, SEQ_B] * 2)
    Q = Q.reshape(2, 2, -1)
    noise = torch.tensor([0.01, 0.02, 0.03, 0.04], dtype=torch.float64).reshape(2, 2, 1)
    plain, noisy = model.posterior(Q), model.posterior(Q, observation_noise=noise)
    assert torch.allclose(noisy.variance, plain.variance + noise, atol=1e-12)


# ----------------------------------------------------------------------- fit
def _log_marginal_likelihood(gp) -> torch.Tensor:
    """``log N(y | m, K + noise I)`` of one component, in closed form."""
    X, y = gp.train_X, gp.train_Y
    K = gp.covar_module(X).to_dense() + gp.noise * torch.eye(X.shape[0], dtype=X.dtype)
    r = (y - gp.mean).unsqueeze(-1)
    return -0.5 * (r.mT @ torch.linalg.solve(K, r)).squeeze() - 0.5 * torch.logdet(K)


def _fitting_data(n_success: int, n_failure: int):
    g = torch.Generator().manual_seed(3)
    S = torch.rand(n_success + n_failure, 2, generator=g, dtype=torch.float64)
    seqs = [SEQ_A, SEQ_B] * (n_success + n_failure)
    X = inputs(S, seqs[: n_success + n_failure])
    Y = torch.cat(
        [
            0.3 + 0.4 * torch.sin(4 * S[:n_success, :1]).abs(),
            -0.5 - 0.4 * torch.cos(3 * S[n_success:, :1]).abs(),
        ]
    )
    return X, Y


@pytest.mark.parametrize(("n_success", "n_failure"), [(12, 10), (1, 12), (2, 1)])
def test_fit_maximises_the_exact_marginal_likelihood(n_success, n_failure):
    """Each component with two or more experiences sits at a stationary point of
    its own exact marginal likelihood at fixed noise, prior mean and prior variance;
    a component with fewer keeps its settings."""
    X, Y = _fitting_data(n_success, n_failure)
    fixed = model_of(X, Y)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # BoTorch's optimisation warnings, if any
        fitted = model_of(X, Y, fit=True)
    for before, gp in zip(
        (fixed.success_gp, fixed.failure_gp), (fitted.success_gp, fitted.failure_gp), strict=True
    ):
        kernel = gp.covar_module.base_kernel
        # The prior variance is a shared modelling choice: fitting leaves it.
        assert float(gp.covar_module.outputscale) == pytest.approx(1.0, abs=1e-7)
        params = [kernel.raw_lengthscale, kernel.sequence_kernel.primitive_kernel.raw_decay]
        moved = [not torch.allclose(a, b) for a, b in zip(
            params,
            [before.covar_module.base_kernel.raw_lengthscale,
             before.covar_module.base_kernel.sequence_kernel.primitive_kernel.raw_decay],
            strict=True,
        )]  # fmt: skip
        if gp.num_train < 2:
            assert not any(moved)
            continue
        assert any(moved)
        grads = torch.autograd.grad(_log_marginal_likelihood(gp), params)
        for grad in grads:
            assert float(grad.abs().max()) < 1e-2
