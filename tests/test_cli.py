"""The ``ilrl`` command: ``run`` (with a real killed and resumed subprocess), ``policy-map``."""

from __future__ import annotations

import csv
import io
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ilrl.cli import main
from ilrl.experiments import default_config
from ilrl.store import STORE_FILENAME, ExperienceStore, StoreError
from ilrl.tasks.base import TeacherRequest

SRC = Path(__file__).resolve().parents[1] / "src"
SEQUENCE = "grasp:start_0 displace:target_0 retract:rest"


def needs_sim():
    pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
    pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)


def rows_without_time(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return [{k: v for k, v in r.items() if k != "time_s"} for r in csv.DictReader(f)]


def fake_run(out: Path, experiment: str = "single-box", seed: int = 0) -> None:
    """A store as ``ilrl run`` creates it, without running anything."""
    ExperienceStore.create(
        out / STORE_FILENAME,
        experiment=experiment,
        seed=seed,
        config={**default_config(experiment).to_dict(), "teacher_kind": "scripted"},
    ).close()


# ------------------------------------------------------------------ demo
@pytest.mark.parametrize("max_length", [3, 12])
def test_demo_prints_the_space_the_encoding_and_the_neighbourhood(max_length, capsys):
    """``ilrl demo`` (``make demo``), against the vocabulary and a brute-force count."""
    from ilrl.tasks.tabletop.vocabulary import PRIMITIVES, REFERENCES

    assert main(["demo", "--max-length", str(max_length)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == (
        f"action space: {len(PRIMITIVES)} primitives, {len(REFERENCES)} reference points, "
        f"max_length={max_length}"
    )
    # The single-box teacher's plan for the task of seed 0, from the plugin itself.
    from ilrl.tasks.registry import find_experiment

    task, experiment = find_experiment("single-box")
    env = task.make_env(task.env_table(**experiment.env), max_length=max_length)
    env.reset(seed=0)
    plan = task.make_teacher(TeacherRequest("scripted", env, task.make_segmenter(), 0)).plan(env)
    env.close()
    steps = [(step.primitive, step.reference) for step in plan]
    assert len(set(steps)) == len(steps) == 3  # the count below is for three distinct steps
    assert lines[1] == f"sequence:   {plan} (the single-box teacher's plan for its task of seed 0)"
    # Primitive ids, then reference ids, each padded with -1 to max_length.
    pad = [-1] * (max_length - len(steps))
    ids = [PRIMITIVES.index(p) for p, _ in steps] + pad
    ids += [REFERENCES.index(r) for _, r in steps] + pad
    assert lines[2] == f"encoding:   {ids}"
    # One edit of three distinct steps over V = |P| * |R| steps: 3 (V - 1)
    # substitutions, 3 deletions and, below max_length, the 4 V insertions less
    # the 3 that repeat a step next to itself.
    V = len(PRIMITIVES) * len(REFERENCES)
    count = 3 * (V - 1) + 3 + (4 * V - 3 if max_length > 3 else 0)
    assert lines[3].startswith(f"one-edit neighbourhood: {count} sequences, e.g. ")
    example = lines[3].split("e.g. ")[1].split()
    assert len(example) in (2, 3, 4) and example != str(plan).split()


def test_the_demo_command_runs_as_make_demo_runs_it():
    proc = subprocess.run(
        [sys.executable, "-m", "ilrl.cli", "demo"],
        env={**os.environ, "PYTHONPATH": str(SRC)},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("action space: 4 primitives, 13 reference points, max_length=12")
    assert "one-edit neighbourhood: 361 sequences" in proc.stdout


# ---------------------------------------------------------------- errors
@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["run", "stack", "--episodes", "0"], "expected a positive integer, got 0"),
        (["run", "stack", "--seed", "-3"], "expected a non-negative integer"),
        (["run", "stacks"], "unknown experiment 'stacks' (did you mean 'stack'?)"),
        (["policy-map", "x", "--start", "0.2", "1.5"], "expected a number in [0, 1]"),
        (["run", "stack", "--teacher-mistakes", "2"], "expected a number in [0, 1], got 2"),
        (["run", "stack", "--teacher-approves", "mine"], "invalid choice: 'mine'"),
        (
            ["sweep", "stack", "--seeds", "0", "--out", "s", "--teacher-mistakes", "0,0"],
            "teacher mistakes 0 is given twice in '0,0'",
        ),
    ],
)
def test_bad_arguments(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def run_cli(argv: list[str], capsys) -> tuple[int, str, str]:
    rc = main(argv)
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def test_bad_config_files(tmp_path: Path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[learner]\ntheta = -1\nthetta = 2\n")
    rc, _, err = run_cli(
        ["run", "stack", "--config", str(bad), "--out", str(tmp_path / "o")], capsys
    )
    assert rc == 2
    assert "bad --config" in err and str(bad) in err
    assert "[learner] theta: must be in (0, 1e+06], got -1" in err and "did you mean 'theta'" in err
    rc, _, err = run_cli(["run", "stack", "--config", str(tmp_path / "none.toml")], capsys)
    assert rc == 2 and "does not exist" in err
    assert not (tmp_path / "o").exists()


def test_an_unknown_teacher_is_named_with_the_tasks_own(tmp_path: Path, capsys):
    rc, _, err = run_cli(["run", "stack", "--teacher", "robot", "--out", str(tmp_path)], capsys)
    assert rc == 2 and "unknown teacher 'robot'; choose one of scripted, terminal" in err


def test_an_installed_plugins_experiment_runs_from_the_command_line(tmp_path: Path, capsys):
    """The example plugin (examples/ilrl-sorting, which make install installs), by entry point."""
    pytest.importorskip("ilrl_sorting", exc_type=ModuleNotFoundError)
    rc, out, _ = run_cli(["tasks"], capsys)
    assert rc == 0 and "sorting: " in out and "ilrl run sorting " in out
    rc, _, err = run_cli(
        [
            "run",
            "sorting",
            "--episodes",
            "6",
            "--seed",
            "3",
            "--out",
            str(tmp_path / "s"),
            "--quiet",
        ],
        capsys,
    )
    assert rc == 0, err
    with ExperienceStore.open(tmp_path / "s" / STORE_FILENAME, read_only=True) as store:
        assert store.meta.config["task"] == "sorting" and len(store) == 6
    header = (tmp_path / "s" / "episodes.csv").read_text().splitlines()[0].split(",")
    assert header[1:5] == ["kind", "item_x", "tote_x", "fragile"]  # the plugin's layout names
    summary = json.loads((tmp_path / "s" / "summary.json").read_text())
    assert summary["episodes"] == 6 and summary["teacher_requests"] >= 1


def test_the_command_starts_without_torch():
    """So that --help, a bad argument and Ctrl-C at start-up answer at once."""
    code = "import sys, ilrl.cli; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_tasks_lists_the_installed_plugins_and_their_experiments(capsys):
    rc, out, _ = run_cli(["tasks"], capsys)
    assert rc == 0
    assert "\ntabletop: " in f"\n{out}"
    assert "ilrl run single-box" in out and "ilrl run stack" in out
    assert "obstacle_height" in out and "teachers: scripted, terminal" in out


def test_refusals(tmp_path: Path, capsys):
    needs_sim()
    out = tmp_path / "run"
    fake_run(out)
    rc, _, err = run_cli(["run", "single-box", "--out", str(out)], capsys)
    assert rc == 2 and "already holds a run (experience.sqlite)" in err and "--force" in err
    rc, _, err = run_cli(["run", "single-box", "--out", str(out), "--resume", "--force"], capsys)
    assert rc == 2 and "not both" in err
    rc, _, err = run_cli(
        ["run", "single-box", "--out", str(out), "--resume", "--seed", "4"], capsys
    )
    assert rc == 2 and "seed: stored 0, requested 4" in err
    notastore = tmp_path / "other"
    notastore.mkdir()
    (notastore / STORE_FILENAME).write_bytes(b"hello")
    rc, _, err = run_cli(["run", "single-box", "--out", str(notastore), "--resume"], capsys)
    assert rc == 2 and "not an ilrl experience store" in err
    rc, _, err = run_cli(["run", "single-box", "--out", str(tmp_path / "new"), "--resume"], capsys)
    assert rc == 2 and "nothing to resume" in err
    rc, _, err = run_cli(["policy-map", str(tmp_path / "new")], capsys)
    assert rc == 2 and "no experience store" in err
    rc, _, err = run_cli(["policy-map", str(notastore)], capsys)
    assert rc == 2 and "not an ilrl experience store" in err
    rc, _, err = run_cli(["policy-map", str(out)], capsys)
    assert rc == 2 and "holds no episode" in err


# ------------------------------------------------------------- real runs
def test_run_report_and_policy_map(tmp_path: Path, capsys):
    needs_sim()
    out = tmp_path / "sb"
    rc, stdout, _ = run_cli(
        ["run", "single-box", "--episodes", "4", "--seed", "1", "--out", str(out)], capsys
    )
    assert rc == 0
    assert "single-box, seed 1: 4 episodes" in stdout
    assert "wall time" in stdout and "simulation" in stdout and "model" in stdout
    assert "teacher" in stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes"] == 4 and summary["seed"] == 1
    rc, stdout, _ = run_cli(["policy-map", str(out), "--grid", "3", "--after", "2", "4"], capsys)
    assert rc == 0, stdout
    # The map written is the library's map of the run (checked against an
    # independent reference in tests/experiments/test_run.py), with its figure.
    from ilrl.experiments.policy_map import policy_map

    data = json.loads((out / "policy_map.json").read_text())
    assert data == json.loads(json.dumps(policy_map(out, grid=3, after=(2, 4)).to_dict()))
    assert data["after"] == [2, 4] and len(data["strategies"]["4"]) == len(data["targets"])
    assert (out / "fig3_policy_map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rc, _, err = run_cli(["run", "single-box", "--episodes", "4", "--out", str(out)], capsys)
    assert rc == 2 and "already holds a run" in err


def test_quiet_prints_nothing(tmp_path: Path, capsys):
    needs_sim()
    rc, stdout, stderr = run_cli(
        ["run", "single-box", "--episodes", "1", "--out", str(tmp_path), "--quiet", "--no-figures"],
        capsys,
    )
    assert rc == 0 and stdout == ""
    assert "ep/s" not in stderr  # no progress bar
    assert not (tmp_path / "fig5_decisions.png").exists()


def test_terminal_teacher_through_stdin(tmp_path: Path, capsys, monkeypatch):
    needs_sim()
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    # Episode 1 has no experience: a demonstration (the typed sequence). Episode
    # 2 asks again (one success is not enough to act alone); then the input ends
    # and the teacher quits. (With a "y" for episode 2, episode 3 acts alone and
    # the run completes.)
    monkeypatch.setattr(sys, "stdin", io.StringIO(f"{SEQUENCE}\n"))
    out = tmp_path / "t"
    argv = ["run", "single-box", "--episodes", "3", "--teacher", "terminal", "--out", str(out)]
    rc, stdout, stderr = run_cli([*argv, "--no-figures"], capsys)
    assert rc == 3  # the run is incomplete: not 0 (issue 16)
    assert "Demonstrate: type a sequence" in stdout
    assert "episode 1: demonstration" in stdout
    assert "teacher quit" in stderr and "--episodes 3 --resume --teacher terminal" in stderr
    with ExperienceStore.open(out / STORE_FILENAME, read_only=True) as store:
        episodes = list(store.episodes())
        assert len(episodes) == 1
        assert episodes[0].outcome == "demonstration"
        assert str(store.demonstration(1).intended) == SEQUENCE
        assert str(episodes[0].executed) == SEQUENCE
        assert store.meta.config["teacher_kind"] == "terminal"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] == "teacher quit" and not summary["complete"]
    assert summary["teacher"] == "terminal"


def _default_sigint() -> None:
    """In the child: SIGINT as a terminal gives it (default handling, not blocked).

    A child inherits an ignored or blocked SIGINT from the process that starts
    it, and a test worker may have either; Python then never raises
    KeyboardInterrupt and the Ctrl-C under test would not be one.
    """
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def _wait_for_episodes(proc: subprocess.Popen, store_path: Path, n: int, timeout: float) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"the run ended before it was killed:\n{proc.stderr.read().decode()}")
        if store_path.exists():
            try:
                with ExperienceStore.open(store_path, read_only=True) as store:
                    if len(store) >= n:
                        return len(store)
            except StoreError:
                pass
        time.sleep(0.05)
    pytest.fail(f"no {n} episodes committed within {timeout} s")


@pytest.mark.slow
def test_killed_run_resumes_to_the_uninterrupted_episodes(tmp_path: Path, capsys):
    """SIGKILL a real ``ilrl run`` after a few committed episodes, then ``--resume`` it.

    The stack experiment with seed 0 asks for demonstrations in episodes 1-6
    and 8, so the resumed part has demonstrations too: the teacher's noise
    and the model must continue exactly as in the uninterrupted run.
    """
    needs_sim()
    n = 10
    args = ["run", "stack", "--episodes", str(n), "--seed", "0", "--quiet", "--no-figures"]
    killed = tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": f"{SRC}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "ilrl.cli", *args, "--out", str(killed)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        committed = _wait_for_episodes(proc, killed / STORE_FILENAME, 3, timeout=120)
    finally:
        proc.kill()  # SIGKILL
        proc.wait()
    assert proc.returncode == -9
    with ExperienceStore.open(killed / STORE_FILENAME, read_only=True) as store:
        stored = len(store)
    assert committed <= stored < n, "the run must be killed before its end"
    assert not (killed / "episodes.csv").exists()

    rc, _, _ = run_cli([*args, "--out", str(killed), "--resume"], capsys)
    assert rc == 0
    reference = tmp_path / "reference"
    rc, _, _ = run_cli([*args, "--out", str(reference)], capsys)
    assert rc == 0
    resumed = json.loads((killed / "summary.json").read_text())
    assert resumed["resumed_at_episode"] == stored + 1 and resumed["episodes"] == n
    assert rows_without_time(killed / "episodes.csv") == rows_without_time(
        reference / "episodes.csv"
    )
    ref = json.loads((reference / "summary.json").read_text())
    for key in ("teacher_requests", "demonstrations", "accepted_proposals", "collisions"):
        assert resumed[key] == ref[key]
    with (
        ExperienceStore.open(killed / STORE_FILENAME, read_only=True) as a,
        ExperienceStore.open(reference / STORE_FILENAME, read_only=True) as b,
    ):
        assert list(a.demonstrations()) == list(b.demonstrations())


@pytest.mark.slow
def test_ctrl_c_keeps_the_episodes_and_writes_the_outputs(tmp_path: Path):
    """SIGINT (Ctrl-C) mid-run: exit status 130, outputs for the committed episodes."""
    needs_sim()
    import signal

    out = tmp_path / "int"
    env = {**os.environ, "PYTHONPATH": f"{SRC}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.Popen(
        # Many more episodes than it will run: the signal must land mid-run even
        # when the machine is busy and the store is read late.
        [sys.executable, "-m", "ilrl.cli", "run", "stack", "--episodes", "150", "--out", str(out)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        preexec_fn=_default_sigint,
    )
    try:
        _wait_for_episodes(proc, out / STORE_FILENAME, 2, timeout=120)
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, stderr.decode()
    assert b"--resume" in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] == "interrupted" and not summary["complete"]
    with ExperienceStore.open(out / STORE_FILENAME, read_only=True) as store:
        assert summary["episodes"] == len(store) >= 2
    assert (out / "fig5_decisions.png").exists()


# ---------------------------------------------------- baselines and sweeps
@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["sweep", "stack", "--seeds", "5-3", "--out", "x"], "runs backwards; write 3-5"),
        (["sweep", "stack", "--seeds", "0,a", "--out", "x"], "bad seed 'a'"),
        (["sweep", "stack", "--seeds", "0"], "the following arguments are required: --out"),
        (["sweep", "stack", "--out", "x"], "the following arguments are required: --seeds"),
        (
            ["sweep", "stack", "--seeds", "0", "--out", "x", "--learners", "ilrl,greedy"],
            "unknown learner 'greedy'",
        ),
        (["sweep", "stack", "--seeds", "0", "--out", "x", "--workers", "0"], "positive integer"),
        (["sweep", "stack", "--seeds", "0", "--out", "x", "--backend", "slurm"], "invalid choice"),
        (["run", "stack", "--learner", "greedy"], "invalid choice: 'greedy'"),
    ],
)
def test_bad_sweep_arguments(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_sweep_refusals(tmp_path: Path, capsys, monkeypatch):
    argv = ["sweep", "single-box", "--seeds", "0", "--out", str(tmp_path / "s")]
    rc, _, err = run_cli([*argv, "--ray-address", "auto"], capsys)
    assert rc == 2 and "--ray-address needs --backend ray" in err
    monkeypatch.setitem(sys.modules, "ray", None)  # Ray missing
    rc, _, err = run_cli([*argv, "--backend", "ray"], capsys)
    assert rc == 2 and "pip install 'ilrl[ray]'" in err
    (tmp_path / "s").mkdir()
    (tmp_path / "s" / "notes.txt").write_text("mine")
    rc, _, err = run_cli(argv, capsys)
    assert rc == 2 and "holds no sweep.json" in err


def test_the_teacher_options(tmp_path: Path, capsys):
    pytest.importorskip("ilrl_sorting", exc_type=ModuleNotFoundError)
    out = tmp_path / "own"
    argv = ["run", "sorting-sturdy", "--episodes", "4", "--out", str(out), "--no-figures"]
    rc, _, err = run_cli(
        [*argv, "--teacher-approves", "own-plan", "--teacher-mistakes", "0.2"], capsys
    )
    assert rc == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["teacher_mistakes"], summary["teacher_approves"]) == (0.2, "own-plan")
    # The stored settings are kept on resume; other ones are refused.
    rc, _, err = run_cli(
        ["run", "sorting-sturdy", "--episodes", "5", "--out", str(out), "--resume"], capsys
    )
    assert rc == 0, err
    rc, _, err = run_cli(
        [*argv[:3], "6", *argv[4:], "--resume", "--teacher-mistakes", "0.1"], capsys
    )
    assert rc == 2 and "teacher.mistakes: stored 0.2, requested 0.1" in err


