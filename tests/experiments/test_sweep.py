"""``ilrl.experiments.sweep``: seeds, the table across seeds, and real sweeps on real workers."""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import signal
import sys
from pathlib import Path

import numpy as np
import pytest

from _numerics import threads

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

from ilrl.experiments import default_config, run_experiment
from ilrl.experiments.sweep import (
    METRICS,
    RunTask,
    SweepError,
    SweepRun,
    parse_learners,
    parse_seeds,
    run_one,
    run_sweep,
    sweep_table,
    write_table,
)

EPISODES = 3


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def without_time(path: Path) -> list[dict[str, str]]:
    return [{k: v for k, v in r.items() if k != "time_s"} for r in read_csv(path)]


# ------------------------------------------------------------------ seeds
@pytest.mark.parametrize(
    ("text", "seeds"),
    [
        ("0-19", list(range(20))),
        ("0,3,5-7", [0, 3, 5, 6, 7]),
        ("7", [7]),
        (" 2 , 4-4 ", [2, 4]),
        ("10-12,1", [10, 11, 12, 1]),
    ],
)
def test_parse_seeds(text, seeds):
    assert parse_seeds(text) == seeds


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "no seeds given"),
        ("  ", "no seeds given"),
        ("5-3", "runs backwards; write 3-5"),
        ("0,,2", "bad seed ''"),
        ("-1", "bad seed '-1'"),
        ("a-b", "bad seed 'a-b'"),
        ("1.5", "bad seed '1.5'"),
        ("0-3-5", "bad seed '0-3-5'"),
        ("0-3,2", "seed 2 is given twice"),
    ],
)
def test_bad_seeds_are_refused(text, message):
    with pytest.raises(ValueError, match=message):
        parse_seeds(text)


def test_parse_learners():
    assert parse_learners("ilrl,pure-rl") == ["ilrl", "pure-rl"]
    assert parse_learners(" confidence ") == ["confidence"]
    with pytest.raises(ValueError, match="unknown learner 'greedy'; choose from ilrl"):
        parse_learners("ilrl,greedy")
    with pytest.raises(ValueError, match="given twice"):
        parse_learners("ilrl,ilrl")
    with pytest.raises(ValueError, match="comma-separated list"):
        parse_learners("ilrl,")


# ------------------------------------------------------------------ table
def test_the_table_is_numpys_median_and_percentiles():
    rng = np.random.default_rng(0)
    runs = []
    for learner in ("ilrl", "pure-rl"):
        for seed in range(11):
            row = {"learner": learner, "seed": seed}
            for key, _, _ in METRICS:
                row[key] = float(rng.integers(0, 40)) if key != "wall_time_s" else rng.random()
            runs.append(row)
    runs[3]["success_rate_after_50"] = None  # a run without episodes after 50
    table = sweep_table(runs)
    assert len(table) == 2 * len(METRICS)
    for row in table:
        values = [
            r[row["metric"]]
            for r in runs
            if r["learner"] == row["learner"] and r[row["metric"]] is not None
        ]
        assert row["n"] == len(values)
        assert row["median"] == pytest.approx(np.median(values), abs=0, rel=1e-15)
        assert row["p10"] == pytest.approx(np.percentile(values, 10), rel=1e-15)
        assert row["p90"] == pytest.approx(np.percentile(values, 90), rel=1e-15)
        assert row["min"] == min(values) and row["max"] == max(values)
    assert next(r for r in table if r["metric"] == "success_rate_after_50")["n"] == 10
    empty = sweep_table([{"learner": "ilrl", **{k: None for k, _, _ in METRICS}}])
    assert all(r["n"] == 0 and r["median"] is None for r in empty)


