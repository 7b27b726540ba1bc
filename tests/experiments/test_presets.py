"""Learner presets: ``[learner] preset = "paper"``, ``ilrl run X --learner paper`` and the
paper learner of a sweep, each against :meth:`LearnerSettings.paper` through the Python API."""

from __future__ import annotations

import csv
import dataclasses
import statistics
from pathlib import Path

import pytest

from ilrl.baselines import LEARNERS, PRESET_OF
from ilrl.cli import main
from ilrl.experiments import default_config, load_config
from ilrl.experiments.config import ConfigError, ExperimentConfig, LearnerConfig
from ilrl.experiments.run import stored_config, stored_learner
from ilrl.experiments.summary import summarize
from ilrl.learner import PRESETS, InteractiveLearner, LearnerSettings
from ilrl.store import STORE_FILENAME, ExperienceStore
from ilrl.tasks.base import TeacherRequest
from ilrl.tasks.registry import find_experiment

#: The paper's method as the paper states it (its Section IV, and our readings where it
#: states nothing), written out here rather than read from PRESETS.
PAPER = {
    "theta": 0.25,
    "alpha": 1.0,
    "q_max": 1.0,
    "success_lengthscale": 0.25,
    "failure_lengthscale": 0.055,
    "state_scale": None,
    "weighting": "reduction",
    "evidence": None,
}


# ------------------------------------------------------------------ the table
def test_the_paper_preset_is_the_papers_method():
    settings = LearnerSettings(preset="paper")
    assert settings.model_dump(exclude={"preset"}) == PAPER
    assert LearnerSettings.paper() == settings
    assert settings.parts() == [] and not settings.needs_layout
    assert LearnerSettings().preset == "ilrl" and PRESETS["ilrl"] == {}
    assert set(PRESETS) == set(LearnerSettings.model_fields["preset"].annotation.__args__)


def test_keys_beside_a_preset_override_it():
    settings = LearnerSettings(preset="paper", theta=0.3, state_scale=0.5)
    assert settings.theta == 0.3 and settings.state_scale == 0.5
    assert settings.alpha == 1.0 and settings.evidence is None


def test_the_file_table_of_the_paper_preset_gives_its_settings():
    table = LearnerConfig(preset="paper")
    assert table.evidence.enabled is False and table.state_scale is None
    assert table.settings() == LearnerSettings.paper()


def test_a_preset_in_a_config_file_round_trips(tmp_path: Path):
    path = tmp_path / "paper.toml"
    path.write_text('[learner]\npreset = "paper"\n')
    config = load_config(path, "stack")
    assert config.learner.settings() == LearnerSettings.paper()
    assert config.learner.max_length == default_config("stack").learner.max_length
    # Written out and read back: the same configuration, state_scale left out as TOML must.
    text = config.to_toml()
    assert "# state_scale: none" in text and "state_scale =" not in text
    again = tmp_path / "again.toml"
    again.write_text(text)
    assert load_config(again, "stack") == config
    assert ExperimentConfig.from_dict(config.to_dict()) == config
    # Keys beside the preset override it, in a file too.
    path.write_text('[learner]\npreset = "paper"\ntheta = 0.4\n')
    assert load_config(path, "stack").learner.settings() == LearnerSettings(
        preset="paper", theta=0.4
    )


def test_changing_the_preset_resets_what_presets_set():
    paper = default_config("stack").replace(learner={"preset": "paper", "theta": 0.4})
    back = paper.replace(learner={"preset": "ilrl"})
    # theta is no preset's: it stays; the paper's keys return to the recommended values.
    assert back.learner == LearnerConfig(theta=0.4)
    assert paper.replace(learner={"preset": "paper"}) == paper


@pytest.mark.parametrize(
    ("table", "problem"),
    [
        ('preset = "papr"', "[learner] preset: expected one of 'ilrl' or 'paper', got the string"),
        ("preset = 1", "[learner] preset: expected one of 'ilrl' or 'paper', got 1 (int)"),
    ],
)
def test_a_bad_preset_is_refused_in_one_line(tmp_path: Path, table, problem):
    path = tmp_path / "bad.toml"
    path.write_text(f"[learner]\n{table}\n")
    with pytest.raises(ConfigError) as caught:
        load_config(path, "stack")
    assert len(caught.value.problems) == 1
    assert caught.value.problems[0].startswith(problem)


