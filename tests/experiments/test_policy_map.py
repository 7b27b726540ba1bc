"""``ilrl.experiments.policy_map``: what it hands the task, from a store of known episodes.

The task's own map is replaced by a recorder (the tabletop's is tested in
tests/tasks/tabletop/test_task_policy_map.py), and so are the env and the learner
factory: what is checked is the generic part, the stages kept, the episodes
and settings passed on, the options filtered and the refusals.
"""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from ilrl.actions import ActionSequence
from ilrl.experiments import default_config
from ilrl.experiments import run as run_module
from ilrl.experiments.policy_map import AFTER, policy_map
from ilrl.records import Episode
from ilrl.store import STORE_FILENAME, ExperienceStore, StoreError

SEQ = ActionSequence.parse("grasp:start_0 push:target_0 retract:rest")
N = 5


def episode(n: int) -> Episode:
    return Episode(
        episode=n,
        state=(0.2, 0.3, 0.1 * n, 0.7, 0.0, 0.0),
        decision="act",
        approved=None,
        proposal=None,
        executed=SEQ,
        reward=0.5,
        success=True,
        decision_score=None,
        time_s=0.1,
    )


def make_store(path, n: int = N, seed: int = 3) -> None:
    config = default_config("single-box").to_dict()
    with ExperienceStore.create(
        path / STORE_FILENAME, experiment="single-box", seed=seed, config=config
    ) as store:
        for i in range(1, n + 1):
            store.append(episode(i))


@pytest.fixture
def recorded(monkeypatch):
    """Replace the task, env and learner factory of ``policy_map``; record their calls."""
    calls: dict = {"closed": 0, "learners": []}

    class Env:
        def close(self):
            calls["closed"] += 1

    def draw(env, table, episodes, new_learner, kept, **options):
        calls.update(env=env, table=table, episodes=episodes, kept=kept, options=options)
        new_learner()
        return "the map"

    task = SimpleNamespace(policy_map=draw, make_segmenter=lambda: "segmenter")

    def task_of(config):
        calls["task_of"] = config
        return task

    def make_env(config):
        calls["make_env"] = config
        return Env()

    monkeypatch.setattr(run_module, "task_of", task_of)
    monkeypatch.setattr(run_module, "make_env", make_env)

    def make_learner(env, teacher, segmenter, config, seed, *, learner):
        calls["learners"].append((env, segmenter, config, seed, learner))
        calls["teacher"] = teacher

    monkeypatch.setattr(run_module, "make_learner", make_learner)
    calls["task"] = task
    return calls


def test_the_paper_stages():
    assert AFTER == (10, 20, 30, 60)


def test_the_stages_kept_are_those_the_run_holds_sorted_once(tmp_path, recorded):
    make_store(tmp_path)
    assert policy_map(tmp_path, after=(N + 1, 2, N, 2, 1)) == "the map"
    assert recorded["kept"] == [1, 2, N]  # N itself is held; N + 1 is not
    assert [e.episode for e in recorded["episodes"]] == list(range(1, N + 1))
    assert recorded["episodes"] == [episode(i) for i in range(1, N + 1)]
    assert recorded["table"] == default_config("single-box").env
    assert recorded["closed"] == 1
    # Only stages beyond the run: the map of all its episodes.
    policy_map(tmp_path, after=(N + 1, 99))
    assert recorded["kept"] == [N]
    # The default stages, for a run of fewer than 10 episodes: all of them.
    policy_map(tmp_path)
    assert recorded["kept"] == [N]


def test_the_learners_are_the_runs_own(tmp_path, recorded):
    make_store(tmp_path, seed=7)
    policy_map(tmp_path / STORE_FILENAME, after=(2,))
    ((env, segmenter, config, seed, learner),) = recorded["learners"]
    assert segmenter == "segmenter" and seed == 7 and learner == "ilrl"
    assert config == recorded["task_of"] == recorded["make_env"] == default_config("single-box")
    assert env is recorded["env"]
    # The rebuilt learner only decides: a teacher that refuses to be asked.
    teacher = recorded["teacher"]
    for ask in (lambda: teacher.judge(env, SEQ), lambda: teacher.demonstrate(env)):
        with pytest.raises(RuntimeError, match="a policy map asks no teacher"):
            ask()


def test_the_store_is_opened_read_only_and_closed(tmp_path, recorded, monkeypatch):
    make_store(tmp_path)
    opened = []
    open_store = ExperienceStore.open

    def spy(path, *, read_only=False):
        store = open_store(path, read_only=read_only)
        opened.append((store, read_only))
        return store

    monkeypatch.setattr(ExperienceStore, "open", staticmethod(spy))
    policy_map(tmp_path, after=(2,))
    ((store, read_only),) = opened
    assert read_only is True and store.closed


def test_options_left_unset_are_not_passed(tmp_path, recorded):
    make_store(tmp_path)
    policy_map(tmp_path, after=(2,), grid=None, start=(0.1, 0.2), n_boxes=None)
    assert recorded["options"] == {"start": (0.1, 0.2)}


def test_an_open_store_is_used_and_left_open(tmp_path, recorded):
    make_store(tmp_path)
    with ExperienceStore.open(tmp_path / STORE_FILENAME, read_only=True) as store:
        policy_map(store, after=(3,))
        assert not store.closed
        assert recorded["kept"] == [3]


@pytest.mark.parametrize("after", [(), (0, 2), (-1,)])
def test_stages_must_be_positive(tmp_path, recorded, after):
    make_store(tmp_path)
    with pytest.raises(ValueError, match="the stages must be positive numbers of episodes"):
        policy_map(tmp_path, after=after)


def test_refusals(tmp_path, recorded):
    with pytest.raises(StoreError, match="no experience store"):
        policy_map(tmp_path / "none")
    make_store(tmp_path / "empty", n=0)
    with pytest.raises(StoreError, match="holds no episode yet"):
        policy_map(tmp_path / "empty")
    make_store(tmp_path / "run")
    recorded["task"].policy_map = None
    with pytest.raises(ValueError, match="task 'tabletop' draws no policy map"):
        policy_map(tmp_path / "run")
    # Stage 1 is the smallest allowed.
    recorded["task"].policy_map = lambda *args, **kw: args[4]
    assert policy_map(tmp_path / "run", after=(1,)) == [1]
