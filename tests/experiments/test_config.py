from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

import ilrl.experiments.config as config_module
from ilrl.experiments import (
    ConfigError,
    ExperimentConfig,
    LearnerConfig,
    default_config,
    load_config,
)
from ilrl.store import ExperienceStore
from ilrl.tasks.registry import experiments
from ilrl.tasks.tabletop.plugin import EnvTable

EXPERIMENTS = {name: default_config(name) for name in experiments()}
#: The experiments whose [env] table is the tabletop's (the generated tables are).
TABLETOP = sorted(name for name, cfg in EXPERIMENTS.items() if isinstance(cfg.env, EnvTable))


@pytest.fixture
def write(tmp_path: Path):
    def write(text: str) -> Path:
        path = tmp_path / "exp.toml"
        path.write_text(text)
        return path

    return write


def problems_of(path: Path, experiment: str = "stack") -> list[str]:
    with pytest.raises(ConfigError) as info:
        load_config(path, experiment)
    assert str(path) in str(info.value)  # every error names the file
    return info.value.problems


class TestDefaults:
    def test_the_two_experiments(self):
        single, stack = default_config("single-box"), default_config("stack")
        assert (single.name, single.env.max_boxes) == ("single-box", 1)
        assert (stack.name, stack.episodes, stack.env.max_boxes) == ("stack", 150, 3)
        for cfg in (single, stack):
            assert cfg.task == "tabletop"
            env, learner = cfg.env, cfg.learner
            assert env.obstacle_center == (0.5, 0.5) and env.obstacle_size == (0.2, 0.2)
            assert env.obstacle_height == 0.1
            assert (env.store_a, env.store_b) == ((0.1, 0.9), (0.9, 0.9))
            assert (learner.theta, learner.alpha, learner.q_max) == (0.25, 0.25, 1.0)
            assert (learner.success_lengthscale, learner.failure_lengthscale) == (0.25, 0.25)
            assert (learner.state_scale, learner.evidence.confidence) == (0.5, 2.0)
            assert learner.evidence.lengthscale == 0.25
            assert learner.evidence.enabled and learner.weighting == "precision"
        assert {"single-box", "stack"} <= set(EXPERIMENTS)

    def test_unknown_experiment(self):
        with pytest.raises(ConfigError, match=r"unknown experiment 'stak' \(did you mean 'stack'"):
            default_config("stak")

    def test_empty_file_gives_the_defaults(self, write):
        assert load_config(write(""), "single-box") == default_config("single-box")

    def test_the_documented_example_is_valid(self, write):
        # The TOML block of the module's docstring spells out the defaults of `stack`.
        doc = config_module.__doc__ or ""
        block = re.search(r"::\n\n((?:    .*\n|\n)+)", doc)
        assert block is not None
        text = "\n".join(line[4:] for line in block.group(1).splitlines())
        assert load_config(write(text), "stack") == default_config("stack")


class TestOverrides:
    def test_overrides_and_int_for_float(self, write):
        cfg = load_config(
            write(
                """
                [env]
                obstacle_center = [0.4, 0.55]
                max_boxes = 2
                store_a = [0.05, 0.95]
                [learner]
                failure_lengthscale = 1   # an integer where a float is expected is fine
                theta = 0.5
                alpha = 0
                """
            ),
            "stack",
        )
        assert cfg.env.obstacle_center == (0.4, 0.55) and cfg.env.max_boxes == 2
        assert cfg.learner.failure_lengthscale == 1.0
        assert type(cfg.learner.failure_lengthscale) is float
        assert cfg.env.store_a == (0.05, 0.95) and cfg.env.store_b == (0.9, 0.9)
        assert (cfg.learner.theta, cfg.learner.alpha) == (0.5, 0.0)
        assert cfg.episodes == 150 and cfg.learner.q_max == 1.0