def test_run_a_baseline(tmp_path: Path, capsys):
    needs_sim()
    out = tmp_path / "demo-only"
    argv = ["run", "single-box", "--episodes", "2", "--learner", "always-demo", "--out", str(out)]
    rc, stdout, _ = run_cli([*argv, "--no-figures"], capsys)
    assert rc == 0 and "single-box, seed 0, learner always-demo: 2 episodes" in stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["learner"] == "always-demo" and summary["demonstrations"] == 2
    rc, _, err = run_cli(
        ["run", "single-box", "--episodes", "3", "--out", str(out), "--resume"], capsys
    )
    assert rc == 2 and "learner: stored 'always-demo', requested 'ilrl'" in err


def test_a_sweep_from_the_command_line(tmp_path: Path, capsys):
    needs_sim()
    out = tmp_path / "sweep"
    argv = ["sweep", "single-box", "--seeds", "0-1", "--episodes", "2", "--learners",
            "always-demo", "--workers", "2", "--out", str(out)]  # fmt: skip
    rc, stdout, stderr = run_cli(argv, capsys)
    assert rc == 0, stderr
    assert "| always-demo | 2/2 | 2 [2, 2] | 2 [2, 2] | 0 [0, 0] |" in stdout
    assert "sweep of 2 runs: 2 run, 0 already complete, 0 not complete; wall time" in stdout
    assert "run/s" in stderr or "s/run" in stderr  # the progress bar
    assert {p.name for p in out.iterdir()} >= {"sweep.md", "sweep.csv", "runs.csv", "sweep.json"}
    rc, stdout, _ = run_cli([*argv, "--quiet"], capsys)
    assert rc == 0 and stdout == ""
    rc, stdout, _ = run_cli(argv, capsys)
    assert rc == 0 and "2 already complete" in stdout
    rc, _, err = run_cli([*argv[:-2], "--episodes", "3", "--out", str(out)], capsys)
    assert rc == 2 and "holds a different sweep" in err and "--force" in err


