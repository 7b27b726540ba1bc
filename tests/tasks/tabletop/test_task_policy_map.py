"""The tabletop's policy map, stage by stage, with learners whose answers are known.

A recording learner stands in for the real one: it remembers which episodes it
was given and answers every state with the sequence of the last of them, so a
stage's map names exactly how many episodes its learner replayed. The grid and
its admissible targets come from their definitions (no simulator is needed).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from ilrl.actions import ActionSequence
from ilrl.records import Episode
from ilrl.tasks.tabletop.figures import classify
from ilrl.tasks.tabletop.policy_map import DEFAULT_START, grid_policy_map, task_policy_map
from ilrl.tasks.tabletop.task import StackTask

PUSH = ActionSequence.parse("grasp:start_0 push:target_0 retract:rest")
LIFT = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")
NONE = ActionSequence.parse("grasp:start_0 retract:rest")
MOVES = [PUSH, LIFT, NONE]


def episode(n: int) -> Episode:
    """Episode ``n`` executed ``MOVES[n % 3]``; every third one (n % 3 == 0) was demonstrated."""
    return Episode(
        episode=n,
        state=(0.2, 0.5, 0.8, 0.5, 0.0, 0.0),
        decision="demonstrate" if n % 3 == 0 else "act",
        approved=None,
        proposal=None,
        executed=MOVES[n % 3],
        reward=0.5,
        success=True,
        decision_score=None,
        time_s=0.1,
    )


EPISODES = [episode(n) for n in range(1, 13)]


class Recording:
    """Acts on the last replayed episode's sequence; asks, proposing it, after a demonstration."""

    def __init__(self, log: list[Recording]) -> None:
        log.append(self)
        self.replayed: list[list[Episode]] = []
        self.states: list[np.ndarray] = []

    def replay(self, episodes):
        self.replayed.append(list(episodes))

    def features(self, obs):
        # The learner's features are not the observation: the map must pass them on.
        return ("features", np.asarray(obs, dtype=float))

    def plan(self, x):
        tag, obs = x
        assert tag == "features"
        self.states.append(obs)
        last = self.replayed[-1][-1]
        if last.demonstrated:
            return SimpleNamespace(kind="propose", sequence=last.executed)
        return SimpleNamespace(kind="act", sequence=last.executed)


@pytest.fixture
def env():
    return SimpleNamespace(unwrapped=SimpleNamespace(task_model=StackTask()))


def grid_reference(task: StackTask, start, grid: int):
    m = task.config.sample_margin
    axis = [m + i * (1 - 2 * m) / (grid - 1) for i in range(grid)]
    cells = [(x, y) for y in axis for x in axis]
    admissible = [c for c in cells if task.inadmissible(np.array(c), np.array(start)) is None]
    return cells, admissible


@pytest.mark.parametrize("stages", [[1, 2, 3, 4], [5, 12], [12]])
def test_each_stage_replays_exactly_its_first_k_episodes(env, stages):
    log: list[Recording] = []
    pm = grid_policy_map(env, EPISODES, lambda: Recording(log), DEFAULT_START, 4, stages, 1)
    assert pm.after == stages and pm.episodes == len(EPISODES)
    # A fresh learner per stage, given the first k episodes once.
    assert len(log) == len(stages)
    for learner, k in zip(log, stages, strict=True):
        assert learner.replayed == [EPISODES[:k]]
    m = len(pm.targets)
    for k in stages:
        last = EPISODES[k - 1]
        if last.demonstrated:
            assert pm.strategies[k] == ["ask"] * m
            assert pm.sequences[k] == [None] * m
            assert pm.proposals[k] == [str(last.executed)] * m
        else:
            assert pm.strategies[k] == [classify(last.executed)] * m
            assert pm.sequences[k] == [str(last.executed)] * m
            assert pm.proposals[k] == [None] * m
        assert pm.demonstrations[k] == k // 3


def test_consecutive_stages_differ_so_an_off_by_one_shows():
    log: list[Recording] = []
    env = SimpleNamespace(unwrapped=SimpleNamespace(task_model=StackTask()))
    pm = grid_policy_map(env, EPISODES, lambda: Recording(log), DEFAULT_START, 3, [1, 2, 3], 1)
    assert [pm.strategies[k][0] for k in (1, 2, 3)] == ["lift", "none", "ask"]
    assert [pm.demonstrations[k] for k in (1, 2, 3)] == [0, 0, 1]