class TestErrors:
    @pytest.mark.parametrize(
        ("text", "expected"),
        [
            (
                "[env]\nobstacle_centre = [0.5, 0.5]",
                "[env] unknown key 'obstacle_centre' (did you mean 'obstacle_center'?)",
            ),
            ("[learner]\ntheat = 0.3", "(did you mean 'theta'?)"),
            (
                "[learner]\nzzz = 0.3",
                "[learner] unknown key 'zzz'; valid keys: preset, theta, alpha",
            ),
            ("[enviroment]\nmax_boxes = 1", "unknown table [enviroment] (did you mean [env]?)"),
            ("[learn]\ntheta = 1", "unknown table [learn] (did you mean [learner]?)"),
            ("[plots]\nx = 1", "unknown table [plots]; valid tables: [env], [learner], [teacher]"),
            ("theta = 0.3", "top-level key 'theta' is not a setting; it belongs in the [learner]"),
            ("episodes = 3", "settings go in a table: [env], [learner], [teacher]"),
            ("env = 3", "env: expected a table [env] of settings, got 3 (int)"),
            ('[learner]\ntheta = "0.25"', "theta: expected a number, got the string '0.25'"),
            ("[learner]\nalpha = true", "alpha: expected a number, got true (a boolean)"),
            ("[env]\nmax_boxes = 2.0", "max_boxes: expected an integer, got 2.0 (float); write 2"),
            ('[env]\nmax_boxes = "2"', "write an integer without quotes"),
            ("[env]\nmax_boxes = true", "max_boxes: expected an integer, got true (a boolean)"),
            ("[env]\nmax_boxes = 4", "[env] max_boxes: must be an integer in 1..3, got 4"),
            ("[env]\nmax_boxes = 0", "must be an integer in 1..3, got 0"),
            ("[learner]\ntheta = 0", "[learner] theta: must be in (0, 1e+06], got 0"),
            ("[learner]\nalpha = -0.5", "[learner] alpha: must be in [0, 1e+06], got -0.5"),
            ("[learner]\ntheta = inf", "theta: expected a finite number, got inf"),
            ("[learner]\nq_max = nan", "q_max: expected a finite number, got nan"),
            (
                "[learner]\nfailure_lengthscale = -1",
                "failure_lengthscale: must be in [1e-06, 1e+06], got -1",
            ),
            ("[learner]\nmax_length = 0", "max_length: must be an integer in 1..32"),
            (
                "[learner.evidence]\nenabled = 1",
                "[learner.evidence] enabled: expected true or false, got 1",
            ),
            (
                "[learner.evidence]\nconfidence = 3\nkappa = 1",
                "[learner.evidence] unknown key 'kappa'; valid keys: confidence, lengthscale, "
                "enabled",
            ),
            ("[learner]\nevidence = 1", "[learner] evidence: expected a table of settings"),
            (
                "[learner.evidence]\nconfidence = 0",
                "[learner.evidence] confidence: must be in (0, 100], got 0",
            ),
            (
                "[learner.evidence]\nlengthscale = -1",
                "[learner.evidence] lengthscale: must be in (0, 1e+06], got -1",
            ),
            # Tables of an older ilrl get a line that says what to write instead.
            (
                "[learner.safe_set]\nenabled = true",
                "[learner] 'safe_set' is not a setting of this ilrl",
            ),
            (
                "[learner.broad_reach]\nscale = 0.1",
                "[learner] 'broad_reach' is not a setting of this",
            ),
            (
                '[learner]\nweighting = "mean"',
                "weighting: expected one of 'precision' or 'reduction'",
            ),
            ("[learner]\nstate_scale = 0", "state_scale: must be in (0, 1e+06], got 0"),
            ("[env]\nobstacle_height = 0.0", "obstacle_height: must be in (0, 0.3], got 0"),
            ("[env]\nobstacle_height = 1e6", "obstacle_height: must be in (0, 0.3], got 1e+06"),
            ("[env]\nobstacle_center = 0.5", "obstacle_center: expected (x, y), two numbers like"),
            ("[env]\nobstacle_center = [0.5]", "expected (x, y), two numbers, got 1: [0.5]"),
            ('[env]\nstore_a = [0.5, "a"]', "store_a: y: expected a number, got the string 'a'"),
            ("[env]\nstore_b = [1.2, 0.5]", "store_b: x: must be in [0, 1], got 1.2"),
            ("[env]\nobstacle_size = [0, 0.2]", "obstacle_size: width: must be in (0, 1], got 0"),
            (
                "[env]\nobstacle_center = [0.95, 0.5]",
                "the obstacle spans x in [0.85, 1.05], y in [0.4, 0.6], outside the workspace",
            ),
            ("[env]\nstore_a = [0.45, 0.5]", "[env] store_a: a box at [0.45, 0.5] would touch"),
            # The point is beside the obstacle, the box standing there is not.
            ("[env]\nstore_a = [0.5, 0.61]", "[env] store_a: a box at [0.5, 0.61] would touch"),
            ("[env]\nstore_a = [0.0, 0.5]", "store_a: a box at [0.0, 0.5] would stand over"),
            ("[env]\nstore_b = [0.12, 0.9]", "[env] store_b: [0.12, 0.9] is too close to store_a"),
            ("[env\nmax_boxes = 1", "not valid TOML"),
            ("[teacher]\nmistakes = 1.5", "[teacher] mistakes: must be in [0, 1], got 1.5"),
            ("[teacher]\nmistakes = -0.1", "[teacher] mistakes: must be in [0, 1], got -0.1"),
            ("[teacher]\nmistakes = true", "mistakes: expected a number, got true (a boolean)"),
            ('[teacher]\napproves = "mine"', "approves: expected one of 'any' or 'own-plan'"),
            ("[teacher]\nmistake = 0.1", "[teacher] unknown key 'mistake' (did you mean 'mist"),
            ("teacher = 0.1", "teacher: expected a table [teacher] of settings, got 0.1"),
            ("mistakes = 0.1", "top-level key 'mistakes' is not a setting; it belongs in the [te"),
        ],
    )
    def test_one_problem(self, write, text, expected):
        problems = problems_of(write(text))
        assert len(problems) == 1, problems
        assert expected in problems[0]

    def test_every_problem_is_reported_at_once(self, write):
        path = write('[env]\nmax_boxes = 9\ncolour = "red"\n[learner]\ntheta = -1\n')
        with pytest.raises(ConfigError) as info:
            load_config(path, "stack")
        assert len(info.value.problems) == 3
        message = str(info.value)
        assert message.startswith(f"{path}: 3 problems in the configuration:")
        assert "[env] max_boxes" in message and "'colour'" in message
        assert "[learner] theta" in message

    def test_syntax_error_names_the_line(self, write):
        (problem,) = problems_of(write("[learner]\ntheta = 0.25\nalpha = \n"))
        assert "line 3" in problem

    def test_missing_file(self, tmp_path: Path):
        with pytest.raises(FileNotFoundError, match=r"missing\.toml does not exist"):
            load_config(tmp_path / "missing.toml", "stack")

    def test_direct_construction_validates_too(self):
        with pytest.raises(ValidationError, match="max_boxes"):
            EnvTable(max_boxes=0)
        with pytest.raises(ValidationError, match="alpha"):
            LearnerConfig(alpha="1")  # type: ignore[arg-type]
        base = default_config("stack")
        with pytest.raises(ConfigError, match=r"episodes: must be an integer in 1\.\.1000000"):
            ExperimentConfig("stack", "tabletop", 0, base.env, base.learner)
        with pytest.raises(ConfigError, match="env: expected the task's"):
            ExperimentConfig("stack", "tabletop", 3, {"max_boxes": 1}, base.learner)  # type: ignore[arg-type]

    def test_a_file_that_is_not_utf8_is_refused(self, write, tmp_path: Path):
        path = tmp_path / "latin.toml"
        path.write_bytes(b"[learner]\n# caf\xe9\ntheta = 0.3\n")
        (problem,) = problems_of(path)
        assert "not UTF-8 text" in problem


