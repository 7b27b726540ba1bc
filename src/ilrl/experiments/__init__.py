"""Experiments of the installed tasks: configurations, running them, their summaries and figures.

See :mod:`ilrl.experiments.config` for the ``--config`` TOML format,
:mod:`ilrl.experiments.run` for ``ilrl run``, :mod:`ilrl.experiments.summary`
for ``summary.json``, :mod:`ilrl.experiments.figures` for the figures and
:mod:`ilrl.experiments.policy_map` for ``ilrl policy-map`` (Fig. 3).
"""

from __future__ import annotations

from ilrl.experiments.config import (
    ConfigError,
    ExperimentConfig,
    LearnerConfig,
    default_config,
    load_config,
)
from ilrl.experiments.run import RunError, RunResult, run_experiment
from ilrl.experiments.summary import summarize

__all__ = [
    "ConfigError",
    "ExperimentConfig",
    "LearnerConfig",
    "RunError",
    "RunResult",
    "default_config",
    "load_config",
    "run_experiment",
    "summarize",
]
