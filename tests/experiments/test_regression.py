"""Pinned short runs: a change that makes the learner worse on these fails CI.

The numbers are what the current defaults achieve on fixed seeds (measured,
not hoped for); tighten them as the learner improves, never loosen them
without saying why in the commit.
"""

from __future__ import annotations

import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

from ilrl.experiments import run_experiment


@pytest.mark.slow
@pytest.mark.parametrize(
    "experiment, episodes, seed, max_demonstrations, max_requests",
    # Measured with the recommended defaults (the evidence part; demonstrations/requests):
    # 1/2, 4/8, 5/11 and 5/8; the bounds allow one request more. (With the safe set
    # and broad reach they were 1/10, 4/10, 6/15 and 5/12.)
    [
        ("single-box", 20, 0, 1, 3),
        ("stack", 30, 0, 4, 9),
        ("stack", 60, 1, 5, 12),
        ("stack", 60, 4, 5, 9),
    ],
)
def test_short_runs_stay_safe_and_cheap(
    tmp_path, experiment, episodes, seed, max_demonstrations, max_requests
):
    out = tmp_path / experiment
    result = run_experiment(experiment, out, seed=seed, episodes=episodes, figures=False)
    s = result.summary
    assert s["episodes"] == episodes
    assert s["collisions"] == 0
    assert s["failures"] == 0
    assert s["demonstrations"] <= max_demonstrations
    assert s["teacher_requests"] <= max_requests
    assert s["mean_reward"] > 0.7
