"""Pinned short runs: a change that makes the learner worse on these fails CI.

The numbers are what the current defaults achieve on fixed seeds (measured,
not hoped for); tighten them as the learner improves, never loosen them
without saying why in the commit.
"""

from __future__ import annotations

import pytest

pytest.importorskip("pybullet")
pytest.importorskip("hmmlearn")

from ilrl.experiments import run_experiment


@pytest.mark.slow
@pytest.mark.parametrize(
    "experiment, episodes, seed, max_demonstrations, max_requests",
    # Measured with the tuned defaults (demonstrations/requests): 1/14, 4/28, 6/32 and
    # 5/21. Seed 4 is one where broad reach sets in early (its first push is
    # rejected in episode 9); without it seed 1 asked 43 times in 60 episodes.
    [
        ("single-box", 20, 0, 1, 16),
        ("stack", 30, 0, 4, 29),
        ("stack", 60, 1, 6, 34),
        ("stack", 60, 4, 5, 23),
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