def test_only_the_unscaled_preset_leaves_state_scale_out():
    data = default_config("stack").to_dict()
    data["learner"]["state_scale"] = None
    with pytest.raises(ConfigError) as caught:
        ExperimentConfig.from_dict(data)
    assert caught.value.problems == [
        '[learner] state_scale: expected a number in (0, 1e+06]; only preset = "paper" measures '
        "the observation as it is (leave state_scale out there)"
    ]


# ------------------------------------------------------------ the learner name
def test_the_paper_is_a_learner_of_its_own():
    assert "paper" in LEARNERS and PRESET_OF == {"paper": "paper"}
    assert set(PRESET_OF.values()) <= set(PRESETS)


def api_run(experiment: str, seed: int, episodes: int) -> list:
    """The run the Python API gives: the task's parts and ``LearnerSettings.paper()``."""
    task, spec = find_experiment(experiment)
    env = task.make_env(task.env_table(**spec.env), max_length=12)
    try:
        segmenter = task.make_segmenter()
        teacher = task.make_teacher(TeacherRequest("scripted", env, segmenter, seed=seed))
        learner = InteractiveLearner(env, teacher, segmenter, LearnerSettings.paper(), seed=seed)
        return [outcome.episode for outcome in learner.run(episodes)]
    finally:
        env.close()


def stored(run: Path) -> tuple[list, ExperimentConfig, str]:
    with ExperienceStore.open(run / STORE_FILENAME, read_only=True) as store:
        config, _ = stored_config(store)
        return list(store.episodes()), config, stored_learner(store)


def same(a: list, b: list) -> bool:
    return [dataclasses.replace(e, time_s=0.0) for e in a] == [
        dataclasses.replace(e, time_s=0.0) for e in b
    ]


def test_ilrl_run_learner_paper_is_the_python_apis_paper(tmp_path: Path):
    pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
    out = tmp_path / "paper"
    argv = ["run", "single-box", "--learner", "paper", "--episodes", "6", "--seed", "3"]
    assert main([*argv, "--out", str(out), "--quiet", "--no-figures"]) == 0
    episodes, config, learner = stored(out)
    assert learner == "paper" and config.learner.preset == "paper"
    assert config.learner.settings() == LearnerSettings.paper()
    assert same(episodes, api_run("single-box", 3, 6))
    # The preset in a config file runs the same learner under the ilrl name.
    path = tmp_path / "paper.toml"
    path.write_text('[learner]\npreset = "paper"\n')
    other = tmp_path / "configured"
    argv = ["run", "single-box", "--config", str(path), "--episodes", "6", "--seed", "3"]
    assert main([*argv, "--out", str(other), "--quiet", "--no-figures"]) == 0
    assert same(stored(other)[0], episodes)


@pytest.mark.slow
def test_the_paper_row_of_a_sweep_is_the_python_apis_paper(tmp_path: Path, capsys):
    """``ilrl sweep stack --learners ilrl,paper``: the paper's runs, episode for episode,
    and its row of the table, are those of ``LearnerSettings.paper()`` through the API."""
    pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
    out, seeds, episodes = tmp_path / "sweep", (0, 1), 20
    argv = ["sweep", "stack", "--learners", "ilrl,paper", "--seeds", "0-1"]
    argv += ["--episodes", str(episodes), "--workers", "2", "--out", str(out), "--quiet"]
    assert main(argv) == 0
    api = {seed: api_run("stack", seed, episodes) for seed in seeds}
    for seed in seeds:
        swept, config, learner = stored(out / "paper" / f"seed-{seed}")
        assert learner == "paper" and config.learner.settings() == LearnerSettings.paper()
        assert same(swept, api[seed]), f"seed {seed}"
        assert not same(stored(out / "ilrl" / f"seed-{seed}")[0], api[seed])
    with (out / "runs.csv").open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["learner"] == "paper"]
    assert sorted(int(r["seed"]) for r in rows) == list(seeds)
    for row in rows:
        summary = summarize(api[int(row["seed"])])
        assert int(row["teacher_requests"]) == summary["teacher_requests"]
        assert int(row["demonstrations"]) == summary["demonstrations"]
    median = statistics.median(summarize(api[s])["teacher_requests"] for s in seeds)
    paper_row = next(
        line for line in (out / "sweep.md").read_text().splitlines() if line.startswith("| paper ")
    )
    assert f"| {median:g} [" in paper_row
