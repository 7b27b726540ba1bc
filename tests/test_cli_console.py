"""The command line of the teaching console and of the simulator's window: refusals in words."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest

from ilrl.cli import main


def test_host_and_port_are_for_the_web_teacher(tmp_path: Path, capsys):
    assert main(["run", "single-box", "--port", "0", "--out", str(tmp_path / "r")]) == 2
    assert "--host and --port are for --teacher web" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("port", ["-1", "70000", "http"])
def test_a_bad_port_is_refused(port, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["run", "single-box", "--teacher", "web", "--port", port])
    assert exc.value.code == 2 and "--port" in capsys.readouterr().err


def test_gui_without_a_display_is_refused(tmp_path: Path, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["run", "single-box", "--gui", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "--gui opens the simulator's window, but there is no display" in err
    assert not (tmp_path / "r").exists()


def test_a_port_in_use_is_named(tmp_path: Path, capsys):
    pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
    pytest.importorskip("uvicorn", exc_type=ModuleNotFoundError)
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        port = taken.getsockname()[1]
        argv = ["run", "single-box", "--teacher", "web", "--port", str(port), "--quiet"]
        rc = main([*argv, "--out", str(tmp_path / "r"), "--no-figures"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert f"cannot listen on 127.0.0.1:{port}" in err and "--port 0 picks a free one" in err


def test_the_tasks_list_offers_the_web_teacher(capsys):
    assert main(["tasks"]) == 0
    out = capsys.readouterr().out
    assert "teachers: scripted, terminal, web" in out  # the tabletop's own console
    # The Panda builds none: it gets the one made from the task contract.
    panda = out.split("panda: ", 1)[1].splitlines()[1]
    assert panda.startswith("  teachers: scripted, web;"), panda


@pytest.mark.slow
def test_gui_opens_the_simulators_window_where_there_is_a_display(tmp_path: Path):
    """Under a virtual X display (xvfb, which make install installs), the same run as headless."""
    import os
    import shutil
    import subprocess
    import sys

    pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
    xvfb = shutil.which("xvfb-run")
    assert xvfb, "xvfb-run is missing: make install installs it (apt-get install xvfb)"
    src = str(Path(__file__).resolve().parents[1] / "src")
    env = {**os.environ, "PYTHONPATH": src}
    env.pop("DISPLAY", None)
    runs = {}
    for name, prefix in (("gui", [xvfb, "-a", "-s", "-screen 0 800x600x24"]), ("direct", [])):
        argv = [sys.executable, "-m", "ilrl.cli", "run", "single-box", "--episodes", "1"]
        argv += ["--out", str(tmp_path / name), "--quiet", "--no-figures"]
        argv += ["--gui"] if name == "gui" else []
        proc = subprocess.run(
            [*prefix, *argv], env=env, capture_output=True, text=True, timeout=300
        )
        assert proc.returncode == 0, proc.stderr
        runs[name] = proc
    assert "GL_VERSION" in runs["gui"].stdout + runs["gui"].stderr  # PyBullet's window opened
    from ilrl.store import ExperienceStore

    rewards = {}
    for name in runs:
        with ExperienceStore.open(tmp_path / name / "experience.sqlite", read_only=True) as s:
            rewards[name] = [(str(e.executed), e.reward) for e in s.episodes()]
    assert rewards["gui"] == rewards["direct"]