def test_the_grid_its_targets_and_the_states_asked(env):
    start, grid = (0.2, 0.5), 5
    log: list[Recording] = []
    pm = grid_policy_map(env, EPISODES, lambda: Recording(log), start, grid, [2], 2)
    task = env.unwrapped.task_model
    cells, admissible = grid_reference(task, start, grid)
    # The axis by its definition against np.linspace's arithmetic: an ulp or two apart.
    np.testing.assert_allclose(
        [p for p, _ in pm.skipped], [c for c in cells if c not in admissible], rtol=0, atol=1e-15
    )
    np.testing.assert_allclose(pm.targets, admissible, rtol=0, atol=1e-15)
    assert pm.skipped and all(isinstance(why, str) and why for _, why in pm.skipped)
    assert len(pm.targets) + len(pm.skipped) == grid * grid
    assert pm.start == start and pm.n_boxes == 2
    # One state per admissible target, in order: the fixed start, that target, the
    # stack of n_boxes with the bottom box highlighted (the tabletop's state layout).
    (learner,) = log
    assert len(learner.states) == len(admissible)
    span = max(task.config.max_boxes - 1, 1)
    for obs, target in zip(learner.states, admissible, strict=True):
        assert obs[:4].tolist() == pytest.approx([*start, *target], abs=1e-12)
        assert obs[4:6].tolist() == pytest.approx([(2 - 1) / span, 0.0], abs=1e-12)


def test_the_start_and_the_options_are_checked(env):
    table = SimpleNamespace(max_boxes=3)
    new = lambda: Recording([])  # noqa: E731
    # The map's own messages (the task's sampler would refuse these starts too, in its words).
    with pytest.raises(ValueError, match=r"^the start \[0\.5, 0\.5\] is not admissible: it"):
        task_policy_map(env, table, EPISODES, new, [2], start=(0.5, 0.5))
    for start in ((1.2, 0.5), (0.5, -0.1), (0.5,), (0.2, 0.5, 0.0)):
        with pytest.raises(ValueError, match=r"^the start must be \(x, y\) in \[0, 1\]\^2, got"):
            task_policy_map(env, table, EPISODES, new, [2], start=start)
    # The closed square: its edges are starts (where the task admits them).
    for start in ((0.0, 0.5), (1.0, 0.5)):
        assert task_policy_map(env, table, EPISODES, new, [2], start=start).start == start
    for grid in (1, 2.5, True):
        with pytest.raises(ValueError, match=r"--grid must be an integer in 2\.\."):
            task_policy_map(env, table, EPISODES, new, [2], grid=grid)
    for n_boxes in (0, 4):
        with pytest.raises(ValueError, match="the stack must have 1 to 3 boxes"):
            task_policy_map(env, table, EPISODES, new, [2], n_boxes=n_boxes)
    # The bounds themselves are allowed.
    for grid, n_boxes in ((2, 1), (2, 3)):
        pm = task_policy_map(env, table, EPISODES, new, [2], grid=grid, n_boxes=n_boxes)
        assert pm.n_boxes == n_boxes and len(pm.targets) + len(pm.skipped) == grid * grid


def test_the_defaults_are_a_12_by_12_grid_and_one_box(env):
    pm = task_policy_map(env, SimpleNamespace(max_boxes=3), EPISODES, lambda: Recording([]), [2])
    assert pm.start == DEFAULT_START and pm.n_boxes == 1
    assert len(pm.targets) + len(pm.skipped) == 12 * 12


def test_a_learner_asking_for_a_demonstration_proposes_nothing(env):
    class Asking(Recording):
        def plan(self, x):
            return SimpleNamespace(kind="demonstrate", sequence=None)

    pm = grid_policy_map(env, EPISODES, lambda: Asking([]), DEFAULT_START, 3, [4], 1)
    m = len(pm.targets)
    assert pm.strategies[4] == ["ask"] * m
    assert pm.sequences[4] == pm.proposals[4] == [None] * m
