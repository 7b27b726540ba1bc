"""Issue 16: no input takes the machine down, no run is stuck, no output lands outside --out."""

from __future__ import annotations

import json
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)

from ilrl.cli import EXIT_CODES, build_parser, main
from ilrl.experiments import RunError, run_experiment
from ilrl.experiments.config import MAX_EPISODES, ConfigError, load_config
from ilrl.experiments.run import RunCrash
from ilrl.files import LOCK_FILENAME, directory_lock
from ilrl.store import STORE_FILENAME, ExperienceStore, StoreError

SRC = Path(__file__).resolve().parents[2] / "src"
EPISODES = 3


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    """A finished 3-episode single-box run (copy it before changing it)."""
    out = tmp_path_factory.mktemp("rel") / "sb"
    run_experiment("single-box", out, seed=0, episodes=EPISODES, figures=False)
    return out


def copy_run(run: Path, to: Path) -> Path:
    shutil.copytree(run, to)
    (to / LOCK_FILENAME).unlink(missing_ok=True)
    for sidecar in ("-wal", "-shm"):  # a reader of the finished run may have left them, empty
        path = to / (STORE_FILENAME + sidecar)
        if path.exists() and (sidecar == "-shm" or path.stat().st_size == 0):
            path.unlink()
    return to


def cli(argv: list[str], capsys) -> tuple[int, str, str]:
    rc = main(argv)
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


# ------------------------------------------------ item 3: max_length vs the plan
def test_max_length_below_the_longest_plan_is_refused_at_start(tmp_path: Path, capsys):
    config = tmp_path / "short.toml"
    config.write_text("[learner]\nmax_length = 5\n")
    with pytest.raises(ConfigError, match=r"short\.toml: \[learner\] max_length: 5 .*\(7 steps\)"):
        load_config(config, "stack")
    assert load_config(config, "single-box").learner.max_length == 5  # 3 steps fit
    argv = ["run", "stack", "--config", str(config), "--out", str(tmp_path / "o")]
    rc, _, err = cli(argv, capsys)
    assert rc == 2 and "give max_length = 7 or more" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------- item 4: the lock
def test_a_second_writer_is_refused_with_the_holders_pid(tmp_path: Path, finished: Path):
    out = copy_run(finished, tmp_path / "r")
    with directory_lock(out):
        for kwargs in ({"resume": True}, {"force": True}, {}):
            with pytest.raises(RunError, match=rf"in use: another ilrl run \(pid {os.getpid()}\)"):
                run_experiment("single-box", out, episodes=EPISODES, figures=False, **kwargs)
    # Released: the run can be used again (resuming a finished run changes nothing).
    run_experiment("single-box", out, episodes=EPISODES, resume=True, figures=False)


def test_the_lock_is_held_across_processes(tmp_path: Path):
    out = tmp_path / "r"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from ilrl.files import directory_lock\n"
            f"with directory_lock({str(out)!r}):\n"
            "    print('held', flush=True); time.sleep(60)",
        ],
        env={**os.environ, "PYTHONPATH": str(SRC)},
        stdout=subprocess.PIPE,
    )
    try:
        assert holder.stdout.readline().strip() == b"held"
        with pytest.raises(RunError, match=rf"pid {holder.pid}\)"):
            run_experiment("single-box", out, episodes=1, figures=False)
    finally:
        holder.kill()
        holder.wait()
    run_experiment("single-box", out, episodes=1, figures=False)  # the kernel dropped it


def test_a_second_sweep_into_one_directory_is_refused(tmp_path: Path):
    from ilrl.experiments.sweep import SweepError, run_sweep

    out = tmp_path / "s"
    with directory_lock(out, "sweep"), pytest.raises(SweepError, match=r"another ilrl sweep"):
        run_sweep("single-box", out, seeds=[0], learners=["ilrl"], episodes=1, workers=1)


# ------------------------------------------------------ item 5: symlinks in --out
def test_planted_symlinks_never_redirect_a_write(tmp_path: Path, finished: Path):
    outside = tmp_path / "outside"
    outside.mkdir()
    victims = {name: outside / name for name in ("summary.json", "episodes.csv", "config.toml")}
    for victim in victims.values():
        victim.write_text("precious")
    out = tmp_path / "r"
    out.mkdir()
    for name, victim in victims.items():
        (out / name).symlink_to(victim)
    stale = out / ".episodes.csv.0123abcd.tmp"  # a temporary's name, pointing outside
    stale.symlink_to(outside / "summary.json")
    run_experiment("single-box", out, episodes=1, force=True, figures=False)
    for name, victim in victims.items():
        assert victim.read_text() == "precious"
        assert (out / name).is_file() and not (out / name).is_symlink()
    assert stale.is_symlink()  # not followed, and not removed as if it were ours
    assert sorted(p.name for p in outside.iterdir()) == sorted(victims)
    # A symlink at the lock's name is refused, not followed.
    other = tmp_path / "r2"
    other.mkdir()
    (other / LOCK_FILENAME).symlink_to(outside / "summary.json")
    with pytest.raises(RunError, match="lock file"):
        run_experiment("single-box", other, episodes=1, figures=False)
    assert victims["summary.json"].read_text() == "precious"


