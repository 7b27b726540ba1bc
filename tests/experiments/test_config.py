from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ilrl.experiments.config as config_module
from ilrl.experiments import (
    EXPERIMENTS,
    ConfigError,
    EnvConfig,
    ExperimentConfig,
    LearnerConfig,
    default_config,
    load_config,
)
from ilrl.store import ExperienceStore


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
            env, learner = cfg.env, cfg.learner
            assert env.obstacle_center == (0.5, 0.5) and env.obstacle_size == (0.2, 0.2)
            assert env.obstacle_height == 0.1
            assert (env.store_a, env.store_b) == ((0.1, 0.9), (0.9, 0.9))
            assert (learner.theta, learner.alpha, learner.q_max) == (0.25, 0.25, 1.0)
            assert (learner.success_lengthscale, learner.failure_lengthscale) == (0.25, 0.25)
            assert (learner.state_scale, learner.act_confidence) == (0.5, 2.0)
            assert learner.safe_exploration and learner.weighting == "precision"
        assert set(EXPERIMENTS) == {"single-box", "stack"}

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
                obstacle_height = 1   # an integer where a float is expected is fine
                max_boxes = 2
                store_a = [0, 1]
                [learner]
                theta = 0.5
                alpha = 0
                """
            ),
            "stack",
        )
        assert cfg.env.obstacle_center == (0.4, 0.55) and cfg.env.max_boxes == 2
        assert cfg.env.obstacle_height == 1.0 and type(cfg.env.obstacle_height) is float
        assert cfg.env.store_a == (0.0, 1.0) and cfg.env.store_b == (0.9, 0.9)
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
            ("[learner]\nzzz = 0.3", "[learner] unknown key 'zzz'; valid keys: theta, alpha"),
            ("[enviroment]\nmax_boxes = 1", "unknown table [enviroment] (did you mean [env]?)"),
            ("[learn]\ntheta = 1", "unknown table [learn] (did you mean [learner]?)"),
            ("[plots]\nx = 1", "unknown table [plots]; valid tables: [env], [learner]"),
            ("theta = 0.3", "top-level key 'theta' is not a setting; it belongs in the [learner]"),
            ("episodes = 3", "settings go in the [env] or [learner] table"),
            ("env = 3", "env: expected a table [env] of settings, got 3 (int)"),
            ('[learner]\ntheta = "0.25"', "theta: expected a number, got the string '0.25'"),
            ("[learner]\nalpha = true", "alpha: expected a number, got true (a boolean)"),
            ("[env]\nmax_boxes = 2.0", "max_boxes: expected an integer, got 2.0 (float); write 2"),
            ('[env]\nmax_boxes = "2"', "write an integer without quotes"),
            ("[env]\nmax_boxes = true", "max_boxes: expected an integer, got true (a boolean)"),
            ("[env]\nmax_boxes = 4", "[env] max_boxes: must be an integer in 1..3, got 4"),
            ("[env]\nmax_boxes = 0", "must be an integer in 1..3, got 0"),
            ("[learner]\ntheta = 0", "[learner] theta: must be > 0, got 0"),
            ("[learner]\nalpha = -0.5", "[learner] alpha: must be >= 0, got -0.5"),
            ("[learner]\ntheta = inf", "theta: expected a finite number, got inf"),
            ("[learner]\nq_max = nan", "q_max: expected a finite number, got nan"),
            ("[learner]\nfailure_lengthscale = -1", "failure_lengthscale: must be > 0"),
            ("[learner]\nmax_length = 0", "max_length: must be an integer in 1..32"),
            ("[learner]\nsafe_exploration = 1", "safe_exploration: expected true or false, got 1"),
            (
                '[learner]\nweighting = "mean"',
                "weighting: expected one of 'precision', 'reduction'",
            ),
            ("[learner]\nstate_scale = 0", "state_scale: must be > 0, got 0"),
            ("[env]\nobstacle_height = 0.0", "obstacle_height: must be > 0, got 0"),
            ("[env]\nobstacle_center = 0.5", "obstacle_center: expected (x, y), two numbers like"),
            ("[env]\nobstacle_center = [0.5]", "expected (x, y), two numbers, got 1: [0.5]"),
            ('[env]\nstore_a = [0.5, "a"]', "store_a: y: expected a number, got the string 'a'"),
            ("[env]\nstore_b = [1.2, 0.5]", "store_b: x: must be in [0, 1], got 1.2"),
            ("[env]\nobstacle_size = [0, 0.2]", "obstacle_size: width: must be in (0, 1], got 0"),
            (
                "[env]\nobstacle_center = [0.95, 0.5]",
                "the obstacle spans x in [0.85, 1.05], y in [0.4, 0.6], outside the workspace",
            ),
            ("[env]\nstore_a = [0.45, 0.5]", "[env] store_a: [0.45, 0.5] lies on the obstacle"),
            ("[env]\nstore_b = [0.1, 0.9]", "[env] store_b: the same place as store_a"),
            ("[env\nmax_boxes = 1", "not valid TOML"),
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
        with pytest.raises(ConfigError, match=r"\[env\] max_boxes"):
            EnvConfig(max_boxes=0)
        with pytest.raises(ConfigError, match=r"\[learner\] alpha.*got the string"):
            LearnerConfig(alpha="1")  # type: ignore[arg-type]
        with pytest.raises(ConfigError, match="episodes: must be an integer >= 1"):
            ExperimentConfig(episodes=0)
        with pytest.raises(ConfigError, match="env: expected an EnvConfig"):
            ExperimentConfig(env={"max_boxes": 1})  # type: ignore[arg-type]


class TestDictRoundTrip:
    def test_to_toml(self, write):
        cfg = default_config("single-box")
        text = cfg.to_toml()
        assert text.startswith("# ilrl run single-box (default 60 episodes)\n\n[env]\n")
        assert (
            "obstacle_center = [0.5, 0.5]\n" in text
            and "failure_lengthscale = 0.25" in text
            and "safe_exploration = true" in text
        )
        assert load_config(write(text), "single-box") == cfg

    def test_json_roundtrip(self):
        for cfg in EXPERIMENTS.values():
            data = json.loads(json.dumps(cfg.to_dict()))
            assert ExperimentConfig.from_dict(data) == cfg
        data = default_config("stack").to_dict()
        assert data["env"]["obstacle_center"] == [0.5, 0.5]
        assert set(data) == {"name", "episodes", "env", "learner"}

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
    # Storage on the left and right edges, never on an obstacle that leaves them free.
    ya, yb = draw(unit), draw(unit)
    env_kwargs = dict(
        obstacle_center=(cx, cy),
        obstacle_size=(w, h),
        obstacle_height=draw(positive),
        max_boxes=draw(st.integers(1, 3)),
        store_a=(0.0, ya),
        store_b=(1.0, yb),
    )
    if cx - w / 2 <= 0 or cx + w / 2 >= 1:
        env_kwargs["obstacle_center"] = (0.5, cy)
    learner = LearnerConfig(
        theta=draw(positive),
        alpha=draw(st.floats(0, 1e3)),
        q_max=draw(positive),
        success_lengthscale=draw(positive),
        failure_lengthscale=draw(positive),
        max_length=draw(st.integers(1, 32)),
    )
    return ExperimentConfig(
        name=draw(st.sampled_from(sorted(EXPERIMENTS))),
        episodes=EXPERIMENTS["stack"].episodes,
        env=EnvConfig(**env_kwargs),
        learner=learner,
    )


@settings(max_examples=60, deadline=None)
@given(cfg=configs())
def test_any_valid_config_roundtrips_through_toml_and_json(tmp_path_factory, cfg):
    path = tmp_path_factory.mktemp("cfg") / "c.toml"
    path.write_text(cfg.to_toml())
    loaded = load_config(path, cfg.name)
    assert loaded.env == cfg.env and loaded.learner == cfg.learner
    assert ExperimentConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg


def test_broad_reach_settings_are_validated_and_round_trip(write):
    problems = problems_of(write("[learner]\nreach_vetting = 0\nreach_scale = 0\n"))
    assert any("reach_vetting" in p for p in problems)
    assert any("reach_scale" in p for p in problems)
    (problem,) = problems_of(write("[learner]\ntainted_confidence = 1.0\n"))
    assert "can only tighten" in problem
    config = load_config(
        write("[learner]\nbroad_reach = false\nreach_scale = 0.2\ntainted_confidence = 4.0\n"),
        "stack",
    )
    assert (config.learner.broad_reach, config.learner.reach_scale) == (False, 0.2)
    assert load_config(write(config.to_toml()), "stack") == config