@pytest.mark.slow
def test_ctrl_c_stops_a_sweep_and_the_same_command_resumes_it(tmp_path: Path, capsys):
    """SIGINT mid-sweep: exit status 130, the runs' outputs written, then a rerun completes it."""
    needs_sim()
    import signal

    out = tmp_path / "sweep"
    # Enough episodes that the signal lands mid-sweep on a busy machine.
    argv = ["sweep", "stack", "--seeds", "0-1", "--episodes", "120", "--learners", "ilrl",
            "--workers", "2", "--out", str(out)]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": f"{SRC}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "ilrl.cli", *argv],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        preexec_fn=_default_sigint,
    )
    try:
        _wait_for_episodes(proc, out / "ilrl" / "seed-0" / STORE_FILENAME, 2, timeout=120)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=90)
    finally:
        proc.kill()
    assert proc.returncode == 130, stderr.decode()
    assert b"rerun the same command" in stderr
    summary = json.loads((out / "ilrl" / "seed-0" / "summary.json").read_text())
    assert summary["interrupted"] == "interrupted" and not summary["complete"]
    stopped_at = summary["episodes"]
    assert b"ilrl seed 0: interrupted" in stderr
    rc, stdout, _ = run_cli(argv, capsys)
    assert rc == 0 and "0 not complete" in stdout
    summary = json.loads((out / "ilrl" / "seed-0" / "summary.json").read_text())
    assert summary["complete"] and summary["resumed_at_episode"] == stopped_at + 1