# ------------------------------------------ items 6 and 9: resume and its hints
def test_resume_keeps_the_requested_episode_count_and_a_finished_run_is_left_alone(
    tmp_path: Path, finished: Path, capsys
):
    out = copy_run(finished, tmp_path / "r")

    def outputs() -> dict[str, bytes]:
        return {p.name: p.read_bytes() for p in out.iterdir() if "sqlite" not in p.name}

    before = outputs()
    (out / ".episodes.csv.deadbeef.tmp").write_text("half a csv")  # a kill during export
    # No --episodes: the run's 3, not the experiment's default of 60.
    rc, out_text, _ = cli(["run", "single-box", "--out", str(out), "--resume"], capsys)
    assert rc == 0 and "already complete" in out_text
    with ExperienceStore.open(out / STORE_FILENAME, read_only=True) as store:
        assert len(store) == EPISODES and store.run_info["requested_episodes"] == EPISODES
    after = outputs()
    assert after == {**before, LOCK_FILENAME: after[LOCK_FILENAME]}  # the stale .tmp is gone
    # Growing it is still allowed, and remembered.
    run_experiment("single-box", out, episodes=EPISODES + 1, resume=True, figures=False)
    with ExperienceStore.open(out / STORE_FILENAME, read_only=True) as store:
        assert store.run_info["requested_episodes"] == EPISODES + 1


def test_a_crash_in_an_episode_keeps_the_outputs_and_the_resume_warns(
    tmp_path: Path, monkeypatch, capsys
):
    from ilrl.learner import InteractiveLearner

    real = InteractiveLearner.run_episode

    def crash_at_2(self):
        if self.next_episode == 2:
            raise ZeroDivisionError("boom")
        return real(self)

    monkeypatch.setattr(InteractiveLearner, "run_episode", crash_at_2)
    out = tmp_path / "c"
    rc, _, err = cli(
        ["run", "single-box", "--episodes", "3", "--out", str(out), "--quiet", "--no-figures"],
        capsys,
    )
    assert rc == 1
    assert "episode 2 crashed: ZeroDivisionError: boom" in err and "--resume would crash" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes"] == 1 and summary["interrupted"] == "crashed"
    assert (out / "episodes.csv").exists()
    with pytest.raises(RunCrash) as info:
        run_experiment("single-box", out, resume=True, figures=False)
    assert info.value.episode == 2
    assert "episode 2 crashed when this run was last continued" in capsys.readouterr().err
    monkeypatch.setattr(InteractiveLearner, "run_episode", real)  # "fixed"
    result = run_experiment("single-box", out, resume=True, figures=False)
    assert result.summary["episodes"] == 3 and result.summary["complete"]
    with ExperienceStore.open(out / STORE_FILENAME, read_only=True) as store:
        assert "crash" not in store.run_info


@pytest.mark.slow
def test_sigterm_is_handled_as_ctrl_c(tmp_path: Path):
    out = tmp_path / "term"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "ilrl.cli",
            *("run", "single-box", "--episodes", "40"),
            *("--out", str(out), "--quiet", "--no-figures"),
        ],
        env={**os.environ, "PYTHONPATH": str(SRC)},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            try:
                with ExperienceStore.open(out / STORE_FILENAME, read_only=True) as store:
                    if len(store) >= 2:
                        break
            except (StoreError, FileNotFoundError, sqlite3.Error):
                pass
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        _, stderr = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 143, stderr.decode()
    assert b"--episodes 40 --resume" in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] == "terminated" and not summary["complete"]
    with ExperienceStore.open(out / STORE_FILENAME, read_only=True) as store:
        assert summary["episodes"] == len(store) >= 2


# ------------------------------------------------------------- item 8: the store
def test_a_read_only_store_is_refused_before_anything_is_written(
    tmp_path: Path, finished: Path, monkeypatch
):
    out = copy_run(finished, tmp_path / "r")
    path = out / STORE_FILENAME
    real_access = os.access
    monkeypatch.setattr(
        os, "access", lambda p, mode: False if Path(p) == path else real_access(p, mode)
    )
    with pytest.raises(StoreError, match="is read-only; make it writable"):
        ExperienceStore.open(path)
    with pytest.raises(RunError, match="read-only"):
        run_experiment("single-box", out, episodes=5, resume=True, figures=False)
    assert not (out / (STORE_FILENAME + "-wal")).exists()
    ExperienceStore.open(path, read_only=True).close()  # reading is fine


