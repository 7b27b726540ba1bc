"""MixtureQModel.fit passes its options on to BoTorch's ``fit_gpytorch_mll``."""

from __future__ import annotations

import warnings

import pytest
import torch

from ilrl.actions import ActionSpace
from ilrl.models import MixtureQModel

SPACE = ActionSpace(["grasp", "push", "lift"], ["a", "b", "c"], max_length=4)


def test_a_one_step_fit_stops_short_of_the_full_fit():
    g = torch.Generator().manual_seed(3)
    S = torch.rand(12, 2, generator=g, dtype=torch.float64)
    seqs = [SPACE.parse("grasp:a push:b"), SPACE.parse("grasp:a lift:c push:b")] * 6
    X = torch.cat([S, SPACE.encode(seqs)], -1)
    Y = 0.3 + 0.4 * torch.sin(4 * S[:, :1]).abs()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # BoTorch warns that one step did not converge
        model = MixtureQModel(X, Y, state_dim=2, max_length=SPACE.max_length, fit=True)
        kernel = model.success_gp.covar_module.base_kernel
        full = float(kernel.lengthscale)
        kernel.lengthscale = 0.25
        model.fit(optimizer_kwargs={"options": {"maxiter": 1}})
        one_step = float(kernel.lengthscale)
        kernel.lengthscale = 0.25
        model.fit()
    assert float(kernel.lengthscale) == pytest.approx(full, rel=1e-6)  # refit: the same optimum
    assert abs(one_step - 0.25) > 1e-3 and abs(one_step - full) > 0.01