# ------------------------------------------------------- PyBullet's banners
PYBULLET_BANNERS = ("argv[0]", "build time")


@pytest.mark.parametrize("quiet", [True, False], ids=["quiet", "report"])
def test_a_run_prints_only_its_own_lines(tmp_path: Path, quiet: bool):
    """PyBullet's build-time and ``argv[0]=`` banners reach neither stdout nor stderr.

    They are printed by C code when pybullet is imported and when it connects,
    so only a real process shows them (pytest's capture would not).
    """
    needs_sim()
    out = tmp_path / "run"
    argv = ["run", "stack", "--episodes", "2", "--out", str(out), "--no-figures"]
    argv += ["--quiet"] if quiet else []
    env = {**os.environ, "PYTHONPATH": f"{SRC}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    result = subprocess.run(
        [sys.executable, "-m", "ilrl.cli", *argv],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    for banner in PYBULLET_BANNERS:
        assert banner not in result.stdout and banner not in result.stderr, banner
    if quiet:
        # --quiet: no progress bar and no report.
        assert result.stdout == "" and result.stderr == ""
    else:
        lines = result.stdout.splitlines()
        assert lines[0] == f"stack, seed 0: 2 episodes in {out}"
        assert lines[1].startswith("  teacher requests 2 ")
        assert lines[-1] == "wrote config.toml, episodes.csv, summary.json"
        assert len(lines) == 6, result.stdout