class TestDictRoundTrip:
    def test_the_teacher_table(self, write):
        cfg = load_config(write('[teacher]\nmistakes = 0.1\napproves = "own-plan"\n'), "stack")
        assert (cfg.teacher.mistakes, cfg.teacher.approves) == (0.1, "own-plan")
        assert not cfg.teacher.perfect and default_config("stack").teacher.perfect
        assert '[teacher]\nmistakes = 0.1\napproves = "own-plan"\n' in cfg.to_toml()
        assert load_config(write(cfg.to_toml()), "stack") == cfg
        assert ExperimentConfig.from_dict(cfg.to_dict()) == cfg
        assert cfg.replace(teacher={"mistakes": 0}).teacher.mistakes == 0
        with pytest.raises(ConfigError, match=r"^config: \[teacher\] mistakes: must be in"):
            cfg.replace(teacher={"mistakes": 2})

    def test_to_toml(self, write):
        cfg = default_config("single-box")
        text = cfg.to_toml()
        assert text.startswith("# ilrl run single-box (tabletop task, default 60 episodes)\n")
        assert (
            "[env]\nobstacle_center = [0.5, 0.5]\n" in text
            and "failure_lengthscale = 0.25" in text
            and "[learner.evidence]\nconfidence = 2.0\nlengthscale = 0.25\nenabled = true\n" in text
        )
        assert load_config(write(text), "single-box") == cfg

    def test_json_roundtrip(self):
        for cfg in EXPERIMENTS.values():
            data = json.loads(json.dumps(cfg.to_dict()))
            assert ExperimentConfig.from_dict(data) == cfg
        data = default_config("stack").to_dict()
        assert data["env"]["obstacle_center"] == [0.5, 0.5]
        assert set(data) == {"name", "task", "episodes", "env", "learner", "teacher"}

    def test_from_dict_is_strict(self):
        data = default_config("stack").to_dict()
        data["learner"]["thetta"] = 1.0
        data["extra"] = 1
        with pytest.raises(ConfigError) as info:
            ExperimentConfig.from_dict(data, source="meta")
        assert len(info.value.problems) == 2 and str(info.value).startswith("meta: 2 problems")
        with pytest.raises(ConfigError, match="name: missing"):
            ExperimentConfig.from_dict({"episodes": 3})

    def test_from_dict_fills_missing_settings_with_the_experiment_defaults(self):
        cfg = ExperimentConfig.from_dict({"name": "single-box", "learner": {"theta": 0.1}})
        assert cfg.env.max_boxes == 1 and cfg.episodes == 60 and cfg.learner.theta == 0.1

    def test_stored_in_an_experience_store(self, tmp_path: Path):
        cfg = dataclasses.replace(
            default_config("stack"), learner=LearnerConfig(theta=0.4, alpha=2)
        )
        path = tmp_path / "experience.sqlite"
        ExperienceStore.create(path, experiment=cfg.name, seed=1, config=cfg.to_dict()).close()
        with ExperienceStore.open(path) as store:
            assert ExperimentConfig.from_dict(store.meta.config) == cfg
            assert store.meta.differences(experiment="stack", seed=1, config=cfg.to_dict()) == []