def test_the_markdown_table_and_the_failures(tmp_path: Path):
    def run(learner, seed, requests, status="done", error=None):
        summary = {key: 0 for key, _, _ in METRICS}
        summary.update(teacher_requests=requests, success_rate_after_50=0.5, episodes=150)
        ok = status == "done"
        out = tmp_path / learner / f"seed-{seed}"
        return SweepRun(learner, seed, out, status, error, summary if ok else None)

    runs = [run("ilrl", s, r) for s, r in enumerate([10, 20, 30])]
    runs.append(run("ilrl", 3, 0, "crashed", "its worker process was killed by SIGKILL"))
    table = sweep_table(
        [{"learner": r.learner, **r.summary} for r in runs if r.summary], learners=["ilrl"]
    )
    files, _ = write_table(tmp_path, runs, table)
    md = (tmp_path / "sweep.md").read_text()
    assert "| ilrl | 3/4 | 20 [12, 28] |" in md  # percentiles 10 and 90 of 10, 20, 30
    assert "50.0% [50.0%, 50.0%]" in md
    assert "- ilrl seed 3: crashed: its worker process was killed by SIGKILL" in md
    rows = read_csv(tmp_path / "runs.csv")
    assert [r["status"] for r in rows] == ["done", "done", "done", "crashed"]
    assert rows[3]["teacher_requests"] == "" and rows[0]["dir"] == "ilrl/seed-0"
    stats = read_csv(tmp_path / "sweep.csv")
    requests = next(r for r in stats if r["metric"] == "teacher_requests")
    assert float(requests["median"]) == 20 and requests["n"] == "3"
    assert {p.name for p in files} >= {"runs.csv", "sweep.csv", "sweep.md"}


