"""Models over (state, action sequence) pairs: the value mixture and the outcome model."""

from __future__ import annotations

from ilrl.models.gp import ExactGPComponent
from ilrl.models.mixture import MixturePosterior, MixtureQModel
from ilrl.models.outcome import OutcomeFit, OutcomeModel

__all__ = ["ExactGPComponent", "MixturePosterior", "MixtureQModel", "OutcomeFit", "OutcomeModel"]
