"""``ilrl.experiments.run``, ``summary``, ``figures`` and ``policy_map`` on real short runs."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)

from ilrl.actions import ActionSequence
from ilrl.experiments import (
    RunError,
    default_config,
    run_experiment,
    summarize,
)
from ilrl.experiments.figures import FIGURES, moving_average
from ilrl.experiments.policy_map import policy_map
from ilrl.experiments.run import OUTPUT_FILES, make_env
from ilrl.files import LOCK_FILENAME
from ilrl.store import SCHEMA_VERSION, STORE_FILENAME, Episode, ExperienceStore
from ilrl.tasks.tabletop.figures import FIGURES as TABLETOP_FIGURES
from ilrl.tasks.tabletop.figures import classify, episode_task, task_config

EPISODES = 12


@pytest.fixture(scope="module")
def short_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run") / "single-box"
    run_experiment("single-box", out, seed=0, episodes=EPISODES)
    return out


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def outcome(row: dict[str, str]) -> str:
    """A CSV row's outcome, from its decision and approval columns."""
    return {
        ("act", ""): "autonomous",
        ("propose", "1"): "proposal_accepted",
        ("propose", "0"): "proposal_rejected",
        ("demonstrate", ""): "demonstration",
    }[row["decision"], row["approved"]]


def demonstrated(row: dict[str, str]) -> bool:
    return outcome(row) in ("demonstration", "proposal_rejected")