unit = st.floats(min_value=0.0, max_value=1.0)
positive = st.floats(min_value=1e-6, max_value=1e3)


@st.composite
def configs(draw) -> ExperimentConfig:
    w, h = draw(st.floats(0.01, 0.5)), draw(st.floats(0.01, 0.5))
    cx, cy = draw(st.floats(w / 2, 1 - w / 2)), draw(st.floats(h / 2, 1 - h / 2))
    edge = st.floats(0.04, 0.96)
    env = dict(
        obstacle_center=[cx, cy],
        obstacle_size=[w, h],
        obstacle_height=draw(st.floats(1e-3, 0.3)),
        max_boxes=draw(st.integers(1, 3)),
        store_a=[draw(edge), draw(edge)],
        store_b=[draw(edge), draw(edge)],
    )
    learner = dict(
        theta=draw(positive),
        alpha=draw(st.floats(0, 1e3)),
        q_max=draw(positive),
        success_lengthscale=draw(positive),
        failure_lengthscale=draw(positive),
        max_length=draw(st.integers(1, 32)),
        evidence={
            "confidence": draw(st.floats(1e-3, 5)),
            "lengthscale": draw(positive),
            "enabled": draw(st.booleans()),
        },
    )
    try:
        return default_config(draw(st.sampled_from(TABLETOP))).replace(env=env, learner=learner)
    except ConfigError:
        assume(False)  # storage on the obstacle: refused, as it should be