def test_the_store_file_alone_holds_every_episode_after_close(tmp_path: Path, finished: Path):
    assert not (finished / (STORE_FILENAME + "-wal")).exists() or (
        (finished / (STORE_FILENAME + "-wal")).stat().st_size == 0
    )
    alone = tmp_path / "alone.sqlite"
    shutil.copyfile(finished / STORE_FILENAME, alone)
    with ExperienceStore.open(alone, read_only=True) as store:
        assert len(store) == EPISODES


def _edit(path: Path, sql: str, *params) -> None:
    conn = sqlite3.connect(path)
    with conn:
        conn.execute(sql, params)
    conn.close()


@pytest.mark.parametrize(
    ("sql", "params", "message"),
    [
        (
            "UPDATE episodes SET executed = ?1, proposal = ?1 WHERE episode = 2",
            ("fly:rest",),
            r"episode 2: its (proposal|executed) sequence is unusable: .*'fly'",
        ),
        (
            "UPDATE episodes SET executed = ?1, proposal = ?1 WHERE episode = 2",
            (" ".join(["retract:rest"] * 13),),
            r"episode 2: its (proposal|executed) sequence is unusable: .*13 steps",
        ),
        ("DELETE FROM episodes WHERE episode = 2 AND ? = 1", (1,), r"episode 2 is missing"),
        (
            "UPDATE episodes SET state = ? WHERE episode = 3",
            ("[0.1, 0.2]",),
            r"episode 3: its state has 2 features",
        ),
        (
            "UPDATE episodes SET state = ? WHERE episode = 1",
            ("not json",),
            r"episode 1's state is not JSON",
        ),
    ],
)
def test_a_bad_row_is_one_store_error_naming_the_store_and_the_episode(
    tmp_path: Path, finished: Path, capsys, sql, params, message
):
    out = copy_run(finished, tmp_path / "r")
    path = out / STORE_FILENAME
    if "DELETE" in sql:
        _edit(path, "DELETE FROM demonstrations WHERE episode = 2")
    _edit(path, sql, *params)
    rc, _, err = cli(
        ["run", "single-box", "--out", str(out), "--resume", "--episodes", "5", "--no-figures"],
        capsys,
    )
    assert rc == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert str(path) in err
    import re

    assert re.search(message, err), err


# ----------------------------------------------------- item 10: messages, not tracebacks
@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["run", "single-box", "--out", ""], "an empty path"),
        (["run", "single-box", "--out", "  "], "an empty path"),
        (["run", "single-box", "--episodes", "9" * 23], f"at most {MAX_EPISODES} episodes"),
        (["run", "single-box", "--episodes", str(MAX_EPISODES + 1)], "at most"),
        (["sweep", "single-box", "--seeds", "0", "--out", ""], "an empty path"),
    ],
)
def test_bad_arguments_get_a_message(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_empty_out_is_refused_by_the_api(tmp_path: Path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(RunError, match="--out is empty"):
        run_experiment("single-box", "", episodes=1)
    assert list(tmp_path.iterdir()) == []


def test_policy_map_into_a_missing_directory(tmp_path: Path, finished: Path, capsys):
    target = tmp_path / "missingdir" / "x.png"
    rc, _, err = cli(["policy-map", str(finished), "--out", str(target), "--grid", "2"], capsys)
    assert rc == 2 and "missingdir does not exist" in err


def test_an_unreadable_config_is_a_message(tmp_path: Path, monkeypatch, capsys):
    config = tmp_path / "c.toml"
    config.write_text("[learner]\n")
    real = Path.open

    def refuse(self, *args, **kwargs):
        if self == config:
            raise PermissionError(13, "Permission denied", str(self))
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Path, "open", refuse)
    rc, _, err = cli(["run", "single-box", "--config", str(config)], capsys)
    assert rc == 2 and "cannot read the file: permission denied" in err


def test_ctrl_c_during_start_up_exits_130_without_a_traceback(monkeypatch, capsys):
    import ilrl.cli

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(ilrl.cli, "build_parser", interrupted)
    assert main(["tasks"]) == 130
    assert capsys.readouterr().err == "interrupted\n"


def test_exit_codes_are_documented():
    text = build_parser()._subparsers._group_actions[0].choices["run"].format_help()
    for code in EXIT_CODES:
        assert f"{code} " in text
    assert "3 the teacher quit" in " ".join(text.split())