def without_time(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [{k: v for k, v in r.items() if k != "time_s"} for r in rows]


# ------------------------------------------------------------------ outputs
def test_a_short_run_writes_every_file(short_run: Path):
    pictures = [*FIGURES.values(), *TABLETOP_FIGURES]
    for name in (STORE_FILENAME, "episodes.csv", "summary.json", "config.toml", *pictures):
        path = short_run / name
        assert path.is_file() and path.stat().st_size > 0, name
    for name in pictures:
        assert (short_run / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def stored_episodes(run: Path) -> list[Episode]:
    with ExperienceStore.open(run / STORE_FILENAME, read_only=True) as store:
        return list(store.episodes())


def test_the_written_figures_are_those_of_the_stored_episodes(short_run: Path, tmp_path: Path):
    from ilrl.experiments.figures import write_run_figures

    write_run_figures(tmp_path, stored_episodes(short_run), default_config("single-box"))
    for name in FIGURES.values():
        assert (tmp_path / name).read_bytes() == (short_run / name).read_bytes(), name


def _lines(ax) -> dict[str, tuple[list[float], list[float]]]:
    return {line.get_label(): (list(line.get_xdata()), list(line.get_ydata())) for line in ax.lines}


def test_fig5_plots_the_decisions_and_running_counts_of_the_csv(short_run: Path):
    from ilrl.experiments.figures import DECISION_COLORS, plot_decisions

    rows = read_csv(short_run / "episodes.csv")
    fig = plot_decisions(stored_episodes(short_run))
    top, bottom = fig.axes
    # One bar per episode, at its episode, in the colour of its decision.
    bars: dict[str, list[float]] = {}
    for patch in top.patches:
        color = "#{:02x}{:02x}{:02x}".format(*(round(255 * c) for c in patch.get_facecolor()[:3]))
        bars.setdefault(color, []).append(patch.get_x() + patch.get_width() / 2)
    for decision, color in DECISION_COLORS.items():
        expected = [int(r["episode"]) for r in rows if outcome(r) == decision]
        assert sorted(bars.get(color, [])) == pytest.approx(expected), decision
    # The running counts, recomputed from the CSV.
    asked = demos = colls = 0
    expected_asked, expected_demos, expected_colls = [], [], []
    for r in rows:
        asked += r["decision"] != "act"
        demos += demonstrated(r)
        colls += r["collision"] == "1"
        expected_asked.append(asked)
        expected_demos.append(demos)
        expected_colls.append(colls)
    lines = _lines(bottom)
    episodes = [int(r["episode"]) for r in rows]
    for label, expected in [
        (f"teacher requests ({asked})", expected_asked),
        (f"demonstrations ({demos})", expected_demos),
        (f"collisions ({colls})", expected_colls),
    ]:
        assert lines[label] == (episodes, expected), label
    failed = [int(r["episode"]) for r in rows if r["success"] == "0" and r["collision"] == "0"]
    assert _lines(top).get("failed", ([], []))[0] == failed


def test_fig6_plots_the_rewards_and_their_moving_average(short_run: Path):
    from ilrl.experiments.figures import plot_rewards

    rows = read_csv(short_run / "episodes.csv")
    lines = _lines(plot_rewards(stored_episodes(short_run), window=3).axes[0])
    labels = {
        "demonstration": "demonstration",
        "proposal_rejected": "proposal rejected, then demonstrated",
        "proposal_accepted": "proposal accepted",
        "autonomous": "autonomous",
    }
    for decision, label in labels.items():
        points = [(int(r["episode"]), float(r["reward"])) for r in rows if outcome(r) == decision]
        x, y = lines.get(label, ([], []))
        assert x == [n for n, _ in points], label
        assert y == pytest.approx([reward for _, reward in points]), label
    rewards = [float(r["reward"]) for r in rows]
    trailing = [
        sum(rewards[max(0, i - 2) : i + 1]) / (i + 1 - max(0, i - 2)) for i in range(len(rewards))
    ]
    x, y = lines["moving average (3 episodes)"]
    assert x == list(range(1, EPISODES + 1)) and y == pytest.approx(trailing)


def test_fig2_draws_every_demonstration_and_counts_lifts_and_pushes(short_run: Path):
    from ilrl.tasks.tabletop.figures import plot_demonstrations, task_config

    rows = [r for r in read_csv(short_run / "episodes.csv") if demonstrated(r)]
    config = task_config(default_config("single-box").env)
    fig = plot_demonstrations(stored_episodes(short_run), config)
    (ax,) = fig.axes
    labels = sorted(int(t.get_text()) for t in ax.texts if t.get_text().isdigit())
    assert labels == [int(r["episode"]) for r in rows]
    lifted = sum(" displace:" in f" {r['executed']}" for r in rows)
    pushed = sum(" push:" in f" {r['executed']}" for r in rows)
    assert ax.get_title().startswith(
        f"Demonstrations: {len(rows)} (lifted in {lifted}, pushed in {pushed})"
    )


def test_summary_agrees_with_the_csv(short_run: Path):
    rows = read_csv(short_run / "episodes.csv")
    summary = json.loads((short_run / "summary.json").read_text())
    assert len(rows) == EPISODES == summary["episodes"]
    assert [int(r["episode"]) for r in rows] == list(range(1, EPISODES + 1))
    decisions = [outcome(r) for r in rows]
    asked = [int(r["episode"]) for r in rows if r["decision"] != "act"]
    demos = [int(r["episode"]) for r in rows if demonstrated(r)]
    assert list(rows[0])[1:7] == ["start_x", "start_y", "target_x", "target_y", "n_boxes", "box"]
    assert summary["teacher_requests"] == len(asked)
    assert summary["demonstrations"] == len(demos) >= 1  # the first episode has no experience
    assert summary["accepted_proposals"] == decisions.count("proposal_accepted")
    assert summary["collisions"] == sum(r["collision"] == "1" for r in rows)
    assert summary["failures"] == sum(r["success"] == "0" for r in rows)
    assert summary["last_teacher_episode"] == max(asked)
    assert summary["last_demonstration_episode"] == max(demos)
    rewards = [float(r["reward"]) for r in rows]
    assert summary["mean_reward_last_50"] == pytest.approx(sum(rewards) / len(rewards))
    assert summary["success_rate_after_50"] is None  # no episode after 50
    assert summary["complete"] and summary["requested_episodes"] == EPISODES
    assert summary["resumed_at_episode"] is None
    times = summary["time_breakdown_s"]
    assert {"simulation", "model", "teacher"} <= times.keys()
    assert summary["wall_time_s"] == pytest.approx(sum(times.values()), rel=1e-6)
    assert summary["config"] == default_config("single-box").to_dict()


def test_the_config_file_reproduces_the_settings(short_run: Path):
    from ilrl.experiments import load_config

    assert load_config(short_run / "config.toml", "single-box") == default_config("single-box")


def test_resuming_a_complete_run_runs_nothing_and_keeps_the_episodes(
    short_run: Path, tmp_path: Path
):
    # On a copy: resuming rewrites summary.json, and the module's run is shared.
    run = shutil.copytree(short_run, tmp_path / "run")
    before = read_csv(run / "episodes.csv")
    result = run_experiment("single-box", run, seed=0, episodes=EPISODES, resume=True)
    assert result.episodes_run == 0 and result.resumed_at == EPISODES + 1
    assert read_csv(run / "episodes.csv") == before
    with pytest.raises(RunError, match=f"already holds {EPISODES}"):
        run_experiment("single-box", run, seed=0, episodes=EPISODES - 1, resume=True)


def test_same_seed_same_episodes(short_run: Path, tmp_path: Path):
    run_experiment("single-box", tmp_path / "again", seed=0, episodes=EPISODES, figures=False)
    a = without_time(read_csv(short_run / "episodes.csv"))
    b = without_time(read_csv(tmp_path / "again" / "episodes.csv"))
    assert a == b


# ---------------------------------------------------------------- refusals
def test_an_existing_run_is_not_overwritten(short_run: Path):
    with pytest.raises(RunError, match=r"already holds a run.*--resume.*--force"):
        run_experiment("single-box", short_run, seed=0, episodes=2)


def test_resume_checks_the_run(tmp_path: Path):
    config = default_config("single-box")
    store_dir = tmp_path / "r"
    ExperienceStore.create(
        store_dir / STORE_FILENAME,
        experiment="single-box",
        seed=0,
        config={**config.to_dict(), "teacher_kind": "scripted"},
    ).close()
    with pytest.raises(RunError, match="seed: stored 0, requested 1"):
        run_experiment("single-box", store_dir, seed=1, resume=True)
    with pytest.raises(RunError, match="holds a 'single-box' run, not 'stack'"):
        run_experiment("stack", store_dir, seed=0, resume=True)
    other = default_config("single-box").replace(env={"obstacle_height": 0.2})
    with pytest.raises(RunError, match=r"env\.obstacle_height: stored 0\.1, requested 0\.2"):
        run_experiment(other, store_dir, seed=0, resume=True)
    with pytest.raises(RunError, match="teacher_kind: stored 'scripted', requested 'terminal'"):
        run_experiment("single-box", store_dir, seed=0, resume=True, teacher="terminal")
    with pytest.raises(RunError, match="nothing to resume"):
        run_experiment("single-box", tmp_path / "empty", seed=0, resume=True)
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / STORE_FILENAME).write_text("not a database")
    with pytest.raises(RunError, match="not an ilrl experience store"):
        run_experiment("single-box", tmp_path / "bad", seed=0, resume=True)
    with pytest.raises(RunError, match="not both"):
        run_experiment("single-box", store_dir, seed=0, resume=True, force=True)
    with pytest.raises(RunError, match="seed must be a non-negative integer"):
        run_experiment("single-box", tmp_path / "x", seed=-1)
    with pytest.raises(RunError, match="unknown teacher"):
        run_experiment("single-box", tmp_path / "x", teacher="robot")


def test_force_replaces_only_the_runs_own_files(tmp_path: Path):
    out = tmp_path / "f"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    (out / "notes.txt").write_text("mine")
    with pytest.raises(RunError, match=r"already holds a run \(summary\.json\)"):
        run_experiment("single-box", out, episodes=1)
    run_experiment("single-box", out, episodes=1, force=True, figures=False)
    assert (out / "notes.txt").read_text() == "mine"
    assert json.loads((out / "summary.json").read_text())["episodes"] == 1
    assert not (out / FIGURES["fig5"]).exists()
    assert set(OUTPUT_FILES) >= {p.name for p in out.iterdir()} - {"notes.txt", LOCK_FILENAME}


# ------------------------------------------------------------------- pieces
def test_make_env_follows_the_env_config():
    config = default_config("stack").replace(
        env={
            "obstacle_center": [0.4, 0.6],
            "obstacle_size": [0.1, 0.3],
            "obstacle_height": 0.15,
            "max_boxes": 2,
            "store_a": [0.1, 0.1],
            "store_b": [0.9, 0.1],
        }
    )
    env = make_env(config)
    try:
        c = env.unwrapped.config
        assert c.obstacle_center == (0.4, 0.6) and c.obstacle_size == (0.1, 0.3)
        assert c.obstacle_height == 0.15 and c.max_boxes == 2
        assert c.storage == ((0.1, 0.1), (0.9, 0.1))
        assert task_config(config.env) == c
    finally:
        env.close()


def _episode(n: int, decision: str, reward: float, **kw) -> Episode:
    seq = ActionSequence.parse("grasp:start_0 push:target_0 retract:rest")
    proposal = kw.pop("proposal", seq if decision == "proposal_accepted" else None)
    if decision == "demonstration" and proposal is not None:
        decision = "proposal_rejected"
    kind, approved = {
        "autonomous": ("act", None),
        "proposal_accepted": ("propose", True),
        "proposal_rejected": ("propose", False),
        "demonstration": ("demonstrate", None),
    }[decision]
    return Episode(
        episode=n,
        state=(0.2, 0.3, 0.8, 0.7, 0.5, 0.0),
        decision=kind,
        approved=approved,
        proposal=proposal,
        executed=seq,
        reward=reward,
        success=kw.pop("success", reward > 0),
        decision_score=None,
        time_s=0.5,
        metrics={"collision": kw.pop("collision", reward < 0), "work": 0.1},
    )


def test_summarize_counts():
    seq = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")
    eps = [_episode(1, "demonstration", 0.8)]
    eps += [_episode(n, "proposal_accepted", 0.9) for n in range(2, 30)]
    eps += [_episode(30, "demonstration", 0.7, proposal=seq)]
    # An approved proposal that collided (a teacher's mistake) is not the learner's own collision.
    eps[1] = _episode(2, "proposal_accepted", -1.0)
    eps += [_episode(n, "autonomous", 0.6) for n in range(31, 52)]
    eps += [_episode(52, "autonomous", -1.0), _episode(53, "autonomous", 0.0)]
    eps += [_episode(n, "autonomous", 0.5) for n in range(54, 101)]
    s = summarize(eps)
    assert s["episodes"] == 100
    assert s["teacher_requests"] == 30 == s["teacher_requests_first_50"]
    assert s["demonstrations"] == 2 and s["rejected_proposals"] == 1
    assert s["accepted_proposals"] == 28 and s["autonomous"] == 70
    assert s["collisions"] == 2 and s["failures"] == 3 and s["autonomous_collisions"] == 1
    assert s["last_teacher_episode"] == 30 and s["last_demonstration_episode"] == 30
    assert s["demonstration_episodes"] == [1, 30]
    assert s["mean_reward_last_50"] == pytest.approx((0.6 - 1.0 + 0.0 + 47 * 0.5) / 50)
    assert s["success_rate_after_50"] == pytest.approx(48 / 50)
    assert s["collisions_after_50"] == 1 and s["nonpositive_rewards_after_50"] == 2
    assert summarize([])["last_teacher_episode"] is None


def test_moving_average_and_episode_task():
    assert moving_average([1, 2, 3, 4], window=2).tolist() == [1, 1.5, 2.5, 3.5]
    tc = task_config(default_config("stack").env)
    task = episode_task(_episode(1, "autonomous", 0.5), tc)
    assert task.n_boxes == 2 and task.box_index == 0
    assert task.start.tolist() == [0.2, 0.3] and task.target.tolist() == [0.8, 0.7]


def test_classify():
    assert classify(ActionSequence.parse("grasp:start_0 push:target_0 retract:rest")) == "push"
    assert classify(ActionSequence.parse("grasp:start_0 displace:target_0")) == "lift"
    assert classify(ActionSequence.parse("grasp:start_0 retract:rest")) == "none"
    mixed = "grasp:start_1 displace:store_a_0 grasp:start_0 push:target_0"
    assert classify(ActionSequence.parse(mixed)) == "lift+push"


def reference_policy_map(run: Path, start, grid: int, stages) -> dict:
    """The policy map recomputed from the stored episodes, without ``policy_map``.

    The grid from its definition, the targets the env accepts, and per stage a
    learner that has seen exactly the first ``k`` stored episodes, asked what it
    would do; the strategy read off the sequence's primitives.
    """
    from ilrl.experiments.run import make_learner
    from ilrl.tasks.tabletop import PrimitiveLibrary

    config = default_config("single-box")
    episodes = stored_episodes(run)
    env = make_env(config)
    try:
        model = env.unwrapped.task_model
        m = model.config.sample_margin
        axis = [m + i * (1 - 2 * m) / (grid - 1) for i in range(grid)]
        targets = [(x, y) for y in axis for x in axis if model.inadmissible((x, y), start) is None]
        # SPEC section 1's state of a one-box stack: start, target, then 0, 0.
        states = [np.array([*start, *t, 0.0, 0.0]) for t in targets]
        maps, asked = {}, {}
        for k in stages:
            learner = make_learner(env, None, PrimitiveLibrary.default(), config, seed=0)
            learner.replay(episodes[:k])
            strategies, proposals = [], []
            for state in states:
                plan = learner.plan(learner.features(state))
                if plan.kind != "act":
                    strategies.append("ask")
                    proposals.append(None if plan.sequence is None else str(plan.sequence))
                    continue
                proposals.append(None)
                prims = {token.split(":")[0] for token in str(plan.sequence).split()}
                lift, push = "displace" in prims, "push" in prims
                strategies.append(
                    "lift+push" if lift and push else "lift" if lift else "push" if push else "none"
                )
            maps[k] = strategies
            asked[k] = proposals
        return {"targets": targets, "strategies": maps, "proposals": asked}
    finally:
        env.close()


def test_policy_map_of_a_short_run(short_run: Path):
    start, grid = (0.2, 0.5), 5
    pm = policy_map(short_run, start=start, grid=grid, after=(60, 2, EPISODES))
    assert pm.after == [2, EPISODES]  # sorted; no stage beyond the stored episodes
    assert pm.episodes == EPISODES and pm.start == start and pm.n_boxes == 1
    reference = reference_policy_map(short_run, start, grid, [2, EPISODES])
    np.testing.assert_allclose(pm.targets, reference["targets"], rtol=0, atol=1e-12)
    assert len(pm.targets) + len(pm.skipped) == grid * grid and pm.skipped  # the obstacle
    assert pm.strategies == reference["strategies"]
    assert pm.proposals == reference["proposals"]
    # The stages differ: a map of all episodes at every stage would be caught.
    assert pm.strategies[2] != pm.strategies[EPISODES]
    rows = read_csv(short_run / "episodes.csv")
    for k in pm.after:
        assert pm.demonstrations[k] == sum(demonstrated(r) for r in rows[:k])
        for strategy, seq, proposal in zip(
            pm.strategies[k], pm.sequences[k], pm.proposals[k], strict=True
        ):
            assert (strategy == "ask") == (seq is None)
            assert seq is None or proposal is None
            assert seq is None or classify(seq) == strategy
    data = json.loads(json.dumps(pm.to_dict()))
    assert data["strategies"] == {str(k): v for k, v in pm.strategies.items()}
    assert data["targets"] == pm.targets.tolist()
    with pytest.raises(ValueError, match="not admissible"):
        policy_map(short_run, start=(0.5, 0.5))
    # A stage beyond the run's episodes alone: the map of all of them.
    assert policy_map(short_run, grid=grid, start=start, after=(99,)).after == [EPISODES]


def test_fig3_plots_the_policy_map(short_run: Path):
    from ilrl.tasks.tabletop.figures import STRATEGY_COLORS, plot_policy_map, task_config

    pm = policy_map(short_run, grid=4, after=(2, EPISODES))
    fig = plot_policy_map(pm, task_config(default_config("single-box").env))
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert len(panels) == len(pm.after)
    for ax, k in zip(panels, pm.after, strict=True):
        strategies = pm.strategies[k]
        counts = {s: strategies.count(s) for s in ("lift", "push", "ask")}
        assert ax.get_title().endswith(
            f"lift {counts['lift']}, push {counts['push']}, ask {counts['ask']}"
        )
        assert ax.get_title().startswith(f"after {k} episodes ({pm.demonstrations[k]} demonstr")
        # One marker per target, where the target is, shaped by its strategy.
        markers = [
            (line.get_marker(), line.get_xdata()[0], line.get_ydata()[0])
            for line in ax.lines
            if len(line.get_xdata()) == 1 and line.get_zorder() == 4
        ]
        shape = {"ask": "o", "none": "x"}
        expected = [
            (shape.get(s, "s"), x, y) for (x, y), s in zip(pm.targets, strategies, strict=True)
        ]
        assert [m for m, _, _ in markers] == [m for m, _, _ in expected]
        assert [(x, y) for _, x, y in markers] == [(x, y) for _, x, y in expected]
        squares = [line for line in ax.lines if line.get_marker() == "s" and line.get_zorder() == 4]
        for line, s in zip(
            squares, [s for s in strategies if shape.get(s, "s") == "s"], strict=True
        ):
            assert line.get_color() == STRATEGY_COLORS[s]


def test_a_store_of_an_older_version_is_refused_naming_both_versions(tmp_path: Path):
    import sqlite3

    out = tmp_path / "old"
    run_experiment("single-box", out, seed=4, episodes=2, figures=False)
    with sqlite3.connect(out / STORE_FILENAME) as db:
        db.execute("PRAGMA user_version=1")
        db.execute("UPDATE meta SET value = '1' WHERE key = 'schema_version'")
    with pytest.raises(
        RunError, match=rf"older ilrl \(store schema 1; this ilrl reads schema {SCHEMA_VERSION}\)"
    ):
        run_experiment("single-box", out, seed=4, episodes=4, figures=False, resume=True)


# ------------------------------------------------------------- the teacher
def test_the_teacher_table_wraps_the_scripted_teacher_and_a_resume_repeats_its_mistakes(
    tmp_path: Path,
):
    pytest.importorskip("ilrl_sorting", exc_type=ModuleNotFoundError)
    config = default_config("sorting-sturdy").replace(teacher={"mistakes": 0.3})
    kw = dict(seed=2, figures=False)
    whole = run_experiment(config, tmp_path / "whole", episodes=30, **kw)
    assert whole.summary["teacher_mistakes"] == 0.3 and whole.summary["teacher_approves"] == "any"
    assert whole.summary["config"]["teacher"] == {"mistakes": 0.3, "approves": "any"}
    run_experiment(config, tmp_path / "part", episodes=12, **kw)
    resumed = run_experiment(config, tmp_path / "part", episodes=30, resume=True, **kw)
    assert resumed.resumed_at == 13
    rows = [
        {k: v for k, v in r.items() if k != "time_s"}
        for r in csv.DictReader((tmp_path / "part" / "episodes.csv").open())
    ]
    assert rows == [
        {k: v for k, v in r.items() if k != "time_s"}
        for r in csv.DictReader((tmp_path / "whole" / "episodes.csv").open())
    ]
    perfect = run_experiment("sorting-sturdy", tmp_path / "perfect", episodes=30, **kw)
    assert perfect.summary["teacher_mistakes"] == 0.0
    assert perfect.summary["teacher_requests"] != whole.summary["teacher_requests"] or (
        perfect.summary["demonstration_episodes"] != whole.summary["demonstration_episodes"]
    )
    with ExperienceStore.open(tmp_path / "whole" / STORE_FILENAME, read_only=True) as store:
        assert store.meta.config["teacher_kind"] == "scripted"
        assert store.meta.config["teacher"]["mistakes"] == 0.3
    other = config.replace(teacher={"mistakes": 0.1})
    with pytest.raises(RunError, match=r"teacher\.mistakes: stored 0\.3, requested 0\.1"):
        run_experiment(other, tmp_path / "whole", episodes=31, resume=True, **kw)


def test_the_teacher_table_is_for_the_scripted_teacher(tmp_path: Path):
    config = default_config("single-box").replace(teacher={"approves": "own-plan"})
    message = r"^the \[teacher\] table .* changes the scripted teacher only, not the terminal one"
    with pytest.raises(RunError, match=message):
        run_experiment(config, tmp_path, teacher="terminal")
    assert not (tmp_path / STORE_FILENAME).exists()


def test_a_teacher_without_the_hooks_is_refused_in_one_line():
    from ilrl.experiments.run import wrap_teacher

    class Bare:
        def demonstrate(self, env): ...

        def judge(self, env, sequence): ...

    config = default_config("single-box").replace(teacher={"mistakes": 0.1})
    with pytest.raises(RunError, match=r"^\[teacher\]: Bare has no plan\(\) hook, which Fallib"):
        wrap_teacher(Bare(), config, 0)
    assert wrap_teacher(bare := Bare(), default_config("single-box"), 0) is bare
