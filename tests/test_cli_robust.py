"""Issue 29 at the command line: every path argument, and what a probe found, in one line.

All through :func:`ilrl.cli.main` in this process: an argument the parser
refuses exits 2 with argparse's usage line and one error line.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from ilrl.cli import main
from ilrl.store import ExperienceStore

LONG = "a" * 300  # over the 255 bytes a name may have


def refused(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as caught:
        main(argv)
    assert caught.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "Errno" not in err
    lines = [line for line in err.splitlines() if "error:" in line]
    assert len(lines) == 1, err
    return lines[0]


@pytest.mark.parametrize(
    ("argv", "argument"),
    [
        (["run", "single-box", "--out", "{tmp}/" + LONG], "--out"),
        (["run", "single-box", "--config", "{tmp}/" + LONG + ".toml"], "--config"),
        (["run", "single-box", "--out", "{tmp}/" + LONG + "/run", "--resume"], "--out"),
        (["replay", "{tmp}/" + LONG, "--episode", "1", "--out", "x.gif"], "DIR"),
        (["replay", "{tmp}", "--episode", "1", "--out", "{tmp}/" + LONG + ".gif"], "--out"),
        (["policy-map", "{tmp}/" + LONG], "DIR"),
        (["policy-map", "{tmp}", "--out", "{tmp}/" + LONG + ".png"], "--out"),
        (["sweep", "single-box", "--seeds", "0", "--out", "{tmp}/" + LONG + "/x"], "--out"),
        (["sweep", "single-box", "--seeds", "0", "--out", "x", "--config", LONG], "--config"),
    ],
)
def test_a_name_over_255_bytes_in_any_path_argument_is_refused(tmp_path, capsys, argv, argument):
    line = refused([a.replace("{tmp}", str(tmp_path)) for a in argv], capsys)
    assert f"argument {argument}: " in line and "is 30" in line and "at most 255 bytes" in line
    assert len(line) < 500


def test_demo_refuses_a_max_length_of_zero(capsys):
    assert "expected a positive integer, got 0" in refused(["demo", "--max-length", "0"], capsys)


def test_sweep_seeds_are_bounded_and_parse_at_once(capsys):
    line = refused(["sweep", "single-box", "--seeds", "0-100000", "--out", "x"], capsys)
    assert "more than 10000 seeds" in line


def test_an_os_error_nobody_named_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch):
    # The last net of main(): an OSError of the file system anywhere below it.
    import ilrl.cli

    def tasks(args):
        raise OSError(28, "No space left on device", str(tmp_path / "x"))

    monkeypatch.setattr(ilrl.cli, "_tasks", tasks)
    assert main(["tasks"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("ilrl tasks: error: no space left")


def test_replay_suggests_a_named_gif_for_a_bare_suffix(tmp_path, capsys):
    path = tmp_path / "experience.sqlite"
    ExperienceStore.create(path, experiment="single-box", seed=0).close()
    assert main(["replay", str(tmp_path), "--episode", "1", "--out", ".gif"]) == 2
    err = capsys.readouterr().err
    assert err == "ilrl replay: error: --out .gif: give a .gif or .mp4 file, e.g. ep.gif\n"


def _stored_run(tmp_path: Path, **meta: str) -> Path:
    """A store whose meta holds a valid single-box run's config, then ``meta`` edited in."""
    from ilrl.experiments.config import default_config
    from ilrl.experiments.run import _run_config

    path = tmp_path / "run" / "experience.sqlite"
    config = _run_config(default_config("single-box"), "scripted")
    ExperienceStore.create(path, experiment="single-box", seed=0, config=config).close()
    conn = sqlite3.connect(path)
    with conn:
        for key, value in meta.items():
            conn.execute("UPDATE meta SET value = ? WHERE key = ?", (value, key))
    conn.close()
    return path.parent


@pytest.mark.parametrize(
    ("meta", "words"),
    [
        ({"seed": "-4"}, "seed -4 is negative"),
        ({"config": "[1, 2]"}, "'config' is a JSON list"),
        ({"config": '{"name": "single-box", "learner": {"max_length": -3}}'}, "max_length"),
    ],
)
@pytest.mark.parametrize("command", ["replay", "policy-map"])
def test_replay_and_policy_map_refuse_a_tampered_store_in_one_line(
    tmp_path, capsys, meta, words, command
):
    run = _stored_run(tmp_path, **meta)
    argv = [command, str(run)] + (
        ["--episode", "1", "--out", "x.gif"] if command == "replay" else []
    )
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"ilrl {command}: error: ") and words in err


def test_replay_refuses_a_gap_in_the_episodes(tmp_path, capsys):
    from test_store import episode

    run = _stored_run(tmp_path)
    with ExperienceStore.open(run / "experience.sqlite") as store:
        for n in (1, 2, 3):
            store.append(episode(n))
    conn = sqlite3.connect(run / "experience.sqlite")
    with conn:
        conn.execute("DELETE FROM episodes WHERE episode = 2")
    conn.close()
    for n in (1, 2, 3):
        assert main(["replay", str(run), "--episode", str(n), "--out", "x.gif"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "holds 2 episodes numbered up to 3: some are missing" in err
