"""The one-line refusals of a configuration, each by its whole message, and the presets.

Written against the mutants that ``scripts/mutate.py experiments-config`` left
alive: each message is checked whole (file, table, key, the value it quotes),
each limit on both sides of its edge, and a change of ``[learner] preset`` by
the values the new preset must give (the paper's failure width 0.055, no
state scaling, no evidence part), not by comparison with the code that lays
the tables over each other.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

import ilrl.experiments.config as config_module
import ilrl.tasks.registry as registry
from ilrl.experiments.config import (
    MAX_CONFIG_BYTES,
    MAX_EPISODES,
    ConfigError,
    ExperimentConfig,
    LearnerConfig,
    TeacherConfig,
    default_config,
    load_config,
)
from ilrl.learner import LearnerSettings
from ilrl.records import MAX_NESTING
from ilrl.tasks.base import Experiment, TeacherRequest
from ilrl.teaching import Fallible, OwnPlan

#: The stack's longest plan with its three boxes (the tabletop's plugin says 7 steps).
STACK_LONGEST = 7


def refused(path: Path, experiment: str = "stack") -> ConfigError:
    with pytest.raises(ConfigError) as caught:
        load_config(path, experiment)
    return caught.value


def written(tmp_path: Path, text: str, name: str = "c.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# --- the message of a ConfigError ----------------------------------------------------


def test_one_problem_is_the_message_prefixed_by_its_source_if_any():
    error = ConfigError(["[env] x: bad"], "run/c.toml")
    assert (str(error), error.source, error.problems) == (
        "run/c.toml: [env] x: bad",
        "run/c.toml",
        ["[env] x: bad"],
    )
    bare = ConfigError(["[env] x: bad"])
    assert (str(bare), bare.source) == ("[env] x: bad", None)


def test_several_problems_are_listed_one_a_line():
    error = ConfigError(["a: 1", "b: 2"], "f.toml")
    assert str(error) == "f.toml: 2 problems in the configuration:\n  - a: 1\n  - b: 2"
    assert (
        str(ConfigError(["a: 1", "b: 2"])) == "2 problems in the configuration:\n  - a: 1\n  - b: 2"
    )


def test_a_problem_with_a_line_break_is_one_line():
    assert str(ConfigError(["key 'a\nb': unknown"])) == "key 'a b': unknown"


def test_a_problem_is_cut_only_past_300_characters():
    exact = "x" * 300
    assert str(ConfigError([exact])) == exact
    long = "y" * 301
    assert str(ConfigError([long])) == "y" * 270 + "... (301 characters in all)"


# --- the presets -----------------------------------------------------------------------


def test_the_paper_preset_as_a_file_holds_it():
    # A file cannot say None, so the paper's missing evidence part is a switched-off table.
    assert LearnerConfig.preset_values("paper") == {
        "alpha": 1.0,
        "failure_lengthscale": 0.055,
        "state_scale": None,
        "weighting": "reduction",
        "evidence": {"enabled": False},
    }
    assert LearnerConfig.preset_values("ilrl") == {}


def _is_the_papers(learner: LearnerConfig, theta: float = 0.25) -> None:
    assert learner.preset == "paper"
    assert (learner.alpha, learner.failure_lengthscale, learner.theta) == (1.0, 0.055, theta)
    assert (learner.state_scale, learner.weighting) == (None, "reduction")
    assert learner.evidence.enabled is False
    assert learner.settings().evidence is None


def _is_ilrls(learner: LearnerConfig) -> None:
    assert learner.preset == "ilrl"
    assert (learner.alpha, learner.failure_lengthscale, learner.theta) == (0.25, 0.25, 0.25)
    assert (learner.state_scale, learner.weighting) == (0.5, "precision")
    assert learner.evidence.enabled is True


def test_a_file_that_names_the_paper_preset_gets_the_papers_method(tmp_path: Path):
    _is_the_papers(load_config(written(tmp_path, '[learner]\npreset = "paper"\n'), "stack").learner)
    beside = '[learner]\npreset = "paper"\ntheta = 0.4\n'
    _is_the_papers(load_config(written(tmp_path, beside), "stack").learner, theta=0.4)


def test_replace_and_from_dict_switch_presets_both_ways():
    stack = default_config("stack")
    paper = stack.replace(learner={"preset": "paper"})
    _is_the_papers(paper.learner)
    _is_the_papers(
        ExperimentConfig.from_dict({"name": "stack", "learner": {"preset": "paper"}}).learner
    )
    # Back from the paper's: every key a preset sets returns to ilrl's value.
    _is_ilrls(paper.replace(learner={"preset": "ilrl"}).learner)
    data = paper.to_dict()
    data["learner"] = {**data["learner"], "preset": "ilrl"}
    # from_dict reads a whole table: the keys beside the preset stand, and ilrl's
    # preset does not measure the observation unscaled.
    with pytest.raises(ConfigError) as caught:
        ExperimentConfig.from_dict(data)
    (problem,) = caught.value.problems
    assert problem.startswith("[learner] state_scale: expected a number in (0, 1e+06]")


def test_naming_the_preset_already_in_force_keeps_the_other_keys():
    tuned = default_config("stack").replace(learner={"failure_lengthscale": 0.1, "alpha": 2.0})
    again = tuned.replace(learner={"preset": "ilrl", "theta": 0.3})
    assert (again.learner.failure_lengthscale, again.learner.alpha) == (0.1, 2.0)
    assert again.learner.theta == 0.3
    paper = default_config("stack").replace(learner={"preset": "paper", "alpha": 3.0})
    assert paper.replace(learner={"preset": "paper"}).learner.alpha == 3.0


def test_an_unknown_preset_is_a_config_error_not_a_crash():
    with pytest.raises(ConfigError) as caught:
        default_config("stack").replace(learner={"preset": "papers"})
    (problem,) = caught.value.problems
    assert problem.startswith("[learner] preset: ") and "'papers'" in problem


def test_a_preset_key_in_another_table_is_an_unknown_key_there():
    with pytest.raises(ConfigError) as caught:
        default_config("stack").replace(env={"preset": "paper"})
    (problem,) = caught.value.problems
    assert problem.startswith("[env] unknown key 'preset'")


def test_a_learner_that_is_not_a_table_is_named(tmp_path: Path):
    error = refused(written(tmp_path, "learner = 3\n"))
    assert error.problems == ["learner: expected a table [learner] of settings, got 3 (int)"]
    with pytest.raises(ConfigError) as caught:
        default_config("stack").replace(learner=3)
    assert caught.value.problems == ["learner: expected a table [learner] of settings, got 3 (int)"]


# --- the longest plan ------------------------------------------------------------------


def _plan_line(max_length: int) -> str:
    return (
        f"[learner] max_length: {max_length} is shorter than the longest plan of task "
        f"'tabletop' under this [env] table ({STACK_LONGEST} steps), so the teacher's "
        f"demonstrations would not fit; give max_length = {STACK_LONGEST} or more"
    )


def test_max_length_must_hold_the_longest_plan(tmp_path: Path):
    fits = load_config(written(tmp_path, f"[learner]\nmax_length = {STACK_LONGEST}\n"), "stack")
    assert fits.learner.max_length == STACK_LONGEST
    path = written(tmp_path, f"[learner]\nmax_length = {STACK_LONGEST - 1}\n")
    error = refused(path)
    assert error.problems == [_plan_line(STACK_LONGEST - 1)]
    assert (str(error), error.source) == (f"{path}: {_plan_line(STACK_LONGEST - 1)}", str(path))
    # One box needs fewer steps: the same max_length fits the single-box experiment.
    assert load_config(path, "single-box").learner.max_length == STACK_LONGEST - 1


def test_the_longest_plan_is_checked_by_every_way_in():
    stack = default_config("stack")
    short = LearnerConfig(max_length=2)
    with pytest.raises(ConfigError) as direct:
        ExperimentConfig("stack", "tabletop", 5, stack.env, short)
    assert (direct.value.problems, direct.value.source) == ([_plan_line(2)], None)
    with pytest.raises(ConfigError) as stored:
        ExperimentConfig.from_dict({"name": "stack", "learner": {"max_length": 2}}, source="meta")
    assert str(stored.value) == f"meta: {_plan_line(2)}"
    with pytest.raises(ConfigError) as replaced:
        stack.replace(learner={"max_length": 2})
    assert str(replaced.value) == f"config: {_plan_line(2)}"


@pytest.fixture
def plugins(monkeypatch):
    """Installs extra tasks beside the real ones (as ``tests/examples/test_check_task.py`` does)."""
    real = registry.installed_tasks
    extra: dict = {}
    monkeypatch.setattr(registry, "installed_tasks", lambda: {**real(), **extra})
    return extra


def test_a_task_without_a_longest_plan_or_not_installed_takes_any_max_length(plugins):
    tabletop = registry.installed_tasks()["tabletop"]
    plugins["planless"] = dataclasses.replace(
        tabletop,
        name="planless",
        experiments=(Experiment("planless-stack", 4),),
        longest_plan=None,
    )
    env = default_config("stack").env
    one = LearnerConfig(max_length=1)
    assert ExperimentConfig("planless-stack", "planless", 4, env, one).learner.max_length == 1
    assert default_config("planless-stack").replace(learner={"max_length": 1}).task == "planless"
    assert ExperimentConfig("x", "not-installed", 4, env, one).task == "not-installed"


def test_a_plugin_whose_own_defaults_are_invalid_is_named(plugins):
    tabletop = registry.installed_tasks()["tabletop"]
    plugins["faulty"] = dataclasses.replace(
        tabletop, name="faulty", experiments=(Experiment("faulty-stack", 4, {"max_boxes": 9}),)
    )
    with pytest.raises(ConfigError) as caught:
        default_config("faulty-stack")
    assert (caught.value.problems, caught.value.source) == (
        [
            "task 'faulty', experiment 'faulty-stack': "
            "[env] max_boxes: must be an integer in 1..3, got 9"
        ],
        None,
    )


# --- ExperimentConfig built directly -----------------------------------------------------


@pytest.mark.parametrize("episodes", [1, MAX_EPISODES])
def test_the_episode_count_may_be_either_end_of_its_range(episodes: int):
    stack = default_config("stack")
    built = ExperimentConfig("stack", "tabletop", episodes, stack.env, stack.learner)
    assert built.episodes == episodes


@pytest.mark.parametrize("episodes", [0, MAX_EPISODES + 1, True, 2.0, "3"])
def test_an_episode_count_outside_the_integers_1_to_a_million_is_refused(episodes):
    stack = default_config("stack")
    with pytest.raises(ConfigError) as caught:
        ExperimentConfig("stack", "tabletop", episodes, stack.env, stack.learner)
    assert caught.value.problems == [
        f"episodes: must be an integer in 1..1000000, got {episodes!r}"
    ]


def test_each_table_of_the_wrong_kind_is_named_with_what_it_got():
    stack = default_config("stack")
    with pytest.raises(ConfigError) as learner:
        ExperimentConfig("stack", "tabletop", 5, stack.env, LearnerSettings())
    (line,) = learner.value.problems
    assert line.startswith("learner: expected a LearnerConfig, got LearnerSettings(")
    assert line.endswith("(LearnerSettings)")
    with pytest.raises(ConfigError) as env:
        ExperimentConfig("stack", "tabletop", 5, 7, stack.learner)  # type: ignore[arg-type]
    assert env.value.problems == ["env: expected the task's [env] table, got 7 (int)"]
    with pytest.raises(ConfigError) as teacher:
        ExperimentConfig("stack", "tabletop", 5, stack.env, stack.learner, {"mistakes": 0.1})  # type: ignore[arg-type]
    assert teacher.value.problems == ["teacher: expected a TeacherConfig, got a table"]


def test_replace_refuses_an_unknown_table():
    with pytest.raises(ConfigError) as caught:
        default_config("stack").replace(plots={"x": 1})
    assert caught.value.problems == [
        "unknown table [plots]; valid tables: [env], [learner], [teacher]"
    ]


# --- from_dict -----------------------------------------------------------------------------


def test_from_dict_names_its_source_in_every_refusal():
    cases = [
        (3, "meta: expected a mapping, got 3 (int)"),
        ({}, "meta: name: missing; give the experiment's name"),
        ({"name": 3}, "name: expected an experiment's name, got 3 (int)"),
        (
            {"name": "stack", "task": "panda"},
            "meta: task: 'panda', but experiment 'stack' is task 'tabletop''s",
        ),
        (
            {"name": "stack", "env": 3},
            "meta: env: expected a table [env] of settings, got 3 (int)",
        ),
        (
            {"name": "stack", "extra": 1},
            "meta: unknown key 'extra'; valid keys: name, task, episodes, env, learner, teacher",
        ),
    ]
    for data, message in cases:
        with pytest.raises(ConfigError) as caught:
            ExperimentConfig.from_dict(data, source="meta")
        assert str(caught.value) == message, data
    with pytest.raises(ConfigError) as default_source:
        ExperimentConfig.from_dict({})
    assert (str(default_source.value), default_source.value.source) == (
        "config: name: missing; give the experiment's name",
        "config",
    )


def test_from_dict_names_an_unknown_experiment_and_its_source():
    with pytest.raises(ConfigError) as caught:
        ExperimentConfig.from_dict({"name": "stak"}, source="meta")
    assert caught.value.source == "meta"
    assert str(caught.value).startswith("meta: unknown experiment 'stak' (did you mean 'stack'?)")


def test_from_dict_takes_the_episodes_and_the_right_task():
    cfg = ExperimentConfig.from_dict({"name": "stack", "task": "tabletop", "episodes": 7})
    assert (cfg.name, cfg.task, cfg.episodes) == ("stack", "tabletop", 7)
    with pytest.raises(ConfigError) as caught:
        ExperimentConfig.from_dict({"name": "stack", "episodes": 0})
    assert caught.value.problems == ["episodes: must be an integer in 1..1000000, got 0"]


# --- load_config's refusals of the file itself --------------------------------------------


def test_a_file_of_exactly_the_limit_is_read_and_one_byte_more_is_not(tmp_path: Path):
    body = "[learner]\ntheta = 0.5\n"
    path = written(tmp_path, body + "#" * (MAX_CONFIG_BYTES - len(body) - 1) + "\n")
    assert path.stat().st_size == MAX_CONFIG_BYTES
    assert load_config(path, "stack").learner.theta == 0.5
    path.write_text(body + "#" * (MAX_CONFIG_BYTES - len(body)) + "\n")
    error = refused(path)
    assert str(error) == (
        f"{path}: the file is larger than {MAX_CONFIG_BYTES} bytes, and a configuration is a "
        f"few hundred; is it the right file?"
    )


def test_a_nesting_of_32_levels_is_read_and_33_is_refused(tmp_path: Path):
    # The file's own table and [learner] are two levels; each bracket adds one.
    within = written(tmp_path, "[learner]\nx = " + "[" * 30 + "]" * 30 + "\n")
    assert refused(within).problems[0].startswith("[learner] unknown key 'x'")
    deep = written(tmp_path, "[learner]\nx = " + "[" * 31 + "]" * 31 + "\n")
    assert str(refused(deep)) == (
        f"{deep}: its arrays or tables nest more than {MAX_NESTING} levels deep; no setting does"
    )


def test_nesting_past_the_toml_readers_recursion_names_the_file(tmp_path: Path):
    path = written(tmp_path, "[learner]\nx = " + "[" * 600 + "]" * 600 + "\n")
    assert str(refused(path)) == (
        f"{path}: its arrays or tables nest too deeply for the TOML reader (no setting nests "
        f"more than a few levels; ilrl reads at most {MAX_NESTING})"
    )


@pytest.mark.skipif(not Path("/proc/self/mem").is_file(), reason="needs Linux's /proc")
def test_a_file_that_cannot_be_read_is_named_with_the_reason():
    # A regular file whose read fails: offset 0 of the process's memory is not mapped.
    error = refused(Path("/proc/self/mem"))
    assert error.source == "/proc/self/mem"
    (problem,) = error.problems
    assert problem.startswith("cannot read the file: ") and "input/output error" in problem
    assert str(error) == f"/proc/self/mem: {problem}"


def test_a_table_before_an_unknown_one_does_not_hide_it(tmp_path: Path):
    error = refused(written(tmp_path, "[env]\nmax_boxes = 2\n[plots]\nx = 1\n"))
    assert error.problems == ["unknown table [plots]; valid tables: [env], [learner], [teacher]"]


def test_without_a_toml_reader_the_message_says_what_to_install(tmp_path: Path, monkeypatch):
    # Python 3.10 without tomli: the reader is missing, which this interpreter cannot be.
    monkeypatch.setattr(config_module, "tomllib", None)
    with pytest.raises(ModuleNotFoundError) as caught:
        load_config(written(tmp_path, ""), "stack")
    assert str(caught.value) == (
        "reading a TOML config on Python 3.10 needs the 'tomli' package: pip install tomli "
        "(Python 3.11 and later read TOML themselves)"
    )


# --- the teacher table -----------------------------------------------------------------------


def _scripted():
    task = registry.installed_tasks()["tabletop"]
    from ilrl.experiments.run import make_env

    env = make_env(default_config("stack"))
    return env, task.make_teacher(TeacherRequest("scripted", env, task.make_segmenter(), 0))


def test_a_perfect_teacher_table_leaves_the_teacher_as_it_is():
    env, teacher = _scripted()
    try:
        assert TeacherConfig().wrap(teacher, 5) is teacher
    finally:
        env.close()


def test_own_plan_goes_inside_and_mistakes_outside_seeded_by_the_run():
    env, teacher = _scripted()
    try:
        own = TeacherConfig(approves="own-plan").wrap(teacher, 5)
        assert type(own) is OwnPlan and own.teacher is teacher
        fallible = TeacherConfig(mistakes=0.2).wrap(teacher, 5)
        assert type(fallible) is Fallible and fallible.teacher is teacher
        assert (fallible.mistakes, fallible.seed) == (0.2, 5)
        both = TeacherConfig(mistakes=0.3, approves="own-plan").wrap(teacher, 9)
        assert type(both) is Fallible and (both.mistakes, both.seed) == (0.3, 9)
        assert type(both.teacher) is OwnPlan and both.teacher.teacher is teacher
    finally:
        env.close()