# ----------------------------------------------------------- real sweeps
def test_a_sweep_runs_every_pair_and_a_rerun_skips_the_finished(tmp_path: Path):
    out = tmp_path / "sweep"
    kw = dict(learners=["always-demo", "pure-rl"], episodes=EPISODES, workers=2)
    result = run_sweep("single-box", out, seeds=[0, 1], **kw)
    assert [(r.learner, r.seed, r.status) for r in result.runs] == [
        ("always-demo", 0, "done"),
        ("always-demo", 1, "done"),
        ("pure-rl", 0, "done"),
        ("pure-rl", 1, "done"),
    ]
    assert not result.failed and not result.interrupted and result.wall_time_s > 0
    for name in ("sweep.json", "runs.csv", "sweep.csv", "sweep.md", "sweep.png"):
        assert (out / name).is_file(), name
    assert (out / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summaries = {}
    for run in result.runs:
        summary = json.loads((out / run.learner / f"seed-{run.seed}" / "summary.json").read_text())
        assert summary["learner"] == run.learner and summary["seed"] == run.seed
        assert summary["episodes"] == EPISODES and summary["complete"]
        assert not (run.out / "fig5_decisions.png").exists()  # no figures by default
        summaries[run.learner, run.seed] = summary
    assert summaries["always-demo", 0]["demonstrations"] == EPISODES
    assert summaries["pure-rl", 1]["teacher_requests"] == 1
    # The table is the statistics of the runs' own summaries.
    for row in read_csv(out / "sweep.csv"):
        values = [summaries[row["learner"], s][row["metric"]] for s in (0, 1)]
        if row["metric"] == "success_rate_after_50":
            assert row["n"] == "0"  # no episode after 50
            continue
        assert float(row["median"]) == pytest.approx(np.median(values))
        assert float(row["p90"]) == pytest.approx(np.percentile(values, 90))
    assert len(read_csv(out / "runs.csv")) == 4

    # The same sweep again: every run is found complete, none runs.
    stamps = {r.seed: (r.out / "summary.json").stat().st_mtime_ns for r in result.runs}
    tables = {name: (out / name).read_text() for name in ("sweep.md", "sweep.csv")}
    runs_before = read_csv(out / "runs.csv")
    again = run_sweep("single-box", out, seeds=[0, 1], **kw)
    assert len(again.skipped) == 4 and again.executed == []
    assert {r.seed: (r.out / "summary.json").stat().st_mtime_ns for r in again.runs} == stamps
    # The no-op rerun writes the same table, byte for byte; runs.csv differs
    # only in each run's status (found complete: skipped).
    for name, text in tables.items():
        assert (out / name).read_text() == text, name
    assert [r["status"] for r in read_csv(out / "runs.csv")] == ["skipped"] * 4
    strip = [{k: v for k, v in r.items() if k != "status"} for r in runs_before]
    assert [{k: v for k, v in r.items() if k != "status"} for r in read_csv(out / "runs.csv")] == (
        strip
    )
    # One more seed: only its runs run.
    more = run_sweep("single-box", out, seeds=[0, 1, 2], **{**kw, "workers": 1})
    assert [(r.learner, r.seed) for r in more.executed] == [("always-demo", 2), ("pure-rl", 2)]
    assert len(more.skipped) == 4 and len(read_csv(out / "runs.csv")) == 6


def flaky_runner(task: RunTask) -> dict:
    """A worker killed midway through one run, and a run that raises."""
    if task.seed == 1:
        run_one(dataclasses.replace(task, episodes=EPISODES - 1))  # commits some episodes
        os.kill(os.getpid(), signal.SIGKILL)
    if task.seed == 2:
        raise RuntimeError("a bug in run 2")
    return run_one(task)


def test_a_killed_worker_is_reported_and_its_run_resumed(tmp_path: Path):
    out = tmp_path / "sweep"
    kw = dict(learners=["pure-rl"], episodes=EPISODES, workers=2)
    result = run_sweep("single-box", out, seeds=[0, 1, 2], runner=flaky_runner, **kw)
    status = {r.seed: (r.status, r.error) for r in result.runs}
    assert status[0] == ("done", None)
    assert status[1] == ("crashed", "its worker process was killed by SIGKILL")
    assert status[2] == ("failed", "RuntimeError: a bug in run 2")
    assert [(r.learner, r.seed) for r in result.failed] == [("pure-rl", 1), ("pure-rl", 2)]
    md = (out / "sweep.md").read_text()
    assert "| pure-rl | 1/3 |" in md and "- pure-rl seed 1: crashed:" in md
    assert [r["status"] for r in read_csv(out / "runs.csv")] == ["done", "crashed", "failed"]

    # Rerun with the real runner: the finished run is skipped, the killed one
    # resumes where its store left off, the failed one runs.
    again = run_sweep("single-box", out, seeds=[0, 1, 2], **kw)
    assert [(r.seed, r.status) for r in again.runs] == [(0, "skipped"), (1, "done"), (2, "done")]
    resumed = json.loads((out / "pure-rl" / "seed-1" / "summary.json").read_text())
    assert resumed["resumed_at_episode"] == EPISODES and resumed["complete"]
    reference = tmp_path / "reference"
    kw = dict(seed=1, episodes=EPISODES, learner="pure-rl", figures=False)
    with threads(1):  # as the sweep's workers: the same summation orders
        run_experiment(default_config("single-box"), reference, **kw)
    assert without_time(out / "pure-rl" / "seed-1" / "episodes.csv") == without_time(
        reference / "episodes.csv"
    )


def test_a_directory_of_another_sweep_is_refused(tmp_path: Path):
    out = tmp_path / "sweep"
    out.mkdir()
    config = dataclasses.replace(default_config("single-box"), episodes=1)
    identity = {
        "experiment": "single-box",
        "teacher": "scripted",
        "config": config.to_dict(),
        "random_workspaces": False,
        "teacher_mistakes_axis": False,
    }
    (out / "sweep.json").write_text(json.dumps({**identity, "learners": [], "seeds": []}))
    message = r"holds a different sweep:\n  - config\.episodes: stored 1, requested 2\n.*--force"
    with pytest.raises(SweepError, match=message):
        run_sweep("single-box", out, seeds=[0], episodes=2, learners=["always-demo"])
    other = config.replace(env={"obstacle_height": 0.2})
    with pytest.raises(SweepError, match=r"config\.env\.obstacle_height: stored 0\.1, requested"):
        run_sweep(other, out, seeds=[0], learners=["always-demo"])
    with pytest.raises(SweepError, match="holds a different sweep"):
        run_sweep("stack", out, seeds=[0], episodes=1, learners=["always-demo"])
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    with pytest.raises(SweepError, match=r"not empty and holds no sweep\.json"):
        run_sweep("single-box", tmp_path / "busy", seeds=[0])
    (out / "bad").mkdir()
    (out / "bad" / "sweep.json").write_text("{not json")
    with pytest.raises(SweepError, match="not a sweep's description"):
        run_sweep("single-box", out / "bad", seeds=[0])
    for kwargs, message in [
        (dict(seeds=[]), "no seeds"),
        (dict(seeds=[0, 0]), "given twice"),
        (dict(seeds=[-1]), "non-negative"),
        (dict(seeds=[0], learners=["greedy"]), "distinct names among ilrl"),
        (dict(seeds=[0], backend="slurm"), "unknown backend 'slurm'"),
        (dict(seeds=[0], ray_address="auto"), "--ray-address needs --backend ray"),
        (dict(seeds=[0], workers=0), "workers must be a positive integer"),
        (dict(seeds=[0], episodes=0), "episodes must be a positive integer"),
    ]:
        with pytest.raises(SweepError, match=message):
            run_sweep("single-box", tmp_path / "new", **kwargs)
    assert not (tmp_path / "new").exists()


def test_a_sweep_over_random_workspaces(tmp_path: Path):
    from ilrl.experiments.sweep import workspace_rows
    from ilrl.tasks.tabletop.plugin import EnvTable, random_workspace

    out = tmp_path / "sweep"
    kw = dict(learners=["pure-rl", "always-demo"], episodes=EPISODES, workers=2)
    result = run_sweep("single-box", out, seeds=[0], workspaces=[5, 9], **kw)
    assert not result.failed
    assert [(r.workspace, r.learner, r.seed) for r in result.runs] == [
        (5, "pure-rl", 0),
        (5, "always-demo", 0),
        (9, "pure-rl", 0),
        (9, "always-demo", 0),
    ]
    for w in (5, 9):
        base = out / f"workspace-{w}"
        env = json.loads((base / "workspace.json").read_text())
        expected = {
            k: list(v) if isinstance(v, tuple) else v
            for k, v in random_workspace(w, EnvTable(max_boxes=1)).items()
        }
        assert {k: env[k] for k in expected} == expected and env["max_boxes"] == 1
        for learner in ("pure-rl", "always-demo"):
            summary = json.loads((base / learner / "seed-0" / "summary.json").read_text())
            assert summary["config"]["env"] == env  # the run ran on that workspace
        # Each workspace's own tables cover its runs only.
        assert [r["learner"] for r in read_csv(base / "runs.csv")] == ["pure-rl", "always-demo"]
        assert "workspace" in (base / "sweep.md").read_text().splitlines()[0]
    rows = read_csv(out / "runs.csv")
    assert [(r["workspace"], r["learner"]) for r in rows] == [
        ("5", "pure-rl"),
        ("5", "always-demo"),
        ("9", "pure-rl"),
        ("9", "always-demo"),
    ]
    # The per-workspace table is the sum and median of the runs' own summaries.
    per = read_csv(out / "workspaces.csv")
    assert per == [
        {k: "" if v is None else str(v) for k, v in row.items()}
        for row in workspace_rows(result.runs)
    ]
    for row in per:
        mine = [
            r for r in rows if r["workspace"] == row["workspace"] and r["learner"] == row["learner"]
        ]
        assert int(row["collisions"]) == sum(int(r["collisions"]) for r in mine)
        assert float(row["teacher_requests"]) == float(mine[0]["teacher_requests"])
    # The figure plots exactly those numbers.
    from ilrl.experiments.sweep import plot_workspaces

    assert (out / "workspaces.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    fig = plot_workspaces(workspace_rows(result.runs))
    top, bottom = fig.axes
    for i, learner in enumerate(["pure-rl", "always-demo"]):
        mine = [r for r in per if r["learner"] == learner]
        assert list(top.lines[i].get_ydata()) == [float(r["teacher_requests"]) for r in mine]
        bars = bottom.containers[i]
        assert [b.get_height() for b in bars] == [int(r["collisions"]) for r in mine]
    md = (out / "sweep.md").read_text()
    assert "2 random workspaces" in md and "## Per workspace" in md
    assert "| 9 | always-demo | 1 | 3 | 0 | 0 |" in md
    # A rerun skips every run; a plain sweep into the same directory is refused.
    again = run_sweep("single-box", out, seeds=[0], workspaces=[5, 9], **kw)
    assert len(again.skipped) == 4
    with pytest.raises(SweepError, match="random_workspaces: stored True, requested False"):
        run_sweep("single-box", out, seeds=[0], **kw)


def test_a_sweep_over_the_teachers_mistakes(tmp_path: Path):
    from ilrl.experiments.sweep import mistake_rows, parse_mistakes

    out = tmp_path / "sweep"
    kw = dict(learners=["always-demo"], episodes=EPISODES, workers=1)
    result = run_sweep("single-box", out, seeds=[0, 1], teacher_mistakes=[0, 0.5], **kw)
    assert not result.failed
    assert [(r.mistakes, r.seed) for r in result.runs] == [(0, 0), (0, 1), (0.5, 0), (0.5, 1)]
    for m in ("0", "0.5"):
        for seed in (0, 1):
            summary = json.loads(
                (
                    out / f"mistakes-{m}" / "always-demo" / f"seed-{seed}" / "summary.json"
                ).read_text()
            )
            assert (
                summary["teacher_mistakes"] == float(m) == summary["config"]["teacher"]["mistakes"]
            )
        # Each ε's own tables cover its runs only.
        assert len(read_csv(out / f"mistakes-{m}" / "runs.csv")) == 2
        assert f"teacher mistakes {m}" in (out / f"mistakes-{m}" / "sweep.md").read_text()
    # One row of the table per learner and ε.
    stats = read_csv(out / "sweep.csv")
    assert {(r["learner"], r["teacher_mistakes"]) for r in stats} == {
        ("always-demo", "0.0"),
        ("always-demo", "0.5"),
    }
    md = (out / "sweep.md").read_text()
    assert "| always-demo (ε = 0) | 2/2 | 3 [3, 3] |" in md
    assert "## Against the teacher's mistakes" in md
    assert "| 0.5 | always-demo | 2 | 3 [3, 3] | 3 [3, 3] | 0 [0, 0] | 0 | 0 |" in md
    rows = mistake_rows(result.runs)
    assert [(r["teacher_mistakes"], r["runs"]) for r in rows] == [(0.0, 2), (0.5, 2)]
    assert read_csv(out / "mistakes.csv") == [
        {k: "" if v is None else str(v) for k, v in row.items()} for row in rows
    ]
    runs = read_csv(out / "runs.csv")
    assert [r["teacher_mistakes"] for r in runs] == ["0.0", "0.0", "0.5", "0.5"]
    assert {r["autonomous_collisions"] for r in runs} == {"0"}
    # A rerun skips every run; a sweep without the axis into the same directory is refused.
    again = run_sweep("single-box", out, seeds=[0, 1], teacher_mistakes=[0, 0.5], **kw)
    assert len(again.skipped) == 4
    with pytest.raises(SweepError, match="teacher_mistakes_axis: stored True, requested False"):
        run_sweep("single-box", out, seeds=[0], **kw)
    assert parse_mistakes("0, 0.05,0.1") == [0.0, 0.05, 0.1]
    for text, message in [
        ("", "give comma-separated probabilities"),
        ("0,x", "item 'x': expected a number"),
        ("1.5", "item '1.5': not in"),
        ("0.1,0.10", "0.1 is given twice"),
    ]:
        with pytest.raises(ValueError, match=message):
            parse_mistakes(text)
    with pytest.raises(SweepError, match="probabilities in \\[0, 1\\], got 2"):
        run_sweep("single-box", out, seeds=[0], teacher_mistakes=[2], **kw)


def test_a_sweep_from_before_the_teacher_table_is_refused_naming_the_table(tmp_path: Path):
    out = tmp_path / "sweep"
    out.mkdir()
    config = dataclasses.replace(default_config("single-box"), episodes=1).to_dict()
    del config["teacher"]  # written before the [teacher] table
    identity = {"experiment": "single-box", "teacher": "scripted", "config": config}
    (out / "sweep.json").write_text(json.dumps({**identity, "random_workspaces": False}))
    with pytest.raises(SweepError, match=r"holds a different sweep:\n.*config\.teacher\."):
        run_sweep("single-box", out, seeds=[0], episodes=1, learners=["always-demo"])


def test_bad_workspaces_are_refused(tmp_path: Path):
    for workspaces, message in [
        ([], "no workspaces given"),
        ([1, 1], "given twice"),
        ([-2], "non-negative"),
        ("3", "must be integers"),
    ]:
        with pytest.raises(SweepError, match=message):
            run_sweep("single-box", tmp_path / "s", seeds=[0], workspaces=workspaces)
    pytest.importorskip("ilrl_sorting", exc_type=ModuleNotFoundError)
    with pytest.raises(SweepError, match="task 'sorting' of experiment 'sorting' has no random"):
        run_sweep("sorting", tmp_path / "s", seeds=[0], workspaces=[0])
    assert not (tmp_path / "s").exists()


def test_force_replaces_the_runs_of_another_sweep(tmp_path: Path):
    out = tmp_path / "sweep"
    kw = dict(seeds=[0], learners=["always-demo"], workers=1)
    run_sweep("single-box", out, episodes=2, **kw)
    with pytest.raises(SweepError, match="holds a different sweep"):
        run_sweep("single-box", out, episodes=1, **kw)
    result = run_sweep("single-box", out, episodes=1, force=True, **kw)
    assert [r.status for r in result.runs] == ["done"]
    summary = json.loads((out / "always-demo" / "seed-0" / "summary.json").read_text())
    assert summary["episodes"] == 1 and summary["resumed_at_episode"] is None
    assert json.loads((out / "sweep.json").read_text())["config"]["episodes"] == 1


def test_run_one_refuses_or_replaces_a_mismatched_run(tmp_path: Path):
    out = tmp_path / "run"
    run_experiment("single-box", out, seed=0, episodes=2, learner="always-demo", figures=False)
    config = dataclasses.replace(default_config("single-box"), episodes=1)
    task = RunTask("always-demo", 0, str(out), config.to_dict(), 1)
    result = run_one(task)
    assert result["status"] == "failed" and "already holds 2" in result["error"]
    result = run_one(dataclasses.replace(task, force=True))
    assert result["status"] == "done" and result["summary"]["episodes"] == 1


def test_the_ray_backend_without_ray_names_the_extra(tmp_path: Path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    with pytest.raises(ImportError, match=r"pip install 'ilrl\[ray\]'"):
        run_sweep("single-box", tmp_path / "s", seeds=[0], backend="ray")
    assert not (tmp_path / "s").exists()


@pytest.mark.slow
def test_the_ray_backend_gives_the_local_runs(tmp_path: Path):
    pytest.importorskip("ray", exc_type=ModuleNotFoundError)
    out = tmp_path / "ray"
    result = run_sweep(
        "single-box", out, seeds=[0, 1], learners=["ilrl"], episodes=5, backend="ray", workers=2
    )
    assert [r.status for r in result.runs] == ["done", "done"], [r.error for r in result.runs]
    for seed in (0, 1):
        reference = tmp_path / f"ref-{seed}"
        with threads(1):  # as the sweep's workers: the same summation orders
            run_experiment("single-box", reference, seed=seed, episodes=5, figures=False)
        assert without_time(out / "ilrl" / f"seed-{seed}" / "episodes.csv") == without_time(
            reference / "episodes.csv"
        )
    assert "| ilrl | 2/2 |" in (out / "sweep.md").read_text()


def test_the_workspace_figure_says_when_no_workspace_collided():
    pytest.importorskip("matplotlib")
    from ilrl.experiments.sweep import plot_workspaces

    def rows(collisions):
        return [
            {"workspace": w, "learner": "ilrl", "runs": 2, "teacher_requests": 14.0,
             "collisions": c, "runs_collided": min(c, 2)}
            for w, c in zip((1000, 1001, 1002), collisions, strict=True)
        ]  # fmt: skip

    _, none = plot_workspaces(rows([0, 0, 0])).axes
    assert [t.get_text() for t in none.texts] == ["no collision in any workspace"]
    assert none.get_ylim() == pytest.approx((0, 1.1))
    _, some = plot_workspaces(rows([0, 3, 1])).axes
    assert len(some.texts) == 0 and some.get_ylim() == pytest.approx((0, 3.3))
    ticks = [t for t in some.get_yticks() if 0 <= t <= 3.3]
    assert ticks == [int(t) for t in ticks] and 3 in ticks