@settings(max_examples=60, deadline=None)
@given(cfg=configs())
def test_any_valid_config_roundtrips_through_toml_and_json(tmp_path_factory, cfg):
    path = tmp_path_factory.mktemp("cfg") / "c.toml"
    path.write_text(cfg.to_toml())
    loaded = load_config(path, cfg.name)
    assert loaded.env == cfg.env and loaded.learner == cfg.learner
    assert ExperimentConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg


def test_evidence_settings_are_validated_and_round_trip(write):
    from ilrl.extensions import EvidenceSettings

    problems = problems_of(write("[learner.evidence]\nconfidence = 0\nlengthscale = 0\n"))
    assert problems == [
        "[learner.evidence] confidence: must be in (0, 100], got 0",
        "[learner.evidence] lengthscale: must be in (0, 1e+06], got 0",
    ]
    wide = load_config(write("[learner.evidence]\nconfidence = 3.0\nlengthscale = 0.5\n"), "stack")
    assert wide.learner.settings().evidence == EvidenceSettings(confidence=3.0, lengthscale=0.5)
    assert load_config(write(wide.to_toml()), "stack") == wide
    config = load_config(
        write("[learner.evidence]\nenabled = false\nconfidence = 4.0\n"),
        "stack",
    )
    assert (config.learner.evidence.enabled, config.learner.evidence.confidence) == (False, 4.0)
    assert config.learner.settings().evidence is None
    assert load_config(write(config.to_toml()), "stack") == config


def test_the_learner_table_is_the_learner_settings():
    from ilrl.learner import LearnerSettings

    # One declaration: the table is the settings' schema, with max_length and a switch.
    assert issubclass(LearnerConfig, LearnerSettings)
    assert set(LearnerConfig.model_fields) == set(LearnerSettings.model_fields) | {"max_length"}
    table = LearnerConfig(theta=0.4, alpha=2, evidence={"confidence": 3.0})
    assert table.settings() == LearnerSettings(
        theta=0.4, alpha=2, evidence={"confidence": 3.0, "lengthscale": 0.25}
    )
    assert type(table.settings()) is LearnerSettings
    # A file cannot say None: the state is always scaled there.
    with pytest.raises(ValidationError, match="state_scale"):
        LearnerConfig(state_scale=None)


@pytest.mark.parametrize(
    "table, hint",
    [("safe_set", r"set \[learner.evidence\] confidence"), ("broad_reach", "remove the table")],
)
def test_a_table_of_an_older_ilrl_gets_one_line_saying_what_to_write(tmp_path: Path, table, hint):
    path = tmp_path / "old.toml"
    path.write_text(f"[learner.{table}]\nenabled = true\n")
    with pytest.raises(ConfigError) as info:
        load_config(path, "stack")
    message = str(info.value)
    assert "\n" not in message
    assert re.search(rf"\[learner\] '{table}' is not a setting of this ilrl: .*{hint}", message)
